"""`reproduce --scale smoke`: every experiment behind docs/results.md at toy size, every table and figure
rendered with its rows, a second invocation skipping what is there, and the docs' generated blocks."""
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from dpo_ros.experiments.cli import main
from dpo_ros.experiments.provenance import code_commit
from dpo_ros.experiments.render import FIGURE_PARTS, replace_blocks, update_docs

ROWS = {"minigolf": 6, "double-integrator": 6, "fault-suite": 15 + 2, "robot-thesis": 4, "cartpole": 2,
        "ros-demo": 1, "cost": 6 + 1}  # the suite's 15 combinations, the mid-run faults (20°, −35°); the cart-pole's
# motor fault in both modes; the cost table's parts, total
REPRODUCE_DOMAIN = 10  # below the smoke suite's 20-83, the ping-pong's 30-69 and the harness's 84-101


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "smoke"
    # The demo part's bringup takes its domain from the environment: one no other test uses, as
    # the ROS test files may run beside this one (`make test` runs two pytest-xdist workers).
    with pytest.MonkeyPatch.context() as env:
        env.setenv("ROS_DOMAIN_ID", str(REPRODUCE_DOMAIN))
        assert main(["reproduce", "--scale", "smoke", "--out", str(out)]) == 0
    return out


def table_rows(path):
    """The data rows of every markdown table in the file (header and rule lines left out)."""
    lines = [line for line in path.read_text().splitlines() if line.startswith("|")]
    return [line for line in lines if not line.startswith("|---") and not line.startswith(("| run ", "| algo",
                                                                                          "| algorithm", "| part"))]


def test_every_table_renders_with_its_rows_and_their_commit(smoke):
    commit = code_commit()
    for name, count in ROWS.items():
        rows = table_rows(smoke / "tables" / f"{name}.md")
        assert len(rows) == count, name
        assert all(commit in row for row in rows if not row.startswith("| total")), name
    demo = table_rows(smoke / "tables" / "ros-demo.md")[0]
    # the demo runs the suite's dpo episodic 20° config on seed 0: over ROS the same θ sequence, no random action
    assert "byte-identical" in demo and "0, 0 |" in demo


def test_every_figure_renders(smoke):
    for name in FIGURE_PARTS:
        with Image.open(smoke / "figures" / name) as image:
            assert image.size[0] > 300 and image.size[1] > 200, name
            assert len(np.unique(np.asarray(image.convert("L")))) > 10, name  # something is drawn


def test_a_second_run_skips_every_part_and_renders_the_same_tables(smoke, capsys):
    before = {p.name: p.read_text() for p in (smoke / "tables").iterdir() if p.name != "cost.md"}
    manifest = json.loads((smoke / "reproduce.json").read_text())
    assert main(["reproduce", "--scale", "smoke", "--out", str(smoke)]) == 0
    assert capsys.readouterr().out.count("finished earlier") == 6  # every part of PARTS
    assert json.loads((smoke / "reproduce.json").read_text()) == manifest
    assert {p.name: p.read_text() for p in (smoke / "tables").iterdir() if p.name != "cost.md"} == before


def test_another_scale_into_the_same_directory_is_refused(smoke, capsys):
    assert main(["reproduce", "--scale", "full", "--out", str(smoke)]) == 2
    assert "--scale smoke" in capsys.readouterr().err


DOC = """# Results
Prose that stays.
<!-- reproduce:minigolf -->
| old | table |
<!-- /reproduce:minigolf -->
More prose.
<!-- reproduce:nosuch -->
kept as it is
<!-- /reproduce:nosuch -->
"""


def test_only_the_generated_blocks_change():
    text, replaced = replace_blocks(DOC, {"minigolf": "| new |\n", "cost": "| unused |\n"})
    assert replaced == ["minigolf"]
    assert text == DOC.replace("| old | table |\n", "| new |\n")


def test_update_docs_takes_only_a_full_reproduction(smoke, tmp_path):
    doc = tmp_path / "results.md"
    doc.write_text(DOC)
    with pytest.raises(ValueError, match="only --scale full"):
        update_docs(smoke, doc)
    full = tmp_path / "full"
    shutil.copytree(smoke, full, ignore=shutil.ignore_patterns("bag", "runs", "seeds"))
    manifest = json.loads((full / "reproduce.json").read_text())
    (full / "reproduce.json").write_text(json.dumps({**manifest, "scale": "full"}))
    (tmp_path / "figures").mkdir()
    assert update_docs(full, doc, ["minigolf"]) == ["minigolf"]
    assert (full / "tables" / "minigolf.md").read_text() in doc.read_text() and "Prose that stays." in doc.read_text()
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["minigolf.png"]

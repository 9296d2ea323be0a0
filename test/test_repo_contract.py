"""The README's two commands are what CI runs, the package metadata parses as ROS expects, and the learner has no
random number generator."""
import io
import re
import tokenize
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"^\s*(make \w+)\s*$", readme, flags=re.M)
    assert commands[:2] == ["make demo", "make test"], commands
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.lstrip().startswith("#")]
    assert "make test" in ci


def test_package_xml_is_format_3_ament_python_with_a_real_maintainer():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "dpo_ros"
    assert root.find("export/build_type").text == "ament_python"
    email = root.find("maintainer").get("email")
    assert re.fullmatch(r"[^@\s]+@[^@\s]+\.[a-z]{2,}", email)


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    cfg = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/dpo_ros" in cfg
    assert "install_scripts=$base/lib/dpo_ros" in cfg
    assert (ROOT / "resource" / "dpo_ros").exists()


def code_names(path: Path) -> set[str]:
    """Every name token of a Python file, comments and strings left out."""
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    return {tok.string for tok in tokens if tok.type == tokenize.NAME}


def test_no_random_number_generator_in_the_learner_or_the_nodes():
    # Determinism and "zero random actions" rest on it: nothing in core, the adaptation loop (its excitation
    # design included), the nodes, the robot interface or the learner's shared modules may draw.
    banned = {"random", "default_rng", "SeedSequence", "Generator", "RandomState", "secrets"}
    parts = ("core", "adaptation", "nodes", "interface", "learning")
    files = [f for part in parts for f in sorted((ROOT / "dpo_ros" / part).glob("*.py"))]
    assert len(files) > 10
    found = {str(f.relative_to(ROOT)): sorted(code_names(f) & banned) for f in files}
    assert {f: names for f, names in found.items() if names} == {}

"""Recovery is defined only where the fault measurably changes the return; finished seeds survive any later failure."""
import json

import pytest

from dpo_ros.experiments import runner
from dpo_ros.experiments.cli import main
from dpo_ros.experiments.recovery import recovery

REFS = {"prefault_return": 4.0, "postfault_return": 3.0, "prefault_se": 0.06, "postfault_se": 0.08}


def test_recovery_known_answers():
    assert recovery(3.9, REFS) == (pytest.approx(0.9), "")
    assert recovery(2.5, REFS)[0] == pytest.approx(-0.5)  # worse than the fault: negative


@pytest.mark.parametrize("post", [4.0, 3.95, 3.901])  # equal, or closer than the SE of the difference (0.1)
def test_recovery_is_undefined_when_the_fault_changes_nothing_measurable(post):
    value, why = recovery(3.9, {**REFS, "postfault_return": post})
    assert value is None and "undefined" in why and "pre-fault 4.000" in why


def test_recovery_is_defined_just_beyond_the_standard_error():
    assert recovery(3.9, {**REFS, "postfault_return": 3.89})[0] == pytest.approx(0.01 / 0.11)


NOFAULT = ["run", "robot-adaptation", "--algo", "dpo", "--seeds", "1", "--iterations", "2",
           "--set", "env.compass_offset_deg=0", "--set", "reference.episodes=5",
           "--set", "batch.episodes=2", "--set", "batch.steps=50"]


def test_a_run_without_a_fault_writes_its_summary_with_recovery_undefined(tmp_path):
    assert main(NOFAULT + ["--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    s, ref = summary["summary"], summary["reference"]
    assert ref["prefault_return"] == ref["postfault_return"]  # the same episodes, no fault
    assert s["recovery"] is None and "undefined" in s["recovery_note"]
    assert s["final_minus_prefault"] == pytest.approx(s["return_final"] - ref["prefault_return"])
    assert (tmp_path / "thetas_seed0.json").is_file()
    assert main(["table", str(tmp_path)]) == 0  # the table shows a dash for an undefined recovery


def test_a_failing_summary_loses_no_finished_seed_and_resume_completes_it(tmp_path, monkeypatch):
    out = tmp_path / "run"
    real_summarise, real_run_seed = runner.summarise, runner.run_seed

    def broken(config, results):
        raise RuntimeError("planted failure in summarise")

    monkeypatch.setattr(runner, "summarise", broken)
    with pytest.raises(RuntimeError, match="planted"):
        main(NOFAULT + ["--seeds", "2", "--workers", "1", "--out", str(out)])
    assert sorted(p.name for p in (out / "seeds").iterdir()) == ["seed0.json", "seed1.json"]
    assert all((out / f"thetas_seed{s}.json").is_file() for s in (0, 1)) and not (out / "summary.json").exists()

    monkeypatch.setattr(runner, "summarise", real_summarise)
    reran = []
    monkeypatch.setattr(runner, "run_seed", lambda *a, **k: reran.append(a[1]) or real_run_seed(*a, **k))
    assert main(NOFAULT + ["--seeds", "2", "--workers", "1", "--out", str(out), "--resume"]) == 0
    assert reran == [] and (out / "summary.json").is_file()
    assert json.loads((out / "summary.json").read_text())["seeds"] == [0, 1]


def test_the_incumbent_fields_are_the_mean_measurement_against_the_references():
    from dpo_ros.learning.summary import add_incumbent

    summary = {"summary": {}, "reference": {"prefault_return": 4.0, "postfault_return": 2.0}}
    add_incumbent(summary, [{"return": 3.0}, {"return": 4.0}])
    assert summary["summary"] == {"incumbent_return": 3.5, "incumbent_recovery": 0.75,
                                  "incumbent_minus_prefault": -0.5}

"""tools/stress_ros_tests.py: the failure counts it reports, and the hogs it never leaves behind."""
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("stress_ros_tests", ROOT / "tools" / "stress_ros_tests.py")
stress = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stress)

JUNIT = """<?xml version="1.0" encoding="utf-8"?><testsuites><testsuite name="pytest">
<testcase classname="test.test_a" name="test_passes" time="0.1"/>
<testcase classname="test.test_a" name="test_fails" time="0.1"><failure message="boom">trace</failure></testcase>
<testcase classname="test.test_b" name="test_errs[x]" time="0.1"><error message="fixture">trace</error></testcase>
<testcase classname="test.test_b" name="test_skips" time="0.0"><skipped message="no"/></testcase>
</testsuite></testsuites>"""


def test_outcomes_name_each_test_by_file_and_count_an_error_as_a_failure(tmp_path):
    (tmp_path / "run.xml").write_text(JUNIT)
    assert stress.outcomes(tmp_path / "run.xml") == {
        "test/test_a.py::test_passes": "passed", "test/test_a.py::test_fails": "failed",
        "test/test_b.py::test_errs[x]": "failed", "test/test_b.py::test_skips": "skipped"}


def test_tally_counts_failures_per_test_over_the_runs_it_took_part_in():
    runs = [{"a": "passed", "b": "failed", "c": "skipped"}, {"a": "failed", "b": "failed", "c": "skipped"},
            {"a": "passed"}]
    taken, failed = stress.tally(runs)
    assert (taken["a"], failed["a"], taken["b"], failed["b"], taken["c"]) == (3, 1, 2, 2, 0)
    assert re.search(r"^a +1/3$", stress.report(taken, failed, [1.0, 2.0, 3.0]), re.M)


def test_a_run_with_a_failing_test_reports_it_and_exits_non_zero(tmp_path, capsys):
    (tmp_path / "test_sample.py").write_text("def test_ok():\n    pass\n\ndef test_bad():\n    assert False\n")
    code = stress.main([str(tmp_path / "test_sample.py"), "--runs", "1", "--hogs", "0", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert code == 1 and re.search(r"test_sample.py::test_bad +1/1", out) and re.search(r"test_sample.py::test_ok +0/1", out)


def test_the_hogs_are_killed_when_a_run_is_interrupted(tmp_path, monkeypatch, capsys):
    started = []
    real_start = stress.start_hogs
    monkeypatch.setattr(stress, "start_hogs", lambda n, s: started.extend(real_start(n, s)) or started)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(stress, "run_pytest", interrupted)
    assert stress.main(["--runs", "1", "--hogs", "2", "--out", str(tmp_path)]) == 130
    assert len(started) == 2 and all(hog.poll() is not None for hog in started)
    assert "interrupted: the report counts the 0 run(s) that completed" in capsys.readouterr().out


def test_the_default_files_are_every_test_file_that_starts_nodes_and_only_those(tmp_path, monkeypatch):
    monkeypatch.setattr(stress, "ROOT", tmp_path)
    (tmp_path / "test").mkdir()
    (tmp_path / "test" / "test_new_ros.py").write_text("import pytest\nfrom ros_harness import probe_node\n")
    (tmp_path / "test" / "test_old_ros.py").write_text("import ros_harness\n")
    (tmp_path / "test" / "test_pure.py").write_text('"""Not ros_harness-based."""\nimport numpy\n')
    (tmp_path / "test" / "test_mentions.py").write_text('def test_x():\n    text = "from ros_harness import x"\n')
    assert stress.ros_test_files(tmp_path / "test") == ["test/test_new_ros.py", "test/test_old_ros.py"]


def test_the_repository_default_holds_the_files_that_start_nodes_and_not_the_others():
    files = set(stress.parse_args([]).files)
    assert {"test/test_ros.py", "test/test_ros_system.py", "test/test_ros_excitation.py",
            "test/test_ros_fuzz_wire.py", "test/test_ros_robot_safety.py", "test/test_bringup.py"} <= files
    assert not {"test/test_stress_tool.py", "test/test_grid.py", "test/test_guard.py"} & files

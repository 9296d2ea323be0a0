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

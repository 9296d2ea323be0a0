"""Run the ROS test files N times in a row beside CPU hogs and count each test's failures.

    .venv/bin/python tools/stress_ros_tests.py                     # 5 runs, one hog per core, the ROS files
    .venv/bin/python tools/stress_ros_tests.py --runs 2 --hogs 0 test/test_ctl.py

A flaky test is one that fails only now and then, usually when the machine is busy and DDS discovery or a
process start takes longer than the test allowed for. The hogs make the machine busy on purpose: each is a
busy-loop process that ends by itself after ``--hog-seconds`` and is killed when the script ends, however it
ends (a failed run, Ctrl-C, SIGTERM; a SIGKILLed script takes them along through the parent-death signal).
Interrupted, it still reports the runs that completed.

Each run is one pytest process writing junit-xml into ``--out``, and its tests' temporary directories (the
runs' node logs) under ``--out``/run<N>-tmp, so a failure can be read afterwards; the report lists every test with its failures
(failed or errored runs) out of the runs it took part in, and the script exits 1 if any test failed once.
Run it inside a private network namespace, like every ROS test:

    unshare -n sh -c 'ip link set lo up && nice -n 10 make test-stress'
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# A test file starts nodes when it imports the ROS test harness at its top level (a mention in a string or a
# function does not count); found, not listed, so a new ROS test file is stressed from the day it lands.
STARTS_NODES = re.compile(r"^(from ros_harness import|import ros_harness)\b", re.M)


def ros_test_files(test_dir: Path = ROOT / "test") -> list[str]:
    """The test files under ``test_dir`` that start ROS nodes, sorted, as paths relative to the repository."""
    return [str(path.relative_to(ROOT)) for path in sorted(test_dir.glob("test_*.py"))
            if STARTS_NODES.search(path.read_text())]


# A hog: spin until its deadline; the kernel ends it with SIGKILL if the script dies first (PR_SET_PDEATHSIG).
HOG = """
import ctypes, signal, sys, time
ctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)
deadline = time.monotonic() + float(sys.argv[1])
while time.monotonic() < deadline:
    pass
"""


def start_hogs(count: int, seconds: float) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", HOG, str(seconds)]) for _ in range(count)]


def kill_all(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
    for proc in procs:
        proc.wait()


def run_pytest(command: list[str], sink) -> int:
    """pytest's exit code. Interrupted, pytest gets SIGINT and time to stop the nodes its tests started (and to
    write its junit-xml) before this script goes on with the interruption."""
    proc = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, cwd=ROOT)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(120)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def outcomes(junit: Path) -> dict[str, str]:
    """{test id: "passed" | "failed" | "skipped"} from one pytest junit-xml file (an error counts as failed)."""
    results = {}
    for case in ET.parse(junit).getroot().iter("testcase"):
        module = case.get("classname", "").replace(".", "/")
        test = f"{module}.py::{case.get('name')}"
        kinds = {child.tag for child in case}
        results[test] = ("failed" if kinds & {"failure", "error"} else "skipped" if "skipped" in kinds
                         else "passed")
    return results


def tally(runs: list[dict[str, str]]) -> tuple[Counter, Counter]:
    """(runs each test took part in, runs it failed) over the outcomes of every run."""
    taken, failed = Counter(), Counter()
    for results in runs:
        for test, outcome in results.items():
            if outcome != "skipped":
                taken[test] += 1
                failed[test] += outcome == "failed"
    return taken, failed


def report(taken: Counter, failed: Counter, seconds: list[float]) -> str:
    width = max(map(len, taken), default=10)
    lines = [f"{'test':<{width}}  failures/runs"]
    lines += [f"{test:<{width}}  {failed[test]}/{taken[test]}" for test in sorted(taken)]
    lines.append(f"{len(taken)} tests, {sum(failed.values())} failures in {len(seconds)} runs; run wall times: "
                 + ", ".join(f"{s:.0f} s" for s in seconds))
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", default=ros_test_files(),
                        help="test files (default: every test file that starts ROS nodes)")
    parser.add_argument("--runs", type=int, default=5, help="pytest runs in a row (default 5)")
    parser.add_argument("--hogs", type=int, default=os.cpu_count(), help="busy-loop processes (default: cores)")
    parser.add_argument("--hog-seconds", type=float, default=4 * 3600.0,
                        help="the longest a hog lives, whatever happens to this script (default 4 h)")
    parser.add_argument("--out", default="stress-runs", help="directory for each run's log and junit-xml")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    out, files = Path(args.out).resolve(), [str(Path(f).resolve()) for f in args.files]
    out.mkdir(parents=True, exist_ok=True)
    # SIGTERM like Ctrl-C: the hogs die, the completed runs are reported
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    hogs = start_hogs(args.hogs, args.hog_seconds)
    runs, seconds, interrupted = [], [], False
    try:
        for run in range(1, args.runs + 1):
            junit, log = out / f"run{run}.xml", out / f"run{run}.log"
            started = time.monotonic()
            with open(log, "w") as sink:
                code = run_pytest([sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider",
                                   f"--junit-xml={junit}", f"--basetemp={out / f'run{run}-tmp'}", *files], sink)
            seconds.append(time.monotonic() - started)
            if not junit.exists():
                print(f"run {run}: pytest exited with {code} and wrote no junit-xml; see {log}", flush=True)
                return 2
            runs.append(outcomes(junit))
            failed = sorted(test for test, outcome in runs[-1].items() if outcome == "failed")
            print(f"run {run}/{args.runs}: exit {code}, {seconds[-1]:.0f} s, {len(failed)} failed"
                  + "".join(f"\n  {test}" for test in failed), flush=True)
    except KeyboardInterrupt:
        interrupted = True
        print(f"interrupted: the report counts the {len(runs)} run(s) that completed", flush=True)
    finally:
        kill_all(hogs)
        signal.signal(signal.SIGTERM, previous)
    taken, failed = tally(runs)
    print(report(taken, failed, seconds), flush=True)
    return 130 if interrupted else 1 if sum(failed.values()) else 0


if __name__ == "__main__":
    sys.exit(main())

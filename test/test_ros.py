"""ROS 2 Jazzy from pip wheels: two-process checks (loopback only, private domain ids)."""
import os
import subprocess
import sys

from ros_harness import ROOT


def test_package_xml_parses_with_catkin_pkg():
    # colcon-ros silently treats an unparsable manifest (e.g. a bad maintainer email) as a
    # plain Python package: no ament_prefix_path hook, so the ament index misses it.
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(ROOT / "package.xml"))
    assert pkg.name == "dpo_ros"
    assert any(e.tagname == "build_type" and e.content == "ament_python" for e in pkg.exports)


def test_pingpong_between_two_processes():
    from dpo_ros.bench.ros_pingpong import run_pingpong

    # Every one of the 50 round trips completes (run_pingpong raises otherwise); how fast is the machine's business.
    result = run_pingpong(50, domain_id=30 + os.getpid() % 40)
    assert result["n"] == 50 and result["rate_hz"] > 0 and result["rtt_max_us"] >= result["rtt_median_us"] > 0


def test_two_process_smoke_suite():
    # pub/sub of the project's message types, Trigger, SetParameters(+Atomically) with a
    # rejecting callback, latched topic, use_sim_time from /clock, domain isolation.
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "ros_smoke.py")],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "4 passed, 0 failed" in r.stdout

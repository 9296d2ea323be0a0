"""Launch-less ROS test harness: nodes as subprocesses, a test-side node in its own context, private domains."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

from dpo_ros.lifecycle_manager import bring_up
from dpo_ros.ros_client import session

ROOT = Path(__file__).resolve().parents[1]
_domains = itertools.count()


def new_domain() -> int:
    """A fresh domain id per call, in 84…101: clear of the smoke test's and ping-pong's ids, and inside the
    range whose Fast DDS ports stay below Linux's ephemeral ports."""
    return 84 + (os.getpid() * 7 + next(_domains)) % 18


def ros_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def start(module: str, params: dict, domain: int, log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", module, "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return subprocess.Popen(args, env=ros_env(domain), stdout=open(log, "ab"), stderr=subprocess.STDOUT, cwd=ROOT)


def stop(*procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@contextmanager
def probe_node(domain: int, name: str = "test_probe"):
    """An rclpy node in a private context on ``domain``; yields (node, spin_until)."""
    with session(domain, name) as probe:
        yield probe.node, probe.spin_until


def call(node, spin_until, client, request, timeout: float = 20.0):
    assert spin_until(client.service_is_ready, timeout), f"service {client.srv_name} not available"
    future = client.call_async(request)
    assert spin_until(future.done, timeout), f"no answer from {client.srv_name}"
    return future.result()


def start_active_controller(params: dict, domain: int, log: Path) -> subprocess.Popen:
    """The controller process, configured and activated as bringup does."""
    proc = start("dpo_ros.nodes.controller", params, domain, log)
    with session(domain, "test_lifecycle_manager") as manager:
        bring_up(manager, ["/controller"], timeout=30.0)
    return proc


def read_to_first_iteration(bringup: subprocess.Popen) -> list[str]:
    """bringup's output lines up to its first progress line (asserted, with what it printed otherwise)."""
    lines = []
    for line in bringup.stdout:
        lines.append(line)
        if line.startswith("iter    1/"):
            return lines
    raise AssertionError("".join(lines) + bringup.stderr.read())

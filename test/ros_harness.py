"""Launch-less ROS test harness: nodes as subprocesses, a test-side node in its own context, private domains."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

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
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin_until(predicate, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.05)
        return predicate()

    try:
        yield node, spin_until
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def call(node, spin_until, client, request, timeout: float = 20.0):
    assert spin_until(client.service_is_ready, timeout), f"service {client.srv_name} not available"
    future = client.call_async(request)
    assert spin_until(future.done, timeout), f"no answer from {client.srv_name}"
    return future.result()

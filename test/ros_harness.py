"""Launch-less ROS test harness: nodes as subprocesses, a test-side node in its own context, private domains.

Nothing here bounds how long discovery may take: a test waits for what it needs (a matched endpoint, an answer,
a status) for up to ``PATIENCE_S``, which only a broken node uses up. What a short-lived process says last is
read from what it leaves behind (its log, its exit code), never from a message it may send before anyone has
matched its writer.
"""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically

from dpo_ros.lifecycle_manager import bring_up
from dpo_ros.ros_client import session

ROOT = Path(__file__).resolve().parents[1]
# How long a condition that must come true may take: discovery on 2 cores busy with other work took > 20 s.
PATIENCE_S = 120.0
RESEND_S = 0.25  # a harmless request unanswered this long is sent again (its response may have been dropped)
_domains = itertools.count()
# The harness's domain ids: clear of the smoke suite's and ping-pong's (20-83) and the smoke reproduction's (10), and
# inside the range whose Fast DDS ports stay below Linux's ephemeral ports.
FIRST_DOMAIN, DOMAINS = 84, 18


def new_domain() -> int:
    """A fresh domain id per call, in 84…101. Under pytest-xdist (`make test` runs two workers) each worker takes
    its own residue class of that range, so the nodes of tests running at once never share a domain."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    if workers > DOMAINS:
        raise RuntimeError(f"{workers} pytest-xdist workers: the ROS tests have only {DOMAINS} domain ids")
    return FIRST_DOMAIN + worker + workers * ((os.getpid() * 7 + next(_domains)) % (DOMAINS // workers))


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
    """An rclpy node in a private context on ``domain``; yields (node, spin_until), whose default timeout is
    ``PATIENCE_S``."""
    with session(domain, name) as probe:
        yield probe.node, lambda predicate, timeout=PATIENCE_S: probe.spin_until(predicate, timeout)


# Requests that change nothing, by service type: answered once, the server's response writer has matched
# this client's reader.
HARMLESS = {SetParameters: SetParameters.Request, SetParametersAtomically: SetParametersAtomically.Request,
            GetParameters: GetParameters.Request}


def call(node, spin_until, client, request, timeout: float = PATIENCE_S):
    """The answer to ``request``, sent once, after a harmless request of the same type has been answered.

    A service looks ready to a client once the client has matched the server; the server may not have matched
    the client's response reader yet, and drops a response it cannot deliver (rmw_fastrtps waits 100 ms for
    that match). Resending the real request could apply it twice (a rejected θ counted twice), so the harmless
    one is resent until answered instead.
    """
    assert spin_until(client.service_is_ready, timeout), f"service {client.srv_name} not available"
    while True:
        future = client.call_async(HARMLESS[client.srv_type]())
        if spin_until(future.done, RESEND_S):
            break
        client.remove_pending_request(future)
        timeout -= RESEND_S
        assert timeout > 0, f"no answer from {client.srv_name}"
    future = client.call_async(request)
    assert spin_until(future.done, timeout), f"no answer from {client.srv_name}"
    return future.result()


class Diagnostics:
    """Every /diagnostics status the probe receives, from the moment it is created, by node name."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from dpo_ros.nodes.ros_common import DIAGNOSTICS_QOS

        self.statuses: dict[str, list] = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: [
            self.statuses.setdefault(s.name, []).append(s) for s in m.status], DIAGNOSTICS_QOS)

    def first(self, spin_until, name: str, predicate=lambda status: True):
        """The first status of ``name`` that satisfies ``predicate`` (waited for up to ``PATIENCE_S``)."""
        def found():
            return next((s for s in self.statuses.get(name, []) if predicate(s)), None)
        assert spin_until(lambda: found() is not None), f"no such /diagnostics status of {name}: {self.statuses}"
        return found()


def start_active_controller(params: dict, domain: int, log: Path) -> subprocess.Popen:
    """The controller process, configured and activated as bringup does."""
    proc = start("dpo_ros.nodes.controller", params, domain, log)
    with session(domain, "test_lifecycle_manager") as manager:
        bring_up(manager, ["/controller"], timeout=PATIENCE_S)
    return proc


def read_to_first_iteration(bringup: subprocess.Popen) -> list[str]:
    """bringup's output lines up to its first progress line (asserted, with what it printed otherwise)."""
    lines = []
    for line in bringup.stdout:
        lines.append(line)
        if line.startswith("iter    1/"):
            return lines
    raise AssertionError("".join(lines) + (bringup.stderr.read() if bringup.stderr else ""))


def children_of(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def child(launcher: int, module: str) -> int:
    """The process id of ``launcher``'s child that runs ``python -m module``."""
    (pid,) = [pid for pid in children_of(launcher)
              if f"\0-m\0{module}\0".encode() in Path(f"/proc/{pid}/cmdline").read_bytes()]
    return pid

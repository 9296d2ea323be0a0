"""rclpy plumbing shared by the nodes: QoS profiles, message builders, and the init/spin/shutdown main."""
from __future__ import annotations

import ctypes
import gc
import os
import signal
import sys
from typing import Callable

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions

# Sensors and commands: reliable, in order; a lost step would stall lockstep. The depth is what a reliable
# writer keeps for a reader that has not acknowledged yet: 1000 steps (2.5 s of lockstep) for a recorder
# that runs behind on a loaded machine (50 lost the run's samples there).
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# Rewards and transitions: also kept for late joiners, so a restarted learner recovers what it missed.
HISTORY_QOS = QoSProfile(depth=4096, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /clock: its history too, so a recorder whose reader matched after the first steps still has every tick (volatile,
# a short run's bag lacked the first tick 1 time in 3); the time sources' best-effort volatile readers match it as well.
CLOCK_QOS = HISTORY_QOS
# /diagnostics as ROS tools expect it (reliable, volatile, the default depth).
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
DIAGNOSTICS_PERIOD_S = 1.0
# Latched announcements (policy_updates): every one, up to 4096, reaches a late subscriber. With depth 1 a learner
# whose reader matched after version 1 was out (a machine under a load of 15) never recorded version 0, and the
# audit counted its commands as unexplained.
LATCHED_QOS = QoSProfile(depth=4096, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


QOS_BY_NAME = {"stream": STREAM_QOS, "history": HISTORY_QOS, "latched": LATCHED_QOS,
               "sensor_data": qos_profile_sensor_data}


def qos_named(name: str) -> QoSProfile:
    """The profile a robot interface names for a stream (``timing.qos``; sensor_data: best effort, as most drivers)."""
    return QOS_BY_NAME[name]


def stamp(sec: int, nanosec: int) -> Time:
    return Time(sec=int(sec), nanosec=int(nanosec))


def stamp_ns(header_stamp) -> int:
    return int(header_stamp.sec) * 1_000_000_000 + int(header_stamp.nanosec)


LAUNCHER_ENV = "DPO_ROS_LAUNCHER_PID"  # set by bringup: the process whose death ends this node
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def end_with_launcher() -> None:
    """A node that bringup started gets SIGTERM when bringup ends, however it ends (SIGKILL included).

    The kernel's parent-death signal; if the launcher died before it was set, the node leaves at once.
    Nodes started any other way (``ros2 run``, a shell) are left alone.
    """
    launcher = os.environ.get(LAUNCHER_ENV)
    if not launcher:
        return
    if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != int(launcher):
        raise SystemExit(f"launcher {launcher} is gone; not starting")


def spin_main(make_node: Callable[[list], object], args=None, drain_on_signal: bool = False) -> int:
    """init → node → spin → clean shutdown on completion, Ctrl-C (SIGINT) or SIGTERM.

    A node ends its own run by setting ``finished = True`` (and ``exit_code``). With ``drain_on_signal``
    SIGINT/SIGTERM call the node's ``finish_soon()`` instead of shutting ROS down at once, so it can still
    take what is queued for it (the recorder) before it sets ``finished``.
    """
    argv = sys.argv if args is None else args
    end_with_launcher()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO if drain_on_signal else
               SignalHandlerOptions.ALL)
    node, signalled = None, []
    if drain_on_signal:
        # Installed before the node exists: a signal while it is being made (its readers may already take
        # messages) is held for it, where the default action would kill it and leave its bag unclosed.
        def drain(*_):
            if node is None:
                signalled.append(True)
            else:
                node.finish_soon()
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, drain)
    # The events executor (experimental in Jazzy's rclpy) dispatches from middleware events instead of
    # rebuilding a wait set per message: 447 vs 240–310 lockstep steps/s (python -m dpo_ros.bench ros).
    executor = EventsExecutor()
    code = 0
    try:
        node = make_node(rclpy.utilities.remove_ros_args(argv))
        # What start-up allocated (modules, models, configs) is never garbage: the collector stops scanning it,
        # which shortens the full collections that would otherwise pause a control step.
        gc.freeze()
        if signalled:
            node.finish_soon()
        executor.add_node(node)
        while rclpy.ok() and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM shut the context down while the events executor was dispatching a callback: its publish
        # fails ("publisher's context is invalid") on a node that is stopping anyway. With the context alive it is
        # a real failure.
        if rclpy.ok():
            raise
    except SystemExit as exit_request:
        code = int(exit_request.code or 0)
    finally:
        executor.shutdown()
        if node is not None:
            code = getattr(node, "exit_code", code)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def diagnostic_array(healths, stamp_msg):
    """diagnostic_msgs/DiagnosticArray of ``health.Health`` records (hardware id: the node's name)."""
    array = DiagnosticArray()
    array.header.stamp = stamp_msg
    array.status = [DiagnosticStatus(level=bytes([h.level]), name=h.name, message=h.message, hardware_id=h.name,
                                     values=[KeyValue(key=k, value=str(v)) for k, v in h.values.items()])
                    for h in healths]
    return array

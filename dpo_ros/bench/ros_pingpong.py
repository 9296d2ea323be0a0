"""ROS 2 ping-pong between two OS processes: round trips per second.

    python -m dpo_ros.bench.ros_pingpong [--n 2000] [--domain-id 77] [--repeats 1]

Process A ("ping") publishes std_msgs/Float64MultiArray ``data=[seq]`` on /pingpong/ping;
process B ("pong") republishes every message it receives on /pingpong/pong; A sends
``seq + 1`` only after the answer for ``seq`` arrived. Both processes are started with the
multiprocessing *spawn* method (no fork: a forked child inherits an initialised rclpy
context), use a SingleThreadedExecutor and reliable QoS with depth 10, and stay on loopback
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, set before rclpy.init()). Everything is bounded:
per-message and whole-run timeouts, B stops on a sentinel or at its own deadline.
The calling process never imports rclpy.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import time

PING, PONG = "/pingpong/ping", "/pingpong/pong"
STOP = -1.0        # sentinel seq: B exits
WARMUP = -2.0      # seq used until the two directions are matched
RUN_DEADLINE_S = 300.0
MSG_TIMEOUT_S = 5.0


def _ros_setup(domain_id: int):
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # loopback only
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    rclpy.init(domain_id=domain_id)
    qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    return rclpy, qos


def _pong_main(domain_id: int, deadline_s: float) -> None:
    rclpy, qos = _ros_setup(domain_id)
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    node = rclpy.create_node("pingpong_pong")
    pub = node.create_publisher(Float64MultiArray, PONG, qos)
    state = {"stop": False}

    def on_ping(msg):
        if msg.data and msg.data[0] == STOP:
            state["stop"] = True
        else:
            pub.publish(msg)

    node.create_subscription(Float64MultiArray, PING, on_ping, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + deadline_s
    try:
        while not state["stop"] and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _ping_main(n: int, domain_id: int, conn) -> None:
    result: dict = {}
    try:
        rclpy, qos = _ros_setup(domain_id)
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray

        node = rclpy.create_node("pingpong_ping")
        pub = node.create_publisher(Float64MultiArray, PING, qos)
        last = {"seq": None}
        node.create_subscription(
            Float64MultiArray, PONG, lambda m: last.__setitem__("seq", m.data[0]), qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)

        # Warm-up: resend until one answer came back, i.e. both directions are matched.
        t0 = time.monotonic()
        msg = Float64MultiArray(data=[WARMUP])
        while last["seq"] != WARMUP:
            if time.monotonic() - t0 > 30.0:
                raise TimeoutError("pong process not discovered within 30 s")
            pub.publish(msg)
            end = time.monotonic() + 0.2
            while last["seq"] != WARMUP and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        result["discovery_s"] = time.monotonic() - t0
        # Drain duplicate warm-up answers still in flight.
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

        rtts = []
        start = time.perf_counter()
        for seq in range(n):
            s = float(seq)
            msg.data = [s]
            t_send = time.perf_counter()
            pub.publish(msg)
            deadline = t_send + MSG_TIMEOUT_S
            while last["seq"] != s:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    raise TimeoutError(f"no answer for seq {seq} within {MSG_TIMEOUT_S} s")
                executor.spin_once(timeout_sec=remaining)
            rtts.append(time.perf_counter() - t_send)
        elapsed = time.perf_counter() - start
        result.update(n=n, elapsed_s=elapsed, rate_hz=n / elapsed,
                      rtt_median_us=statistics.median(rtts) * 1e6,
                      rtt_p99_us=sorted(rtts)[int(0.99 * (n - 1))] * 1e6,
                      rtt_max_us=max(rtts) * 1e6)
        for _ in range(3):  # tell B to stop (reliable, but B also has its own deadline)
            pub.publish(Float64MultiArray(data=[STOP]))
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    except BaseException as exc:  # report instead of dying silently in the child
        result["error"] = f"{type(exc).__name__}: {exc}"
    conn.send(result)
    conn.close()


def run_pingpong(n: int = 2000, domain_id: int = 77) -> dict:
    """Run one ping-pong measurement in two fresh processes; returns the stats dict."""
    if n < 1:
        raise ValueError("n must be >= 1")
    if not 0 <= domain_id <= 101:
        raise ValueError("domain_id must be in 0..101 (Fast DDS ports on Linux)")
    ctx = mp.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe(duplex=False)
    pong = ctx.Process(target=_pong_main, args=(domain_id, RUN_DEADLINE_S), daemon=True)
    ping = ctx.Process(target=_ping_main, args=(n, domain_id, child_conn), daemon=True)
    pong.start()
    ping.start()
    child_conn.close()
    try:
        if not parent_conn.poll(RUN_DEADLINE_S):
            raise TimeoutError(f"ping-pong did not finish within {RUN_DEADLINE_S} s")
        try:
            result = parent_conn.recv()
        except EOFError:
            ping.join(timeout=5)
            raise RuntimeError(f"ping process died without a result (exitcode {ping.exitcode})")
    finally:
        for proc in (ping, pong):
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5)
    if "error" in result:
        raise RuntimeError(f"ping-pong failed: {result['error']}")
    return result


def measure_pingpong(n: int, domain_id: int) -> float:
    """Round trips per second over ``n`` ping-pong exchanges between two processes."""
    return run_pingpong(n, domain_id)["rate_hz"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--domain-id", type=int, default=77)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    for _ in range(args.repeats):
        r = run_pingpong(args.n, args.domain_id)
        print(f"ros_pingpong n={r['n']} domain={args.domain_id} "
              f"round_trips_per_s={r['rate_hz']:.1f} elapsed_s={r['elapsed_s']:.3f} "
              f"rtt_median_us={r['rtt_median_us']:.0f} rtt_p99_us={r['rtt_p99_us']:.0f} "
              f"rtt_max_us={r['rtt_max_us']:.0f} discovery_s={r['discovery_s']:.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

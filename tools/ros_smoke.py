"""Two-process ROS 2 Jazzy smoke test for the pip-wheel install (no setup.bash).

    .venv/bin/python tools/ros_smoke.py            # run every scenario, print a summary
    .venv/bin/python tools/ros_smoke.py server ... # (internal) one role per process
    .venv/bin/python tools/ros_smoke.py client ...

The driver starts a *server* and a *client* as two separate OS processes and checks:
pub/sub echo of sensor_msgs/Imu, sensor_msgs/MagneticField, geometry_msgs/Vector3Stamped,
geometry_msgs/TwistStamped (cmd_vel), std_msgs/Float64MultiArray; a std_srvs/Trigger service; a DOUBLE_ARRAY parameter changed
through rcl_interfaces/srv/SetParameters and SetParametersAtomically, with the server's
on-set-parameters callback rejecting bad values (reason checked at the caller); a
transient-local (latched) publisher seen by a late subscriber; use_sim_time driven by
/clock; isolation between distinct ROS_DOMAIN_IDs; and SIGINT/SIGTERM shutdown.

Every scenario is loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, or the
deprecated ROS_LOCALHOST_ONLY=1). ROS_* variables are set from Python through os.environ
before rclpy.init(); rcl reads them at init time, so that works.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

REJECT_REASON = "gains must be 3 finite non-negative values"
LATCHED_DATA = [42.0, 7.0]
# How long what must happen may take (discovery on a busy machine takes seconds); only a failure waits this long.
PATIENCE_S = 60.0
RESEND_S = 0.5  # a request (all of them here are idempotent) unanswered this long is sent again


def _apply_env(env_json: str) -> None:
    for key, value in json.loads(env_json).items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


# ----------------------------------------------------------------------------- server
def run_server(env_json: str) -> int:
    _apply_env(env_json)
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rcl_interfaces.msg import SetParametersResult
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from sensor_msgs.msg import Imu, MagneticField
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    rclpy.init()  # domain id from ROS_DOMAIN_ID set via os.environ above

    class Server(Node):
        def __init__(self) -> None:
            super().__init__(
                "smoke_server",
                parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)],
            )
            self.declare_parameter("gains", [1.0, 2.0, 3.0])  # -> PARAMETER_DOUBLE_ARRAY
            self.declare_parameter("scale", 1.0)
            self.add_on_set_parameters_callback(self._on_set)
            self._echo_pubs = {}
            for name, typ in (("imu", Imu), ("mag", MagneticField),
                              ("vec", Vector3Stamped), ("twist", TwistStamped), ("arr", Float64MultiArray)):
                pub = self.create_publisher(typ, f"b2a/{name}", 10)
                self._echo_pubs[name] = pub
                self.create_subscription(typ, f"a2b/{name}", pub.publish, 10)
            self.triggers = 0
            self.create_service(Trigger, "trigger", self._on_trigger)
            self.create_service(Trigger, "report_time", self._on_report_time)
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.latched_pub = self.create_publisher(Float64MultiArray, "latched", latched)
            self.latched_pub.publish(Float64MultiArray(data=LATCHED_DATA))
            self.ticks = 0
            self.create_timer(1.0, self._tick)  # node clock: ROS time (sim time from /clock)

        def _on_set(self, params):
            for p in params:
                if p.name == "gains":
                    v = list(p.value)
                    if len(v) != 3 or not all(math.isfinite(x) and x >= 0.0 for x in v):
                        return SetParametersResult(successful=False, reason=REJECT_REASON)
            return SetParametersResult(successful=True)

        def _on_trigger(self, req, resp):
            self.triggers += 1
            resp.success = True
            resp.message = f"triggered {self.triggers}"
            return resp

        def _on_report_time(self, req, resp):
            resp.success = True
            resp.message = json.dumps({
                "now_ns": self.get_clock().now().nanoseconds,
                "ticks": self.ticks,
                "use_sim_time": self.get_parameter("use_sim_time").value,
                "gains": list(self.get_parameter("gains").value),
                "scale": self.get_parameter("scale").value,
                "domain_id": self.context.get_domain_id(),
            })
            return resp

        def _tick(self):
            self.ticks += 1

    node = Server()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("READY", flush=True)
    how = "returned"
    try:
        executor.spin()
    except KeyboardInterrupt:
        how = "KeyboardInterrupt"
    except ExternalShutdownException:
        how = "ExternalShutdownException"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"SERVER_EXIT {how}", flush=True)
    return 0


# ----------------------------------------------------------------------------- client
def run_client(env_json: str, domain_id: int, expect_isolated: bool) -> int:
    _apply_env(env_json)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import get_rmw_implementation_identifier
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, MagneticField
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    rclpy.init(domain_id=domain_id)  # explicit kwarg (overrides ROS_DOMAIN_ID)
    node = rclpy.create_node("smoke_client")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    results: dict = {"rmw": get_rmw_implementation_identifier(),
                     "domain_id": node.context.get_domain_id()}
    ok = True

    def check(name, cond, detail=None):
        nonlocal ok
        results[name] = bool(cond) if detail is None else {"ok": bool(cond), "detail": detail}
        ok = ok and bool(cond)

    def spin_until(pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            ex.spin_once(timeout_sec=0.05)
        return pred()

    def call(cli, req, timeout=PATIENCE_S):
        # A server drops a response while its response writer has not matched this client's reader (rmw_fastrtps
        # waits 100 ms for that): every request here may be sent twice, so it is resent until answered.
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            fut = cli.call_async(req)
            if spin_until(fut.done, min(RESEND_S, end - time.monotonic())):
                return fut.result()
            cli.remove_pending_request(fut)
        return None

    trigger = node.create_client(Trigger, "/trigger")
    if expect_isolated:
        found = trigger.wait_for_service(timeout_sec=5.0)
        spin_until(lambda: False, 1.0)
        names = node.get_node_names()
        check("isolated_no_service", not found)
        check("isolated_no_server_node", "smoke_server" not in names, names)
        check("isolated_no_latched_pub", node.count_publishers("/latched") == 0)
        print(json.dumps(results), flush=True)
        ex.shutdown(); node.destroy_node(); rclpy.try_shutdown()
        return 0 if ok else 1

    t0 = time.monotonic()
    check("discover_trigger_service", trigger.wait_for_service(timeout_sec=PATIENCE_S))
    results["discovery_s"] = round(time.monotonic() - t0, 3)

    # ---- late transient-local subscriber (server published at startup, before we existed)
    got_latched, got_volatile = [], []
    latched_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Float64MultiArray, "/latched",
                             lambda m: got_latched.append(list(m.data)), latched_qos)
    node.create_subscription(Float64MultiArray, "/latched",
                             lambda m: got_volatile.append(list(m.data)), 10)
    check("latched_late_subscriber", spin_until(lambda: got_latched, PATIENCE_S), got_latched)
    check("volatile_late_subscriber_gets_nothing", not got_volatile, got_volatile)

    # ---- pub/sub echo through the other process
    def mk_imu(i):
        m = Imu(); m.header.frame_id = f"imu{i}"; m.header.stamp = Time(sec=i, nanosec=5)
        m.orientation.w = 1.0; m.angular_velocity.z = 0.25 * i
        m.linear_acceleration.z = 9.81; m.orientation_covariance[0] = 0.01
        return m

    def mk_mag(i):
        m = MagneticField(); m.header.frame_id = f"mag{i}"
        m.magnetic_field.x = 2.5e-5 * i; m.magnetic_field_covariance[8] = 1e-12
        return m

    def mk_vec(i):
        m = Vector3Stamped(); m.header.frame_id = f"vec{i}"
        m.vector.x, m.vector.y, m.vector.z = float(i), -1.5, 3.25
        return m

    def mk_twist(i):
        m = TwistStamped(); m.header.frame_id = "base_link"; m.header.stamp = Time(sec=i, nanosec=20_000_000)
        m.twist.linear.x, m.twist.angular.z = 0.125 * i, -1.0
        return m

    def mk_arr(i):
        return Float64MultiArray(data=[float(i), 1.0e300, -0.0, 3.14159])

    for name, typ, mk in (("imu", Imu, mk_imu), ("mag", MagneticField, mk_mag),
                          ("vec", Vector3Stamped, mk_vec), ("twist", TwistStamped, mk_twist),
                          ("arr", Float64MultiArray, mk_arr)):
        inbox = []
        pub = node.create_publisher(typ, f"/a2b/{name}", 10)
        node.create_subscription(typ, f"/b2a/{name}", inbox.append, 10)
        matched = spin_until(lambda: pub.get_subscription_count() > 0
                             and node.count_publishers(f"/b2a/{name}") > 0, PATIENCE_S)
        sent = mk(7)
        received = False
        end = time.monotonic() + PATIENCE_S
        while not received and time.monotonic() < end:  # resent: the echo's writer may match our reader later
            pub.publish(sent)
            received = spin_until(lambda: inbox, 1.0)
        check(f"echo_{typ.__module__.split('.')[0]}/{typ.__name__}",
              matched and received and inbox[0] == sent)

    # ---- std_srvs/Trigger
    r = call(trigger, Trigger.Request())
    check("trigger_service", r is not None and r.success and r.message.startswith("triggered"),
          r.message if r else None)

    # ---- parameters through rcl_interfaces services
    setp = node.create_client(SetParameters, "/smoke_server/set_parameters")
    seta = node.create_client(SetParametersAtomically,
                              "/smoke_server/set_parameters_atomically")
    getp = node.create_client(GetParameters, "/smoke_server/get_parameters")
    for c in (setp, seta, getp):
        c.wait_for_service(timeout_sec=PATIENCE_S)

    def p(name, value):
        return Parameter(name, value=value).to_parameter_msg()

    r = call(setp, SetParameters.Request(parameters=[p("gains", [0.5, 0.6, 0.7])]))
    check("set_parameters_good", r and r.results[0].successful)
    r = call(setp, SetParameters.Request(parameters=[p("gains", [-1.0, 0.0, 0.0])]))
    check("set_parameters_rejected_with_reason",
          r and not r.results[0].successful and r.results[0].reason == REJECT_REASON,
          r.results[0].reason if r else None)
    r = call(setp, SetParameters.Request(parameters=[p("gains", "not-an-array")]))
    check("set_parameters_wrong_type_rejected", r and not r.results[0].successful,
          r.results[0].reason if r else None)
    res = call(getp, GetParameters.Request(names=["gains"]))
    check("get_parameters_after_reject",
          res and res.values[0].type == ParameterType.PARAMETER_DOUBLE_ARRAY
          and list(res.values[0].double_array_value) == [0.5, 0.6, 0.7],
          list(res.values[0].double_array_value) if res else None)
    r = call(seta, SetParametersAtomically.Request(
        parameters=[p("scale", 9.0), p("gains", [1.0, float("nan"), 1.0])]))
    check("atomic_rejected_with_reason",
          r and not r.result.successful and r.result.reason == REJECT_REASON,
          r.result.reason if r else None)
    res = call(getp, GetParameters.Request(names=["gains", "scale"]))
    check("atomic_reject_changed_nothing",
          res and list(res.values[0].double_array_value) == [0.5, 0.6, 0.7]
          and res.values[1].double_value == 1.0)
    r = call(seta, SetParametersAtomically.Request(
        parameters=[p("scale", 2.0), p("gains", [4.0, 5.0, 6.0])]))
    res = call(getp, GetParameters.Request(names=["gains", "scale"]))
    check("atomic_good",
          r and r.result.successful and list(res.values[0].double_array_value)
          == [4.0, 5.0, 6.0] and res.values[1].double_value == 2.0)

    # ---- use_sim_time driven by our /clock publisher
    report = node.create_client(Trigger, "/report_time")
    report.wait_for_service(timeout_sec=PATIENCE_S)
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    spin_until(lambda: clock_pub.get_subscription_count() > 0, PATIENCE_S)

    def server_state():
        return json.loads(call(report, Trigger.Request()).message)

    def clock_reaches(t_ns):
        """Publish /clock = t_ns until the server's clock reads it: one step at a time, none coalesced."""
        end = time.monotonic() + PATIENCE_S
        while True:
            clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
            spin_until(lambda: False, 0.05)
            state = server_state()
            if state["now_ns"] == t_ns or time.monotonic() > end:
                return state

    state = clock_reaches(100 * 10**9)
    check("sim_time_follows_clock", state["now_ns"] == 100 * 10**9, state)
    ticks0 = state["ticks"]
    for k in range(1, 21):  # 100.0 s -> 105.0 s in 0.25 s sim steps
        state = clock_reaches(100 * 10**9 + k * 250_000_000)
    check("sim_time_after_steps", state["now_ns"] == 105 * 10**9, state["now_ns"])
    # a 1 s timer on a sim-time node fires per simulated second, not wall second
    check("sim_time_timer_ticks", 4 <= state["ticks"] - ticks0 <= 6, state["ticks"] - ticks0)
    results["server_state"] = state
    results["dev_shm_fastrtps_files"] = sorted(
        f for f in os.listdir("/dev/shm") if "fastrtps" in f) if os.path.isdir("/dev/shm") else []

    print(json.dumps(results), flush=True)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok else 1


# ----------------------------------------------------------------------------- driver
def _spawn(role, *args, env=None):
    return subprocess.Popen([sys.executable, os.path.abspath(__file__), role, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)


def _wait_ready(proc, timeout=PATIENCE_S):
    end = time.monotonic() + timeout
    line = ""
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if line.strip() == "READY" or not line:
            break
    return line.strip() == "READY"


def scenario(label, env, server_domain, client_domain, stop_signal=signal.SIGINT):
    env_json = json.dumps({**env, "ROS_DOMAIN_ID": str(server_domain)})
    t0 = time.monotonic()
    server = _spawn("server", env_json)
    ready = _wait_ready(server)
    time.sleep(1.0)  # make the client truly late for the latched message
    client = _spawn("client", json.dumps(env), client_domain,
                    int(server_domain != client_domain))
    try:
        c_out, c_err = client.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        client.kill()
        c_out, c_err = client.communicate()
    server.send_signal(stop_signal)
    try:
        s_out, s_err = server.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        server.kill()
        s_out, s_err = server.communicate()
        s_out += "\n(server hung after signal, killed)"
    lines = [ln for ln in c_out.splitlines() if ln.startswith("{")]
    res = json.loads(lines[-1]) if lines else {"error": c_err[-2000:]}
    exit_line = [ln for ln in s_out.splitlines() if ln.startswith("SERVER_EXIT")]
    summary = {
        "scenario": label, "server_ready": ready, "client_rc": client.returncode,
        "server_rc": server.returncode,
        "server_exit": exit_line[-1] if exit_line else s_out[-300:],
        "elapsed_s": round(time.monotonic() - t0, 2), "results": res,
        "client_stderr": c_err.strip()[-600:], "server_stderr": s_err.strip()[-600:],
    }
    return summary


def main() -> int:
    base = 20 + os.getpid() % 60  # distinct ids per run; valid Fast DDS range is 0..101/215..232
    loop = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOCALHOST_ONLY": None}
    legacy = {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": None}
    udp_xml = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", "ROS_LOCALHOST_ONLY": None,
               "FASTRTPS_DEFAULT_PROFILES_FILE": os.path.join(
                   os.path.dirname(os.path.abspath(__file__)), "fastdds_udp_loopback.xml")}
    runs = [
        scenario("same_domain_LOCALHOST_range_SIGINT", loop, base, base, signal.SIGINT),
        scenario("same_domain_ROS_LOCALHOST_ONLY_SIGTERM", legacy, base + 1, base + 1,
                 signal.SIGTERM),
        scenario("different_domains_isolated", loop, base + 2, base + 3, signal.SIGINT),
        scenario("same_domain_udp_loopback_xml_no_shm", udp_xml, base + 4, base + 4),
    ]
    all_ok = True
    for r in runs:
        passed = r["client_rc"] == 0 and r["server_ready"]
        all_ok = all_ok and passed
        print(json.dumps(r, indent=1))
        print(f"{'PASS' if passed else 'FAIL'} {r['scenario']}", flush=True)
    npass = sum(r["client_rc"] == 0 for r in runs)
    print(f"{npass} passed, {len(runs) - npass} failed")
    return 0 if all_ok else 1


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "server":
        sys.exit(run_server(sys.argv[2]))
    if len(sys.argv) > 1 and sys.argv[1] == "client":
        sys.exit(run_client(sys.argv[2], int(sys.argv[3]), bool(int(sys.argv[4]))))
    sys.exit(main())

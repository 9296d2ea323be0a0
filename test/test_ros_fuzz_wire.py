"""Every subscription of every node survives what the wire brings: malformed and forged messages on every topic
the learner, the controller and the simulator read, the latched ones included, during a lockstep bringup run."""
import json
import sys
import time

import numpy as np
from geometry_msgs.msg import TwistStamped, Vector3, Vector3Stamped
from std_msgs.msg import Float64MultiArray

from dpo_ros.nodes.ros_common import HISTORY_QOS, LATCHED_QOS, STREAM_QOS
from dpo_ros.nodes.run_store import RunStore
from dpo_ros.nodes.wire import encode_policy_update, encode_transition, fill_command, step_to_time
from ros_harness import new_domain
from test_ros_system import DT_NS, SMALL, offline_run, run_bringup_beside


def bringup_args(out, domain, iterations=3):
    return [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", str(iterations), "--out",
            str(out), "--domain-id", str(domain), "--wait-timeout", "0", *[a for s in SMALL for a in ("--set", s)]]


def test_a_malformed_transition_on_the_latched_history_does_not_end_the_run(tmp_path):
    """One 3-value Float64MultiArray on ``transitions`` (transient-local: every learner that starts is handed it)."""
    out, domain = tmp_path / "run", new_domain()
    refusal = "refused a transitions message from /intruder"

    def plant(node):
        pub = node.create_publisher(Float64MultiArray, "transitions", HISTORY_QOS)
        pub.publish(Float64MultiArray(data=[1.0, 2.0, 3.0]))
        # the world waits until the learner, which must discover this node first, has been handed the message
        return lambda: False, lambda: refusal in (out / "logs" / "learner.log").read_text()

    code, output = run_bringup_beside(bringup_args(out, domain), domain, plant, hold="sim_bridge.node")
    assert code == 0 and "0 mismatches, 0 random actions" in output, output[-3000:]
    assert json.loads((out / "thetas_seed0.json").read_text()) == offline_run(3)[0]
    assert refusal in (out / "logs" / "learner.log").read_text()


def stamp_of(step):
    from builtin_interfaces.msg import Time
    sec, nanosec = step_to_time(step, DT_NS)
    return Time(sec=sec, nanosec=nanosec)


BURST = 25  # barrages sent at once while the world is held, each one refused and counted by every reader


def test_malformed_and_forged_messages_on_every_subscribed_topic_change_nothing_and_are_reported(tmp_path):
    """A node beside a lockstep run publishes, on every topic a node of the graph subscribes to, forged messages
    that would decode (a different action, reward, θ or hold at real steps), malformed ones and truncated bytes:
    some before the learner starts (the transient-local ones reach it as history), most during the run."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu, MagneticField
    from std_msgs.msg import Header

    from dpo_ros.nodes.ros_common import DIAGNOSTICS_QOS

    out, domain = tmp_path / "run", new_domain()
    sent, statuses = {}, {}

    def fuzz(node):
        pubs = {topic: node.create_publisher(msg_type, topic, qos) for msg_type, topic, qos in (
            (Imu, "imu", STREAM_QOS), (MagneticField, "magnetic_field", STREAM_QOS),
            (Vector3Stamped, "velocity", STREAM_QOS), (Vector3Stamped, "goal_compass", STREAM_QOS),
            (Header, "sim_bridge/holding", STREAM_QOS), (TwistStamped, "cmd_vel", STREAM_QOS),
            (Float64MultiArray, "transitions", HISTORY_QOS), (Vector3Stamped, "reward", HISTORY_QOS),
            (Float64MultiArray, "policy_updates", LATCHED_QOS))}
        seen = []  # every 4th real step, from the simulator's rewards
        node.create_subscription(Vector3Stamped, "reward", lambda m: seen.append(
            (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // DT_NS) if m.vector.z % 4 == 1 else None,
            HISTORY_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: statuses.update(
            {s.name: s for s in m.status}), DIAGNOSTICS_QOS)

        def barrage(step):
            t = stamp_of(step)
            imu, mag, vel, compass = Imu(), MagneticField(), Vector3Stamped(), Vector3Stamped()
            for msg in (imu, mag, vel, compass):
                msg.header.stamp = t
            imu.angular_velocity.z = mag.magnetic_field.x = vel.vector.x = compass.vector.x = 0.5
            forged = {  # each decodes: used even once, the θ sequence or the audit would differ
                "imu": imu, "magnetic_field": mag, "velocity": vel, "goal_compass": compass,
                "sim_bridge/holding": Header(stamp=t, frame_id="base_link"),
                "cmd_vel": fill_command(TwistStamped(), step, [1.0, 1.0], DT_NS),
                "transitions": Float64MultiArray(data=encode_transition(step, 0, np.full(9, 0.5), np.ones(2))),
                "reward": Vector3Stamped(header=Header(stamp=t), vector=Vector3(x=100.0, y=0.0, z=2.0)),
                "policy_updates": Float64MultiArray(data=encode_policy_update(1 + step % 3, np.full(18, 5.0)))}
            malformed = {"transitions": Float64MultiArray(data=[1.0, 2.0, 3.0]),
                         "reward": Vector3Stamped(header=Header(stamp=stamp_of(step)), vector=Vector3(
                             x=float("nan"), y=float("nan"), z=-1.0)),
                         "policy_updates": Float64MultiArray(data=[])}
            for topic, pub in pubs.items():
                pub.publish(forged[topic])
                if topic in malformed:
                    pub.publish(malformed[topic])
                pub.publish(b"\x00\x01\x00\x00\x07")  # truncated CDR
                sent[topic] = sent.get(topic, 0) + 1

        barrage(1)  # before the run: the latched and history topics hand these to every node that starts
        last, held = [1, time.monotonic()], [True]

        def step():
            while seen:
                last[0] = seen.pop()
                barrage(last[0])
            if held[0] and time.monotonic() - last[1] > 0.25:  # while the world is held: the streams go on
                last[1] = time.monotonic()
                barrage(last[0])
            return False

        def ready():
            # The simulator is held (not the learner or the controller, which must discover this node to be handed
            # anything): until the recorder reads every stream and both have refused this node on all they read;
            # then a burst of BURST barrages, and on until both report at least BURST refusals on every topic.
            if not burst:
                if not (all(p.get_subscription_count() >= 1 for p in pubs.values())
                        and all(refused_in_log(name) for name in ("learner", "controller"))):
                    return False
                for _ in range(BURST):
                    barrage(last[0])
                burst.append(True)
            held[0] = not all(reported(name, topic) >= BURST for name in ("learner", "controller")
                              for topic in reads[name])
            return not held[0]
        return step, ready

    burst = []

    def reported(name, topic):
        values = {v.key: v.value for v in statuses[name].values} if name in statuses else {}
        return int(values.get(f"refused on {topic} from /intruder (foreign)", 0))

    def refused_in_log(name):
        log = out / "logs" / f"{name}.log"
        lines = log.read_text().splitlines() if log.exists() else []
        return all(any(f" {topic} " in line and "from /intruder: only /" in line for line in lines)
                   for topic in reads[name])

    reads = {"learner": ["transitions", "reward", "policy_updates"], "sim_bridge": ["cmd_vel"],
             "controller": ["imu", "magnetic_field", "velocity", "goal_compass", "/sim_bridge/holding"]}
    code, output = run_bringup_beside(bringup_args(out, domain), domain, fuzz, hold="sim_bridge.node")
    assert code == 0 and "0 mismatches, 0 random actions" in output, output[-3000:]
    thetas = json.loads((out / "thetas_seed0.json").read_text())
    assert thetas == offline_run(3)[0]  # nothing forged was used, bit for bit
    ran = {tuple(np.ravel(theta)) for theta in thetas}
    assert all(tuple(theta) in ran for theta in RunStore(out).load_versions().values())  # no forged first writer
    assert min(sent.values()) > 20
    logs = {name: (out / "logs" / f"{name}.log").read_text() for name in ("learner", "controller", "sim_bridge")}
    # The learner's counts from its summary: its last /diagnostics before it ends may reach nobody (under load
    # the probe's newest learner status was from the first iteration, 9 refusals in).
    learner_counts = json.loads((out / "summary.json").read_text())["refused"]
    for name, topics in reads.items():
        values = learner_counts if name == "learner" else {v.key: v.value for v in statuses[name].values}
        for topic in topics:  # as the node names it
            assert any(f" {topic} " in line and "from /intruder: only /" in line
                       for line in logs[name].splitlines()), (name, topic)
            key = f"refused on {topic} from /intruder (foreign)"
            # The simulator is the process held (SIGSTOP) while the burst goes out, and what a stopped reader was
            # sent does not always reach it after SIGCONT (a clean clone's simulator counted 12 of the intruder's 216
            # commands, the recorder had all; Fast DDS's shared-memory ports, likely): one refusal is this test's to
            # see; counting a flood whole is the foreign-publisher test's (> 100, its simulator never stopped).
            assert int(values[key]) >= (BURST if name != "sim_bridge" else 1), (name, key, values)
        if name != "learner":
            assert statuses[name].level == b"\x01", (name, statuses[name].message)  # WARN

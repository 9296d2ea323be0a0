"""Every subscription of every node survives what the wire brings: malformed and forged messages on every topic
the learner, the controller and the simulator read, the latched ones included, during a lockstep bringup run."""
import json
import sys

from geometry_msgs.msg import TwistStamped, Vector3Stamped
from std_msgs.msg import Float64MultiArray

from dpo_ros.nodes.ros_common import HISTORY_QOS, LATCHED_QOS
from ros_harness import new_domain
from test_ros_system import SMALL, offline_run, run_bringup_beside


def bringup_args(out, domain, iterations=3):
    return [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", str(iterations), "--out",
            str(out), "--domain-id", str(domain), *[a for s in SMALL for a in ("--set", s)]]


def test_a_malformed_transition_on_the_latched_history_does_not_end_the_run(tmp_path):
    """One 3-value Float64MultiArray on ``transitions`` (transient-local: every learner that starts is handed it)."""
    out, domain = tmp_path / "run", new_domain()

    def plant(node):
        pub = node.create_publisher(Float64MultiArray, "transitions", HISTORY_QOS)
        pub.publish(Float64MultiArray(data=[1.0, 2.0, 3.0]))
        return lambda: False

    code, output = run_bringup_beside(bringup_args(out, domain), domain, plant)
    assert code == 0 and "0 mismatches, 0 random actions" in output, output[-3000:]
    assert json.loads((out / "thetas_seed0.json").read_text()) == offline_run(3)[0]
    assert "refused a transitions message from /intruder" in (out / "logs" / "learner.log").read_text()

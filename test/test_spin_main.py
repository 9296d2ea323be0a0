"""spin_main's shutdown: a callback cut off by a signal's shutdown ends the node cleanly; a real error does not; a draining
node signalled while it is being made still drains."""
import subprocess
import sys

from ros_harness import ROOT, new_domain, ros_env

NODE = """
import sys

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from std_msgs.msg import Empty

from dpo_ros.nodes.ros_common import spin_main


class Ticking(Node):
    def __init__(self):
        super().__init__("ticking")
        self.publisher = self.create_publisher(Empty, "tick", 1)
        self.create_timer(0.01, self.tick)

    def tick(self):
        if sys.argv[1] == "shut-down":
            rclpy.shutdown()  # what SIGINT/SIGTERM's handler does while a callback is under way
        else:
            raise RCLError("a failure with the context alive")
        self.publisher.publish(Empty())


sys.exit(spin_main(lambda argv: Ticking(), sys.argv))
"""


def run_node(case: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", NODE, case], env=ros_env(new_domain()), cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_a_publish_cut_off_by_the_signals_shutdown_ends_the_node_cleanly():
    done = run_node("shut-down")
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr


def test_an_rcl_error_with_the_context_alive_still_fails_the_node():
    done = run_node("broken")
    assert done.returncode != 0
    assert "a failure with the context alive" in done.stderr


DRAINING_NODE = """
import os
import signal
import sys

from rclpy.node import Node

from dpo_ros.nodes.ros_common import spin_main


class Draining(Node):
    def __init__(self):
        super().__init__("draining")
        os.kill(os.getpid(), signal.SIGTERM)  # what a launcher sends while the node is still starting
        self.finished = False

    def finish_soon(self):
        print("draining", flush=True)
        self.finished = True


sys.exit(spin_main(lambda argv: Draining(), sys.argv, drain_on_signal=True))
"""


def test_a_signal_while_a_draining_node_is_being_made_is_held_until_it_can_drain():
    done = subprocess.run([sys.executable, "-c", DRAINING_NODE], env=ros_env(new_domain()), cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "draining\n"

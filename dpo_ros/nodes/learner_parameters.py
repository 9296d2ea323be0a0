"""The learner's ROS parameters and the run config they resolve to (a stored run's config wins)."""
from __future__ import annotations

from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

from ..config_files import DEFAULT_TASK, config_interface_path
from ..interface import RobotInterface, load_interface
from ..learning.agent import DPO_VARIANTS
from ..learning.config import resolve_with_options
from .run_store import RunStore

BATCH_MODES = ("episodic", "continuous")


def declare_learner_parameters(node, run_dir: str) -> None:
    """Every learner parameter is read once, at start-up: read-only, so a change is refused, not ignored."""
    def declare(name, value, description):
        node.declare_parameter(name, value, ParameterDescriptor(read_only=True, description=description))

    declare("run_dir", run_dir, "run directory (required)")
    declare("task", DEFAULT_TASK, "the task config (config/tasks) of a new run")
    declare("interface", "", "the robot interface file (default: the one the task config names)")
    declare("dt", Parameter.Type.DOUBLE, "control step (s); default: the interface's control_period")
    declare("seed", 0, "world seed of the run (references, summary)")
    # No defaults: a parameter the user did not set leaves the task config's value (and `set`) alone.
    declare("iterations", Parameter.Type.INTEGER, "default: the config's")
    declare("batch_mode", Parameter.Type.STRING, "episodic | continuous (default: the config's batch.mode)")
    declare("algo", "dpo", f"DPO preset: {' | '.join(DPO_VARIANTS)}")
    node.declare_parameter("set", [""], ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
        description="section.key=value overrides of the task config"))
    declare("sim_holds", False, "the simulator holds after every episode or segment until released (lockstep)")
    declare("sim_node", "", "the only node whose rewards the learner takes, and whose reset it calls (default: the "
                            "interface's reward publishers and episodes services)")
    declare("controller_node", "controller", "the only node whose transitions and policy updates the learner "
                                             "takes, and whose θ it sets")
    declare("shadow", False, "shadow mode: compute every update, publish it on /learner/proposals, push nothing")
    declare("proposal_readers", 0, "the run ends once this many readers of ~/proposals (the recorder) have every "
                                   "proposal; none within 30 s is an error")
    declare("settle_seconds", 1.0, "wall seconds to take in topic history before acting (after a restart)")


def robot_interface(node, config: dict) -> RobotInterface:
    """The ``interface`` parameter's file, else the one the run's task config names."""
    return load_interface(node.get_parameter("interface").value or config_interface_path(config))


def run_config(node) -> tuple[RunStore, dict]:
    """The run directory's store and config: the stored one on resume, else resolved from the parameters."""
    value = lambda name: node.get_parameter(name).value  # noqa: E731
    if not value("run_dir"):
        raise ValueError("learner needs the run_dir parameter (or --run-dir)")
    store = RunStore(Path(value("run_dir")))
    config = store.load_config()
    if config is None:
        if value("algo") not in DPO_VARIANTS:
            raise ValueError(f"learner algo must be one of {', '.join(DPO_VARIANTS)} (deterministic), "
                             f"got {value('algo')!r}")
        given = lambda name: node.get_parameter_or(name).value  # noqa: E731 (None: not set)
        config = resolve_with_options(value("task"), value("algo"), [s for s in value("set") if s], {
            "iterations": ("parameter iterations", given("iterations")),
            "batch.mode": ("parameter batch_mode", given("batch_mode"))}, set_name="parameter set")
        config["seed"] = int(value("seed"))
    store.save_config(config)
    if config["batch"]["mode"] not in BATCH_MODES:
        raise ValueError(f"batch mode must be one of {BATCH_MODES}, got {config['batch']['mode']!r}")
    return store, config

"""``python -m dpo_ros.bringup robot-adaptation`` (or ``cartpole-adaptation``): the ROS nodes as processes, no launch
system.

Starts the nodes with the parameters of the resolved task config, in the
order of ``node_commands``; a managed (lifecycle) node is configured and
activated, as nav2's lifecycle manager does, before the nodes after it start
(the controller is active before the simulator publishes its first
observation, so lockstep stays exact). It relays the learner's progress (one
line per iteration), takes the managed nodes down through their states and
stops the others on completion, Ctrl-C or a node's failure, and leaves the run
directory with summary.json, audit.json, figure.png, trajectories.png (the
factory, faulty and final policies' paths: ``dpo_ros.experiments show``), bag/
and the node logs.
Running it again on an unfinished run directory resumes that run. Its nodes
end with it however it ends (parent-death signal), and it refuses to start
on a domain where nodes of the same names already run.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from lifecycle_msgs.srv import ChangeState

from .config_files import config_interface_path
from .experiments.plots import plot_learning_figure
from .experiments.setups import robot_incumbent_return, robot_references, simulated_robot
from .experiments.show import show_run
from .interface import InterfaceError, RobotInterface, load_interface
from .learning.agent import DPO_VARIANTS
from .learning.config import ConfigError, resolve_with_options
from .learning.robot_task import theta0_of
from .learning.summary import add_incumbent, write_json_atomic
from .lifecycle_manager import TransitionFailed, bring_down, bring_up
from .nodes.ros_common import DIAGNOSTICS_PERIOD_S, LAUNCHER_ENV
from .nodes.run_store import RunStore
from .ros_client import NodeMissing, session
from .tasks.world_task import task_world

# A managed node's lifecycle services appear once its process has imported and initialised: 2-5 s idle, over 30 s
# at a load average of 15-20. Its process living, bringup waits this long for them.
START_UP_S = 180.0
MANAGED = ("controller", "learner")  # lifecycle nodes, brought up in start order and down in reverse
IDENTIFIED_READERS = 2  # per topic a node reads with publisher identity: the hidden reader and its doorbell
DISCOVERY_S = 2.0  # how long to look for nodes of the same names before starting any
BACKGROUND_NICENESS = {"recorder": 5}  # the control loop comes first (the learner nices its update thread)


def build_config(args) -> dict:
    """The task config with the user's --set values; --iterations, --batch-mode and --interface only when given."""
    config = resolve_with_options(args.task, args.algo, args.set or [], {
        "iterations": ("--iterations", args.iterations), "batch.mode": ("--batch-mode", args.batch_mode)})
    if args.interface:
        config["interface"] = str(Path(args.interface).resolve())
    config["seed"] = args.seed
    return config


def write_references(store: RunStore, config: dict, robot: RobotInterface) -> None:
    """The run's references.json, from offline runs of the simulated robot (the learner, which has no simulator,
    reads it; a resumed run keeps the one it has)."""
    path = store.root / "references.json"
    if not path.exists():
        path.write_text(json.dumps(robot_references(config, int(config["seed"]), theta0_of(config, robot))))


def node_commands(config: dict, run_dir: Path, mode: str, realtime_factor: float,
                  wait_timeout: float = 60.0, record: bool = True, resume: dict | None = None,
                  robot: RobotInterface | None = None, shadow: bool = False) -> dict[str, list[str]]:
    """The node processes' command lines; ``resume`` (``RunStore.resume_point``) continues a stored run: the
    controller with its θ and version (and every version the run executed, so rollbacks to them pass), the
    simulator past its episodes and steps. ``robot``: the interface (default: the one the config names); ``shadow``:
    the learner proposes its updates on /learner/proposals and pushes none."""
    robot = robot or load_interface(config_interface_path(config))
    py = [sys.executable, "-m"]
    batch, lockstep = config["batch"], mode == "lockstep"
    # Lockstep: the world holds after every episode (episodic) or batch segment (continuous) until the learner
    # releases it, so nothing it does depends on how long an update takes.
    segment = batch["steps"] * (1 if batch["mode"] == "episodic" else batch["episodes"])
    settings, simulated = task_world(config), simulated_robot(config["task"])
    world = [arg for key in simulated.world_keys for arg in ("-p", f"{key}:={json.dumps(settings[key])}")]
    resume = resume or {"theta": None, "version": 0, "episode": 0, "step": 0}
    theta = np.ravel(resume["theta"] or theta0_of(config, robot)).tolist()
    dt = simulated.world_config.from_dict(settings).control_period_ns / 1e9
    interface = ["-p", f"interface:={robot.path}", "-p", f"dt:={dt}"]
    commands = {  # start order
        "recorder": py + ["dpo_ros.nodes.recorder", "--ros-args", "-p", f"bag:={run_dir / 'bag'}",
                          "-p", f"interface:={robot.path}"],
        "controller": py + ["dpo_ros.nodes.controller", "--ros-args", "-p", "use_sim_time:=true", *interface,
                            "-p", f"theta:={json.dumps(theta)}",
                            "-p", f"wait_for_command_readers:={IDENTIFIED_READERS + record}",
                            "-p", f"first_version:={resume['version']}",
                            "-p", f"executed_versions:={RunStore(run_dir).versions_path}",
                            *(["-p", f"max_theta_step:={float(config['dpo']['max_step'])}"]
                              if config["dpo"].get("max_step") else [])],
        "sim_bridge": py + [simulated.node, "--ros-args", "-p", f"seed:={config['seed']}", "-p", f"mode:={mode}",
                            "-p", f"episode_steps:={segment if lockstep else 0}", "-p", f"realtime_factor:={realtime_factor}",
                            "-p", f"wait_timeout:={float(wait_timeout)}",
                            "-p", f"wait_for_subscribers:={IDENTIFIED_READERS + record}", *world,
                            "-p", f"first_episode:={resume['episode']}", "-p", f"first_step:={resume['step']}"],
        "learner": py + ["dpo_ros.nodes.learner", "--ros-args", "-p", "use_sim_time:=true", *interface,
                         "-p", f"run_dir:={run_dir}", "-p", f"sim_holds:={str(lockstep).lower()}",
                         "-p", f"shadow:={str(shadow).lower()}",
                         "-p", f"proposal_readers:={int(record and shadow)}"],
    }
    if not record:
        del commands["recorder"]
    return commands


def ros_environment(domain_id: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env[LAUNCHER_ENV] = str(os.getpid())
    return env


def stop(processes: dict, timeout: float = 10.0) -> None:
    for proc in processes.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in processes.values():
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def launch(name: str, command: list[str], env: dict, logs: Path) -> subprocess.Popen:
    """A node process in its own session: Ctrl-C reaches bringup only, which takes the nodes down in order.

    The recorder's writes yield the cores to the control loop (sim_bridge and controller), as the learner's
    update thread does: in realtime they would otherwise delay commands.
    """
    log = open(logs / f"{name}.log", "ab")
    stdout = subprocess.PIPE if name == "learner" else log
    niceness = BACKGROUND_NICENESS.get(name, 0)
    return subprocess.Popen(command, env=env, stdout=stdout, stderr=log, start_new_session=True,
                            text=name == "learner", preexec_fn=(lambda: os.nice(niceness)) if niceness else None)


def relay(proc: subprocess.Popen, log_path: Path) -> threading.Thread:
    """Print the learner's progress lines and keep them in its log."""
    def copy() -> None:
        with open(log_path, "a") as log:
            for line in proc.stdout:
                print(line, end="", flush=True)
                log.write(line)
    thread = threading.Thread(target=copy, daemon=True)
    thread.start()
    return thread


def failure_reason(log_path: Path) -> str:
    """The last fatal (else error) line a node logged: what it was waiting for, what it refused."""
    lines = log_path.read_text(errors="replace").splitlines() if log_path.exists() else []
    for level in ("[FATAL]", "[ERROR]"):
        found = [line for line in lines if level in line]
        if found:
            return found[-1]
    return lines[-1] if lines else "(empty log)"


def supervise(processes: dict, logs: Path) -> int:
    """Wait for the learner to finish; a node that ends before it ends the run with its reason."""
    relaying = relay(processes["learner"], logs / "learner.log")
    while processes["learner"].poll() is None:
        for name, proc in processes.items():
            if name != "learner" and proc.poll() is not None:
                print(f"error: {name} exited with {proc.returncode}: {failure_reason(logs / (name + '.log'))}",
                      file=sys.stderr, flush=True)
                return proc.returncode or 1
        time.sleep(0.2)
    relaying.join(5.0)
    return processes["learner"].returncode


def take_down(manager, processes: dict) -> None:
    """Managed nodes through deactivate → cleanup → shutdown (the ones still running), then the rest by SIGINT."""
    running = [f"/{name}" for name in MANAGED if name in processes and processes[name].poll() is None]
    try:
        bring_down(manager, running, timeout=30.0)
    except (TransitionFailed, NodeMissing) as err:
        print(f"warning: {err}; stopping the nodes by signal", file=sys.stderr, flush=True)
    stop(processes)


def run(args) -> int:
    out = Path(args.out)
    requested = build_config(args)  # before anything is written: a bad command line leaves no run directory
    load_interface(config_interface_path(requested))  # ... nor a broken interface file
    store = RunStore(out)
    config, resume = store.load_config(), None
    if config is None:
        config = requested
        store.save_config(config)
    else:
        state = store.load_state() or {}
        if state.get("iteration", 0) >= config["iterations"] and (out / "summary.json").exists():
            print(f"{out} holds a finished run; nothing to do", flush=True)
            return _report(out, 0.0)
        resume = store.resume_point()
        print(f"resuming the run in {out} at policy version {resume['version']}, episode {resume['episode']} (its "
              "stored config wins over the command line; the world goes on from a new start)", flush=True)
    robot = load_interface(config_interface_path(config))
    # The offline references take seconds (38 s under a load of 19): they run beside the recorder's and the
    # controller's start-up and are in place before the simulator starts, so its stall clock (wait_timeout)
    # counts the learner's start-up only.
    references = ThreadPoolExecutor(max_workers=1).submit(write_references, store, config, robot)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    env = ros_environment(args.domain_id)
    commands = node_commands(config, out, args.mode, args.realtime_factor, args.wait_timeout, not args.no_recorder,
                             resume, robot, args.shadow)
    with session(args.domain_id, "bringup") as manager:
        clash = sorted(manager.node_names(DISCOVERY_S) & {f"/{name}" for name in commands})
        if clash:
            print(f"error: ROS domain {args.domain_id} already has nodes named {', '.join(clash)}; stop them or pick "
                  "another --domain-id", file=sys.stderr, flush=True)
            return 2
        print(f"{config['task']} ({robot.robot}, {robot.path.name}) over ROS 2 ({args.mode}, "
              f"{config['batch']['mode']}), seed {config['seed']}, {config['iterations']} iterations, "
              f"domain {args.domain_id} -> {out}\n"
              f"operate it with: python -m dpo_ros.ctl --domain-id {args.domain_id} status | pause | resume | hold | "
              "release | fault VALUE | param get|set NODE NAME [VALUE]", flush=True)
        processes = {}
        started = time.monotonic()
        try:
            for name, command in commands.items():
                if name in ("sim_bridge", "learner"):  # from the world's start on, it waits only for its learner
                    references.result()
                processes[name] = launch(name, command, env, logs)
                if name in MANAGED:
                    if not manager.offered(ChangeState, f"/{name}/change_state", START_UP_S,
                                           lambda: processes[name].poll() is None):
                        raise NodeMissing(f"{name} offered no lifecycle services within {START_UP_S:g} s of start")
                    bring_up(manager, [f"/{name}"], timeout=30.0)
            code = supervise(processes, logs)
            if code == 0:  # one more /diagnostics period: every node's last status is out (and in the bag)
                time.sleep(1.5 * DIAGNOSTICS_PERIOD_S)
        except KeyboardInterrupt:
            print("\ninterrupted: stopping the nodes; run again with the same --out to resume", flush=True)
            code = 130
        except (TransitionFailed, NodeMissing) as err:
            exited = [f"{name} exited with {proc.returncode}: {failure_reason(logs / (name + '.log'))}"
                      for name, proc in processes.items() if proc.poll() is not None]
            print(f"error: {'; '.join(exited) or err}", file=sys.stderr, flush=True)
            code = 1
        finally:
            take_down(manager, processes)
    if code == 0 and (out / "summary.json").exists():
        seconds = time.monotonic() - started
        if config.get("guard", {}).get("enabled"):
            measure_incumbent(out, config)
        plot_learning_figure([out], out / "figure.png", title=f"{config['task']} over ROS 2, seed {config['seed']}")
        print(f"drew {show_run(out)[0]}", flush=True)
        return _report(out, seconds)
    return code


def measure_incumbent(out: Path, config: dict) -> None:
    """The run ended on the guard's incumbent (its last θ): its return with the fault, measured afresh in
    simulation on the references' episodes as the offline runner measures it, goes into summary.json. This is
    the simulator's business, so bringup does it, not the learner (which runs on hardware too)."""
    summary = json.loads((out / "summary.json").read_text())
    theta = np.asarray(summary["theta_final"][0])
    summary["incumbent_per_seed"] = [robot_incumbent_return(config, config["seed"], theta)]
    add_incumbent(summary, summary["incumbent_per_seed"])
    write_json_atomic(out / "summary.json", summary)


def _report(out: Path, seconds: float) -> int:
    summary = json.loads((out / "summary.json").read_text())
    s, audit = summary["summary"], summary["audit"]
    recovery = "n/a" if s["recovery"] is None else f"{s['recovery']:.2f}"
    print(f"done in {seconds:.0f} s: final return {s['return_final']:.3f}, recovery {recovery}; audit: "
          f"{audit['commands_checked']} commands, {audit['mismatches']} mismatches, {audit['random_actions']} random "
          f"actions; results in {out}: summary.json, audit.json, figure.png, logs/, "
          f"{', '.join(b.name + '/' for b in sorted(out.glob('bag*')))} (rosbag2, MCAP: python -m dpo_ros.audit "
          f"--bag {out / 'bag'})", flush=True)
    return 0 if audit["random_actions"] == 0 else 1


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("task", choices=["robot-adaptation", "cartpole-adaptation"])
    parser.add_argument("--interface", help="the robot interface file (default: the one the task config names)")
    parser.add_argument("--shadow", action="store_true",
                        help="shadow mode: the learner publishes every update on /learner/proposals, pushes none")
    parser.add_argument("--iterations", type=int, help="DPO iterations (default: the task config's iterations)")
    parser.add_argument("--out", required=True, help="run directory (an unfinished one is resumed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--algo", choices=DPO_VARIANTS, default="dpo",
                        help="DPO preset of the task config (default: dpo)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    parser.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    parser.add_argument("--batch-mode", choices=["episodic", "continuous"],
                        help="default: the task config's batch.mode")
    parser.add_argument("--realtime-factor", type=float, default=1.0)
    parser.add_argument("--no-recorder", action="store_true",
                        help="no rosbag2 bag (RUN_DIR/bag): only to measure what recording costs")
    parser.add_argument("--wait-timeout", type=float, default=60.0,
                        help="lockstep: seconds the simulator waits for a command or a reset before the run fails")
    # A ROS_DOMAIN_ID in the environment is the user's choice, as for every ROS 2 process and for ctl; without one,
    # an id from the process id keeps two bringups on one machine apart. argparse converts a string default with int.
    parser.add_argument("--domain-id", type=int, default=os.environ.get("ROS_DOMAIN_ID") or 1 + os.getpid() % 100,
                        help="ROS_DOMAIN_ID of the nodes (default: $ROS_DOMAIN_ID, else one from the process id)")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except (ConfigError, InterfaceError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

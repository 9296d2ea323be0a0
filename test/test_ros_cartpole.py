"""The cart-pole over ROS with nothing but its task config and interface file: ``bringup cartpole-adaptation`` in
lockstep gives the offline runner's θ file byte for byte, its summary carries the point robot's fields, and both
audits (the stored episodes, the bag alone) are clean.

Run inside ``unshare -n`` like every ROS test."""
import json
import subprocess
import sys

from dpo_ros.bag_audit import audit_bag
from dpo_ros.experiments.config import resolve_config
from dpo_ros.experiments.runner import run_seed
from dpo_ros.learning.summary import write_json_atomic
from ros_harness import ROOT, new_domain

# Short: the guard's first candidate after one batch, so θ moves within three iterations.
SMALL = ["batch.episodes=2", "batch.steps=40", "reference.episodes=2", "guard.min_evidence=1"]
EXECUTED = "/sim_bridge/executed_effort"


def test_cartpole_lockstep_is_the_offline_run_byte_for_byte_and_audits_clean(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "dpo_ros.bringup", "cartpole-adaptation", "--iterations", "3",
                           "--out", str(out), "--domain-id", str(new_domain()), *[a for s in SMALL for a in ("--set", s)]],
                          capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    config = resolve_config("cartpole-adaptation", "dpo", SMALL)
    config["iterations"] = 3
    offline = run_seed(config, 0)
    write_json_atomic(tmp_path / "offline.json", offline["thetas"])  # as the offline runner writes its θ file
    assert (out / "thetas_seed0.json").read_bytes() == (tmp_path / "offline.json").read_bytes()  # byte for byte
    assert len({json.dumps(theta) for theta in offline["thetas"]}) > 1  # ... of a run whose θ moved
    summary = json.loads((out / "summary.json").read_text())
    assert summary["curves"]["return"] == [offline["curves"]["return"]]
    assert summary["summary"]["random_actions"] == 0 and "recovery" in summary["summary"]
    assert summary["theta_final"] == [offline["thetas"][-1]]
    for command in (["dpo_ros.audit", str(out)], ["dpo_ros.audit", "--bag", str(out / "bag")]):  # no --interface
        audit = subprocess.run([sys.executable, "-m", *command], capture_output=True, text=True, cwd=ROOT)
        assert audit.returncode == 0 and " 0 mismatches" in audit.stdout, audit.stdout + audit.stderr
    bag = audit_bag(out / "bag", load_cartpole())
    assert (bag["commands_checked"], bag["random_actions"]) == (summary["audit"]["commands_checked"], 0) == (240, 0)
    assert audit_bag(plant_force(out / "bag", tmp_path / "planted"), load_cartpole())["mismatches"] == 1


def load_cartpole():
    from dpo_ros.config_files import task_interface_path
    from dpo_ros.interface import load_interface

    return load_interface(task_interface_path("cartpole-adaptation"))


def plant_force(bag, planted):
    """A copy of the bag in which the simulator's record says it executed one force (the 10th) off by 1 ulp."""
    import numpy as np
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store, executed = get_typestore(Stores.ROS2_JAZZY), 0
    with Reader(bag) as reader, Writer(planted, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store) for c in reader.connections}
        for connection, t, raw in reader.messages():
            if connection.topic == EXECUTED:
                executed += 1
                if executed == 10:
                    msg = store.deserialize_cdr(raw, connection.msgtype)
                    msg.effort = np.nextafter(msg.effort, np.inf)
                    raw = store.serialize_cdr(msg, connection.msgtype)
            writer.write(out[connection.id], t, raw)
    return planted

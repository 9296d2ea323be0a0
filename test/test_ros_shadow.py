"""Shadow mode over ROS: the learner computes every update and publishes it with its verdict, nothing reaches the
controller, and the proposals are recorded (the bag, the θ records)."""
import json
import subprocess
import sys

import numpy as np
from rosbags.rosbag2 import Reader

from dpo_ros.experiments.setups import load_factory_theta
from dpo_ros.nodes.run_store import RunStore
from dpo_ros.nodes.shadow import read_proposal
from ros_harness import ROOT, new_domain
from test_ros_system import SMALL, bag_messages, offline_run


def test_a_shadow_learner_pushes_nothing_and_records_the_offline_proposals(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--shadow", "--iterations", "2",
            "--out", str(out), "--domain-id", str(new_domain()), *[a for s in SMALL for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    factory = load_factory_theta()
    # No parameter set reached the controller: it ran version 0, the factory θ, throughout.
    versions = {v: np.asarray(t).tolist() for v, t in RunStore(out).load_versions().items()}
    assert versions == {0: factory.ravel().tolist()}
    with Reader(out / "bag") as reader:
        updates = bag_messages(reader, "/policy_updates")
        proposals = [read_proposal(m.data) for m in bag_messages(reader, "/learner/proposals")]
    assert [int(m.data[0]) for m in updates] == [0]
    assert [p["iteration"] for p in proposals] == [0, 1] and {p["version_in_force"] for p in proposals} == {0}
    # The first batch is the offline runner's, so the first proposal is its first update, bit for bit; the second
    # batch ran the factory θ again, and the learner learned from it as such.
    thetas, _, _ = offline_run(2)  # of one iteration, the guard's last step would hand back the incumbent (final)
    assert proposals[0]["theta_proposed"].tobytes() == np.asarray(thetas[1]).tobytes()
    assert all(p["theta_in_force"].tobytes() == factory.tobytes() for p in proposals)
    assert proposals[0]["decision"] == "update"
    for iteration in (0, 1):
        record = json.loads((out / "thetas" / f"{iteration:04d}.json").read_text())
        assert not record["accepted"] and record["version"] == 0
        assert np.asarray(record["theta"]).tobytes() == proposals[iteration]["theta_proposed"].tobytes()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"]["random_actions"] == 0 and summary["theta_final"] == [factory.tolist()]

"""Over ROS, continuous lockstep with excitation rounds gives the offline runner's θ file byte for byte."""
import json
import subprocess
import sys

from ros_harness import ROOT, new_domain
from test_ros_system import SMALL, offline_run


def test_continuous_lockstep_with_excitation_is_bit_identical_to_the_offline_runner(tmp_path):
    # Every batch counts as starved: rounds of design points, cut by a tight budget, back to the centre,
    # pooled updates — each design point a policy version pushed through the controller's validation.
    sets = SMALL + ["batch.mode=continuous", "excitation.min_level=100", "excitation.budget=0.05"]
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "6", "--out", str(out),
            "--domain-id", str(new_domain()), *[a for s in sets for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.count("(excitation)") == 4  # + point, back to the centre (cut), twice
    thetas, returns, _ = offline_run(6, sets=sets)
    assert json.loads((out / "thetas_seed0.json").read_text()) == thetas
    summary = json.loads((out / "summary.json").read_text())
    assert summary["curves"]["return"] == [returns]
    audit = summary["audit"]
    assert audit["mismatches"] == 0 and summary["summary"]["random_actions"] == 0
    assert audit["excitation_versions"] == 2 and audit["excitation_commands"] == 2 * 2 * 40
    assert summary["summary"]["excitation_segments"] == 2 and summary["summary"]["excitation_rounds"] == 2

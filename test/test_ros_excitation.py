"""Over ROS, continuous lockstep with excitation and rollbacks gives the offline runner's θ file byte for byte."""
import json
import subprocess
import sys

from ros_harness import ROOT, new_domain
from test_ros_system import SMALL, offline_run


def test_continuous_lockstep_with_excitation_and_rollbacks_is_bit_identical_to_the_offline_runner(tmp_path):
    # Every batch counts as starved, but a tight budget starts no round around a θ below the guard's incumbent
    # (iteration 5); the fault (−35°) appears with batch 2 and a guard this jumpy rejects the candidates at
    # iterations 4 and 6 (offline, seed 0): a round (+ point, − point, back to the centre), its pooled update,
    # two rollbacks, the final return to the incumbent — each design point a policy version pushed through the
    # controller's validation.
    sets = SMALL + ["batch.mode=continuous", "excitation.min_level=100", "excitation.budget=0.05",
                    "env.fault_at_iteration=2", "env.compass_offset_deg=-35.0", "guard.cusum_h=0.01",
                    "guard.drop=0.0001", "guard.max_hold=1", "guard.max_candidate_batches=1"]
    out = tmp_path / "run"
    args = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--iterations", "8", "--out", str(out),
            "--domain-id", str(new_domain()), *[a for s in sets for a in ("--set", s)]]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.count("(excitation)") == 3 and done.stdout.count("(rollback)") == 2
    thetas, returns, _ = offline_run(8, sets=sets)
    assert json.loads((out / "thetas_seed0.json").read_text()) == thetas
    summary = json.loads((out / "summary.json").read_text())
    assert summary["curves"]["return"] == [returns] and summary["summary"]["rollbacks"] == 2
    audit = summary["audit"]
    assert audit["mismatches"] == 0 and summary["summary"]["random_actions"] == 0
    assert audit["excitation_versions"] == 2 and audit["excitation_commands"] == 2 * 2 * 40
    assert summary["summary"]["excitation_segments"] == 2 and summary["summary"]["excitation_rounds"] == 1

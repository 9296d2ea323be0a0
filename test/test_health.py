"""/diagnostics levels as an operator reads them (pure, no ROS)."""
import pytest

from dpo_ros.nodes.health import ERROR, OK, WARN, controller_health, learner_health, sim_health

RUNNING = dict(state="active", version=3, safety_stops=0, stopped=False, rejected_updates=0, last_rejection=None,
               data_age=0.01)
SIM = dict(mode="lockstep", step=100, steps_per_s=400.0, realtime_factor=8.0, target_factor=1.0,
           rejected_commands=0, foreign_commands=0, waiting_for="")


@pytest.mark.parametrize("change, level, words", [
    ({}, OK, "policy version 3 in force"),
    ({"data_age": None}, OK, "waiting for the first observation"),
    ({"last_rejection": "theta step 2 exceeds max_theta_step 1", "rejected_updates": 1}, WARN, "rejected: theta step"),
    ({"state": "inactive"}, WARN, "inactive: holding"),
    ({"stopped": True, "data_age": 0.7, "state": "active"}, ERROR, "safety stop"),
    ({"stopped": True, "data_age": 0.7, "last_rejection": "x"}, ERROR, "no valid sensor data for 0.70 s"),
])
def test_controller_levels(change, level, words):
    health = controller_health(**{**RUNNING, **change})
    assert health.level == level and words in health.message
    assert health.values["policy version"] == 3


@pytest.mark.parametrize("change, level, words", [
    ({}, OK, "lockstep, step 100"),
    ({"rejected_commands": 2}, WARN, "2 malformed"),
    ({"foreign_commands": 5, "rejected_commands": 2}, WARN, "5 command(s) from publishers other than the controller"),
    ({"mode": "realtime", "realtime_factor": 0.5}, WARN, "0.50× real time"),
    ({"mode": "realtime", "realtime_factor": 0.95}, OK, "realtime"),
    ({"waiting_for": "waited 61 s for ~/reset", "foreign_commands": 1}, ERROR, "stalled: waited 61 s for ~/reset"),
    ({"mode": "realtime", "realtime_factor": 1.0, "latency_s": [0.001, 0.019]}, OK, "realtime"),
    ({"mode": "realtime", "realtime_factor": 1.0, "latency_s": [0.001, 0.021, 0.5]}, WARN,
     "2 command(s) arrived later than one control step (20 ms)"),
])
def test_sim_levels(change, level, words):
    health = sim_health(**{**SIM, **change})
    assert health.level == level and words in health.message


LEARNING = dict(state="active", phase="collecting", iteration=4, iterations=10, last_return=3.25, recovery="  0.61",
                guard="learning, anchor mean 3.100 over 3 batch(es); 0 rollback(s) in all", update_seconds=0.4,
                rejected=None, stale_segments=0)


@pytest.mark.parametrize("change, level, words", [
    ({}, OK, "collecting, iteration 4/10"),
    ({"state": "inactive", "rejected": "theta step 2 exceeds max_theta_step 1"}, WARN, "inactive: learning paused"),
    ({"rejected": "theta step 2 exceeds max_theta_step 1"}, WARN, "rejected the last θ: theta step 2"),
    ({"guard": "holding the incumbent (2 batch(es) to go), incumbent mean 3.100 ± 0.100 over 5 batch(es)"}, WARN,
     "guard: holding"),
    ({"guard": "candidate on trial (2 batch(es), CUSUM 1.20), incumbent mean 3.100 ± 0.100 over 5 batch(es)"}, OK,
     "collecting, iteration 4/10"),
    ({"stale_segments": 2, "state": "inactive"}, ERROR, "2 batch segment(s) in a row ran another policy version"),
])
def test_learner_levels(change, level, words):
    health = learner_health(**{**LEARNING, **change})
    assert health.level == level and words in health.message
    assert health.values["iteration"] == "4/10" and health.values["recovery estimate"] == "0.61"

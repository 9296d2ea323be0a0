"""Starvation detection and the deterministic excitation design (dpo_ros/adaptation/excitation.py)."""
import json

import numpy as np
import pytest

from dpo_ros.adaptation import AdaptationLoop, Excitation, ExcitationConfig, Guard, GuardConfig
from dpo_ros.adaptation.excitation import hadamard_directions, pooled
from dpo_ros.adaptation.richness import excitation_level
from dpo_ros.audit import audit_run
from dpo_ros.core import Batch, LinearPolicy, StateGrid
from dpo_ros.nodes.run_store import RunStore, write_json

GRID_BINS = [1, 1, 5, 5, 5, 5, 5, 1, 1]
THETA0 = np.arange(18, dtype=float).reshape(2, 9) / 10


def robot_batch(offset: float, mode: str, batches: int = 1):
    """The last of ``batches`` batches of the factory θ on the robot (seed 100), and a grid fitted on the first."""
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_grid, task_setup

    config = resolve_config("robot-adaptation", "dpo", [f"env.compass_offset_deg={offset}", f"batch.mode={mode}"])
    setup, grid = task_setup(config, 100), make_grid(config)
    for _ in range(batches):
        batch = setup.collect(lambda s, e: setup.policy.act(setup.theta0, s), None).to_batch()
        grid.fit(batch.states)
    return batch, grid


def orbit_batch(n=400, centre=0.0):
    """A synthetic orbit: every reading constant but the magnetometer, which turns; one action throughout."""
    angle = np.linspace(0, 8 * np.pi, n + 1)
    states = np.tile([1.8, 1.4, 1.0, 0.05, 2.4, 0.0, 0.0, 0.6, -0.7], (n + 1, 1)) + centre
    states[:, 5], states[:, 6] = 0.5 * np.cos(angle), 0.5 * np.sin(angle)
    return Batch.from_arrays(states[:-1], np.tile([1.0, 0.78], (n, 1)), np.zeros(n), states[1:])


def rich_grid():
    grid = StateGrid(GRID_BINS)
    grid.set_bounds(np.array([-3, -1, -1, -1, 0, -0.5, -0.5, -1, -1.0]), np.array([4, 17, 1, 1, 3, 0.5, 0.5, 1, 1.0]))
    return grid


def test_starvation_fires_on_a_synthetic_orbit_and_not_on_a_rich_batch():
    grid = rich_grid()
    assert excitation_level(orbit_batch().states, grid) < 1e-9  # compass and gyro frozen: one flat direction
    rng = np.random.default_rng(0)
    states = rng.uniform(grid.low, grid.high, (400, 9))
    assert excitation_level(states, grid) > 0.2  # uniform over the grid: ≈ 0.29 bin widths in every direction


def test_starvation_on_recorded_robot_batches_orbit_and_healthy():
    config = ExcitationConfig()
    healthy, grid = robot_batch(0, "episodic")
    assert excitation_level(healthy.states, grid) > 1.5 * config.min_level
    orbit, grid = robot_batch(-35, "continuous", batches=2)  # the second batch orbits the first goal
    assert excitation_level(orbit.states, grid) < config.min_level / 5


def test_design_table_is_a_balanced_orthogonal_two_level_design():
    table = hadamard_directions(18)
    assert table.shape == (32, 18) and set(np.unique(table)) == {-1.0, 1.0}
    np.testing.assert_array_equal(table.sum(axis=0), 0)  # every entry raised as often as lowered
    np.testing.assert_array_equal(table.T @ table, 32 * np.eye(18))  # every two entries uncorrelated
    assert len({row.tobytes() for row in table}) == 32  # no direction repeats within a cycle
    np.testing.assert_array_equal(table, hadamard_directions(18))  # a constant table


class StubDPO:
    """What the loop needs of DPO: θ, the grid, the config's max step; ``update`` records its input."""

    class config:
        predict = False
        max_step = 1.0

    def __init__(self, theta):
        self.theta, self.grid, self.updates = theta.copy(), rich_grid(), []

    def update(self, batch):
        self.updates.append((self.theta.copy(), len(batch)))
        self.theta = self.theta + 0.01
        return self.theta.copy(), None


def make_loop(**settings):
    dpo = StubDPO(THETA0)
    excitation = Excitation(ExcitationConfig(**settings), dpo.config.max_step, THETA0.shape)
    return AdaptationLoop(dpo, Guard(GuardConfig(min_evidence=1)), excitation), dpo


def run(loop, plan):
    """Feed the loop ``plan``: (batch, mean segment return) per iteration; the steps and the θs deployed."""
    steps = []
    for batch, level in plan:
        steps.append(loop.step(batch, level + 0.01 * np.array([-1.0, 1.0, 0.0, 0.5])))
    return steps


def test_a_starved_batch_runs_an_antithetic_pair_returns_to_the_centre_then_updates_on_the_pooled_round():
    loop, dpo = make_loop()
    orbit = orbit_batch()
    steps = run(loop, [(orbit, 0.0), (orbit, 0.004), (orbit, -0.002), (orbit, 0.0)])  # within the noise
    assert [s.decision for s in steps] == ["excite", "excite", "excite", "update"]
    a = 0.5 * (1 - 1e-9)  # the full amplitude: the orbit's level is 0
    # Each column over the largest reading of its state in the grid (at least 1): accelerometer y's up to 17.
    scale = 1 / np.maximum(1, np.maximum(np.abs(dpo.grid.low), np.abs(dpo.grid.high)))
    direction = hadamard_directions(18)[0].reshape(2, 9) * scale
    np.testing.assert_allclose(steps[0].theta, THETA0 + a * direction, rtol=0, atol=1e-15)
    np.testing.assert_allclose(steps[1].theta, THETA0 - a * direction, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(steps[2].theta, THETA0)  # back to the executed centre
    (start, size), = dpo.updates
    np.testing.assert_array_equal(start, THETA0)  # the update starts from the centre ...
    assert size == 4 * len(orbit)  # ... on the starved batch, the pair's and the centre's new one
    assert loop.excitation.counts() == {"rounds": 1, "segments": 2, "spent": pytest.approx(-0.002), "cut": 0,
                                        "taken": 0}
    # The guard saw only the starved batch: no design point became its incumbent, none was judged by it; the
    # round's update is its candidate, derived from the centre.
    np.testing.assert_array_equal(loop.guard.incumbent, THETA0)
    assert loop.guard.evidence.means == [pytest.approx(0.00125)] and loop.guard.counts["batches"] == 1
    np.testing.assert_array_equal(loop.guard.trial, steps[3].theta)


def test_every_deployed_theta_is_within_the_step_bound_of_the_one_before_or_an_executed_one():
    loop, dpo = make_loop()
    orbit = orbit_batch()
    executed, previous = [THETA0], THETA0
    for i in range(40):  # rounds after rounds: the design rows cycle, every θ passes the controller's test
        step = loop.step(orbit, np.full(4, 0.01 * (i % 3)))
        assert (np.abs(step.theta - previous).max() <= dpo.config.max_step
                or any(np.array_equal(step.theta, t) for t in executed))
        if step.decision == "excite":  # a design point, its centre, or the point taken: near the round's centre
            assert np.abs(step.theta - loop.excitation.centre).max() <= 0.5
        executed.append(step.theta)
        previous = step.theta


def test_the_excitation_is_deterministic_a_pure_function_of_the_data():
    plans = [(orbit_batch(centre=0.001 * i), float(np.sin(i))) for i in range(25)]
    first = [s.theta.tobytes() for s in run(make_loop()[0], plans)]
    second = [s.theta.tobytes() for s in run(make_loop()[0], plans)]
    assert first == second and len(set(first)) >= 5


def test_a_design_point_below_the_centre_by_more_than_the_budget_ends_the_round_at_once():
    loop, dpo = make_loop(budget=0.5)
    orbit = orbit_batch()
    steps = run(loop, [(orbit, 1.0), (orbit, 0.2), (orbit, 1.0), (orbit, 1.0)])
    assert [s.decision for s in steps] == ["excite", "excite", "update", "excite"]
    np.testing.assert_array_equal(steps[1].theta, THETA0)  # the − point is not run
    assert "cut" in steps[1].reason and loop.excitation.cut == 1
    assert loop.excitation.spent == pytest.approx(0.8)


def test_the_better_point_of_a_pair_that_beats_the_centre_becomes_the_learners_theta():
    loop, dpo = make_loop()
    orbit = orbit_batch()
    steps = run(loop, [(orbit, 0.0), (orbit, 0.0), (orbit, 2.0)])
    assert steps[-1].decision == "excite" and "taken" in steps[-1].reason
    np.testing.assert_array_equal(steps[-1].theta, steps[1].theta)  # the − point, executed already
    assert not loop.excitation.running and loop.excitation.taken == 1
    np.testing.assert_array_equal(loop.guard.trial, steps[-1].theta)  # the guard's candidate ...
    assert loop.step(orbit, np.full(4, 2.0)).decision == "promote"  # ... judged by it on its own batches
    assert loop.guard.counts["candidates"] == 1  # no pooled update: the point taken is the guard's candidate


def test_a_starved_theta_below_the_incumbent_by_more_than_the_budget_is_left_to_the_guard():
    loop, dpo = make_loop(budget=0.5)
    orbit = orbit_batch()
    # round 1 around θ0 (starved, 1.0): its pair and centre at 1.0, then the update: the guard's candidate
    steps = run(loop, [(orbit, 1.0)] * 4)
    assert [s.decision for s in steps] == ["excite"] * 3 + ["update"]
    # The candidate's starved batch is 0.6 below the incumbent, too noisy for the guard's CUSUM to reject at
    # once: no round around it (the budget), the trial walks on and stays the guard's to judge.
    step = loop.step(orbit, 0.4 + np.array([-3.0, 3.0, -3.0, 3.0]))
    assert step.decision == "update" and loop.excitation.rounds == 1
    assert loop.guard.trial_batches == 1 and np.array_equal(loop.guard.trial, step.theta)
    # A drop the CUSUM sees at once is a rollback to the incumbent, before excitation is asked.
    step = loop.step(orbit, np.full(4, -2.0))
    assert step.decision == "rollback" and loop.excitation.rounds == 1
    np.testing.assert_array_equal(step.theta, THETA0)


def test_a_rich_batch_never_excites():
    loop, dpo = make_loop()
    rng = np.random.default_rng(1)
    states = rng.uniform(dpo.grid.low, dpo.grid.high, (401, 9))
    rich = Batch.from_arrays(states[:-1], rng.uniform(-1, 1, (400, 2)), np.zeros(400), states[1:])
    assert [s.decision for s in run(loop, [(rich, 0.0)] * 5)] == ["update"] * 5
    assert loop.excitation.rounds == 0


def test_state_round_trip_mid_round_continues_identically():
    plans = [(orbit_batch(centre=0.001 * i), 0.3 * float(np.cos(i))) for i in range(12)]
    loop, _ = make_loop()
    run(loop, plans[:2])
    assert loop.excitation.running
    resumed, dpo = make_loop()
    resumed.excitation.load_state_dict(json.loads(json.dumps(loop.excitation.state_dict())))
    resumed.guard.load_state_dict(json.loads(json.dumps(loop.guard.state_dict())))
    dpo.theta = loop.theta.copy()
    assert ([s.theta.tobytes() for s in run(loop, plans[2:])] == [s.theta.tobytes() for s in run(resumed, plans[2:])])


def test_pooled_batches_keep_their_episodes_apart():
    a, b = orbit_batch(10), orbit_batch(20)
    both = pooled([a, b])
    assert len(both) == 30 and np.array_equal(both.episode, [0] * 10 + [1] * 20)
    np.testing.assert_array_equal(both.states[10:], b.states)


@pytest.mark.parametrize("bad", [{"min_level": 0}, {"amplitude": -1}, {"budget": 0}, {"z": 0}])
def test_config_validation(bad):
    with pytest.raises(ValueError):
        ExcitationConfig(**bad)


def test_an_amplitude_beyond_half_the_step_bound_is_refused():
    with pytest.raises(ValueError, match="max_step / 2"):
        Excitation(ExcitationConfig(amplitude=0.6), 1.0, THETA0.shape)


# -- the audit ------------------------------------------------------------------------------------------------

CENTRE = THETA0 / 100  # commands inside the action box: a perturbed θ changes them
DESIGN = CENTRE + 0.05 * hadamard_directions(18)[0].reshape(2, 9)


def fake_run(tmp_path, command_theta):
    """A run directory: version 0 = θ0, version 1 an excitation design point, version 2 θ0 again; version
    1's commands computed with ``command_theta``."""
    store = RunStore(tmp_path)
    store.save_versions({0: CENTRE.reshape(-1).tolist(), 1: DESIGN.reshape(-1).tolist(),
                         2: CENTRE.reshape(-1).tolist()})  # 2: back to the centre, a re-deployment
    for iteration, (decision, version) in enumerate([("excite", 1), ("excite", 2)]):
        write_json(tmp_path / "thetas" / f"{iteration:04d}.json",
                   {"iteration": iteration, "decision": decision, "accepted": True, "version": version})
    policy, observations = LinearPolicy(9, -np.ones(2), np.ones(2)), orbit_batch(30).states
    for iteration, (version, theta) in enumerate([(0, CENTRE), (1, command_theta), (2, CENTRE)]):
        store.save_episode(iteration, 0, {
            "steps": np.arange(30) + 30 * iteration, "versions": np.full(30, version), "observations": observations,
            "actions": policy.act(theta, observations), "rewards": np.zeros(30), "next_observations": observations,
            "alive": np.ones(30, bool)})


def test_the_audit_explains_excitation_commands_and_counts_their_versions_apart(tmp_path):
    fake_run(tmp_path, DESIGN)
    result = audit_run(tmp_path)
    assert result["mismatches"] == 0 and result["random_actions"] == 0 and result["commands_checked"] == 90
    assert result["excitation_versions"] == 1 and result["excitation_commands"] == 30


def test_the_audit_refuses_commands_of_a_perturbed_theta_that_never_passed_validation(tmp_path):
    fake_run(tmp_path, DESIGN + 1e-3)  # commands of a θ no recorded version holds
    result = audit_run(tmp_path)
    assert result["mismatches"] == 30 and result["random_actions"] == 30


def test_a_healthy_robot_never_excites_and_learns_exactly_as_without_excitation():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.runner import run_seed

    runs = {}
    for enabled in (True, False):
        config = resolve_config("robot-adaptation", "dpo", ["env.compass_offset_deg=0", "batch.mode=continuous",
                                                            "reference.episodes=2", f"excitation.enabled={enabled}"])
        config["iterations"] = 5  # the guard's first candidate after min_evidence (3) batches of θ0
        runs[enabled] = run_seed(config, 100)
    assert runs[True]["excitation"]["rounds"] == 0 and runs[False]["excitation"] is None
    assert runs[True]["thetas"] == runs[False]["thetas"] and runs[True]["thetas"][3] != runs[True]["thetas"][0]


def test_a_refused_design_point_ends_the_round_and_the_theta_in_force_runs_on_as_an_ordinary_policy():
    loop, dpo = make_loop()
    orbit = orbit_batch()
    first = loop.step(orbit, np.zeros(4))
    assert first.decision == "excite" and loop.excitation.running
    loop.deployment_refused(THETA0, "a step beyond max_theta_step")  # the controller kept θ0
    np.testing.assert_array_equal(loop.theta, THETA0)
    assert not loop.excitation.running and loop.excitation.pool == []
    # θ0's next batch is an ordinary starved batch of θ0: a new round starts around it, with the next design row.
    second = loop.step(orbit, np.zeros(4))
    assert second.decision == "excite" and loop.excitation.rounds == 2
    assert not np.array_equal(second.theta - THETA0, first.theta - THETA0)

"""The rollback guard: sized from the measured batch noise, it rolls back harmful θ and leaves a stationary one be."""
import numpy as np
import pytest

from dpo_ros.adaptation import AdaptationLoop, Guard, GuardConfig

SD = 0.63  # per-episode spread: a 10-episode batch mean varies by ≈ 0.2, as measured on the robot


def batch(rng, mean):
    return rng.normal(mean, SD, 10)


def drive(guard, levels, rng):
    """Feed batches; θ is the iteration count, the anchor's θ is what a rollback returns. Returns verdicts."""
    theta, out = np.zeros(1), []
    for t, level in enumerate(levels):
        v = guard.observe(theta, batch(rng, level(theta)))
        out.append(v)
        theta = v.theta if v.action != "learn" else np.array([t + 1.0])
    return out


def test_a_planted_harmful_theta_is_rolled_back_within_three_batches():
    # θ0 scores 0, every learned θ scores −1.5 (the compass columns rotated a further 30° drop the robot's
    # return by more than that): the first window of 3 batches must call for the rollback, to θ0.
    for seed in range(20):
        verdicts = drive(Guard(GuardConfig()), [harmful] * 6,
                         np.random.default_rng(seed))
        first = next(i for i, v in enumerate(verdicts) if v.action == "rollback")
        assert first <= 3 and np.array_equal(verdicts[first].theta, [0.0])


def test_a_stationary_sequence_triggers_few_false_rollbacks():
    # Every θ as good as θ0: stated rate ≈ 0.75 false rollbacks per 100 iterations (docs/results.md).
    counts = [sum(v.action == "rollback" for v in drive(Guard(GuardConfig()), [lambda th: 0.0] * 100,
                                                         np.random.default_rng(seed)))
              for seed in range(200)]
    assert np.mean(counts) < 1.2


def harmful(th):
    return 0.0 if th[0] == 0 else -1.5


def test_repeated_rollbacks_hold_the_anchor_for_hold_batches_then_learning_is_tried_again():
    guard = Guard(GuardConfig(hold_batches=10))
    actions = [v.action for v in drive(guard, [harmful] * 40, np.random.default_rng(3))]
    second = [i for i, a in enumerate(actions) if a == "rollback"][1]
    # the anchor runs the 10 batches after the second rollback; the tenth lets learning start again
    assert actions[second + 1:second + 10] == ["hold"] * 9 and actions[second + 10] == "learn"
    assert actions.count("rollback") >= 3  # the next attempt fails as well and is rolled back


def test_a_held_anchor_resumes_at_once_when_conditions_change():
    guard, rng, theta = Guard(GuardConfig(hold_batches=50)), np.random.default_rng(3), np.zeros(1)
    actions = [v.action for v in drive(guard, [harmful] * 15, rng)]
    assert actions.count("rollback") == 2 and actions[-1] == "hold" and guard.holding
    # the world changes (a fault appears): the held anchor's own batches drop, and learning resumes
    after = [guard.observe(theta, batch(rng, -3.0)) for _ in range(3)]
    assert any("conditions changed" in v.reason for v in after) and not guard.holding
    assert guard.anchor.mean < -2.0  # the anchor is measured afresh under the new conditions


def test_status_names_what_the_guard_is_doing():
    guard = Guard(GuardConfig(hold_batches=10))
    assert guard.status() == "no batch yet"
    actions, rng, theta = [], np.random.default_rng(3), np.zeros(1)
    while "rollback" not in actions:
        verdict = guard.observe(theta, batch(rng, harmful(theta)))
        actions.append(verdict.action)
        theta = verdict.theta if verdict.action != "learn" else np.array([len(actions) * 1.0])
    assert guard.status().startswith("rolled back to the anchor") and "1 rollback(s) in all" in guard.status()
    drive(guard, [harmful] * 8, rng)
    assert guard.holding and guard.status().startswith(f"holding the anchor ({guard.held}/10 batches)")


def test_an_improving_learner_promotes_its_anchor():
    guard = Guard(GuardConfig())
    verdicts = drive(guard, [lambda th: min(th[0] * 0.05, 1.0)] * 60, np.random.default_rng(4))
    assert any(v.reason.startswith("promoted") for v in verdicts)
    assert guard.anchor.mean > 0.5 and guard.anchor_theta[0] > 10


def test_state_round_trip_continues_identically():
    a, b = Guard(GuardConfig()), Guard(GuardConfig())
    levels = [lambda th: 0.0 if th[0] == 0 else -0.8] * 12
    drive(a, levels[:7], np.random.default_rng(9))
    drive(b, levels[:7], np.random.default_rng(9))
    c = Guard(GuardConfig())
    c.load_state_dict(b.state_dict())
    rng_a, rng_c = np.random.default_rng(10), np.random.default_rng(10)
    for _ in range(5):
        va, vc = a.observe(np.ones(1), batch(rng_a, -0.8)), c.observe(np.ones(1), batch(rng_c, -0.8))
        assert (va.action, va.reason) == (vc.action, vc.reason)


@pytest.mark.parametrize("bad", [{"window": 0}, {"window": 11, "long_window": 10}, {"z": 0}, {"max_rollbacks": 0},
                                 {"hold_batches": 0}])
def test_config_validation(bad):
    with pytest.raises(ValueError):
        GuardConfig(**bad)


def test_model_check_needs_predictions():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_dpo, task_setup

    config = resolve_config("robot-adaptation", "dpo", ["dpo.predict=false"])
    dpo = make_dpo(config, task_setup(config, 0))
    with pytest.raises(ValueError, match="dpo.predict"):
        AdaptationLoop(dpo, Guard(GuardConfig(model_check=True)))


def test_the_loop_rolls_back_to_an_executed_theta_and_skips_the_update():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_dpo, task_setup

    config = resolve_config("robot-adaptation", "dpo", ["batch.episodes=2", "batch.steps=60"])
    setup = task_setup(config, 5)
    loop = AdaptationLoop(make_dpo(config, setup), Guard(GuardConfig()))
    executed, rng = [], np.random.default_rng(0)
    planted = [0.0, -2.0, -2.0, -2.0]  # the learned θs score far below θ0: the third of them calls a rollback
    for level in planted:
        executed.append(loop.theta.copy())
        batch = setup.collect(lambda s, e, th=loop.theta.copy(): setup.policy.act(th, s), None).to_batch()
        step = loop.step(batch, rng.normal(level, 0.2, 10))
    assert step.decision == "rollback" and step.report is None and "below the anchor" in step.reason
    np.testing.assert_array_equal(step.theta, executed[0])  # θ0, already executed: no new kind of action
    np.testing.assert_array_equal(loop.theta, executed[0])
    assert not np.array_equal(executed[1], executed[0])  # the updates before it did move θ


def exact(mean):
    """A batch of two returns whose mean is ``mean`` and whose mean's squared standard error is exactly 1."""
    return np.array([mean - 1.0, mean + 1.0])


def run_scores(guard, learned):
    """θ is its own score: the anchor's batches score what its θ says, each learned θ the next of ``learned``."""
    theta, actions = np.zeros(1), []
    for score in learned:
        verdict = guard.observe(theta, exact(theta[0]))
        actions.append(verdict.action)
        theta = verdict.theta if verdict.action != "learn" else np.array([score])
    return actions


def hold_lengths(actions):
    lengths, run = [], 0
    for action in actions:
        if action == "hold":
            run += 1
        elif run:
            lengths.append(run)
            run = 0
    return lengths


def test_a_slow_drift_below_the_short_windows_reach_is_caught_by_the_long_window():
    # One anchor batch (SE 1) against learned batches 2.2 below it, each of SE 1: the 3-batch window's
    # difference needs 2 × √(1 + 1/3) = 2.31, the 10-batch mean's only 2 × √(1 + 1/10) = 2.10.
    actions = run_scores(Guard(GuardConfig(window=3, long_window=10)), [-2.2] * 12)
    assert "rollback" in actions
    assert "rollback" not in run_scores(Guard(GuardConfig(window=3, long_window=3)), [-2.2] * 12)


def test_each_hold_without_a_promotion_lasts_twice_as_long_and_a_promotion_starts_again_at_one():
    harmful_run = [-5.0] * 60
    lengths = hold_lengths(run_scores(Guard(GuardConfig(hold_batches=4)), harmful_run))
    assert lengths[:2] == [3, 7]  # 4 batches, then 8 (the last batch of each hold lets learning start)
    guard = Guard(GuardConfig(hold_batches=4))
    first = run_scores(guard, [-5.0] * 12)
    assert hold_lengths(first) == [3] and not guard.holding
    run_scores(guard, [5.0] * 4)  # the guard keeps its state: a far better θ is promoted, holds start again
    assert guard.holds == 0 and guard.anchor_theta[0] == 5.0
    assert hold_lengths(run_scores(guard, [-5.0] * 30))[0] == 3


@pytest.mark.parametrize("z, rollback_z, drop, expected", [(10.0, 1.0, -2.0, "rollback"), (1.0, 10.0, -2.0, None)])
def test_the_rollback_threshold_is_rollback_z_and_the_promotion_threshold_is_z(z, rollback_z, drop, expected):
    # A drop of 2 against an SE of the difference of √(1 + 1/3) = 1.15 clears 1 SE and not 10.
    actions = run_scores(Guard(GuardConfig(z=z, rollback_z=rollback_z)), [drop] * 4)
    assert ("rollback" in actions) == (expected == "rollback")
    guard = Guard(GuardConfig(z=rollback_z, rollback_z=z))  # the mirror: a gain of 2 promotes under z = 1 only
    run_scores(guard, [-drop] * 4)
    assert (guard.anchor_theta[0] == -drop) == (rollback_z == 1.0)


class _PredictingDPO:
    """What the loop needs of DPO, with a chosen δ-MDP prediction for θ and θ'."""

    class config:
        predict = True

    def __init__(self, before, after):
        from dpo_ros.core import StateGrid

        self.theta, self.grid, self.prediction = np.zeros((1, 1)), StateGrid([1]), (before, after)

    def update(self, batch):
        from types import SimpleNamespace

        before, after = self.prediction
        return self.theta + 1.0, SimpleNamespace(predicted_before=before, predicted_after=after)


@pytest.mark.parametrize("before, after, decision", [(1.0, 0.5, "kept"), (1.0, 1.5, "update")])
def test_the_model_check_refuses_a_theta_the_model_predicts_worse_and_deploys_one_it_predicts_better(
        before, after, decision):
    from dpo_ros.core import Batch

    loop = AdaptationLoop(_PredictingDPO(before, after), Guard(GuardConfig(model_check=True)))
    batch = Batch.from_arrays(np.zeros((4, 1)), np.zeros((4, 1)), np.zeros(4), np.zeros((4, 1)))
    step = loop.step(batch, exact(0.0))
    assert step.decision == decision
    np.testing.assert_array_equal(step.theta, np.zeros((1, 1)) if decision == "kept" else np.ones((1, 1)))

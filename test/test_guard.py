"""The incumbent guard: candidates from the incumbent, a one-sided sequential test, promotion on a lower bound and
a fresh re-measure, evidence only for the θ that ran the batch."""
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from dpo_ros.adaptation import AdaptationLoop, Guard, GuardConfig
from dpo_ros.adaptation.guard import batch_statistics
from dpo_ros.bench.guard_rates import EPISODE_SD, toy_rates, toy_run

DEFAULT = GuardConfig()
SINGLE = GuardConfig(step_batches=6, max_candidate_batches=6)  # every candidate from the incumbent, 6 batches each
INCUMBENT_LOSS_BOUND = 0.2  # the stated bound on what the incumbent can lose to 0.01-worse candidates (300 seeds: −0.16)


def batch(mean, spread=0.6):
    """Ten returns with exactly this mean and squared standard error spread²/9 (deterministic)."""
    return mean + spread * np.tile([-1.0, 1.0], 5)


def started(config=DEFAULT, level=0.0):
    """A guard that measured θ0 for min_evidence batches and asks for a candidate."""
    guard, theta0 = Guard(config), np.zeros(1)
    for _ in range(config.min_evidence - 1):
        assert guard.observe(theta0, batch(level)).decision == "measure"
    assert guard.observe(theta0, batch(level)).action == "derive"
    return guard, theta0


def test_small_harmful_candidates_cannot_add_up():
    # Each θ 0.01 worse than the one it is derived from, 100 batches: deployed and kept one after the other they
    # would lose up to 1.0. The incumbent changes only on a promotion confirmed on fresh batches, so its loss
    # stays below the bound on all 300 seeds, and a trial is stopped (CUSUM) or expires after 20 θs.
    runs = [toy_run(DEFAULT, lambda rng: -0.01, seed) for seed in range(300)]
    assert min(r.worst_drift for r in runs) > -INCUMBENT_LOSS_BOUND
    assert np.mean([r.drift for r in runs]) > -0.02 and np.mean([r.drift < -0.05 for r in runs]) < 0.1
    assert min(r.ran.min() for r in runs) >= -0.01 * DEFAULT.max_candidate_batches - INCUMBENT_LOSS_BOUND


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=40))
@example([-0.6, 0.36, -0.345, -0.345])  # CUSUM 2.875, promoted (0.95), re-measured: rejected at 4.15, not from 0
def test_a_trial_runs_on_only_while_every_stretch_of_it_is_within_the_stated_loss_bound(means):
    # The rule's bound: while a trial runs, every stretch of n of its batches falls short of the incumbent's mean
    # by less than cusum_h × σ + n × drop / 2 in all (σ: one batch mean's SE, 0.2 here) — whatever the trial's
    # θs do, walks, promotions and re-measures included. The batch that breaks it ends the trial.
    guard, _ = started()
    incumbent, sigma = guard.evidence.mean, 0.2
    theta, trial = np.ones(1), []
    guard.deploy(theta)
    for k, mean in enumerate(means):
        verdict = guard.observe(theta, batch(mean))
        trial.append(mean)
        stretches = np.cumsum(incumbent - np.array(trial)[::-1])  # the newest n batches' shortfall, n = 1, 2, …
        within = np.all(stretches < DEFAULT.cusum_h * sigma + np.arange(1, len(trial) + 1) * DEFAULT.drop / 2)
        assert verdict.reason.startswith("rejected") == (not within)  # the CUSUM is the largest stretch's
        if verdict.decision == "rollback" or guard.trial is None:  # rejected, expired, or confirmed
            return
        if verdict.action == "derive":
            theta = np.full(1, k + 2.0)
            guard.deploy(theta)


def test_candidates_from_the_incumbent_alone_lose_even_less():
    worst = [toy_run(SINGLE, lambda rng: -0.01, seed).worst_drift for seed in range(300)]
    assert min(worst) > -0.05


def test_the_measured_rates_on_neutral_candidates():
    # The rates docs/architecture.md states (300 fixed seeds × 100 batches).
    rates = toy_rates(DEFAULT, lambda rng: 0.0)
    assert rates["promoted_per_candidate"] < 0.12  # false promotions
    assert rates["rejected_per_candidate"] < 0.25  # false rollbacks


def test_a_large_drop_is_rejected_on_the_candidates_first_batch():
    guard, theta0 = started()
    guard.deploy(np.ones(1))
    verdict = guard.observe(np.ones(1), batch(-1.5))
    assert verdict.decision == "rollback" and verdict.reason.startswith("rejected: CUSUM")
    np.testing.assert_array_equal(verdict.theta, theta0)


@pytest.mark.parametrize("config", [DEFAULT, SINGLE])
def test_a_persistent_loss_accumulates_in_the_sequential_test(config):
    # A loss of 0.4 per batch (2 SE of one batch mean) is rejected by the CUSUM on the third batch, though no
    # single batch is alarming on its own — over one candidate's batches, or over the θs a trial walks through.
    guard, _ = started(config)
    decisions = []
    for k in range(1, 4):
        theta = np.full(1, float(k if config.step_batches == 1 else 1))
        guard.deploy(theta)
        decisions.append(guard.observe(theta, batch(-0.4)).decision)
    assert decisions[:2] == (["update"] * 2 if config.step_batches == 1 else ["continue"] * 2)
    assert decisions[2] == "rollback"


def test_a_walking_trial_credits_each_theta_only_with_its_own_batches():
    # Two θs of one trial at +0.3 each: pooled, their mean would clear the lower bound (0.3 − 1.5 × 0.18 > 0);
    # each on its own batch does not (0.3 − 1.5 × 0.231 < 0). One θ with both batches is promoted.
    guard, _ = started()
    for k in (1, 2):
        guard.deploy(np.full(1, float(k)))
        assert guard.observe(np.full(1, float(k)), batch(0.3)).decision == "update"
    guard, _ = started(GuardConfig(step_batches=2))
    guard.deploy(np.ones(1))
    assert [guard.observe(np.ones(1), batch(0.3)).decision for _ in range(2)] == ["continue", "promote"]


def test_candidates_are_rejected_or_expire_and_the_incumbent_holds_longer_after_each_failure():
    guard, theta0 = started(GuardConfig(max_hold=4))
    gaps = []
    for k in range(1, 6):
        guard.deploy(np.full(1, k))
        assert guard.observe(np.full(1, k), batch(-1.5)).decision == "rollback"
        n = 1
        while guard.observe(theta0, batch(0.0)).action != "derive":
            n += 1
        gaps.append(n)
    assert gaps == [1, 2, 4, 4, 4]  # doubling per failure in a row, up to max_hold


def test_a_promotion_is_re_measured_on_fresh_batches_and_the_trial_walks_on_when_they_fall_short():
    guard, theta0 = started()
    before = list(guard.evidence.means)
    guard.deploy(np.ones(1))
    assert guard.observe(np.ones(1), batch(1.0)).decision == "promote"  # a lucky batch selects it
    for _ in range(DEFAULT.remeasure - 1):
        assert guard.observe(np.ones(1), batch(-0.1)).decision == "continue"
    verdict = guard.observe(np.ones(1), batch(-0.1))  # its fresh batches: below the incumbent, within the CUSUM
    assert verdict.action == "derive" and verdict.reason.startswith("not confirmed")
    np.testing.assert_array_equal(verdict.theta, np.ones(1))  # the walk goes on from the promoted θ ...
    np.testing.assert_array_equal(guard.incumbent, theta0)  # ... and the incumbent is unchanged
    assert guard.evidence.means == before  # its evidence intact, with none of the candidate's
    assert guard.counts["promotions"] == 1 and guard.counts["confirmed"] == 0 and guard.failures == 0
    cusum = guard.cusum
    guard.deploy(np.full(1, 2.0))  # the trial's next θ: the CUSUM goes on over the whole walk
    assert guard.kind == "candidate" and guard.cusum == cusum > 0
    assert guard.observe(np.full(1, 2.0), batch(-0.1)).decision == "update" and guard.cusum > cusum


def test_the_sequential_test_runs_over_the_re_measure_too():
    # A θ promoted on one lucky batch whose fresh batches fall 1.5 below the incumbent is rejected on the first
    # of them: a promotion buys no batches below the incumbent.
    guard, theta0 = started()
    guard.deploy(np.ones(1))
    assert guard.observe(np.ones(1), batch(1.0)).decision == "promote"
    verdict = guard.observe(np.ones(1), batch(-1.5))
    assert verdict.decision == "rollback" and verdict.reason.startswith("rejected: CUSUM")
    np.testing.assert_array_equal(verdict.theta, theta0)


def test_a_trial_expires_after_max_candidate_batches_without_a_promotion():
    # Neutral batches (0.0 against the incumbent's 0.0): never rejected, never promoted; the count of batches
    # starts again at a promotion.
    config = GuardConfig(max_candidate_batches=5)
    guard, theta0 = started(config)
    decisions = []
    for k in range(1, 6):
        guard.deploy(np.full(1, float(k)))
        decisions.append(guard.observe(np.full(1, float(k)), batch(0.0)).decision)
    assert decisions == ["update"] * 4 + ["rollback"] and guard.counts["expired"] == 1
    guard, theta0 = started(config)
    guard.deploy(np.ones(1))
    guard.observe(np.ones(1), batch(0.0))
    guard.deploy(np.full(1, 2.0))
    assert guard.observe(np.full(1, 2.0), batch(1.0)).decision == "promote"
    decisions = [guard.observe(np.full(1, 2.0), batch(0.0)).decision for _ in range(config.remeasure)]
    assert decisions[-1] == "update"  # not confirmed: walks on, 3 batches since the promotion
    guard.deploy(np.full(1, 3.0))
    assert guard.observe(np.full(1, 3.0), batch(0.0)).decision == "update"  # the 4th since the promotion
    guard.deploy(np.full(1, 4.0))
    assert guard.observe(np.full(1, 4.0), batch(0.0)).decision == "rollback"  # the 5th: 7 in the whole trial
    assert guard.counts["expired"] == 1


def test_a_confirmed_promotion_counts_only_its_fresh_batches_and_resets_the_backoff():
    guard, theta0 = started()
    guard.deploy(np.full(1, 9.0))
    guard.observe(np.full(1, 9.0), batch(-1.5))  # a failure: the incumbent holds for a batch
    assert guard.failures == 1 and guard.observe(theta0, batch(0.0)).action == "derive"
    guard.deploy(np.ones(1))
    assert guard.observe(np.ones(1), batch(2.0)).decision == "promote"
    fresh = [0.5, 0.7, 0.6][:DEFAULT.remeasure]
    for level in fresh:
        verdict = guard.observe(np.ones(1), batch(level))
    assert verdict.reason.startswith("confirmed")
    np.testing.assert_array_equal(guard.incumbent, np.ones(1))
    assert guard.evidence.means == fresh and guard.failures == 0 and guard.hold == 0
    for _ in range(DEFAULT.min_evidence - DEFAULT.remeasure):  # measured up to min_evidence, no hold
        verdict = guard.observe(np.ones(1), batch(0.6))
    assert verdict.action == "derive"


def test_promotion_needs_the_lower_bound_to_clear_the_margin():
    # Incumbent: 3 batches at 0, squared SE 0.04 each; a candidate batch at 0.5 with squared SE 0.04:
    # difference 0.5, SE √(0.04 + 0.04/3) = 0.231; the lower bound is 0.154 at z = 1.5 and −0.42 at z = 4.
    spread = 0.6  # batch() gives squared SE spread² · 10/9 / 10
    assert batch_statistics(batch(0.0, spread))[1] == pytest.approx(0.04)
    for z, decision in ((1.5, "promote"), (4.0, "continue")):
        guard, _ = started(GuardConfig(promote_z=z, change_z=4.0, cusum_h=1.5, step_batches=6))
        guard.deploy(np.ones(1))
        assert guard.observe(np.ones(1), batch(0.5)).decision == decision
    guard, _ = started(GuardConfig(promote_z=1.5, margin=0.2, step_batches=6))
    guard.deploy(np.ones(1))
    assert guard.observe(np.ones(1), batch(0.5)).decision == "continue"


def test_a_change_of_conditions_restarts_the_incumbents_evidence():
    # The incumbent's batch 1.0 below its earlier ones: 4.3 SE (√(0.04 + 0.04/3) = 0.231), a change at
    # change_z 4, not at 5; the promotion z plays no part.
    for change_z, changed in ((4.0, True), (5.0, False)):
        guard, theta0 = started(GuardConfig(change_z=change_z, promote_z=10.0))
        verdict = guard.observe(theta0, batch(-1.0))
        assert ("conditions changed" in verdict.reason) is changed
        assert guard.evidence.means == ([-1.0] if changed else [0.0] * 3 + [-1.0])


def test_evidence_counts_only_for_the_theta_that_ran_the_batch():
    guard, theta0 = started()
    candidate = np.array([0.5])
    guard.deploy(candidate)
    guard.observe(candidate, batch(0.1))
    assert len(guard.trial_evidence) == 1 and len(guard.evidence) == 3
    other = np.nextafter(candidate, 1.0)  # one ulp away: not the θ on trial
    verdict = guard.observe(other, batch(5.0))
    assert verdict.decision == "rollback" and guard.counts["foreign"] == 1
    assert len(guard.evidence) == 3 and guard.trial is None  # counted for nobody
    np.testing.assert_array_equal(verdict.theta, theta0)


def test_a_refused_deployment_keeps_the_theta_in_force_and_is_visible():
    guard, theta0 = started()
    guard.deploy(np.ones(1))
    guard.deployment_refused(theta0, "theta step 3 exceeds max_theta_step 1")
    assert guard.trial is None and "refused" in guard.status() and "max_theta_step" in guard.status()
    assert guard.state_dict()["counts"]["refused"] == 1 and "max_theta_step" in guard.state_dict()["refusal"]
    guard.observe(theta0, batch(0.0))  # the next batch is the incumbent's: theta0 ran it
    assert len(guard.evidence) == 4


def test_a_refused_return_to_the_incumbent_gives_the_candidates_batch_to_nobody():
    # Issue 21: the controller refuses the rollback, the rejected candidate runs on; its batch must not be
    # added to the incumbent's evidence.
    guard, theta0 = started()
    candidate = np.ones(1)
    guard.deploy(candidate)
    assert guard.observe(candidate, batch(-1.5)).decision == "rollback"
    guard.deployment_refused(candidate, "theta step 2 exceeds max_theta_step 1")
    guard.observe(candidate, batch(-1.5))
    assert guard.evidence.means == [0.0] * 3


def test_status_names_what_the_guard_is_doing():
    guard = Guard(DEFAULT)
    assert guard.status() == "no batch yet"
    guard, theta0 = started()
    assert guard.status().startswith("learning from the incumbent, incumbent mean 0.000")
    guard.deploy(np.ones(1))
    guard.observe(np.ones(1), batch(-1.5))
    assert guard.status().startswith("holding the incumbent (1 batch(es) to go)") and "1 rejected" in guard.status()


def test_state_round_trip_continues_identically():
    rng = np.random.default_rng(9)
    a, theta0 = started()
    a.deploy(np.ones(1))
    a.observe(np.ones(1), rng.normal(0.0, EPISODE_SD, 10))
    b = Guard(DEFAULT)
    b.load_state_dict(a.state_dict())
    for k in range(30):
        returns = rng.normal(0.0, EPISODE_SD, 10)
        theta = a.trial if a.trial is not None else a.incumbent
        va, vb = a.observe(theta, returns), b.observe(theta, returns)
        assert (va.action, va.decision, va.reason) == (vb.action, vb.decision, vb.reason)
        if va.action == "derive":
            a.deploy(np.full(1, k + 2.0))
            b.deploy(np.full(1, k + 2.0))
    assert a.state_dict() == b.state_dict()


@pytest.mark.parametrize("bad", [{"remeasure": 0}, {"max_candidate_batches": 0}, {"min_evidence": 0},
                                 {"max_hold": 0}, {"drop": 0}, {"cusum_h": 0}, {"promote_z": 0}, {"change_z": -1},
                                 {"step_batches": 0}, {"confirm_z": -1}])
def test_config_validation(bad):
    with pytest.raises(ValueError):
        GuardConfig(**bad)


class FakeReport:
    def __init__(self, before, after):
        self.predicted_before, self.predicted_after = before, after


class FakeDPO:
    """DPO.update's contract: θ' from self.theta; records the θ each update started from."""

    def __init__(self, predicted=(0.0, 1.0)):
        from dpo_ros.core import StateGrid

        self.theta, self.started_from, self.predicted = np.zeros(1), [], predicted
        self.grid = StateGrid([1], low=[0.0], high=[1.0])
        self.config = type("C", (), {"predict": True})()

    def update(self, batch):
        self.started_from.append(self.theta.copy())
        self.theta = self.theta + 1.0 + len(self.started_from)  # a new θ each time
        return self.theta.copy(), FakeReport(*self.predicted)


def FakeBatch():
    from dpo_ros.core import Batch

    return Batch.from_arrays(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2), np.zeros((2, 1)))


@pytest.mark.parametrize("config", [DEFAULT, SINGLE])
def test_every_trial_starts_from_the_incumbent_and_the_run_ends_on_it(config):
    dpo = FakeDPO()
    loop = AdaptationLoop(dpo, Guard(config), iterations=40)
    levels, walked = {0.0: 0.0}, 0
    for _ in range(40):
        ran, updates = loop.theta.copy(), len(dpo.started_from)
        step = loop.step(FakeBatch(), batch(levels.setdefault(float(loop.theta[0]), -0.3)))
        if len(dpo.started_from) > updates:  # an update: from the incumbent, or from the θ on trial that ran
            start = dpo.started_from[-1]
            assert np.array_equal(start, np.zeros(1)) or (config.step_batches == 1 and np.array_equal(start, ran))
            walked += not np.array_equal(start, np.zeros(1))
    assert step.decision == "final" and "ends on the incumbent" in step.reason
    np.testing.assert_array_equal(step.theta, np.zeros(1))
    np.testing.assert_array_equal(loop.theta, np.zeros(1))
    assert len(dpo.started_from) >= 3 and (walked > 0) == (config.step_batches == 1)


@pytest.mark.parametrize("predicted, decision", [((1.0, 0.5), "kept"), ((0.5, 1.0), "update")])
def test_the_model_check_refuses_a_theta_the_model_predicts_worse(predicted, decision):
    dpo = FakeDPO(predicted)
    loop = AdaptationLoop(dpo, Guard(GuardConfig(model_check=True)))
    steps = [loop.step(FakeBatch(), batch(0.0)) for _ in range(DEFAULT.min_evidence)]
    assert steps[-1].decision == decision
    if decision == "kept":
        np.testing.assert_array_equal(loop.theta, np.zeros(1))  # the incumbent runs again
    else:
        assert loop.guard.trial is not None and np.array_equal(loop.theta, loop.guard.trial)


def test_deployment_refused_in_the_loop_restores_the_theta_in_force():
    loop = AdaptationLoop(FakeDPO(), Guard(DEFAULT))
    for _ in range(DEFAULT.min_evidence):
        step = loop.step(FakeBatch(), batch(0.0))
    assert step.decision == "update"
    loop.deployment_refused(np.zeros(1), "refused")
    np.testing.assert_array_equal(loop.theta, np.zeros(1))
    assert loop.step(FakeBatch(), batch(0.0)).decision == "update"  # judged as the incumbent's batch
    assert len(loop.guard.evidence) == DEFAULT.min_evidence + 1


def test_model_check_needs_predictions():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_dpo, task_setup

    config = resolve_config("robot-adaptation", "dpo", ["dpo.predict=false"])
    dpo = make_dpo(config, task_setup(config, 0))
    with pytest.raises(ValueError, match="dpo.predict"):
        AdaptationLoop(dpo, Guard(GuardConfig(model_check=True)))


def test_the_loop_returns_to_an_executed_theta_and_skips_the_update():
    from dpo_ros.experiments.config import resolve_config
    from dpo_ros.experiments.setups import make_dpo, task_setup

    config = resolve_config("robot-adaptation", "dpo", ["batch.episodes=2", "batch.steps=60"])
    setup = task_setup(config, 5)
    loop = AdaptationLoop(make_dpo(config, setup), Guard(GuardConfig()))
    executed = []
    for k in range(DEFAULT.min_evidence + 1):
        executed.append(loop.theta.copy())
        rollout = setup.collect(lambda s, e, th=loop.theta.copy(): setup.policy.act(th, s), None)
        step = loop.step(rollout.to_batch(), batch(0.0 if k < DEFAULT.min_evidence else -2.0))
    assert step.decision == "rollback" and step.report is None and "rejected" in step.reason
    np.testing.assert_array_equal(step.theta, executed[0])  # θ0, already executed: no new kind of action
    np.testing.assert_array_equal(loop.theta, executed[0])
    assert not np.array_equal(executed[-1], executed[0])  # the candidate did move θ


def test_the_toys_trial_losses_sum_each_stretch_of_batches_off_the_incumbent():
    from dpo_ros.bench.guard_rates import ToyRun

    run = ToyRun(0.0, 0.0, np.zeros(7), np.array([0.0, 0.1, 0.2, 0.0, 0.3, 0.0, -0.5]), {})
    np.testing.assert_allclose(run.trial_losses(), [0.3, 0.3, -0.5])

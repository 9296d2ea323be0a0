"""Tests for the randomised baselines (GPOMDP, PGPE).

Monte-Carlo checks compare the mean of many independent batch estimates with
an exact gradient, within 4.5 standard errors of that mean.  Fixed seeds keep
them deterministic.  An off-by-one in the discounting, a wrong baseline or a
wrong score function shifts the estimate by many standard errors.
"""
import numpy as np
import pytest
from scipy.stats import norm

from dpo_ros.baselines import GPOMDP, PGPE, GaussianPolicy

# --- tiny vectorised linear-Gaussian test problem (double-integrator-like) ---
# s' = A s + a + ν, ν ~ N(0, V² I), reward r_{t+1} = −(s'ᵀ Q s' + C_A ‖a‖²).
# Features φ(s) = [s, 1], so a = K s + k + σ ε with W = [Kᵀ; kᵀ] of shape (3, 2).
A = np.array([[1.0, 0.5], [0.0, 1.0]])
Q = np.diag([1.0, 0.3])
C_A, V, GAMMA, HORIZON = 0.1, 0.2, 0.8, 3
S0_MEAN, S0_STD = np.array([1.0, -0.5]), 0.3
W0 = np.array([[-0.4, 0.1], [0.2, -0.6], [0.05, -0.1]])
LOG_STD0 = -1.0


def affine_features(states):
    return np.concatenate([states, np.ones(states.shape[:-1] + (1,))], axis=-1)


def lq_rollouts(policy, E, rng):
    """Padded arrays for E full-length episodes (no termination)."""
    states = np.empty((E, HORIZON, 2))
    actions = np.empty((E, HORIZON, 2))
    rewards = np.empty((E, HORIZON))
    s = S0_MEAN + S0_STD * rng.standard_normal((E, 2))
    for t in range(HORIZON):  # time is inherently sequential; episodes are vectorised
        a = policy.sample(s, rng)
        s_next = s @ A.T + a + V * rng.standard_normal((E, 2))
        states[:, t], actions[:, t] = s, a
        rewards[:, t] = -(np.einsum("ei,ij,ej->e", s_next, Q, s_next) + C_A * np.sum(a**2, axis=1))
        s = s_next
    return states, actions, rewards, np.ones((E, HORIZON), dtype=bool)


def lq_exact_return(params):
    """Exact J by propagating the Gaussian state's mean and covariance."""
    W, sigma = params[:-1].reshape(3, 2), np.exp(params[-1])
    K, k = W[:2].T, W[2]
    mu, cov = S0_MEAN, S0_STD**2 * np.eye(2)
    J = 0.0
    for t in range(HORIZON):
        a_mean, a_sq = K @ mu + k, np.trace(K @ cov @ K.T) + 2 * sigma**2
        F = A + K
        mu, cov = F @ mu + k, F @ cov @ F.T + (sigma**2 + V**2) * np.eye(2)
        J -= GAMMA**t * (mu @ Q @ mu + np.trace(Q @ cov) + C_A * (a_mean @ a_mean + a_sq))
    return J


def central_fd(f, x, h=1e-5):
    eye = np.eye(x.size)
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in eye])


def mc_mean_and_se(estimates):
    estimates = np.asarray(estimates)
    return estimates.mean(axis=0), estimates.std(axis=0, ddof=1) / np.sqrt(len(estimates))


# --- GPOMDP -----------------------------------------------------------------


def test_gaussian_policy_score_matches_finite_differences():
    rng = np.random.default_rng(0)
    policy = GaussianPolicy(W0, LOG_STD0, affine_features)
    s, a = rng.standard_normal((4, 2)), rng.standard_normal((4, 2))

    def log_pdf(params):
        p = GaussianPolicy(params[:-1].reshape(W0.shape), params[-1], affine_features)
        sig = np.exp(p.log_std)
        return np.sum(-0.5 * ((a - p.mean(s)) / sig) ** 2 - np.log(sig))

    dW, dlogstd = policy.log_prob_grad(s, a)
    assert dW.shape == (4, 3, 2) and dlogstd.shape == (4,)
    analytic = np.append(dW.sum(axis=0).ravel(), dlogstd.sum())
    np.testing.assert_allclose(analytic, central_fd(log_pdf, policy.params), rtol=1e-6, atol=1e-8)


def test_gpomdp_gradient_matches_exact_linear_gaussian():
    rng = np.random.default_rng(1)
    policy = GaussianPolicy(W0, LOG_STD0, affine_features)
    alg = GPOMDP(policy, alpha=0.05, gamma=GAMMA)
    mean, se = mc_mean_and_se([alg.gradient(*lq_rollouts(policy, 5000, rng)) for _ in range(40)])
    exact = central_fd(lq_exact_return, policy.params)
    assert np.all(np.abs(mean - exact) < 4.5 * se), (mean, exact, se)


# Terminating toy with a closed-form J: constant state, φ = [1], two steps.
# Step 0: r_1 = −(a_0 − 1)²; the episode ends if a_0 > TAU.
# Step 1 (only if alive): r_2 = BONUS − (a_1 − 1)².
TAU, BONUS, GAMMA_T = 0.7, 5.0, 0.9


def terminating_rollouts(policy, E, rng):
    states = np.zeros((E, 2, 1))
    actions = policy.sample(states, rng)
    a0, a1 = actions[:, 0, 0], actions[:, 1, 0]
    alive = np.stack([np.ones(E, dtype=bool), a0 <= TAU], axis=1)
    rewards = np.stack([-((a0 - 1) ** 2), BONUS - (a1 - 1) ** 2], axis=1)
    return states, actions, rewards, alive


def terminating_exact_gradient(w, log_std):
    sigma = np.exp(log_std)
    z = (TAU - w) / sigma
    p, dp_dw, dp_dls = norm.cdf(z), -norm.pdf(z) / sigma, -norm.pdf(z) * z
    m = BONUS - (w - 1) ** 2 - sigma**2  # E[r_2 | alive]
    dJ_dw = -2 * (w - 1) + GAMMA_T * (dp_dw * m + p * (-2 * (w - 1)))
    dJ_dls = -2 * sigma**2 + GAMMA_T * (dp_dls * m + p * (-2 * sigma**2))
    return np.array([dJ_dw, dJ_dls])


def test_gpomdp_unbiased_with_termination():
    # Fails if the baseline is subtracted only on alive steps: that removes most
    # of the "terminating forfeits BONUS" signal, so dJ/dw comes out ≈ +1.11
    # instead of the exact −0.89.
    rng = np.random.default_rng(2)
    w, log_std = 0.5, -0.5
    policy = GaussianPolicy([[w]], log_std, lambda s: np.ones(s.shape[:-1] + (1,)))
    alg = GPOMDP(policy, alpha=0.05, gamma=GAMMA_T)
    mean, se = mc_mean_and_se([alg.gradient(*terminating_rollouts(policy, 5000, rng)) for _ in range(40)])
    exact = terminating_exact_gradient(w, log_std)
    assert np.all(np.abs(mean - exact) < 4.5 * se), (mean, exact, se)


def test_gpomdp_baseline_hand_computed_two_episodes():
    # m = D = 1, φ(s) = s, W = 0.5, σ = 1 (log σ = 0), γ = 0.5, T = 2.
    # Episode 1: s = (1, 2), a = (2.5, 1), r = (1, 6), alive at both steps.
    # Episode 2: s = (2, ·), a = (0.5, ·), r = (3, ·), terminated after step 0.
    # Score with u = a − 0.5 s: dW = s u, dlogσ = u² − 1.
    #   ep1 t0: u = 2 → (2, 3);   ep1 t1: u = 0 → (0, −1);   ep2 t0: u = −0.5 → (−1, −0.75)
    # Cumulative c = (W, logσ): ep1 (2, 3), (2, 2); ep2 (−1, −0.75), frozen after termination.
    # Discounted rewards γ^l r_{l+1}: ep1 (1, 3); ep2 (3, 0).
    # W:    b_0 = (4·1 + 1·3)/(4 + 1) = 7/5,  b_1 = (4·3 + 1·0)/5 = 12/5
    #       ep1: 2(1 − 7/5) + 2(3 − 12/5) = 2/5;  ep2: −(3 − 7/5) − (0 − 12/5) = 4/5;  mean 3/5
    # logσ: b_0 = (9·1 + (9/16)·3)/(9 + 9/16) = 19/17,  b_1 = (4·3 + 0)/(4 + 9/16) = 192/73
    #       ep1: 3(1 − 19/17) + 2(3 − 192/73) = −6/17 + 54/73
    #       ep2: −(3/4)(3 − 19/17) − (3/4)(0 − 192/73) = −24/17 + 144/73
    #       mean (−30/17 + 198/73)/2 = 588/1241
    states = np.array([[[1.0], [2.0]], [[2.0], [99.0]]])
    actions = np.array([[[2.5], [1.0]], [[0.5], [-7.0]]])
    rewards = np.array([[1.0, 6.0], [3.0, 42.0]])
    alive = np.array([[True, True], [True, False]])
    policy = GaussianPolicy([[0.5]], 0.0, lambda s: s)
    grad = GPOMDP(policy, alpha=0.1, gamma=0.5).gradient(states, actions, rewards, alive)
    np.testing.assert_allclose(grad, [3 / 5, 588 / 1241], rtol=1e-12)


def random_terminating_batch(rng, lengths, T):
    E = len(lengths)
    alive = np.arange(T)[None, :] < np.asarray(lengths)[:, None]
    states = rng.standard_normal((E, T, 2))
    actions = rng.standard_normal((E, T, 2))
    rewards = rng.standard_normal((E, T))
    return states, actions, rewards, alive


def test_gpomdp_padding_is_ignored():
    rng = np.random.default_rng(3)
    lengths = [5, 1, 3, 0, 5, 2]  # includes an empty and full-length episodes
    states, actions, rewards, alive = random_terminating_batch(rng, lengths, T=5)
    alg = GPOMDP(GaussianPolicy(W0, LOG_STD0, affine_features), alpha=0.05, gamma=0.9)
    reference = alg.gradient(states, actions, rewards, alive)
    assert np.all(np.isfinite(reference)) and np.any(reference != 0)

    pad = ~alive
    for garbage in (np.nan, np.inf, -1e300, 12345.0):
        s, a, r = states.copy(), actions.copy(), rewards.copy()
        s[pad], a[pad], r[pad] = garbage, garbage, garbage
        with np.errstate(all="raise"):  # garbage must not even reach the arithmetic
            np.testing.assert_array_equal(alg.gradient(s, a, r, alive), reference)

    # Extra padded time steps change nothing either.
    extra = 4
    padded = (
        np.concatenate([states, rng.standard_normal((6, extra, 2))], axis=1),
        np.concatenate([actions, rng.standard_normal((6, extra, 2))], axis=1),
        np.concatenate([rewards, rng.standard_normal((6, extra))], axis=1),
        np.concatenate([alive, np.zeros((6, extra), dtype=bool)], axis=1),
    )
    np.testing.assert_allclose(alg.gradient(*padded), reference, rtol=1e-12, atol=1e-12)


def test_gpomdp_update_is_plain_ascent():
    rng = np.random.default_rng(4)
    policy = GaussianPolicy(W0, LOG_STD0, affine_features)
    alg = GPOMDP(policy, alpha=0.05, gamma=GAMMA)
    batch = lq_rollouts(policy, 50, rng)
    before = policy.params
    grad = alg.update(*batch)
    np.testing.assert_allclose(policy.params, before + 0.05 * grad, rtol=0, atol=1e-15)
    assert policy.W.shape == W0.shape


def test_gpomdp_deterministic_given_seed():
    def run(seed):
        rng = np.random.default_rng(seed)
        policy = GaussianPolicy(W0, LOG_STD0, affine_features)
        alg = GPOMDP(policy, alpha=0.05, gamma=GAMMA)
        for _ in range(3):
            alg.update(*lq_rollouts(policy, 20, rng))
        return policy.params

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


# --- PGPE -------------------------------------------------------------------

C = np.array([1.0, -2.0, 0.5])


def quad_returns(thetas):
    return -np.sum((thetas - C) ** 2, axis=1)


def quad_expected(rho, omega):
    return -np.sum((rho - C) ** 2) - np.sum(np.exp(2 * omega))


def test_pgpe_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    hp = PGPE(np.array([0.3, -1.0, 1.5]), sigma0=0.5, alpha=1.0)
    hp.omega = np.log([0.5, 0.3, 0.8])  # distinct σ_i, so per-component scaling is tested
    estimates = []
    for _ in range(40):
        thetas = hp.sample(2000, rng)
        estimates.append(np.concatenate(hp.gradient(thetas, quad_returns(thetas))))
    mean, se = mc_mean_and_se(estimates)
    exact = np.concatenate([
        central_fd(lambda r: quad_expected(r, hp.omega), hp.rho),
        central_fd(lambda w: quad_expected(hp.rho, w), hp.omega),
    ])
    assert np.all(np.abs(mean - exact) < 4.5 * se), (mean, exact, se)


def test_pgpe_per_component_baseline_hand_computed():
    # P = 1, ρ = 0, σ = 1: score_ρ = θ, score_ω = θ² − 1.
    # θ = (1, 2), G = (3, 5).
    # ρ: b = (1·3 + 4·5)/(1 + 4) = 23/5; g = (1·(3 − 23/5) + 2·(5 − 23/5))/2 = (−8/5 + 4/5)/2 = −2/5.
    # ω: scores (0, 3); b = (0 + 9·5)/9 = 5; g = (0 + 3·(5 − 5))/2 = 0.
    hp = PGPE([0.0], sigma0=1.0, alpha=1.0)
    g_rho, g_omega = hp.gradient(np.array([[1.0], [2.0]]), np.array([3.0, 5.0]))
    np.testing.assert_allclose(g_rho, [-2 / 5], atol=1e-12)
    np.testing.assert_allclose(g_omega, [0.0], atol=1e-12)


@pytest.mark.parametrize("rule", ["natural", "vanilla"])
def test_pgpe_update_rule(rule):
    rng = np.random.default_rng(6)
    hp = PGPE(np.zeros(3), sigma0=0.5, alpha=0.3, rule=rule)
    rho, omega = hp.rho.copy(), hp.omega.copy()
    thetas = hp.sample(100, rng)
    g_rho, g_omega = hp.update(thetas, quad_returns(thetas))
    if rule == "natural":
        np.testing.assert_allclose(hp.rho, rho + 0.3 * 0.25 * g_rho)
        np.testing.assert_allclose(hp.omega, omega + 0.3 * g_omega / 2)
    else:
        np.testing.assert_allclose(hp.rho, rho + 0.3 * g_rho)
        np.testing.assert_allclose(hp.omega, omega + 0.3 * g_omega)


@pytest.mark.parametrize("rule, alpha", [("natural", 1.0), ("vanilla", 0.2)])
def test_pgpe_improves_on_quadratic(rule, alpha):
    rng = np.random.default_rng(7)
    hp = PGPE(np.zeros(3), sigma0=0.5, alpha=alpha, rule=rule)
    J0 = quad_expected(hp.rho, hp.omega)  # −(1 + 4 + 0.25) − 3·0.25 = −6.0
    for _ in range(10):
        thetas = hp.sample(100, rng)
        hp.update(thetas, quad_returns(thetas))
    J = quad_expected(hp.rho, hp.omega)
    assert J > 0.2 * J0, (J0, J)  # at least 80% of the gap to the optimum J* = 0 closed


def test_pgpe_natural_is_the_default_and_rule_is_checked():
    assert PGPE(np.zeros(2), 0.5, 1.0).rule == "natural"
    with pytest.raises(ValueError):
        PGPE(np.zeros(2), 0.5, 1.0, rule="adam")


def test_pgpe_deterministic_given_seed():
    def run(seed):
        rng = np.random.default_rng(seed)
        hp = PGPE(np.zeros(3), sigma0=0.5, alpha=1.0)
        for _ in range(3):
            thetas = hp.sample(20, rng)
            hp.update(thetas, quad_returns(thetas))
        return np.concatenate([hp.rho, hp.omega])

    np.testing.assert_array_equal(run(11), run(11))
    assert not np.array_equal(run(11), run(12))

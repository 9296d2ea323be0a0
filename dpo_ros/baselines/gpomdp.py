"""GPOMDP ("REINFORCE" in the thesis) with a linear-in-features Gaussian policy.

Thesis §3.1.2, eq. 3.9 with the component-wise variance-minimising baseline of
eq. 3.10 (Peters & Schaal, 2008).  Update: plain gradient ascent
``params += alpha * grad`` over ``[W.ravel(), log_std]``, as in the thesis
(α 0.05 / log σ −2 for "REINFORCE", α 0.005 / log σ −3 for "REINFORCE*").
Plain ascent is stable at those settings.  Check: my reading of the §6.1
Minigolf (N = 500, H = 20, γ = 0.99, θ₀ = 1, 300 iterations, 2 seeds),
summing the batch mean return over the iterations as in the grid search.
α 0.05 / log σ −2: −224 and −221, ‖grad‖ ≈ 10 on the first iteration and
≤ 1 from iteration 30 on, log σ drifting to −2.5.  α 0.005 / log σ −3: −463.
α 0.05 with log σ −3 or −4 collapses within about 30 iterations: W goes
negative, every action is clipped to 10⁻⁵ and the result is −4441 / −5408.
Thesis Table 6.3 has the same pattern (−551.86 vs −2965.25 / −4971.86).

Variable-length episodes use the absorbing-state convention: after
termination the agent sits in a zero-reward state and takes no actions, so the
cumulative score ``c_l = Σ_{k≤l} ∇log π(a_k|s_k)`` of a terminated episode
stays frozen and its reward is 0.  Padded entries are never read.  Terminated
episodes still enter the baseline average ⟨·⟩_N of eq. 3.10 and contribute
``-c_l b_l`` to eq. 3.9.  This is what keeps the estimator unbiased:
E[c_l] = 0 over all episodes, but E[c_l · 1{alive at l}] is generally not 0,
because whether an episode is alive depends on its earlier actions.  If the
baseline were subtracted only on alive steps, the gradient would be biased.
The terminating test problem in ``test/test_baselines.py`` checks this
against the closed-form gradient.
"""
import numpy as np


class GaussianPolicy:
    """π(a|s) = N(features(s) @ W, σ² I_D) with σ = exp(log_std) shared by all action dims."""

    def __init__(self, W, log_std, features):
        W = np.array(W, dtype=float)  # copy: updates must not alias the caller's array
        if W.ndim != 2:
            raise ValueError(f"W must have shape (m, D), got {W.shape}")
        self.W = W
        self.log_std = float(log_std)
        self.features = features

    @property
    def params(self):
        """Flat parameter vector [W.ravel(), log_std]."""
        return np.append(self.W.ravel(), self.log_std)

    @params.setter
    def params(self, flat):
        flat = np.asarray(flat, dtype=float)
        self.W = flat[:-1].reshape(self.W.shape).copy()
        self.log_std = float(flat[-1])

    def mean(self, states):
        return self.features(states) @ self.W

    def sample(self, states, rng):
        """Raw Gaussian actions, shape (..., D); clipping is the environment's job."""
        mu = self.mean(states)
        return mu + np.exp(self.log_std) * rng.standard_normal(mu.shape)

    def log_prob_grad(self, states, actions):
        """Score function: (dW (..., m, D), dlogstd (...)) of log π(actions|states)."""
        phi = self.features(states)
        sigma = np.exp(self.log_std)
        z = (np.asarray(actions, dtype=float) - phi @ self.W) / sigma
        dW = phi[..., :, None] * (z / sigma)[..., None, :]
        dlogstd = np.sum(z**2, axis=-1) - z.shape[-1]
        return dW, dlogstd


class GPOMDP:
    """GPOMDP gradient estimator (eqs. 3.9–3.10) and plain gradient ascent."""

    def __init__(self, policy, alpha, gamma):
        self.policy = policy
        self.alpha = float(alpha)
        self.gamma = float(gamma)

    def _cumulative_scores(self, states, actions, alive):
        """c[e, l] = Σ_{k≤l, alive} ∇log π(a_k|s_k), shape (E, T, P)."""
        E, T = alive.shape
        # Evaluate the score on alive steps only, so padding (NaN, inf, anything)
        # never reaches the features or the arithmetic.
        dW, dlogstd = self.policy.log_prob_grad(states[alive], actions[alive])
        scores = np.zeros((E, T, self.policy.params.size))
        scores[alive] = np.concatenate([dW.reshape(len(dlogstd), -1), dlogstd[:, None]], axis=1)
        return np.cumsum(scores, axis=1)

    def gradient(self, states, actions, rewards, alive):
        """Flat estimate of ∇J over [W.ravel(), log_std] from padded rollouts.

        states (E,T,N), actions (E,T,D) raw sampled actions, rewards (E,T) with
        rewards[e, t] = r_{t+1}, alive (E,T) bool.
        """
        alive = np.asarray(alive, dtype=bool)
        states, actions = np.asarray(states), np.asarray(actions)
        c = self._cumulative_scores(states, actions, alive)
        T = alive.shape[1]
        disc = np.where(alive, rewards, 0.0) * self.gamma ** np.arange(T)  # γ^l r_{l+1}, 0 once absorbed
        c2 = c**2
        num = np.einsum("etp,et->tp", c2, disc)
        den = c2.sum(axis=0)
        # Where every episode has a zero score component the baseline does not
        # matter (it multiplies c = 0), so 0 is as good as anything.
        b = np.divide(num, den, out=np.zeros_like(num), where=den > 0)  # (T, P), eq. 3.10
        return np.mean(np.sum(c * (disc[..., None] - b), axis=1), axis=0)

    def update(self, states, actions, rewards, alive):
        """One ascent step params += alpha * grad; returns the gradient used."""
        grad = self.gradient(states, actions, rewards, alive)
        self.policy.params = self.policy.params + self.alpha * grad
        return grad

"""PGPE (Sehnke et al., 2008), thesis §3.1.2 eqs. 3.11–3.13.

Hyper-policy: θ ~ N(ρ, diag(σ²)) with σ = exp(ω).  ρ and ω are both learned,
and one θ is drawn per episode.  For ε = (θ − ρ)/σ the scores are
∂_ρ log p = ε/σ and ∂_ω log p = ε² − 1.  Each component gets its own
variance-minimising baseline b_i = E[(∂_i log p)² G] / E[(∂_i log p)²].

Update rule (``rule=``):
  "natural" (default): natural gradient of the hyper-policy.  Its Fisher
      matrix is diagonal and known: 1/σ_i² for ρ_i and 2 for ω_i.  The step is
      ρ += α σ² g_ρ and ω += α g_ω / 2.
  "vanilla": ρ += α g_ρ and ω += α g_ω.

Why natural is the default: the thesis uses α = 1, σ₀ = 0.5.  Take the
quadratic J(θ) = −k‖θ − c‖².  Its expectation under the hyper-policy is
−k‖ρ − c‖² − kΣσ², so ∇_ρ = −2k(ρ − c) and ∇_ω = −2kσ².  One step of each
rule then does:
  vanilla: ρ − c ← (1 − 2kα)(ρ − c).  With α = 1 this does not converge for
      k ≥ 1 (k = 1 flips the sign every step).  ω ← ω − 2kσ².
  natural: ρ − c ← (1 − 2kσ²)(ρ − c), which contracts whenever kσ² < 1, and
      ω ← ω − kσ².  As σ shrinks, the step shrinks with it.
Numeric checks (scratch scripts, not part of the tests), always α = 1 and
σ₀ = 0.5:
* Quadratic, P = 2, c = (1, −2), ρ₀ = 0, N = 500, 30 iterations, 5 seeds.
  With k = 1, the final ‖ρ − c‖ was 0.08–0.11 for natural (σ → 0.12).  For
  vanilla it was 0.43–1.58: the mean step flips the sign of ρ − c, so noise
  makes ρ wander.  With k = 4, natural reached 0.32–0.69 and vanilla
  overflowed to NaN on every seed.
* Double Integrator as I read §6.2 (start states uniform in [−1, 1]²; θ₀ = (−0.3, −0.3), N = 500, H = 20,
  γ = 0.95), summing the batch mean return over 100 iterations as in the
  grid search, 5 seeds.  Natural: −150.4 (range −149.1 … −152.5).  Thesis
  Table 6.5, α = 1, σ = 0.5: −153.93.  Vanilla: −596 (−471 … −773), with
  ‖ρ‖ wandering up to 14.
* Limitation: the natural step is still proportional to the spread of the
  returns.  Test: P = 18, N = 10 (robot-like), 100 iterations, quadratic with
  curvature k.  Natural improved on 10/10 seeds for k ≤ 0.3.  At k = 1,
  where returns in a batch differ by several units, only 3/10 improved and σ
  blew up on the others.
"""
import numpy as np

RULES = ("natural", "vanilla")


class PGPE:
    def __init__(self, rho0, sigma0, alpha, rule="natural"):
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        self.rho = np.array(rho0, dtype=float).ravel()  # copy: updates must not alias the caller's array
        self.omega = np.full(self.rho.shape, np.log(sigma0))
        self.alpha = float(alpha)
        self.rule = rule

    @property
    def sigma(self):
        return np.exp(self.omega)

    def sample(self, n, rng):
        """n parameter draws, shape (n, P): one per episode."""
        return self.rho + self.sigma * rng.standard_normal((n, self.rho.size))

    def gradient(self, thetas, returns):
        """Vanilla (Euclidean) gradient estimates (g_rho (P,), g_omega (P,)) of J(ρ, ω)."""
        thetas = np.asarray(thetas, dtype=float)
        returns = np.asarray(returns, dtype=float)
        eps = (thetas - self.rho) / self.sigma
        return _baselined(eps / self.sigma, returns), _baselined(eps**2 - 1.0, returns)

    def update(self, thetas, returns):
        """One ascent step with the selected rule; returns the (vanilla) gradient."""
        g_rho, g_omega = self.gradient(thetas, returns)
        if self.rule == "natural":
            # Divide by the diagonal Fisher: 1/σ² for ρ, 2 for ω.
            self.rho = self.rho + self.alpha * self.sigma**2 * g_rho
            self.omega = self.omega + self.alpha * g_omega / 2.0
        else:
            self.rho = self.rho + self.alpha * g_rho
            self.omega = self.omega + self.alpha * g_omega
        return g_rho, g_omega


def _baselined(score, returns):
    """Mean of score_i (G − b_i) with the per-component optimal baseline b_i."""
    s2 = score**2
    den = s2.sum(axis=0)
    b = np.divide(s2.T @ returns, den, out=np.zeros_like(den), where=den > 0)
    return np.mean(score * (returns[:, None] - b), axis=0)

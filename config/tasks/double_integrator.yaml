# Double Integrator, thesis §6.2, appendix A.1 and Table 6.8. Every key can be overridden with --set section.key=value.
task: double-integrator
iterations: 120
env:
  tau: 1.0
  mass: 1.0
  noise_std: 0.1  # ν: ε ~ N(0, ν² I)
  q: [1.0, 0.0]  # diagonal of Q
  r: 0.1
  bound: 1.0  # states and actions clipped to [−1, 1]
  horizon: 20
  gamma: 0.95
policy:
  theta0: [[-0.3, -0.3]]  # a = clip(θ s)
batch:
  episodes: 500
grid:
  bins: [9, 9]
  low: [-1.0, -1.0]
  high: [1.0, 1.0]
  sink: false
dpo:
  alpha: 0.025            # step size of the Adam projection (the bench's baseline; the projection is exact)
  lam: 1.0e-4
  model: mle
  # Fictitious next states by eq. 4.17 with the task's A = [[1, τ], [0, 1]]; "estimate" fits A to each batch.
  a_matrix: [[1.0, 1.0], [0.0, 1.0]]
  # L_d = |B_d| / σ_d (A.5 with eq. 4.28): B = [0, τ/m], σ = ν = 0.1. null leaves a dimension unconstrained.
  lipschitz_per_dim: [0.0, 10.0]
  solver_workers: 1  # processes solving the MLE's per-cell problems: the same result with any number
  lipschitz: 0.0
  epsilon: 1.0e-7
  tie_tolerance: 1.0e-6
  projection_steps: 1000      # the Adam projection (the bench's baseline): steps at most
  projection_patience: 100    # ... stopping once this many in a row found no lower loss
  projection_targets: shifted  # the cell's optimum plus each sample's deviation from its cell's mean action (docs/stochastic.md)
pgpe:
  alpha: 1.0
  sigma0: 0.5
  rule: natural
# Presets: what each --algo changes in the sections above.
algorithms:
  dpo: {}
  dpo-linear: {dpo.model: linear}
  dpo-nearest: {dpo.projection_targets: nearest}  # the thesis's projection targets, for comparison
  pgpe: {}

# Minigolf, thesis §6.1 and Table 6.8. Every key can be overridden with --set section.key=value.
task: minigolf
iterations: 700
env:
  friction_low: 0.131
  friction_high: 0.19
  s_min: 0.0
  s_max: 20.0
  action_low: 1.0e-5
  action_high: 5.0
  hole_depth: 4.0
  goal_reward: 0.0
  failure_reward: -100.0
  step_reward: -1.0
  horizon: 20
  gamma: 0.99
policy:
  centres: [4.0, 8.0, 12.0, 16.0]
  widths: [4.0, 4.0, 4.0, 4.0]
  theta0: [1.0, 1.0, 1.0, 1.0]
batch:
  episodes: 500
grid:
  bins: [12]
  low: [0.0]
  high: [20.0]
  sink: true
dpo:
  alpha: 0.001            # step size of the Adam projection (the bench's baseline; the projection is exact)
  lam: 0.0005
  model: delta
  lipschitz: 0.0
  epsilon: 1.0e-7
  tie_tolerance: 1.0e-6
  projection_steps: 1000      # the Adam projection (the bench's baseline): steps at most
  projection_patience: 100    # ... stopping once this many in a row found no lower loss
  projection_targets: shifted  # the cell's optimum plus each sample's deviation from its cell's mean action (core/projection.py)
reinforce:
  alpha: 0.05
  log_std: -2.0
# Presets: what each --algo changes in the sections above.
algorithms:
  dpo: {}
  dpo-interval: {dpo.model: interval, dpo.lipschitz: 0.3}
  dpo-nearest: {dpo.projection_targets: nearest}  # the thesis's projection targets, for comparison
  reinforce: {}
  reinforce-star: {reinforce.alpha: 0.005, reinforce.log_std: -3.0}

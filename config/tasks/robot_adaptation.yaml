# Robot Adaptation, thesis §6.3 and Table 6.8: the factory policy after a 20° goal-compass fault.
# Every key can be overridden with --set section.key=value.
task: robot-adaptation
interface: interfaces/point_robot.yaml  # the robot as the nodes see it (docs/robots.md)
iterations: 100
env:                      # sim_bridge.world.WorldConfig
  frame_skip: 10          # 10 × 2 ms physics steps per control step (50 Hz)
  goal_radius: 0.3
  goal_bonus: 1.0
  placement_extent: 2.0
  goal_min_distance: 0.4
  compass_offset_deg: 20.0  # the fault
  fault_at_iteration: 0   # ... from this batch on (0: from the first; K: a healthy robot for K batches)
policy:
  theta0: factory         # config/robot_factory_policy.yaml, or a 2×9 list
batch:
  episodes: 10
  steps: 200
  mode: episodic          # episodic: reset before each episode; continuous: one stream, never reset
grid:                     # 5 bins on compass, gyro and magnetometer, one on accelerometer and velocimeter
  bins: [1, 1, 5, 5, 5, 5, 5, 1, 1]
  low: null               # null: bounds from the first batch
  high: null
  sink: false
dpo:
  # The thesis's gradient projection: these settings were tuned with it (seeds 100–103); the exact one
  # (projection: exact) with them gave recovery 0.767 against 0.795 on seeds 100–101 (docs/results.md).
  projection: adam
  alpha: 0.005            # step size of the Adam projection
  lam: 0.01               # the pull toward the old θ (thesis 0.05): small steps are the guard's to undo
  model: delta
  lipschitz: 0.0
  horizon: 200            # γ = 1: finite-horizon planning over one episode
  epsilon: 1.0e-7
  tie_tolerance: 1.0e-6
  projection_steps: 1000      # the Adam projection's steps at most
  projection_patience: 100    # ... stopping once this many in a row found no lower loss
  projection_targets: nearest  # thesis; shifted: plus each sample's deviation from its cell's mean action (core/projection.py)
  rewards: cell           # R(X, a_j): the mean reward of the cell (thesis §6.3) or own: sample j's reward
  predict: true           # the δ-MDP's value of θ and θ' for every update: the calibration record
  max_step: 1.0           # largest |θ'_ij − θ_ij| of one update, the controller's max_theta_step (bringup passes it)
guard:                    # dpo_ros/adaptation/guard.py: the incumbent guard (candidates from the incumbent)
  enabled: true
  drop: 0.05              # the per-batch-mean drop its one-sided CUSUM is sized for ...
  cusum_h: 4.0            # ... and its threshold, in per-batch standard errors
  promote_z: 1.5          # a candidate is promoted when its lower bound, this many SE of the difference ...
  margin: 0.0             # ... below its mean gain over the incumbent, clears this ...
  remeasure: 3            # ... then re-measured on this many fresh batches ...
  confirm_z: 1.0          # ... whose mean, less this many SE of the difference, must reach the incumbent's
  max_candidate_batches: 20  # a trial neither rejected nor promoted after this many batches expires
  step_batches: 1         # batches each θ of a trial runs before the trial's next θ is derived from it
  min_evidence: 3         # incumbent batches before a candidate is judged against it
  max_hold: 16            # incumbent batches after a failed candidate: 1, 2, 4, … up to this
  change_z: 4.0           # the incumbent's newest batch this far below its earlier: conditions changed
  model_check: false      # also refuse a θ' the δ-MDP predicts worse than θ
excitation:               # dpo_ros/adaptation/excitation.py: a fixed design around θ while batches are starved
  enabled: true
  min_level: 0.2          # starved: the batch's states spread less than this along some direction (bin widths)
  amplitude: 0.5          # the design's step per θ entry when the states do not move (<= dpo.max_step / 2)
  budget: 0.5             # a design point this far below its centre ends the round; a starved θ this far
                          # below the guard's incumbent starts none
  z: 2.0                  # the pair's better point is taken as θ when it beats the centre by z SE
pgpe:
  alpha: 1.0
  sigma0: 0.5
  rule: natural
reference:
  episodes: 100           # episodes for the pre-/post-fault returns of θ0, per seed
report:
  visitation_dims: [2, 3] # compass cos, sin: the heat map of Figures 6.4–6.7
factory:                  # the pre-deployment PGPE training (python -m dpo_ros.experiments factory)
  iterations: 150
  sigma0: 0.1
  alpha: 1.0
  checkpoint_every: 10    # ρ checkpoints scored on validation episodes; the best one ships
  validation_episodes: 30
  evaluation_episodes: 100
algorithms:
  # The default: one configuration for every compass fault, chosen on tuning seeds 100-103 over offsets
  # -35, 20 and 35 (docs/results.md, "One default for every fault"): grid and λ above, with the guard.
  dpo: {}
  # The thesis's settings (§6.3): 5 bins on all nine readings, λ 0.05, no guard.
  dpo-thesis: {grid.bins: [5, 5, 5, 5, 5, 5, 5, 5, 5], dpo.lam: 0.05, guard.enabled: false}
  # The grid over the navigation sensors only (compass, gyro, velocimeter: 5⁵ cells; accelerometer and
  # magnetometer in one bin each, as the goal-seeking task does not depend on them) and λ 0.1, both
  # chosen on tuning seeds 100-104 (docs/results.md, "Beyond the thesis settings").
  dpo-nav: {grid.bins: [1, 1, 5, 5, 5, 1, 1, 5, 5], dpo.lam: 0.1}
  pgpe: {}

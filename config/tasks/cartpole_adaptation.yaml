# Cart-pole adaptation: the LQR factory policy after the cart motor loses 40 % of its force (issue 23 §3).
# Every key can be overridden with --set section.key=value.
task: cartpole-adaptation
interface: interfaces/cartpole.yaml  # the robot as the nodes see it (docs/robots.md)
iterations: 100
env:                      # sim_bridge.cartpole_world.CartPoleConfig
  frame_skip: 10          # 10 × 2 ms physics steps per control step (50 Hz, the benchmark's 20 ms)
  motor_efficiency: 0.6   # the fault: the cart motor delivers 60 % of its command
  fault_at_iteration: 0   # ... from this batch on (0: from the first; K: a healthy robot for K batches)
  start_position: 0.5     # perturbed starts: each reading uniform in ± these (m, m/s, rad, rad/s)
  start_velocity: 0.5
  start_angle: 0.15
  start_angular_velocity: 0.5
  push_period: 100        # a push on the pole every 100 control steps (2 s) since the reset ...
  push_speed: 1.0         # ... changing its angular velocity by a draw uniform in ±1 rad/s
  fall_angle: 0.8         # a pole leaning further is caught and stood up at a new start (counted)
  position_scale: 3.0     # reward −min(1, (x / 3 m)² + (φ / 0.2 rad)²) per step: mostly the pole, the rail a little
  angle_scale: 0.2
policy:
  theta0: factory         # config/cartpole_factory_policy.yaml, or a 1×4 list
batch:
  episodes: 10
  steps: 200
  mode: episodic          # episodic: reset before each episode; continuous: one stream, never reset
grid:
  bins: [1, 1, 5, 5]      # the pole only: one bin on the cart (see docs/architecture.md, cart-pole)
  low: null               # null: bounds from the first batch
  high: null
  sink: false
dpo:
  # The cart-pole moves little per 20 ms step against its cells, and its samples' changes depend on their
  # states as much as on their actions: the delta model (Δ of a sample applied anywhere in its cell) credits
  # an action with its state's luck and every update weakened the gains (tuning seed 100). The linear model
  # corrects each fictitious sample by A (s̃ − s); A is the factory derivation's (it is the physics, which
  # the fault leaves alone: the fault is in B), not estimated, because closed-loop data of a linear policy
  # cannot tell A from B (a = θ s). The reward is the interface's declared function of the next state.
  projection: exact
  alpha: 0.005            # step size of the Adam projection (projection: adam)
  lam: 0.01               # the pull toward the old θ
  model: linear
  lipschitz: 0.0
  a_matrix:               # config/cartpole_factory_policy.yaml derivation.a (test_cartpole_task checks it)
  - [1.0, 0.02, -0.000156, -1.0e-06]
  - [0.0, 1.0, -0.01416, -0.000127]
  - [0.0, 0.0, 1.003425, 0.020021]
  - [0.0, 0.0, 0.31152, 1.002802]
  horizon: 200            # γ = 1: finite-horizon planning over one episode
  epsilon: 1.0e-7
  tie_tolerance: 0.1       # return units: an action this close to the cell's best counts as optimal, so
                          # noise-sized differences move nothing (1e-6 drove the cart gain negative, seeds 100-101)
  projection_steps: 1000
  projection_patience: 100
  projection_targets: shifted  # the cell's mean action moves to the δ-MDP's choice, the gains stay
  rewards: model          # R(s̃′): the interface's declared reward function of the fictitious next state
  predict: true
  max_step: 1.0           # largest |θ'_ij − θ_ij| of one update, the controller's max_theta_step
guard:                    # dpo_ros/adaptation/guard.py: the incumbent guard, the point robot's settings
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
excitation:               # dpo_ros/adaptation/excitation.py
  enabled: true
  min_level: 0.2
  amplitude: 0.5
  budget: 0.5
  z: 2.0
pgpe:
  alpha: 1.0
  sigma0: 0.5
  rule: natural
reference:
  episodes: 100           # episodes for the pre-/post-fault returns of θ0, per seed
report:
  visitation_dims: [0, 2] # cart position, pole angle
factory:                  # python -m dpo_ros.experiments factory --task cartpole-adaptation
  q: [1.0, 0.1, 10.0, 0.1]  # LQR state weights (x, ẋ, φ, φ̇) ...
  r: 30.0                 # ... and command weight: a gentle controller that never saturates from the starts
  evaluation_episodes: 100
algorithms:
  dpo: {}
  pgpe: {}

# Pre-fault cart-pole policy: discrete LQR on the linearised healthy world (see 'command').
command: python -m dpo_ros.experiments factory --task cartpole-adaptation
created: '2026-12-17'
theta:
- - 0.165218
  - 0.280826
  - 3.342102
  - 0.845983
return: -12.396110255736694
faulty_return: -29.511176256086536
evaluation: "100 episodes \xD7 200 steps of CartPoleWorld(seed=1000), motor efficiency 1 and 0.6"
derivation:
  method: discrete LQR on the control step linearised about upright rest (central differences, h = 1e-06, pushes off)
  q:
  - 1.0
  - 0.1
  - 10.0
  - 0.1
  r: 30.0
  a:
  - - 1.0
    - 0.02
    - -0.000156
    - -1.0e-06
  - - 0.0
    - 1.0
    - -0.01416
    - -0.000127
  - - 0.0
    - 0.0
    - 1.003425
    - 0.020021
  - - 0.0
    - 0.0
    - 0.31152
    - 1.002802
  b:
  - - 0.002144
  - - 0.19494
  - - -0.003174
  - - -0.288685

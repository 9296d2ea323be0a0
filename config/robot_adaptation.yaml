# ROS 2 parameters of the compass-fault adaptation, for
#   ros2 run dpo_ros <node> --ros-args --params-file config/robot_adaptation.yaml
# (python -m dpo_ros.bringup passes the same values from config/tasks/robot_adaptation.yaml.)
sim_bridge:
  ros__parameters:
    seed: 0
    mode: lockstep            # lockstep | realtime
    realtime_factor: 1.0
    episode_steps: 200        # lockstep: hold after this many steps until ~/reset or ~/proceed (0: never);
                              # continuous batches: episodes × steps (2000), the learner then proceeds
    frame_skip: 10
    goal_radius: 0.3
    goal_bonus: 1.0
    placement_extent: 2.0
    goal_min_distance: 0.4
    compass_offset_deg: 20.0  # the fault; change it at run time with set_parameters
    wait_timeout: 60.0        # lockstep: seconds to wait for a command or a reset before failing (0: forever)
    controller_node: controller  # the only node whose cmd_vel is executed
controller:
  ros__parameters:
    use_sim_time: true
    max_theta_step: 1.0       # largest |θ'_ij − θ_ij| one update may make
    stale_timeout: 0.5        # wall seconds without sensor data before commanding zero
    dt: 0.02                  # control step of the sim (frame_skip × 2 ms)
    sim_node: sim_bridge      # the only node whose sensor data is acted on
    # theta: defaults to config/robot_factory_policy.yaml (2 × 9, row-major)
learner:
  ros__parameters:
    use_sim_time: true
    run_dir: runs/ros         # resumed if it holds an unfinished run
    seed: 0
    iterations: 100
    batch_mode: episodic      # episodic | continuous
    sim_holds: true           # the sim holds after every episode or segment (lockstep): release it when done
    algo: dpo                 # dpo (one setting for every fault) | dpo-thesis | dpo-nav (docs/results.md)
    set: [""]                 # section.key=value overrides of config/tasks/robot_adaptation.yaml

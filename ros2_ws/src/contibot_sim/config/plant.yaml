# Parameters of the plant node (ros2 run contibot_sim plant --ros-args --params-file ...)
/**/plant:
  ros__parameters:
    mode: realtime
    publish_rate: 500.0
    physics_dt: 0.001
    max_force: 200.0
    command_timeout: 0.1
    disturbance_level: 0.0
    disturbance_mode: additive
    disturbance_sigma: [4.3467, 4.2487, 0.5304, 1.2562, 9.2149, 3.194]   # = calibrated.yaml (contibot_control)
    disturbance_seed: 1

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
    disturbance_sigma: [3.771, 3.668, 1.466, 1.429, 7.217, 3.361]
    disturbance_seed: 1

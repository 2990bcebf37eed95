# Defaults of every parameter of the lossy_relay node (contibot_sim), with what each means and
# allows. Written from the parameter specs in contibot_sim.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_sim lossy_relay --ros-args --params-file lossy_relay.yaml
/**/lossy_relay:
  ros__parameters:
    # topic to read (relative names follow the node's namespace) (start-up only)
    input_topic: in
    # topic to write (start-up only)
    output_topic: out
    # type of both topics, pkg/msg/Type (e.g. sensor_msgs/msg/JointState,
    #   contibot_msgs/msg/ActuatorForces) (start-up only)
    message_type: sensor_msgs/msg/JointState
    # fraction of the messages dropped (>= 0.0 and <= 1.0; runtime)
    drop: 0.0
    # fraction of the messages not dropped that are held back `delay` seconds (>= 0.0 and <=
    #   1.0; runtime)
    delay_fraction: 0.0
    # how long a delayed message is held back [s] (>= 0.0 and <= 60.0; runtime)
    delay: 0.0
    # let later messages overtake a delayed one (false: keep the order) (start-up only)
    reorder: false
    # seed of the drop and delay draws (>= 0 and <= 2147483647; start-up only)
    seed: 1
    # queue depth of the reliable subscription and publication (>= 1 and <= 100000; start-up
    #   only)
    depth: 1000
    # period of ~/status [s] (>= 0.01 and <= 3600.0; start-up only)
    status_period: 1.0

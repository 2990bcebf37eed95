# Defaults of every parameter of the arm_markers node (contibot_viz), with what each means and
# allows. Written from the parameter specs in contibot_viz.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_viz arm_markers --ros-args --params-file arm_markers.yaml
/**/arm_markers:
  ros__parameters:
    # largest marker array rate [Hz] (> 0.0 and <= 1000.0; runtime)
    publish_rate: 30.0
    # actuator spacing drawn [m] (the plant's l) (> 0.0 and <= 1.0; runtime)
    l: 0.1
    # also the module frames on tf (base -> module_1..3, with each marker array) and world_frame
    #   -> base on tf_static (start-up only)
    publish_tf: true
    # the parent of base on tf_static (the arm's mount): a frame name (letters, digits, _), not
    #   base or module_N (start-up only)
    world_frame: world

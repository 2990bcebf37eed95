# Defaults of every parameter of the ctc_controller node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control ctc_controller --ros-args --params-file ctc_controller.yaml
/**/ctc_controller:
  ros__parameters:
    # error stiffness [1/s^2] (6 values; each > 0.0 and <= 1000000000.0; runtime)
    kp: [400.0, 400.0, 400.0, 400.0, 400.0, 400.0]
    # error damping [1/s] (6 values; each > 0.0 and <= 1000000000.0; runtime)
    kv: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
    # nominal model: masses and inertias off by this fraction (>= -0.9 and <= 10.0; runtime)
    mass_error: 0.0
    # nominal model: springs off by this fraction (>= -0.9 and <= 10.0; runtime)
    spring_error: 0.0
    # nominal model: dampers off by this fraction (>= -0.9 and <= 10.0; runtime)
    damping_error: 0.0
    # what the controller does while the manager relays another: cold: nothing (no computation,
    #   no publishing; as an inactive ros2_control controller), activated from a reset law on
    #   the newest state; hot: computes and publishes every answer, adaptation frozen, for tools
    #   that compare outputs (one of ['cold', 'hot']; runtime)
    standby: cold

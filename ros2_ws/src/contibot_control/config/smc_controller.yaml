# Defaults of every parameter of the smc_controller node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control smc_controller --ros-args --params-file smc_controller.yaml
/**/smc_controller:
  ros__parameters:
    # sliding surface slope [1/s] (6 values; each > 0.0 and <= 1000000000.0; runtime)
    lambda: [7.071, 7.071, 7.071, 7.071, 7.071, 7.071]
    # switching gain, acceleration units [m/s^2 | rad/s^2] (6 values; each >= 0.0 and <=
    #   1000000000.0; runtime)
    k: [22.53, 18.53, 94.88, 39.19, 71.77, 4943.0]
    # boundary layer width (> 0; small = sign function; keep phi >= k T, T the control period,
    #   or the controller warns) (6 values; each > 0.0 and <= 1000000000.0; runtime)
    phi: [0.09012, 0.07412, 0.3795, 0.1568, 0.2871, 19.77]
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

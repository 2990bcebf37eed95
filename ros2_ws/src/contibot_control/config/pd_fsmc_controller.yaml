# Defaults of every parameter of the pd_fsmc_controller node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control pd_fsmc_controller --ros-args --params-file pd_fsmc_controller.yaml
/**/pd_fsmc_controller:
  ros__parameters:
    # PD part: proportional gains (6 values; each > 0.0 and <= 1000000000.0; runtime)
    kp: [3000.0, 3000.0, 7324.22, 30.0, 10.0, 14.3051]
    # PD part: derivative gains (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    kv: [49.846, 13.9353, 19.016, 1.3005, 0.227684, 0.0366156]
    # sliding surface slope [1/s] (6 values; each > 0.0 and <= 1000000000.0; runtime)
    lambda: [7.071, 7.071, 7.071, 7.071, 7.071, 7.071]
    # fuzzy adaptation gains (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    gamma: [3818.7, 3818.7, 3818.7, 38.187, 12.729, 3.8187]
    # fuzzy input universe half-width (in S) (6 values; each > 0.0 and <= 1000000000.0; runtime)
    span: [0.6864, 1.284, 2.654, 1.412, 2.287, 33.23]
    # bound of the fuzzy consequents [N | N m] (6 values; each > 0.0 and <= 1000000000.0;
    #   runtime)
    theta_max: [100.0, 100.0, 100.0, 10.0, 5.0, 2.0]
    # fuzzy rules per coordinate (>= 2 and <= 51; start-up only)
    n_rules: 5
    # membership functions (one of ['gaussian', 'triangular']; start-up only)
    shape: gaussian
    # sliding gain, acceleration units (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    k: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0]
    # boundary layer width (6 values; each > 0.0 and <= 1000000000.0; runtime)
    phi: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    # super-twisting k1 (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    k1: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    # super-twisting k2 (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    k2: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
    # |S| below which super-twisting acts (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    dead_zone: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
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

# Defaults of every parameter of the pd_controller node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control pd_controller --ros-args --params-file pd_controller.yaml
/**/pd_controller:
  ros__parameters:
    # proportional gains [N/m | N m/rad] (6 values; each > 0.0 and <= 1000000000.0; runtime)
    kp: [3000.0, 3000.0, 7324.22, 30.0, 10.0, 14.3051]
    # derivative gains [N s/m | N m s/rad] (6 values; each >= 0.0 and <= 1000000000.0; runtime)
    kv: [49.846, 13.9353, 19.016, 1.3005, 0.227684, 0.0366156]
    # what the controller does while the manager relays another: cold: nothing (no computation,
    #   no publishing; as an inactive ros2_control controller), activated from a reset law on
    #   the newest state; hot: computes and publishes every answer, adaptation frozen, for tools
    #   that compare outputs (one of ['cold', 'hot']; runtime)
    standby: cold

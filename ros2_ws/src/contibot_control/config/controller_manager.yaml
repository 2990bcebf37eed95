# Defaults of every parameter of the controller_manager node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control controller_manager --ros-args --params-file controller_manager.yaml
/**/controller_manager:
  ros__parameters:
    # controller whose forces reach the plant (one of ['pd', 'smc', 'pd_fsmc', 'ctc']; runtime)
    active_controller: pd
    # taken over when the active one falls silent (one of ['pd', 'smc', 'pd_fsmc', 'ctc'];
    #   runtime)
    fallback_controller: pd
    # bumpless transfer: after a switch the forces move linearly from the forces last relayed to
    #   the new controller's over this time (0: hard switch) [s] (>= 0.0 and <= 5.0; runtime)
    blend_time: 0.05
    # silence of the active controller before fallback [s] (> 0.0 and <= 10.0; runtime)
    fallback_timeout: 0.25
    # switch to this controller at the first state stamped at or after scheduled_time (the graph
    #   keeps the time, not a client; '' = none; set it with scheduled_time in one
    #   SetParametersAtomically or a parameters file) (one of ['', 'pd', 'smc', 'pd_fsmc',
    #   'ctc']; runtime)
    scheduled_controller: ''
    # robot time of the scheduled switch; refused once the robot has passed it [s] (>= 0.0 and
    #   <= 10000000.0; runtime)
    scheduled_time: 0.0

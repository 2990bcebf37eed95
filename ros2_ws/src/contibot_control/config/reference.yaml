# Defaults of every parameter of the reference node (contibot_control), with what each means and
# allows. Written from the parameter specs in contibot_control.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_control reference --ros-args --params-file reference.yaml
/**/reference:
  ros__parameters:
    # trajectory shape (one of ['sine', 'step', 'constant']; runtime)
    kind: sine
    # amplitude per coordinate [m | rad] (6 values; each >= -1.0 and <= 1.0; runtime)
    amplitude: [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]
    # sine frequency [Hz] (> 0.0 and <= 100.0; runtime)
    frequency: 0.5
    # centre / constant value (default: the default robot's rest state) (6 values; each >= -2.0
    #   and <= 2.0; runtime)
    center: [0.2603005, 0.2553955, 0.251962, 0.0, 0.0, 0.0]
    # time of the step [s] (>= 0.0 and <= 1000000.0; runtime)
    step_time: 0.0
    # sine phase at t = 0 [rad] (default pi/2: the reference starts at its maximum, a step away
    #   from the robot at rest) (>= -6.283185307179586 and <= 6.283185307179586; runtime)
    phase: 1.5707963267948966
    # answer each state with the sample for the next state's stamp too, so that it is at the
    #   controllers before that state (false: each state's own sample on its arrival, one more
    #   hop on the path from state to forces) (runtime)
    send_ahead: true

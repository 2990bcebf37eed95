# Parameters of the controllers, the reference and the manager (defaults shown).
/**/controller_manager:
  ros__parameters:
    active_controller: pd
    fallback_controller: pd
    fallback_timeout: 0.25
/**/reference:
  ros__parameters:
    kind: sine
    frequency: 0.5
    amplitude: [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]
    phase: 1.5707963267948966   # pi/2: starts at its maximum, a step away from the robot at rest
# The controllers' gains (pd, smc, pd_fsmc) and the plant's disturbance reference are
# calibrated by scripts/calibrate.sh into calibrated.yaml beside this file; the nodes'
# defaults are those values (a test keeps them equal).

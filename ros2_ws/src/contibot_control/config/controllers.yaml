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
/**/smc_controller:
  ros__parameters:
    phi: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]

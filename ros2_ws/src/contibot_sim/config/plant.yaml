# Defaults of every parameter of the plant node (contibot_sim), with what each means and
# allows. Written from the parameter specs in contibot_sim.parameters by
# `python -m contibot_bringup.params_doc --write`: do not edit by hand.
#   ros2 run contibot_sim plant --ros-args --params-file plant.yaml
/**/plant:
  ros__parameters:
    # realtime: paced by the wall clock; lockstep: one period per answered state (one of
    #   ['realtime', 'lockstep']; start-up only)
    mode: realtime
    # joint_states and /clock rate [Hz] (>= 1.0 and <= 2000.0; start-up only)
    publish_rate: 500.0
    # integration step [s]; the publish period is rounded to a whole number of steps (>= 1e-05
    #   and <= 0.01; start-up only)
    physics_dt: 0.001
    # fixed-step integrator (one of ['rk4', 'semi_implicit_euler']; start-up only)
    integrator: rk4
    # actuator force limit; larger commands are clamped and flagged [N] (> 0.0 and <= 1000000.0;
    #   runtime)
    max_force: 200.0
    # no valid command for this long (sim time) zeroes the forces [s] (> 0.0 and <= 60.0;
    #   runtime)
    command_timeout: 0.1
    # periods from a state to the period its answer acts in (docs/model.md section 4). Lockstep:
    #   exactly this (1: a ros2_control loop's read-update-write; 0: the paper's idealised
    #   loop). Realtime: at least this, a command answering the newest state acting from the
    #   next period at the earliest; status.command_age_* measure it [periods] (>= 0 and <= 50;
    #   runtime)
    actuation_delay: 1
    # lockstep: wall time to wait for the forces answering a state (re-sending it every
    #   lockstep_resend) before advancing with the last ones; counted in
    #   status.lockstep_timeouts. The first state waits for the graph to come up and is re-sent
    #   until answered [s] (> 0.0 and <= 600.0; runtime)
    lockstep_timeout: 5.0
    # lockstep: wall time after which an unanswered state is sent again (the same stamp:
    #   answering it twice is harmless) [s] (>= 0.001 and <= 10.0; runtime)
    lockstep_resend: 0.05
    # sim time at which the plant stops and the node exits cleanly (0: never) [s] (>= 0.0 and <=
    #   1000000000.0; start-up only)
    end_time: 0.0
    # realtime mode: SCHED_FIFO priority of the loop thread (0: normal scheduling); falls back
    #   with a warning when not permitted (>= 0 and <= 99; start-up only)
    realtime_priority: 50
    # publish /clock (off when several plants share a graph) (start-up only)
    publish_clock: true
    # hold the initial state, publishing nothing, until ~/resume (set up the whole graph and its
    #   recorder first, then start time) (start-up only)
    start_paused: false
    # status topic rate [Hz] (>= 0.1 and <= 100.0; start-up only)
    status_rate: 2.0
    # actuators: first-order lag of each drive (0: none) [s] (>= 0.0 and <= 10.0; start-up only)
    actuator_time_constant: 0.0
    # actuators: largest change of force (0: none) [N/s] (>= 0.0 and <= 1000000000.0; start-up
    #   only)
    actuator_rate_limit: 0.0
    # actuators: largest force a drive delivers (0: none; below max_force, which flags the
    #   command) [N] (>= 0.0 and <= 1000000.0; start-up only)
    actuator_saturation: 0.0
    # actuators: a command smaller than this acts as 0 [N] (>= 0.0 and <= 1000000.0; start-up
    #   only)
    actuator_dead_band: 0.0
    # actuators: each F1i/F2i only pulls, as a tendon (a command below 0 applies 0) (start-up
    #   only)
    actuator_unilateral: false
    # band-limited white noise on the forces, relative to the input (0.4 = the paper's 40 %) (>=
    #   0.0 and <= 10.0; runtime)
    disturbance_level: 0.0
    # additive: level x disturbance_sigma, one sequence for every controller; multiplicative:
    #   level x |force| (one of ['additive', 'multiplicative']; runtime)
    disturbance_mode: additive
    # additive mode: noise standard deviation per actuator at level 1 (RMS of the calibrated
    #   PD's undisturbed force per actuator (analysed window)) [N] (6 values; each > 0.0 and <=
    #   1000000.0; runtime)
    disturbance_sigma: [4.347, 4.249, 0.5299, 1.2566, 9.2149, 3.194]
    # noise sample hold time [s] (> 0.0 and <= 1.0; runtime)
    disturbance_sample_time: 0.01
    # noise seed (>= 0 and <= 2147483647; runtime)
    disturbance_seed: 1
    # initial position relative to the gravity rest state [m, m, m, rad, rad, rad]; applies at
    #   start and reset (6 values; each >= -1.0 and <= 1.0; runtime)
    initial_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # initial velocity; applies at start and reset (6 values; each >= -10.0 and <= 10.0;
    #   runtime)
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # module masses [kg] (3 values; each > 0.0 and <= 100.0; runtime)
    mass: [0.5, 0.35, 0.2]
    # rod inertias [kg m^2] (3 values; each > 0.0 and <= 100.0; runtime)
    inertia: [0.00041666666666666675, 0.00029166666666666664, 0.00016666666666666672]
    # actuator 1 springs [N/m] (3 values; each >= 0.0 and <= 1000000.0; runtime)
    k1: [500.0, 500.0, 500.0]
    # actuator 2 springs [N/m] (3 values; each >= 0.0 and <= 1000000.0; runtime)
    k2: [500.0, 500.0, 500.0]
    # actuator 1 dampers [N s/m] (3 values; each >= 0.0 and <= 100000.0; runtime)
    c1: [10.0, 10.0, 10.0]
    # actuator 2 dampers [N s/m] (3 values; each >= 0.0 and <= 100000.0; runtime)
    c2: [10.0, 10.0, 10.0]
    # module rest lengths [m] (3 values; each > 0.0 and <= 10.0; runtime)
    s0: [0.25, 0.25, 0.25]
    # actuator spacing [m] (> 0.0 and <= 1.0; runtime)
    l: 0.1
    # gravity along +n2 [m/s^2] (>= -100.0 and <= 100.0; runtime)
    g: 9.81

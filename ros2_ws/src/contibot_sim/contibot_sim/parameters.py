"""The parameters of contibot_sim's nodes (``plant``, ``lossy_relay``), ROS-free.

The one place they are written: the nodes declare them (``ParameterSet``), and
``python -m contibot_bringup.params_doc --write`` writes ``config/<node>.yaml`` and the
README's tables from them. The disturbance reference's default is the calibrated one
(``contibot_model.disturbance.DEFAULT_SIGMA``, equal to the controllers' config/calibrated.yaml:
a test keeps them equal).
"""
from __future__ import annotations

from contibot_common.params import Spec
from contibot_model.actuation import DEFAULT_ACTUATION_DELAY, MAX_DELAY
from contibot_model.actuators import MAX_FORCE, MAX_RATE, MAX_TIME_CONSTANT, ActuatorSettings
from contibot_model.disturbance import DEFAULT_SAMPLE_TIME, DEFAULT_SIGMA, SIGMA_REFERENCE
from contibot_model.dynamics import ContinuumParams

DEFAULT = ContinuumParams()
DISTURBANCE = ("disturbance_level", "disturbance_sample_time", "disturbance_seed", "disturbance_mode",
               "disturbance_sigma")

PLANT = [
    Spec("mode", "realtime", "realtime: paced by the wall clock; lockstep: one period per "
         "answered state", runtime=False, choices=("realtime", "lockstep")),
    Spec("publish_rate", 500.0, "joint_states and /clock rate [Hz]", 1.0, 2000.0, runtime=False),
    Spec("physics_dt", 0.001, "integration step [s]; the publish period is rounded to a whole "
         "number of steps", 1e-5, 0.01, runtime=False),
    Spec("integrator", "rk4", "fixed-step integrator", runtime=False,
         choices=("rk4", "semi_implicit_euler")),
    Spec("max_force", 200.0, "actuator force limit; larger commands are clamped and flagged [N]",
         0.0, 1e6, open_lo=True),
    Spec("command_timeout", 0.1, "no valid command for this long (sim time) zeroes the forces [s]",
         0.0, 60.0, open_lo=True),
    Spec("actuation_delay", DEFAULT_ACTUATION_DELAY, "periods from a state to the period its "
         "answer acts in (docs/model.md section 4). Lockstep: exactly this (1: a ros2_control "
         "loop's read-update-write; 0: the paper's idealised loop). Realtime: at least this, "
         "a command answering the newest state acting from the next period at the earliest; "
         "status.command_age_* measure it [periods]", 0, MAX_DELAY),
    Spec("lockstep_timeout", 5.0, "lockstep: wall time to wait for the forces answering a "
         "state (re-sending it every lockstep_resend) before advancing with the last ones; "
         "counted in status.lockstep_timeouts. The first state waits for the graph to come "
         "up and is re-sent until answered [s]", 0.0, 600.0, open_lo=True),
    Spec("lockstep_resend", 0.05, "lockstep: wall time after which an unanswered state is "
         "sent again (the same stamp: answering it twice is harmless) [s]", 0.001, 10.0),
    Spec("end_time", 0.0, "sim time at which the plant stops and the node exits cleanly "
         "(0: never) [s]", 0.0, 1e9, runtime=False),
    Spec("realtime_priority", 50, "realtime mode: SCHED_FIFO priority of the loop thread "
         "(0: normal scheduling); falls back with a warning when not permitted", 0, 99,
         runtime=False),
    Spec("publish_clock", True, "publish /clock (off when several plants share a graph)",
         runtime=False),
    Spec("start_paused", False, "hold the initial state, publishing nothing, until ~/resume "
         "(set up the whole graph and its recorder first, then start time)", runtime=False),
    Spec("status_rate", 2.0, "status topic rate [Hz]", 0.1, 100.0, runtime=False),
    # The actuator model (contibot_model.actuators), each part off at 0 / false.
    Spec("actuator_time_constant", 0.0, "actuators: first-order lag of each drive (0: none) [s]",
         0.0, MAX_TIME_CONSTANT, runtime=False),
    Spec("actuator_rate_limit", 0.0, "actuators: largest change of force (0: none) [N/s]",
         0.0, MAX_RATE, runtime=False),
    Spec("actuator_saturation", 0.0, "actuators: largest force a drive delivers (0: none; below "
         "max_force, which flags the command) [N]", 0.0, MAX_FORCE, runtime=False),
    Spec("actuator_dead_band", 0.0, "actuators: a command smaller than this acts as 0 [N]",
         0.0, MAX_FORCE, runtime=False),
    Spec("actuator_unilateral", False, "actuators: each F1i/F2i only pulls, as a tendon "
         "(a command below 0 applies 0)", runtime=False),
    Spec("disturbance_level", 0.0, "band-limited white noise on the forces, relative to the "
         "input (0.4 = the paper's 40 %)", 0.0, 10.0),
    Spec("disturbance_mode", "additive", "additive: level x disturbance_sigma, one sequence for "
         "every controller; multiplicative: level x |force|", choices=("additive", "multiplicative")),
    Spec("disturbance_sigma", list(DEFAULT_SIGMA), "additive mode: noise standard deviation per "
         f"actuator at level 1 ({SIGMA_REFERENCE}) [N]", 0.0, 1e6, open_lo=True, length=6),
    Spec("disturbance_sample_time", DEFAULT_SAMPLE_TIME, "noise sample hold time [s]", 0.0, 1.0,
         open_lo=True),
    Spec("disturbance_seed", 1, "noise seed", 0, 2**31 - 1),
    Spec("initial_offset", [0.0] * 6, "initial position relative to the gravity rest state "
         "[m, m, m, rad, rad, rad]; applies at start and reset", -1.0, 1.0, length=6),
    Spec("initial_velocity", [0.0] * 6, "initial velocity; applies at start and reset",
         -10.0, 10.0, length=6),
    Spec("mass", list(DEFAULT.m), "module masses [kg]", 0.0, 100.0, open_lo=True, length=3),
    Spec("inertia", list(DEFAULT.I), "rod inertias [kg m^2]", 0.0, 100.0, open_lo=True, length=3),
    Spec("k1", list(DEFAULT.k1), "actuator 1 springs [N/m]", 0.0, 1e6, length=3),
    Spec("k2", list(DEFAULT.k2), "actuator 2 springs [N/m]", 0.0, 1e6, length=3),
    Spec("c1", list(DEFAULT.c1), "actuator 1 dampers [N s/m]", 0.0, 1e5, length=3),
    Spec("c2", list(DEFAULT.c2), "actuator 2 dampers [N s/m]", 0.0, 1e5, length=3),
    Spec("s0", list(DEFAULT.s0), "module rest lengths [m]", 0.0, 10.0, open_lo=True, length=3),
    Spec("l", DEFAULT.l, "actuator spacing [m]", 0.0, 1.0, open_lo=True),
    Spec("g", DEFAULT.g, "gravity along +n2 [m/s^2]", -100.0, 100.0),
]


def params_from(values: dict) -> ContinuumParams:
    """The physical parameters from the plant's parameter values (ValueError when invalid)."""
    return ContinuumParams(m=values["mass"], I=values["inertia"], k1=values["k1"], k2=values["k2"],
                           c1=values["c1"], c2=values["c2"], s0=values["s0"], l=values["l"],
                           g=values["g"])

LOSSY_RELAY = [
    Spec("input_topic", "in", "topic to read (relative names follow the node's namespace)",
         runtime=False),
    Spec("output_topic", "out", "topic to write", runtime=False),
    Spec("message_type", "sensor_msgs/msg/JointState", "type of both topics, pkg/msg/Type "
         "(e.g. sensor_msgs/msg/JointState, contibot_msgs/msg/ActuatorForces)", runtime=False),
    Spec("drop", 0.0, "fraction of the messages dropped", 0.0, 1.0),
    Spec("delay_fraction", 0.0, "fraction of the messages not dropped that are held back "
         "`delay` seconds", 0.0, 1.0),
    Spec("delay", 0.0, "how long a delayed message is held back [s]", 0.0, 60.0),
    Spec("reorder", False, "let later messages overtake a delayed one (false: keep the order)",
         runtime=False),
    Spec("seed", 1, "seed of the drop and delay draws", 0, 2**31 - 1, runtime=False),
    Spec("depth", 1000, "queue depth of the reliable subscription and publication", 1, 100000,
         runtime=False),
    Spec("status_period", 1.0, "period of ~/status [s]", 0.01, 3600.0, runtime=False),
]

NODES: dict[str, list[Spec]] = {"plant": PLANT, "lossy_relay": LOSSY_RELAY}


def actuator_settings(values: dict) -> ActuatorSettings:
    """The plant's ``actuator_*`` parameters as the actuator model's settings (ValueError
    naming the parameter when they do not make one)."""
    return ActuatorSettings(time_constant=values["actuator_time_constant"],
                            rate_limit=values["actuator_rate_limit"],
                            saturation=values["actuator_saturation"],
                            dead_band=values["actuator_dead_band"],
                            unilateral=values["actuator_unilateral"])

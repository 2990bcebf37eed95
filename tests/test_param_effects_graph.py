"""What a parameter change does, over DDS: a refused change acts not at all, an accepted
one acts once (the on-set callback only validates; the post-set callback acts)."""
import re
import time

from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from contibot_msgs.msg import ActuatorForces, ControllerSwitch, PlantStatus
from graph import call, get_parameters, set_parameters, wait_for

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def start_loop(procs, probe, laws=("pd",), plant=None):
    """Lockstep plant, reference, the controllers and the manager (pd active), resumed
    once the probe knows the publishers of what it collects; the manager's process."""
    manager = procs.start_robot(laws, {"plant": {"mode": "lockstep", "start_paused": True, **(plant or {})},
                                       "controller_manager": {"active_controller": "pd"}})["controller_manager"]
    probe.wait_discovered()
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
    return manager


def set_atomically(probe, node: str, **values):
    request = SetParametersAtomically.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return call(probe, SetParametersAtomically, f"{node}/set_parameters_atomically", request).result


def test_a_switch_acts_once_and_a_refused_one_not_at_all(procs, probe):
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=LATCHED)
    active = probe.collect(String, "active_controller", qos=LATCHED)
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=100)
    manager = start_loop(procs, probe, laws=("pd", "smc"))
    wait_for(lambda: len(relayed) > 20 and switches and active, 60, "the loop under pd")
    assert [(m.previous, m.active) for _, m in switches] == [("", "pd")]     # the start-up record
    # Refused by validation: ctc is not running. Refused in one atomic set with a bad
    # value of another parameter: smc is running, but the set as a whole is refused.
    result = set_parameters(probe, "controller_manager", active_controller="ctc")[0]
    assert not result.successful and "not running" in result.reason, result.reason
    result = set_atomically(probe, "controller_manager", active_controller="smc", fallback_timeout=0.0)
    assert not result.successful and "fallback_timeout" in result.reason, result.reason
    time.sleep(0.5)      # what a refused set would have published has arrived by now
    assert [(m.previous, m.active) for _, m in switches] == [("", "pd")]
    assert [m.data for _, m in active] == ["pd"]
    assert get_parameters(probe, "controller_manager", ["active_controller", "fallback_timeout"]) == \
        {"active_controller": "pd", "fallback_timeout": 0.25}
    # Accepted: one switch, one announcement; setting the same value again does nothing.
    assert set_parameters(probe, "controller_manager", active_controller="smc")[0].successful
    wait_for(lambda: len(switches) > 1, 10, "the switch record")
    assert set_parameters(probe, "controller_manager", active_controller="smc")[0].successful
    time.sleep(0.5)
    assert [(m.previous, m.active, m.reason) for _, m in switches] == [("", "pd", "startup"),
                                                                      ("pd", "smc", "parameter")]
    assert [m.data for _, m in active] == ["pd", "smc"]
    procs.stop(manager)
    log = procs.log(manager)
    assert len(re.findall(r"active controller: pd -> smc \(parameter\)", log)) == 1, log


def test_a_refused_plant_change_never_reaches_the_gate(procs, probe):
    """max_force = 4 N together with an initial offset that makes a module length negative
    is refused as a whole: no command is clamped. Alone it is accepted and clamps."""
    status = probe.collect(PlantStatus, "status", qos=100)
    start_loop(procs, probe, plant={"status_rate": 20.0})
    wait_for(lambda: status and status[-1][1].sim_time > 1.0, 60, "1 s of the loop under pd")
    assert status[-1][1].clamped_commands == 0
    result = set_atomically(probe, "plant", max_force=4.0, initial_offset=[-0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert not result.successful and "initial_offset" in result.reason, result.reason
    sim_time = status[-1][1].sim_time
    wait_for(lambda: status[-1][1].sim_time > sim_time + 1.0, 30, "1 s more of the loop")
    assert status[-1][1].clamped_commands == 0
    assert get_parameters(probe, "plant", ["max_force"]) == {"max_force": 200.0}
    assert set_parameters(probe, "plant", max_force=4.0)[0].successful
    wait_for(lambda: status[-1][1].clamped_commands > 0, 30, "commands clamped to 4 N")

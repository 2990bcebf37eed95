"""ros_params refusals in one process (a node on a private context), ros_cli's typing."""
import math
import os
import re

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rcl_interfaces.msg import ParameterType, SetParametersResult  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from contibot_common.ros_cli import coerce, format_value  # noqa: E402
from contibot_common.ros_params import ParameterSet, Spec  # noqa: E402

SPECS = [Spec("gain", 1.0, "a closed range", 0.0, 5.0),
         Spec("width", 1.0, "an open range", 0.0, 5.0, open_lo=True),
         Spec("gains", [1.0, 2.0, 3.0], "three", 0.0, 10.0, length=3),
         Spec("count", 3, "an integer", 0, 9),
         Spec("fixed", 2, "read-only", 0, 9, runtime=False),
         Spec("kind", "a", "a choice", choices=("a", "b"))]


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("ros_params_test", context=context, start_parameter_services=False,
                             enable_rosout=False)
    node.validated, node.applied = [], []

    def validate(c):
        node.validated.append(c)
        return "gain 4.5 is not allowed with kind b" if c.get("gain") == 4.5 else ""

    def apply(c):
        # what the node sees when it acts: rclpy and ParameterSet hold the new values
        node.applied.append((c, node.get_parameter("gain").value, dict(node.params.values)))
    node.params = ParameterSet(node, SPECS, validate, apply)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def refuse(node, name, value=None, kind=None):
    p = Parameter(name, kind, value) if kind is not None else Parameter(name, value=value)
    result = node.set_parameters([p])[0]
    assert not result.successful, (name, value)
    return result.reason


def test_every_refusal_names_the_parameter_and_keeps_the_old_value(node):
    cases = [("gain", "abc", None, "gain is a double; got a string ('abc')"),
             ("gain", 3, None, "gain is a double; got an integer (3): write 3.0"),
             ("gain", None, Parameter.Type.NOT_SET, "gain cannot be unset"),
             ("gain", math.nan, None, "Parameter gain out of range"),     # rclpy's range
             ("gain", 6.0, None, "Parameter gain out of range"),
             ("width", 0.0, None, "width must be > 0.0, got 0.0"),
             ("width", math.inf, None, "width must be finite, got inf"),
             ("gains", [], None, "gains needs 3 values, got 0"),        # typed BYTE_ARRAY
             ("gains", [1, 2, 3], None, "gains is a double array; got an integer array"),
             ("gains", [1.0, math.nan, 1.0], None, "gains must be finite, got nan"),
             ("gains", [1.0, 11.0, 1.0], None, "gains must be <= 10.0, got 11.0"),
             ("gains", [1.0], None, "gains needs 3 values, got 1"),
             ("count", 2.0, None, "count is an integer; got a double (2.0)"),
             ("count", 10, None, "Parameter count out of range"),
             ("fixed", 3, None, "Trying to set a read-only parameter: fixed."),
             ("fixed", "x", None, "Trying to set a read-only parameter: fixed."),
             ("kind", "c", None, "kind must be one of ['a', 'b'], got 'c'"),
             ("kind", [1.0], None, "kind is a string; got a double array ([1.0])"),
             ("use_sim_time", "yes", None, "use_sim_time is a bool; got a string ('yes')"),
             ("gain", 4.5, None, "gain 4.5 is not allowed with kind b")]      # validate
    before = {n: node.get_parameter(n).value for n in node.params.values}
    for name, value, kind, words in cases:
        reason = refuse(node, name, value, kind)
        assert words in reason, (name, value, reason)
    assert {n: node.get_parameter(n).value for n in node.params.values} == before
    assert node.params.values == {"gain": 1.0, "width": 1.0, "gains": [1.0, 2.0, 3.0], "count": 3,
                                  "fixed": 2, "kind": "a"}
    # The descriptors still tell the declared types (the refused values never touched them).
    assert [node.describe_parameter(n).type for n in ("gain", "gains", "count", "kind")] == \
        [ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY,
         ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_STRING]
    # Refused: nothing acted; validate saw only what check let through.
    assert node.applied == []
    assert node.validated == [{"gain": 4.5}]
    # A refused wrong type does not stick to the next, good, set, which acts once, after
    # rclpy stored it.
    assert node.set_parameters([Parameter("gain", value=2.5)])[0].successful
    assert node.params["gain"] == 2.5 and node.get_parameter("gain").value == 2.5
    assert node.validated[-1] == {"gain": 2.5}
    assert node.applied == [({"gain": 2.5}, 2.5, {**before, "gain": 2.5})]


def test_a_set_refused_after_validation_never_acts():
    """Another on-set callback refusing the set after ParameterSet validated it (rclpy runs
    the newest callback first): nothing acted, the side effects wait for the post-set
    callback, which rclpy runs only for a set it stored."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("ros_params_later", context=context, start_parameter_services=False,
                             enable_rosout=False)
    try:
        def later(params):      # (declaring a parameter runs it too: refuse only 2.5)
            refused = any(p.name == "gain" and p.value == 2.5 for p in params)
            return SetParametersResult(successful=not refused, reason="refused by a later callback")
        node.add_on_set_parameters_callback(later)
        validated, applied = [], []
        params = ParameterSet(node, SPECS, lambda c: validated.append(c) or "", applied.append)
        assert refuse(node, "gain", 2.5) == "refused by a later callback"
        assert validated == [{"gain": 2.5}] and applied == []
        assert params["gain"] == 1.0 and node.get_parameter("gain").value == 1.0
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_closed_ranges_are_rclpy_s_and_never_reach_the_callbacks(node):
    """rclpy refuses a closed range from the descriptor before any on-set callback: the
    node's validation never sees it (so contibot does not check it again)."""
    for name, value in (("gain", 6.0), ("gain", math.nan), ("gain", -math.inf), ("count", 10)):
        assert "out of range" in refuse(node, name, value)
    assert node.validated == [] and node.applied == []


def test_atomic_set_refuses_all_for_one_bad_value(node):
    result = node.set_parameters_atomically([Parameter("gain", value=2.0),
                                             Parameter("gains", value="abc")])
    assert not result.successful and result.reason.startswith("gains is a double array")
    assert node.params["gain"] == 1.0 and node.get_parameter("gain").value == 1.0
    result = node.set_parameters_atomically([Parameter("gain", value=4.5), Parameter("kind", value="b")])
    assert not result.successful and result.reason == "gain 4.5 is not allowed with kind b"
    assert node.params["kind"] == "a" and node.applied == []
    result = node.set_parameters_atomically([Parameter("gain", value=2.0),
                                             Parameter("gains", value=[4.0, 5.0, 6.0])])
    assert result.successful and node.params["gains"] == [4.0, 5.0, 6.0]
    # one set, one apply, with both changes
    assert [c for c, _, _ in node.applied] == [{"gain": 2.0, "gains": [4.0, 5.0, 6.0]}]


def test_start_up_values_outside_the_range_are_a_clear_error():
    for override, words in ((Parameter("gain", value=9.0), "Parameter gain out of range"),
                            (Parameter("gain", value=2), "gain is a double; got an integer (2)"),
                            (Parameter("width", value=-1.0), "width must be > 0.0, got -1.0")):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node("ros_params_start", context=context, enable_rosout=False,
                                 start_parameter_services=False, parameter_overrides=[override])
        try:
            with pytest.raises(ValueError, match=re.escape(words)):
                ParameterSet(node, SPECS)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)


T = ParameterType


@pytest.mark.parametrize("kind,text,value", [
    (T.PARAMETER_DOUBLE, "50", 50.0), (T.PARAMETER_DOUBLE, "-1.5e3", -1500.0),
    (T.PARAMETER_DOUBLE, "nan", math.nan), (T.PARAMETER_INTEGER, "7", 7),
    (T.PARAMETER_BOOL, "true", True), (T.PARAMETER_BOOL, "False", False),
    (T.PARAMETER_STRING, "smc", "smc"), (T.PARAMETER_STRING, "'a b'", "a b"),
    (T.PARAMETER_STRING, "[1,2]", "[1,2]"),
    (T.PARAMETER_DOUBLE_ARRAY, "[3000,3000,3000,30,10,3]", [3000.0, 3000.0, 3000.0, 30.0, 10.0, 3.0]),
    (T.PARAMETER_DOUBLE_ARRAY, "[ 0.5 , 1e-3 ]", [0.5, 0.001]), (T.PARAMETER_DOUBLE_ARRAY, "[]", []),
    (T.PARAMETER_INTEGER_ARRAY, "[1, 2]", [1, 2]), (T.PARAMETER_BOOL_ARRAY, "[true,false]", [True, False]),
    (T.PARAMETER_STRING_ARRAY, "['/joint_states', all]", ["/joint_states", "all"]),
    (T.PARAMETER_BYTE_ARRAY, "[1, 255]", [b"\x01", b"\xff"]),
])
def test_ros_cli_reads_text_as_the_declared_type(kind, text, value):
    got = coerce("p", kind, text)
    if isinstance(value, float) and math.isnan(value):
        assert math.isnan(got)
    else:
        assert got == value and type(got) is type(value)
        assert all(type(a) is type(b) for a, b in zip(got, value)) if isinstance(value, list) else True
    # what param-get prints, param-set reads back
    msg = Parameter("p", Parameter.Type(kind), got).to_parameter_msg().value
    again = coerce("p", kind, format_value(msg))
    assert again == got or (isinstance(got, float) and math.isnan(again))


@pytest.mark.parametrize("kind,text,words", [
    (T.PARAMETER_DOUBLE_ARRAY, "abc", "kp is a double array; 'abc' is not"),
    (T.PARAMETER_DOUBLE_ARRAY, "[1, x]", "kp is a double array; '[1, x]' is not"),
    (T.PARAMETER_DOUBLE_ARRAY, "3000", "kp is a double array; '3000' is not"),
    (T.PARAMETER_DOUBLE, "abc", "kp is a double; 'abc' is not"),
    (T.PARAMETER_INTEGER, "7.5", "kp is an integer; '7.5' is not"),
    (T.PARAMETER_BOOL, "1", "kp is a bool; '1' is not"),
    (T.PARAMETER_BYTE_ARRAY, "[256]", "kp is a byte array; '[256]' is not"),
    (T.PARAMETER_NOT_SET, "1", "kp has no settable type"),
])
def test_ros_cli_says_when_the_text_is_not_of_the_type(kind, text, words):
    with pytest.raises(ValueError) as info:
        coerce("kp", kind, text)
    assert str(info.value) == words or str(info.value).startswith(words)

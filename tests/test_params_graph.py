"""Every declared parameter of every node, set to bad values through SetParameters.

The nine nodes run at once; one probe finds their parameters with ListParameters and
DescribeParameters (no list written here), sends every bad value for every parameter of
a node in one SetParameters request, and checks with GetParameters that nothing
changed. Then ros_cli against the same running nodes.
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

from contibot_control import registry
from graph import ROOT, Probe, Processes, joint_state_bag, wait_for
from harness import ros_value

T = ParameterType
NODES = {   # node name -> (package, executable, start-up parameters)
    "plant": ("contibot_sim", "plant", {"mode": "lockstep", "start_paused": True}),
    "reference": ("contibot_control", "reference", {}),
    "pd_controller": ("contibot_control", "pd_controller", {}),
    "smc_controller": ("contibot_control", "smc_controller", {}),
    "pd_fsmc_controller": ("contibot_control", "pd_fsmc_controller", {}),
    "ctc_controller": ("contibot_control", "ctc_controller", {}),
    "controller_manager": ("contibot_control", "controller_manager", {}),
    "recorder": ("contibot_bag", "recorder", {}),
    "player": ("contibot_bag", "player", {"start_paused": True, "loop": True}),
}
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}   # declared by rclpy itself
FIELD = {T.PARAMETER_BOOL: "bool_value", T.PARAMETER_INTEGER: "integer_value",
         T.PARAMETER_DOUBLE: "double_value", T.PARAMETER_STRING: "string_value",
         T.PARAMETER_BYTE_ARRAY: "byte_array_value", T.PARAMETER_BOOL_ARRAY: "bool_array_value",
         T.PARAMETER_INTEGER_ARRAY: "integer_array_value",
         T.PARAMETER_DOUBLE_ARRAY: "double_array_value",
         T.PARAMETER_STRING_ARRAY: "string_array_value"}
SAMPLE = {T.PARAMETER_BOOL: True, T.PARAMETER_INTEGER: 1, T.PARAMETER_DOUBLE: 0.5,
          T.PARAMETER_STRING: "abc", T.PARAMETER_BYTE_ARRAY: [b"\x01"],
          T.PARAMETER_BOOL_ARRAY: [True], T.PARAMETER_INTEGER_ARRAY: [1, 2, 3],
          T.PARAMETER_DOUBLE_ARRAY: [0.5, 0.5], T.PARAMETER_STRING_ARRAY: ["a", "b"]}
ARRAYS = {T.PARAMETER_BYTE_ARRAY, T.PARAMETER_BOOL_ARRAY, T.PARAMETER_INTEGER_ARRAY,
          T.PARAMETER_DOUBLE_ARRAY, T.PARAMETER_STRING_ARRAY}


def value(kind: int, v=None) -> ParameterValue:
    pv = ParameterValue(type=kind)
    if kind != T.PARAMETER_NOT_SET:
        setattr(pv, FIELD[kind], v)
    return pv


def current(pv: ParameterValue):
    v = getattr(pv, FIELD[pv.type])
    return list(v) if pv.type in ARRAYS else v


def bounds(constraints: str) -> tuple[tuple[float, bool] | None, float | None]:
    """((lo, open), hi) from the descriptor's additional_constraints."""
    lo = re.search(r"(>=?) (-?[\d.e+-]+)", constraints)
    hi = re.search(r"<= (-?[\d.e+-]+)", constraints)
    return ((float(lo.group(2)), lo.group(1) == ">") if lo else None,
            float(hi.group(1)) if hi else None)


def bad_values(d, old: ParameterValue) -> list[tuple[str, str, ParameterValue]]:
    """Every bad value (kind of fault, label, value) for one parameter, from its
    descriptor and current value."""
    kind = d.type
    out = [("wrong type", f"type {k}", value(k, SAMPLE[k])) for k in FIELD if k != kind]
    out.append(("wrong type", "not set", value(T.PARAMETER_NOT_SET)))
    out.append(("empty array", "[]", value(kind if kind in ARRAYS else T.PARAMETER_DOUBLE_ARRAY, [])))
    (lo, hi) = bounds(d.additional_constraints)
    outside = []
    if lo is not None:
        outside += [lo[0]] if lo[1] else []
        outside += [lo[0] - max(1.0, abs(lo[0]))]
    if hi is not None:
        outside += [hi + max(1.0, abs(hi))]
    non_finite = (math.nan, math.inf, -math.inf)
    if kind == T.PARAMETER_DOUBLE:
        out += [("non-finite", repr(x), value(kind, x)) for x in non_finite]
        out += [("out of range", repr(x), value(kind, x)) for x in outside]
    elif kind == T.PARAMETER_INTEGER:
        ints = [int(lo[0]) - 1] if lo is not None else []
        ints += [int(hi) + 1] if hi is not None else []
        out += [("out of range", repr(x), value(kind, x)) for x in ints]
    elif kind == T.PARAMETER_DOUBLE_ARRAY:
        old_list = current(old)
        for x in (*non_finite, *outside):
            fault = "out of range" if math.isfinite(x) else "non-finite"
            out.append((fault, f"one element {x!r}", value(kind, [x] + old_list[1:])))
    elif kind == T.PARAMETER_STRING and "one of" in d.additional_constraints:
        out.append(("out of range", "not a choice", value(kind, "no_such_choice")))
    length = re.search(r"(\d+) values", d.additional_constraints)
    if kind in ARRAYS and length:
        n = int(length.group(1))
        old_list = current(old)
        out.append(("wrong length", f"{n + 1} values", value(kind, (old_list + old_list)[:n + 1])))
        if n > 1:
            out.append(("wrong length", f"{n - 1} values", value(kind, old_list[:n - 1])))
    return out


def names_it(name: str, reason: str) -> bool:
    return re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", reason) is not None


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """The nine nodes (stopped at the end, pass or fail) and one probe."""
    tmp = tmp_path_factory.mktemp("params")
    joint_state_bag(tmp / "bag", "/played", 10)
    procs = Processes(tmp)
    probe = Probe("param_probe")
    try:
        starts = {}
        for name, (package, exe, params) in NODES.items():
            extra = {"recorder": {"output": str(tmp / "recorded")},
                     "player": {"bag": str(tmp / "bag")}}.get(name, {})
            # Each node reads its default parameters file (config/<node>.yaml, written from
            # the specs): every value in it is accepted at start-up; a later -p overrides it.
            config = ROOT / "ros2_ws" / "src" / package / "config" / f"{name}.yaml"
            overrides = [a for k, v in {**params, **extra}.items() for a in ("-p", f"{k}:={ros_value(v)}")]
            starts[name] = procs.start(package, exe, extra=["--params-file", str(config), *overrides])
        clients = {}
        for name in NODES:
            clients[name] = {srv: probe.node.create_client(srv, f"/{name}/{suffix}")
                             for srv, suffix in ((ListParameters, "list_parameters"),
                                                 (DescribeParameters, "describe_parameters"),
                                                 (GetParameters, "get_parameters"),
                                                 (SetParameters, "set_parameters"))}
        wait_for(lambda: all(c.service_is_ready() for cs in clients.values() for c in cs.values()),
                 60, f"the parameter services of {list(NODES)}")
        yield procs, probe, clients, starts
    finally:
        probe.close()
        procs.close()


def ask_all(clients, srv, requests: dict, timeout: float = 30.0) -> dict:
    """One request per node, all in flight at once; the responses by node."""
    futures = {name: clients[name][srv].call_async(req) for name, req in requests.items()}
    wait_for(lambda: all(f.done() for f in futures.values()), timeout,
             f"{srv.__name__} answers from {sorted(futures)}")
    return {name: f.result() for name, f in futures.items()}


def test_every_parameter_refuses_bad_values_with_its_name(graph):
    procs, probe, clients, starts = graph
    for n, proc in starts.items():      # started from their config files
        assert proc.poll() is None, (n, procs.log(proc))
    start = time.monotonic()
    listed = ask_all(clients, ListParameters, {n: ListParameters.Request() for n in NODES})
    names = {n: sorted(listed[n].result.names) for n in NODES}
    described = ask_all(clients, DescribeParameters,
                        {n: DescribeParameters.Request(names=names[n]) for n in NODES})
    before = ask_all(clients, GetParameters, {n: GetParameters.Request(names=names[n]) for n in NODES})
    requests, cases, problems = {}, {}, []
    for n in NODES:
        assert len(described[n].descriptors) == len(names[n]) >= 3, (n, names[n])
        params, labels = [], []
        for d, old in zip(described[n].descriptors, before[n].values):
            if d.name not in RCLPY_OWN:
                if not d.description:
                    problems.append(f"{n} {d.name}: no description")
                if d.type in (T.PARAMETER_DOUBLE, T.PARAMETER_INTEGER, T.PARAMETER_DOUBLE_ARRAY) \
                        and bounds(d.additional_constraints) == (None, None):
                    problems.append(f"{n} {d.name}: no range declared")
            for fault, label, pv in bad_values(d, old):
                params.append(ParameterMsg(name=d.name, value=pv))
                labels.append((d.name, fault, label, d.read_only))
        requests[n] = SetParameters.Request(parameters=params)
        cases[n] = labels
    results = ask_all(clients, SetParameters, requests)
    after = ask_all(clients, GetParameters, {n: GetParameters.Request(names=names[n]) for n in NODES})
    total = 0
    examples = {}
    for n in NODES:
        assert len(results[n].results) == len(cases[n])
        for (name, fault, label, read_only), r in zip(cases[n], results[n].results):
            total += 1
            if r.successful:
                problems.append(f"{n} {name} = {label}: accepted")
            elif not names_it(name, r.reason):
                problems.append(f"{n} {name} = {label}: reason does not name it: {r.reason!r}")
            elif read_only and "read-only" not in r.reason:
                problems.append(f"{n} {name} = {label}: read-only, but the reason says {r.reason!r}")
            key = "read-only" if read_only else f"{fault} ({'ours' if name not in RCLPY_OWN else name})"
            examples.setdefault(key, f"{key:>24}: {n} {name} = {label}: {r.reason}")
        for name, old, new in zip(names[n], before[n].values, after[n].values):
            if old != new:
                problems.append(f"{n} {name}: changed from {current(old)!r} to {current(new)!r}")
    elapsed = time.monotonic() - start
    for line in examples.values():
        print(line)
    print(f"{total} bad values for {sum(len(v) for v in names.values())} parameters of "
          f"{len(NODES)} nodes refused in {elapsed:.2f} s")
    assert not problems, "\n".join(problems)
    for n, proc in starts.items():
        assert proc.poll() is None, (n, procs.log(proc))


def ros_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """ros_cli's own last bound (its guard, 90 s at its default --timeout: it then prints
    every thread's stack) comes before this one."""
    return subprocess.run([sys.executable, "-m", "contibot_common.ros_cli", *args], env=os.environ,
                          capture_output=True, text=True, timeout=timeout)


def get(clients, node: str, name: str):
    got = ask_all(clients, GetParameters, {node: GetParameters.Request(names=[name])})
    return current(got[node].values[0])


def test_ros_cli_types_what_the_user_typed(graph):
    procs, probe, clients, starts = graph
    runs = [("param-set", "/pd_controller", "kp", "[3000,3000,3000,30,10,3]"),
            ("param-set", "/plant", "max_force", "50"),
            ("param-set", "/controller_manager", "blend_time", "0"),
            ("param-set", "/plant", "disturbance_seed", "7"),
            ("param-set", "/plant", "use_sim_time", "false"),
            ("param-set", "/pd_controller", "kv", "abc"),
            ("param-set", "/plant", "disturbance_seed", "7.5"),
            ("param-set", "/smc_controller", "phi", "[0.1, 0.1]"),
            ("param-set", "/ctc_controller", "mass_error", "nan"),
            ("param-set", "/plant", "publish_rate", "100"),
            ("param-set", "/plant", "no_such_parameter", "1"),
            ("param-get", "/controller_manager", "active_controller"),
            ("param-get", "/reference", "amplitude"),
            ("param-get", "/plant", "no_such_parameter")]
    with ThreadPoolExecutor(4) as pool:
        done = dict(zip(runs, pool.map(lambda a: ros_cli(*a), runs)))

    def outcome(*args):
        r = done[args]
        return r.returncode, (r.stdout + r.stderr).strip()
    code, text = outcome("param-set", "/pd_controller", "kp", "[3000,3000,3000,30,10,3]")
    assert code == 0, text
    assert get(clients, "pd_controller", "kp") == [3000.0, 3000.0, 3000.0, 30.0, 10.0, 3.0]
    code, text = outcome("param-set", "/plant", "max_force", "50")
    assert code == 0 and get(clients, "plant", "max_force") == 50.0, text
    code, text = outcome("param-set", "/controller_manager", "blend_time", "0")
    assert code == 0 and get(clients, "controller_manager", "blend_time") == 0.0, text
    code, text = outcome("param-set", "/plant", "disturbance_seed", "7")
    assert code == 0 and get(clients, "plant", "disturbance_seed") == 7, text
    code, text = outcome("param-set", "/plant", "use_sim_time", "false")
    assert code == 0 and get(clients, "plant", "use_sim_time") is False, text
    # Text that is not of the parameter's type: one line, exit 2, nothing sent.
    code, text = outcome("param-set", "/pd_controller", "kv", "abc")
    assert code == 2 and text == "ros_cli: kv is a double array; 'abc' is not", text
    code, text = outcome("param-set", "/plant", "disturbance_seed", "7.5")
    assert code == 2 and text == "ros_cli: disturbance_seed is an integer; '7.5' is not", text
    # Of the right type but refused by the node: its reason, exit 1, the old value stays.
    smc_phi = registry.defaults("smc")["phi"]   # the calibrated default (config/calibrated.yaml)
    for args, name, old in ((("param-set", "/smc_controller", "phi", "[0.1, 0.1]"), "phi", smc_phi),
                            (("param-set", "/ctc_controller", "mass_error", "nan"), "mass_error", 0.0),
                            (("param-set", "/plant", "publish_rate", "100"), "publish_rate", 500.0)):
        code, text = outcome(*args)
        assert code == 1 and text.startswith("ros_cli: refused: ") and names_it(name, text), text
        assert len(text.splitlines()) == 1, text
        assert get(clients, args[1].strip("/"), name) == old
    code, text = outcome("param-set", "/plant", "no_such_parameter", "1")
    assert code == 1 and "no_such_parameter" in text, text
    # param-get prints the value alone, as param-set reads it.
    code, text = outcome("param-get", "/controller_manager", "active_controller")
    assert (code, text) == (0, "pd")
    code, text = outcome("param-get", "/reference", "amplitude")
    assert code == 0 and text == "[" + ", ".join(repr(x) for x in get(clients, "reference", "amplitude")) + "]"
    code, text = outcome("param-get", "/plant", "no_such_parameter")
    assert code == 1 and text == "ros_cli: /plant has no parameter no_such_parameter", text


def test_bad_start_up_values_end_the_node_with_one_line(procs):
    """Outside the declared range or of the wrong type on the command line: exit 2 and
    one line naming the parameter (not a traceback)."""
    cases = [("blend_time:=10.0", "blend_time"), ("blend_time:=1", "blend_time"),
             ("fallback_timeout:=.nan", "fallback_timeout"), ("active_controller:=foo",
                                                               "active_controller")]
    started = [(procs.start("contibot_control", "controller_manager", namespace="/startup",
                            extra=["-p", arg]), name) for arg, name in cases]
    for proc, name in started:
        assert proc.wait(30) == 2, procs.log(proc)
        log = procs.log(proc).strip()
        assert "Traceback" not in log and names_it(name, log) and len(log.splitlines()) == 1, log
        print(log)

"""The laws by name, with their ROS parameters: one table for nodes, scripts and tests."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from contibot_common.params import Spec

from .ctc import CTCLaw
from .law_base import ControlLaw
from .nominal import nominal_model
from .pd import DEFAULT_KP, DEFAULT_KV, PDLaw
from .pd_fsmc import DEFAULT_GAMMA, DEFAULT_LAMBDA, DEFAULT_SPAN, DEFAULT_THETA_MAX, PDFSMCLaw
from .smc import DEFAULT_K, DEFAULT_PHI, SMCLaw
from .smc import DEFAULT_LAMBDA as SMC_LAMBDA

LAW_NAMES = ("pd", "smc", "pd_fsmc", "ctc")


def law_list(text: str) -> tuple[str, ...]:
    """``"pd,smc"`` -> the named laws in the registry's order; ValueError (what is allowed)
    for an unknown name, a repeat or an empty list."""
    names = [n.strip() for n in text.split(",")]
    if any(n not in LAW_NAMES for n in names) or len(set(names)) != len(names):
        raise ValueError(f"must name each of {', '.join(LAW_NAMES)} at most once, comma-separated, "
                         f"got {text!r}")
    return tuple(n for n in LAW_NAMES if n in names)


def _gain(name: str, default, text: str) -> Spec:
    """Six gains in (0, 1e9]."""
    return Spec(name, [float(x) for x in default], text, 0.0, 1e9, open_lo=True, length=6)


def _non_negative_gain(name: str, default, text: str) -> Spec:
    """Six gains in [0, 1e9]."""
    return Spec(name, [float(x) for x in default], text, 0.0, 1e9, open_lo=False, length=6)


MODEL_SPECS = [
    Spec("mass_error", 0.0, "nominal model: masses and inertias off by this fraction", -0.9, 10.0),
    Spec("spring_error", 0.0, "nominal model: springs off by this fraction", -0.9, 10.0),
    Spec("damping_error", 0.0, "nominal model: dampers off by this fraction", -0.9, 10.0),
]

SPECS: dict[str, list[Spec]] = {
    "pd": [_gain("kp", DEFAULT_KP, "proportional gains [N/m | N m/rad]"),
           _non_negative_gain("kv", DEFAULT_KV, "derivative gains [N s/m | N m s/rad]")],
    "ctc": [_gain("kp", [400.0] * 6, "error stiffness [1/s^2]"),
            _gain("kv", [40.0] * 6, "error damping [1/s]")] + MODEL_SPECS,
    "smc": [_gain("lambda", SMC_LAMBDA, "sliding surface slope [1/s]"),
            _non_negative_gain("k", DEFAULT_K, "switching gain, acceleration units [m/s^2 | rad/s^2]"),
            _gain("phi", DEFAULT_PHI, "boundary layer width (> 0; small = sign function; keep "
                  "phi >= k T, T the control period, or the controller warns)")] + MODEL_SPECS,
    "pd_fsmc": [_gain("kp", DEFAULT_KP, "PD part: proportional gains"),
                _non_negative_gain("kv", DEFAULT_KV, "PD part: derivative gains"),
                _gain("lambda", DEFAULT_LAMBDA, "sliding surface slope [1/s]"),
                _non_negative_gain("gamma", DEFAULT_GAMMA, "fuzzy adaptation gains"),
                _gain("span", DEFAULT_SPAN, "fuzzy input universe half-width (in S)"),
                _gain("theta_max", DEFAULT_THETA_MAX, "bound of the fuzzy consequents [N | N m]"),
                Spec("n_rules", 5, "fuzzy rules per coordinate", 2, 51, runtime=False),
                Spec("shape", "gaussian", "membership functions", runtime=False,
                     choices=("gaussian", "triangular")),
                _non_negative_gain("k", [5.0] * 6, "sliding gain, acceleration units"),
                _gain("phi", [0.5] * 6, "boundary layer width"),
                _non_negative_gain("k1", [2.0] * 6, "super-twisting k1"),
                _non_negative_gain("k2", [20.0] * 6, "super-twisting k2"),
                _non_negative_gain("dead_zone", [0.05] * 6, "|S| below which super-twisting acts")]
    + MODEL_SPECS,
}


def build(name: str, values: dict[str, Any], batch: int | None = None) -> ControlLaw:
    """A law from parameter values (names as in SPECS). Raises ValueError when invalid.

    batch: None for one robot, or N to run the law on N states at once ((N, 6) arrays).
    """
    model = nominal_model(values.get("mass_error", 0.0), values.get("spring_error", 0.0),
                          values.get("damping_error", 0.0))
    makers: dict[str, Callable[[], ControlLaw]] = {
        "pd": lambda: PDLaw(values["kp"], values["kv"]),
        "ctc": lambda: CTCLaw(values["kp"], values["kv"], model=model),
        "smc": lambda: SMCLaw(values["lambda"], values["k"], values["phi"], model=model),
        "pd_fsmc": lambda: PDFSMCLaw(values["kp"], values["kv"], values["lambda"], values["gamma"],
                                     values["span"], values["n_rules"], values["shape"],
                                     values["theta_max"], values["k"], values["phi"],
                                     values["k1"], values["k2"], values["dead_zone"], model=model,
                                     batch=batch),
    }
    if name not in makers:
        raise ValueError(f"unknown controller {name!r}; known: {list(LAW_NAMES)}")
    return makers[name]()


def defaults(name: str) -> dict[str, Any]:
    return {s.name: s.default for s in SPECS[name]}


def carry_state(old: ControlLaw, new: ControlLaw) -> None:
    """Keep adapted weights across a gain change, so that retuning does not reset learning."""
    if isinstance(old, PDFSMCLaw) and isinstance(new, PDFSMCLaw) and \
            old.fuzzy.theta.shape == new.fuzzy.theta.shape:
        new.fuzzy.theta[:] = old.fuzzy.theta
        new.v[:] = old.v

"""Compiled twins of the physics: numba compiles the numpy path's own functions.

One implementation of the physics, two ways to run it:

- the model: ``equations.kernel``, ``solve`` and ``accelerations`` are compiled as
  they are (plain arithmetic on six components: floats, (N,) arrays, or here tuples);
- the integrators: ``integrators.rk4_step`` and ``semi_implicit_euler_step`` as they
  are, with tuple twins of their two component-wise helpers (``axpy``, ``rk4_sum``);
- this module adds only control flow: loops over steps (one plant, stopping at the
  first state out of the physical range, as ``Plant`` does) and over plants (in
  parallel on every core, ``prange``); for many plants, blocks of LANES stepped stage
  by stage on SIMD lanes: the one place where the structure of ``rk4_step`` is written
  again (with its own helpers; the tests hold every plant to its single-plant run, bit
  for bit).

Same operations in the same order, and the same libm for sin/cos as Python's ``math``:
the compiled single-plant path gives the numpy path's floats bit for bit (the tests
check 1e-12, and the lockstep graph is deterministic either way); batched numpy uses
numpy's own sin/cos, which may differ in the last bit.

Selection: compiled where numba imports, unless the environment sets
``CONTIBOT_NO_NUMBA=1``; ``use_compiled(False)`` picks the numpy path in a running
process (tests and the bench compare both in one run). numba is imported only when a
compiled kernel is first needed (plant and sweep, not every controller process), and
its compilations are cached on disk (``cache=True``: ``__pycache__`` beside this file,
else numba's user-wide cache, or ``NUMBA_CACHE_DIR``), keyed by the contents of every
source file they come from, so that an edit of the physics never runs a stale kernel.
"""
from __future__ import annotations

import hashlib
import math
import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from . import equations, integrators
from .equations import N_COEFFS, accelerations

ENV_DISABLE = "CONTIBOT_NO_NUMBA"
INTEGRATOR_NAMES = ("rk4", "semi_implicit_euler")
# Every source file whose code the kernels are compiled from (the cache key).
SOURCES = [Path(equations.__file__), Path(integrators.__file__), Path(__file__)]

_lock = threading.Lock()
_wanted = os.environ.get(ENV_DISABLE, "").strip() in ("", "0")
_built: Kernels | None = None
_tried = False
_active: Kernels | None = None
unavailable = ""       # why the compiled path is off ("" while on or not yet tried)

# Set when numba is loaded (``_build``); plain Python stand-ins until then.
prange = range
to_fixed_tuple: Any = None


def use_compiled(flag: bool) -> bool:
    """Compiled (True) or numpy path (False) from now on in this process; returns the
    previous choice. True has no effect where numba is unavailable."""
    global _wanted, _active
    previous = _wanted
    _wanted = bool(flag)
    _active = _built if _wanted else None
    return previous


def kernels() -> Kernels | None:
    """The compiled kernels, or None for the numpy path (numba off or unavailable)."""
    if _active is not None or not _wanted or _tried:
        return _active
    return _build()


def enabled() -> bool:
    """Whether the compiled path is in use."""
    return kernels() is not None


# -- tuple twins of the component-wise helpers, and the compiled entry points ---------

def _plus_t(x, y):
    return (x[0] + y[0], x[1] + y[1], x[2] + y[2], x[3] + y[3], x[4] + y[4], x[5] + y[5])


def _plus_none(x, y):
    return x


def _no_forces(rhs, u, hl, s2, sa1, ca1, sa12, ca12):
    return rhs


def _axpy_t(x, a, y):
    return (x[0] + a * y[0], x[1] + a * y[1], x[2] + a * y[2], x[3] + a * y[3],
            x[4] + a * y[4], x[5] + a * y[5])


def _rk4_sum_t(x, s, a, b, c, d):
    return (x[0] + s * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]),
            x[1] + s * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]),
            x[2] + s * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]),
            x[3] + s * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]),
            x[4] + s * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4]),
            x[5] + s * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5]))


def _accel(q, q_dot, u, c, tau_ext):
    return accelerations(q, q_dot, u, c, tau_ext, math.sin, math.cos)


def _in_range(q, q_dot):
    """The physical range ``Plant`` checks: every component finite, s1..s3 > 0."""
    for k in range(6):
        if not (math.isfinite(q[k]) and math.isfinite(q_dot[k])):
            return False
    return q[0] > 0.0 and q[1] > 0.0 and q[2] > 0.0


def _forward_dynamics(q, q_dot, u, c, tau_ext):
    return _accel(q, q_dot, u, c, tau_ext)


def _step(method, accel, x, v, dt, u, c, tau_ext):
    if method == 0:
        return integrators.rk4_step(accel, x, v, dt, u, c, tau_ext)
    return integrators.semi_implicit_euler_step(accel, x, v, dt, u, c, tau_ext)


def _advance(method, q, q_dot, u, c, tau_ext, dt, n):
    """n steps from (q, q_dot); stops before the first state out of range.

    Returns (steps done, q, q_dot, the next state: the rejected one when done < n).
    """
    cc = to_fixed_tuple(c, N_COEFFS)
    x, v = q, q_dot
    for k in range(n):
        xn, vn = _step(method, _accel, x, v, dt, u, cc, tau_ext)
        if not _in_range(xn, vn):
            return k, x, v, xn, vn
        x, v = xn, vn
    return n, x, v, x, v


def _batch_advance(method, Q, Q_DOT, U, C, dt, n):
    """n steps of N plants in place: Q, Q_DOT (N, 6), U (N, 6) held, C (N, N_COEFFS)."""
    for i in prange(Q.shape[0]):
        x = to_fixed_tuple(Q[i], 6)
        v = to_fixed_tuple(Q_DOT[i], 6)
        u = to_fixed_tuple(U[i], 6)
        c = to_fixed_tuple(C[i], N_COEFFS)
        for _ in range(n):
            x, v = _step(method, _accel, x, v, dt, u, c, None)
        for j in range(6):
            Q[i, j] = x[j]
            Q_DOT[i, j] = v[j]


# -- many plants on SIMD lanes ---------------------------------------------------------
#
# The plants of a block of LANES step together, stage by stage of the integrator: each
# stage is one loop over the plants of straight arithmetic (the model inlined), which
# LLVM turns into SIMD instructions four plants wide; sin and cos stay libm calls, one
# per plant, as on the single plant, so that the floats are the same. The stages are
# those of ``rk4_step`` (and ``semi_implicit_euler_step``), with its helpers, in the
# same order of operations; the tests check plant by plant that the result is the
# single-plant run's, bit for bit. One scratch array S holds a block's rows of LANES
# (a constant), so that LLVM sees that no row overlaps another.

LANES = 128
_RQ, _RV, _RU, _RC = 0, 6, 12, 18             # rows of S: q, q_dot, u, c (N_COEFFS)
_RIN, _ROUT = _RC + N_COEFFS, _RC + N_COEFFS + 12   # a stage's input (v, a) and output (v, a)
_RSV, _RSA = 74, 92                           # the stages' velocities v2..v4, accelerations a1..a4
_ROWS = 116


def _row6(S, row, i):
    k = row * LANES + i
    return (S[k], S[k + LANES], S[k + 2 * LANES], S[k + 3 * LANES], S[k + 4 * LANES], S[k + 5 * LANES])


def _row8(S, row, i):
    return _row6(S, row, i) + (S[(row + 6) * LANES + i], S[(row + 7) * LANES + i])


def _store6(S, row, i, x):
    k = row * LANES + i
    S[k] = x[0]
    S[k + LANES] = x[1]
    S[k + 2 * LANES] = x[2]
    S[k + 3 * LANES] = x[3]
    S[k + 4 * LANES] = x[4]
    S[k + 5 * LANES] = x[5]


def _copy_rows(S, src, dst, rows):
    S[dst * LANES:(dst + rows) * LANES] = S[src * LANES:(src + rows) * LANES]


def _lanes_stage(S, first, h):
    """A stage for every plant of a block: the acceleration at (q + h v, q_dot + h a) for
    (v, a) in the input rows, or at (q, q_dot) for the first; its velocity and acceleration
    to the output rows. Every row a constant: LLVM sees them apart, and vectorizes."""
    for i in range(LANES):
        q = _row6(S, _RQ, i)
        q_dot = _row6(S, _RV, i)
        if not first:
            q = integrators.axpy(q, h, _row6(S, _RIN, i))
            q_dot = integrators.axpy(q_dot, h, _row6(S, _RIN + 6, i))
        c = _row8(S, _RC, i) + _row8(S, _RC + 8, i) + _row8(S, _RC + 16, i) + _row8(S, _RC + 24, i)
        _store6(S, _ROUT, i, q_dot)
        _store6(S, _ROUT + 6, i, equations.accelerations(q, q_dot, _row6(S, _RU, i), c, None, math.sin, math.cos))


def _lanes_rk4_step(S, dt):
    """``rk4_step`` for every plant of a block, stage by stage."""
    h = 0.5 * dt
    # stage k (0..3) starts from the previous one's velocity and acceleration:
    # (q_dot, a1), (v2, a2), (v3, a3) for k = 1, 2, 3, with steps h, h, dt
    for k, step in enumerate((0.0, h, h, dt)):
        if k:
            _copy_rows(S, _RSV + 6 * (k - 2) if k > 1 else _RV, _RIN, 6)
            _copy_rows(S, _RSA + 6 * (k - 1), _RIN + 6, 6)
        _lanes_stage(S, k == 0, step)
        if k:
            _copy_rows(S, _ROUT, _RSV + 6 * (k - 1), 6)      # v2, v3, v4
        _copy_rows(S, _ROUT + 6, _RSA + 6 * k, 6)            # a1..a4
    s = dt / 6.0
    v2, v3, v4 = _RSV, _RSV + 6, _RSV + 12
    a1, a2, a3, a4 = _RSA, _RSA + 6, _RSA + 12, _RSA + 18
    for i in range(LANES):
        q, q_dot = _row6(S, _RQ, i), _row6(S, _RV, i)
        _store6(S, _RQ, i, integrators.rk4_sum(q, s, q_dot, _row6(S, v2, i), _row6(S, v3, i),
                                                _row6(S, v4, i)))
        _store6(S, _RV, i, integrators.rk4_sum(q_dot, s, _row6(S, a1, i), _row6(S, a2, i),
                                                _row6(S, a3, i), _row6(S, a4, i)))


def _lanes_euler_step(S, dt):
    """``semi_implicit_euler_step`` for every plant of a block."""
    _lanes_stage(S, True, 0.0)
    for i in range(LANES):
        q_dot = integrators.axpy(_row6(S, _RV, i), dt, _row6(S, _ROUT + 6, i))
        _store6(S, _RQ, i, integrators.axpy(_row6(S, _RQ, i), dt, q_dot))
        _store6(S, _RV, i, q_dot)


def _lanes_block(method, Q, Q_DOT, U, C, dt, n, b):
    """n steps of block b of LANES plants, in place (the last block filled up with
    copies of the last plant, which are computed and dropped)."""
    N = Q.shape[0]
    S = np.zeros(_ROWS * LANES)
    for i in range(LANES):
        p = min(b * LANES + i, N - 1)
        for j in range(6):
            S[(_RQ + j) * LANES + i] = Q[p, j]
            S[(_RV + j) * LANES + i] = Q_DOT[p, j]
            S[(_RU + j) * LANES + i] = U[p, j]
        for j in range(N_COEFFS):
            S[(_RC + j) * LANES + i] = C[p, j]
    for _ in range(n):
        if method == 0:
            _lanes_rk4_step(S, dt)
        else:
            _lanes_euler_step(S, dt)
    for i in range(min(LANES, N - b * LANES)):
        for j in range(6):
            Q[b * LANES + i, j] = S[(_RQ + j) * LANES + i]
            Q_DOT[b * LANES + i, j] = S[(_RV + j) * LANES + i]


def _batch_advance_lanes(method, Q, Q_DOT, U, C, dt, n):
    """``_batch_advance`` by blocks of LANES plants, the blocks spread over the cores."""
    for b in prange((Q.shape[0] + LANES - 1) // LANES):
        _lanes_block(method, Q, Q_DOT, U, C, dt, n, b)


class Kernels:
    """The compiled entry points, with the conversions their callers need."""

    def __init__(self, jit) -> None:
        opts = {"cache": True, "error_model": "numpy", "nogil": True}
        self._fd = cached(jit(**opts)(_forward_dynamics))
        self._fd_entry: dict[bool, Any] = {}
        self._advance = cached(jit(**opts)(_advance))
        self._batch = cached(jit(parallel=True, **opts)(_batch_advance))
        self._batch_lanes = cached(jit(parallel=True, **opts)(_batch_advance_lanes))

    def forward_dynamics(self, q, q_dot, u, c: np.ndarray, tau_ext=None) -> np.ndarray:
        """``dynamics.forward_dynamics`` (c: ``ContinuumParams.coeff_array``).

        Calls the compiled function's entry point, which takes its arguments as they
        are (sequences of six numbers) without numba's type dispatch: a third of the
        cost of a call of a few hundred nanoseconds of arithmetic. ``overloads[...]
        .entry_point`` is a numba internal (the compiled wrapper of one signature),
        present in numba 0.49-0.68 (0.68 pinned and tested).
        """
        entry = self._fd_entry.get(tau_ext is None) or self._fd_entry_for(tau_ext is None)
        try:
            return np.array(entry(_six(q), _six(q_dot), _six(u), c, None if tau_ext is None else _six(tau_ext)))
        except TypeError:
            raise ValueError("forward_dynamics: q, q_dot, u and tau_ext need six numbers each, got "
                             f"{q!r}, {q_dot!r}, {u!r}, {tau_ext!r}") from None

    def _fd_entry_for(self, plain: bool):
        import numba
        six = (0.0,) * 6
        example = (six, six, six, np.ones(N_COEFFS), None if plain else six)
        self._fd(*example)                      # compiled, or loaded from the cache
        entry = self._fd.overloads[tuple(numba.typeof(a) for a in example)].entry_point
        self._fd_entry[plain] = entry
        return entry

    def advance(self, integrator: str, q: Sequence[float], q_dot: Sequence[float], u: Sequence[float],
                c: np.ndarray, tau_ext: Sequence[float] | None, dt: float, n: int):
        """n steps of one plant: (steps done, q, q_dot, next q, next q_dot), tuples of six floats;
        done < n when the next state left the physical range (finite, s > 0)."""
        return self._advance(INTEGRATOR_NAMES.index(integrator), _six(q), _six(q_dot), _six(u), c,
                             None if tau_ext is None else _six(tau_ext), float(dt), int(n))

    def batch_advance(self, integrator: str, Q: np.ndarray, Q_DOT: np.ndarray, U: np.ndarray,
                      C: np.ndarray, dt: float, n: int) -> None:
        """n steps of N plants in place (all arrays C-contiguous float64, (N, 6) / (N, N_COEFFS))."""
        run = self._batch_lanes if Q.shape[0] >= LANES else self._batch
        run(INTEGRATOR_NAMES.index(integrator), Q, Q_DOT, U, C, float(dt), int(n))


def _six(x) -> tuple:
    """A sequence of numbers as a tuple (an array's as Python floats: numpy scalars are
    slow to make and to convert)."""
    return tuple(x.tolist() if type(x) is np.ndarray else x)


def _sources_digest(sources: Sequence[Path] = ()) -> str:
    h = hashlib.sha256()
    for path in [*SOURCES, *sources]:
        h.update(path.read_bytes())
    return h.hexdigest()


def cached(dispatcher, sources: Sequence[Path] = ()):
    """Give a numba dispatcher the on-disk cache keyed by every source file its code
    comes from (these kernels' and ``sources``), not only its own file's.

    Uses numba internals, on purpose: ``numba.core.caching``'s locators key a cached
    compilation by the stamp of the dispatcher's own file only, so an edit of
    ``equations`` (which the kernels inline) would load a stale kernel. numba has no
    public hook for that key; subclassing its three locators (``get_source_stamp``) and
    setting the dispatcher's ``_cache`` is the narrowest change. Written for and checked
    with numba 0.68 (the pinned version; ``test_compiled`` checks the stamp); the same
    classes exist unchanged since 0.49. Should they change, the kernels still run, from
    a fresh compilation (``RuntimeError`` is caught below; an ImportError is not).
    """
    from numba.core import caching

    digest = _sources_digest(sources)

    def keyed(base):
        class Locator(base):
            def get_source_stamp(self):
                return (super().get_source_stamp(), digest)
        Locator.__name__ = f"Contibot{base.__name__}"
        return Locator

    class Impl(caching.CompileResultCacheImpl):
        _locator_classes: ClassVar[list] = [keyed(c) for c in (caching.UserProvidedCacheLocator,
                                               caching.InTreeCacheLocator,
                                               caching.UserWideCacheLocator)]

    class Cache(caching.FunctionCache):
        _impl_class = Impl

    try:
        dispatcher._cache = Cache(dispatcher.py_func)
    except RuntimeError as exc:          # no writable cache directory: compile each start
        print(f"contibot: compiled kernels not cached ({exc})", file=sys.stderr)
    return dispatcher


def _build() -> Kernels | None:
    global _built, _tried, _active, unavailable, prange, to_fixed_tuple
    with _lock:
        if _tried:
            return _active
        # The parallel kernels' OpenMP threads sleep when their work is done instead of
        # spinning for it: beside other busy processes (the study's pool workers, a ROS
        # graph) spinning threads took the cores from them (a study 5x slower on two cores).
        # Set before numba starts its thread pool; an explicit setting is kept.
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        try:
            import numba
            from numba.extending import overload, register_jitable

            # to_fixed_tuple (array row -> UniTuple) lives in numba.np.unsafe: public in
            # practice (numba's docs point to it) but not in numba's API; 0.50-0.68.
            from numba.np.unsafe.ndarray import to_fixed_tuple as fixed
        except ImportError as exc:
            unavailable = f"numba not importable ({exc}); using the numpy path"
            print(f"contibot: {unavailable}", file=sys.stderr)
            _tried = True
            return None
        prange, to_fixed_tuple = numba.prange, fixed
        # The model inlined at numba's IR level (LLVM does not inline across numba's
        # functions): one straight run of arithmetic, which the lanes run as SIMD.
        # Inlining the integrators' four evaluations as well multiplies the compile
        # time (minutes), for little: they call ``_accel``, compiled once.
        for func in (equations.kernel, equations.kernel_trig, equations.solve, equations.accelerations,
                     equations.times, equations.dot6, equations.actuator_forces,
                     _in_range, _row6, _row8, _store6, _copy_rows):
            register_jitable(inline="always")(func)
        for func in (integrators.rk4_step, integrators.semi_implicit_euler_step, _accel, _step,
                     _lanes_stage, _lanes_rk4_step, _lanes_euler_step, _lanes_block):
            register_jitable(func)
        for func, twin in ((integrators.axpy, _axpy_t),
                           (integrators.rk4_sum, _rk4_sum_t)):
            overload(func, strict=False, inline="always")(lambda *args, _twin=twin: _twin)
        # Inlined code is typed before numba prunes its ``is None`` branches: the twins
        # for None (no external forces, no actuator forces: the bias alone) are chosen by
        # the argument's type instead.
        overload(equations.plus, strict=False, inline="always")(
            lambda x, y: _plus_none if isinstance(y, numba.types.NoneType) else _plus_t)
        overload(equations.plus_forces, strict=False, inline="always")(
            lambda rhs, u, *trig: _no_forces if isinstance(u, numba.types.NoneType) else equations.plus_forces)
        _built = Kernels(numba.njit)
        _tried = True
        _active = _built if _wanted else None
        return _active

"""Compiled twins of the physics: numba compiles the numpy path's own functions.

One implementation of the physics, two ways to run it:

- the model: ``dynamics._kernel``, ``_solve`` and ``_accelerations`` are compiled as
  they are (plain arithmetic on six components: floats, (N,) arrays, or here tuples);
- the integrators: ``integrators.rk4_step`` and ``semi_implicit_euler_step`` as they
  are, with tuple twins of their two component-wise helpers (``_axpy``, ``_rk4_sum``);
- this module adds only control flow: loops over steps (one plant, stopping at the
  first state out of the physical range, as ``Plant`` does) and over plants (in
  parallel on every core, ``prange``).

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

from . import dynamics, integrators
from .dynamics import _accelerations

ENV_DISABLE = "CONTIBOT_NO_NUMBA"
INTEGRATOR_NAMES = ("rk4", "semi_implicit_euler")
# Every source file whose code the kernels are compiled from (the cache key).
SOURCES = [Path(dynamics.__file__), Path(integrators.__file__), Path(__file__)]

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


def _accel(q, qd, u, c, tau_ext):
    return _accelerations(q, qd, u, c, tau_ext, math.sin, math.cos)


def _in_range(q, qd):
    """The physical range ``Plant`` checks: every component finite, s1..s3 > 0."""
    for k in range(6):
        if not (math.isfinite(q[k]) and math.isfinite(qd[k])):
            return False
    return q[0] > 0.0 and q[1] > 0.0 and q[2] > 0.0


def _forward_dynamics(q, qd, u, c, tau_ext):
    return _accel(q, qd, u, c, tau_ext)


def _step(method, x, v, dt, u, c, tau_ext):
    if method == 0:
        return integrators.rk4_step(_accel, x, v, dt, u, c, tau_ext)
    return integrators.semi_implicit_euler_step(_accel, x, v, dt, u, c, tau_ext)


def _advance(method, q, qd, u, c, tau_ext, dt, n):
    """n steps from (q, qd); stops before the first state out of range.

    Returns (steps done, q, qd, the next state: the rejected one when done < n).
    """
    cc = to_fixed_tuple(c, 32)
    x, v = q, qd
    for k in range(n):
        xn, vn = _step(method, x, v, dt, u, cc, tau_ext)
        if not _in_range(xn, vn):
            return k, x, v, xn, vn
        x, v = xn, vn
    return n, x, v, x, v


def _batch_advance(method, Q, QD, U, C, dt, n):
    """n steps of N plants in place: Q, QD (N, 6), U (N, 6) held, C (N, 32)."""
    for i in prange(Q.shape[0]):
        x = to_fixed_tuple(Q[i], 6)
        v = to_fixed_tuple(QD[i], 6)
        u = to_fixed_tuple(U[i], 6)
        c = to_fixed_tuple(C[i], 32)
        for _ in range(n):
            x, v = _step(method, x, v, dt, u, c, None)
        for j in range(6):
            Q[i, j] = x[j]
            QD[i, j] = v[j]


class Kernels:
    """The compiled entry points, with the conversions their callers need."""

    def __init__(self, jit) -> None:
        opts = {"cache": True, "error_model": "numpy", "nogil": True}
        self._fd = _cached(jit(**opts)(_forward_dynamics))
        self._fd_entry: dict[bool, Any] = {}
        self._advance = _cached(jit(**opts)(_advance))
        self._batch = _cached(jit(parallel=True, **opts)(_batch_advance))

    def forward_dynamics(self, q, qd, u, c: np.ndarray, tau_ext=None) -> np.ndarray:
        """``dynamics.forward_dynamics`` (c: ``ContinuumParams._carray``).

        Calls the compiled function's entry point, which takes its arguments as they
        are (sequences of six numbers) without numba's type dispatch: a third of the
        cost of a call of a few hundred nanoseconds of arithmetic.
        """
        entry = self._fd_entry.get(tau_ext is None) or self._fd_entry_for(tau_ext is None)
        try:
            return np.array(entry(_six(q), _six(qd), _six(u), c, None if tau_ext is None else _six(tau_ext)))
        except TypeError:
            raise ValueError("forward_dynamics: q, qd, u and tau_ext need six numbers each, got "
                             f"{q!r}, {qd!r}, {u!r}, {tau_ext!r}") from None

    def _fd_entry_for(self, plain: bool):
        import numba
        six = (0.0,) * 6
        example = (six, six, six, np.ones(32), None if plain else six)
        self._fd(*example)                      # compiled, or loaded from the cache
        entry = self._fd.overloads[tuple(numba.typeof(a) for a in example)].entry_point
        self._fd_entry[plain] = entry
        return entry

    def advance(self, integrator: str, q: Sequence[float], qd: Sequence[float], u: Sequence[float],
                c: np.ndarray, tau_ext: Sequence[float] | None, dt: float, n: int):
        """n steps of one plant: (steps done, q, qd, next q, next qd), tuples of six floats;
        done < n when the next state left the physical range (finite, s > 0)."""
        return self._advance(INTEGRATOR_NAMES.index(integrator), _six(q), _six(qd), _six(u), c,
                             None if tau_ext is None else _six(tau_ext), float(dt), int(n))

    def batch_advance(self, integrator: str, Q: np.ndarray, QD: np.ndarray, U: np.ndarray,
                      C: np.ndarray, dt: float, n: int) -> None:
        """n steps of N plants in place (all arrays C-contiguous float64, (N, 6) / (N, 32))."""
        self._batch(INTEGRATOR_NAMES.index(integrator), Q, QD, U, C, float(dt), int(n))


def _six(x) -> tuple:
    """A sequence of numbers as a tuple (an array's as Python floats: numpy scalars are
    slow to make and to convert)."""
    return tuple(x.tolist() if type(x) is np.ndarray else x)


def _sources_digest() -> str:
    h = hashlib.sha256()
    for path in SOURCES:
        h.update(path.read_bytes())
    return h.hexdigest()


def _cached(dispatcher):
    """Give a dispatcher the cache keyed by every source file (not only its own)."""
    from numba.core import caching

    digest = _sources_digest()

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
        try:
            import numba
            from numba.extending import overload, register_jitable
            from numba.np.unsafe.ndarray import to_fixed_tuple as fixed
        except ImportError as exc:
            unavailable = f"numba not importable ({exc}); using the numpy path"
            print(f"contibot: {unavailable}", file=sys.stderr)
            _tried = True
            return None
        prange, to_fixed_tuple = numba.prange, fixed
        for func in (dynamics._kernel, dynamics._solve, dynamics._accelerations,
                     integrators.rk4_step, integrators.semi_implicit_euler_step,
                     _accel, _in_range, _step):
            register_jitable(func)
        for func, twin in ((dynamics._plus, _plus_t), (integrators._axpy, _axpy_t),
                           (integrators._rk4_sum, _rk4_sum_t)):
            overload(func, strict=False)(lambda *args, _twin=twin: _twin)
        _built = Kernels(numba.njit)
        _tried = True
        _active = _built if _wanted else None
        return _active

"""Compile the model's numba kernels into their on-disk cache, or say why they are off.

``python -m contibot_model.warm --warm`` compiles every kernel for the argument types the
project passes (``scripts/build.sh`` runs it), so that no node pays the compilation at its
first start after a change; without ``--warm`` it only says whether they are available.
"""
from __future__ import annotations

import time

import numpy as np

from . import compiled
from .dynamics import ContinuumParams, rest_state


def warm() -> float:
    """Compile every kernel for the argument types the project passes (or load it from
    the cache); returns the seconds it took. Run by ``scripts/build.sh``, so that no
    node pays the compilation (tens of seconds) at its first start after a change."""
    t0 = time.perf_counter()
    fast = compiled.kernels()
    if fast is None:
        return 0.0
    c = ContinuumParams()
    q = [float(x) for x in rest_state(c)]
    zero = [0.0] * 6
    for ext in (None, zero):
        fast.forward_dynamics(q, zero, zero, c.coeff_array, ext)
        for name in compiled.INTEGRATOR_NAMES:
            fast.advance(name, q, zero, zero, c.coeff_array, ext, 1e-3, 1)
    for n in (1, compiled.LANES):                          # the per-plant and the lanes kernels
        Q, Q_DOT, U = np.tile(q, (n, 1)), np.zeros((n, 6)), np.zeros((n, 6))
        for name in compiled.INTEGRATOR_NAMES:
            fast.batch_advance(name, Q, Q_DOT, U, np.tile(c.coeff_array, (n, 1)), 1e-3, 1)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="Compile the numba kernels into their cache (or say why not).")
    ap.add_argument("--warm", action="store_true", help="compile every kernel now")
    args = ap.parse_args(argv)
    if args.warm:
        seconds = warm()
        off = f"off ({compiled.unavailable or compiled.ENV_DISABLE + ' set'})"
        state = f"ready in {seconds:.1f} s" if compiled.enabled() else off
        print(f"contibot: compiled kernels {state}")
    else:
        print(f"contibot: compiled kernels {'available' if compiled.enabled() else 'off'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

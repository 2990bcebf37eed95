"""The report's figures (matplotlib, Agg): trajectories, errors, forces, chattering.

Every axis says its unit. A run that diverged never sets the scale of the others: the
axes are fitted to the reference and the runs that tracked, and a run that leaves them
is drawn clipped and marked "(diverged, clipped)" in the legend.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from contibot_model.joints import JOINT_NAMES

from .evaluation import FORCE_NAMES

UNITS = ("m", "m", "m", "rad", "rad", "rad")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _limits(curves: list[np.ndarray], pad: float = 0.1) -> tuple[float, float]:
    lo = min(float(np.nanmin(c)) for c in curves)
    hi = max(float(np.nanmax(c)) for c in curves)
    span = hi - lo if hi > lo else max(abs(hi), 1e-9)
    return lo - pad * span, hi + pad * span


def _label(name: str, clipped: bool) -> str:
    return f"{name} (diverged, clipped)" if clipped else name


def _save(plt, fig, path: Path, title: str) -> None:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def coordinate_axis(j: int) -> tuple[str, str]:
    """Title and y label of the panel of coordinate j (its name and unit)."""
    return JOINT_NAMES[j], f"{JOINT_NAMES[j]} [{UNITS[j]}]"


def joint_figure(path: Path, title: str, draw: Callable[[int, object], tuple[str, str]]) -> None:
    """One panel per coordinate (3 x 2, column by column, time axis shared), saved to path.

    draw(j, ax) plots panel j and returns its (title, y label); the grid, the time label of
    the bottom row and the legend (of the first panel) are added here.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for j, ax in enumerate(axes.T.flat):
        name, ylabel = draw(j, ax)
        ax.set_title(name)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    _save(plt, fig, path, title)


def trajectories(runs: list[dict], path: Path, title: str, zoom: tuple[float, float] | None = None) -> None:
    """Six coordinates against the reference (the paper's Figs. 6 and 7), optionally zoomed.

    runs: dicts with label, t, q, ref, diverged.
    """
    def draw(j: int, ax) -> tuple[str, str]:
        base = runs[0]
        sel = np.ones_like(base["t"], bool) if zoom is None else (base["t"] >= zoom[0]) & (base["t"] <= zoom[1])
        ax.plot(base["t"][sel], base["ref"][sel, j], "k--", lw=1.2, label="reference")
        good = [r["q"][(r["t"] >= base["t"][sel][0]) & (r["t"] <= base["t"][sel][-1]), j]
                for r in runs if not r["diverged"]] + [base["ref"][sel, j]]
        lo, hi = _limits(good)
        for r in runs:
            m = (r["t"] >= base["t"][sel][0]) & (r["t"] <= base["t"][sel][-1])
            y = r["q"][m, j]
            clipped = bool(np.any((y < lo) | (y > hi)))
            ax.plot(r["t"][m], np.clip(y, lo, hi), lw=1, label=_label(r["label"], clipped))
        ax.set_ylim(lo, hi)
        return coordinate_axis(j)

    joint_figure(path, title, draw)


def signals(runs: list[dict], path: Path, title: str, kind: str) -> None:
    """Errors relative to the amplitude (kind 'errors', in %) or actuator forces ('forces', N)."""
    def draw(j: int, ax) -> tuple[str, str]:
        ys = []
        for r in runs:
            if kind == "errors":
                ys.append(100.0 * (r["ref"][:, j] - r["q"][:, j]) / r["amplitude"][j])
            else:
                ys.append(r["u"][:, j])
        good = [y for y, r in zip(ys, runs) if not r["diverged"]] or ys
        lo, hi = _limits(good, 0.05)
        for y, r in zip(ys, runs):
            clipped = bool(np.any((y < lo) | (y > hi)))
            ax.plot(r["t"], np.clip(y, lo, hi), lw=0.7, label=_label(r["label"], clipped))
        ax.set_ylim(lo, hi)
        if kind == "errors":
            return f"error of {JOINT_NAMES[j]}", "e / |A| [%]"
        return FORCE_NAMES[j], f"{FORCE_NAMES[j]} [N]"

    joint_figure(path, title, draw)


def chattering(runs: list[dict], path: Path, title: str, window: tuple[float, float],
               cutoff: float) -> None:
    """SMC against PD+FSMC: a short stretch of the module-3 forces and their spectra."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6))
    for i, name in enumerate(("F13", "F23")):
        col = FORCE_NAMES.index(name)
        ax, sp = axes[0, i], axes[1, i]
        for r in runs:
            m = (r["t"] >= window[0]) & (r["t"] <= window[1])
            ax.plot(r["t"][m], r["u"][m, col], lw=0.8, label=r["label"])
            w = r["t"] >= r["window"][0]
            u = r["u"][w, col]
            dt = float(np.median(np.diff(r["t"][w])))
            f = np.fft.rfftfreq(len(u), dt)
            amp = 2.0 * np.abs(np.fft.rfft(u - u.mean())) / len(u)
            sp.semilogy(f[1:], np.maximum(amp[1:], 1e-9), lw=0.7, label=r["label"])
        ax.set_title(f"{name}, {window[0]:g} to {window[1]:g} s")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name} [N]")
        sp.axvline(cutoff, color="k", lw=0.8, ls=":")
        sp.set_title(f"{name}: amplitude spectrum over the analysed window (cut-off {cutoff:g} Hz)")
        sp.set_xlabel("frequency [Hz]")
        sp.set_ylabel("amplitude [N]")
        for a in (ax, sp):
            a.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    _save(plt, fig, path, title)


def curves(panels: list[dict], path: Path, title: str) -> None:
    """Line plots of a metric against a parameter: panels of {title, xlabel, ylabel,
    lines: {label: (x, y, lo, hi)}, marks: {label: [(x, text)]}} (lo/hi: min/max over seeds)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for label, (x, y, lo, hi) in panel["lines"].items():
            line, = ax.plot(x, y, marker="o", ms=3, label=label)
            if lo is not None:
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2)
        for label, marks in panel.get("marks", {}).items():
            for x, text in marks:
                ax.annotate(text, (x, ax.get_ylim()[1]), fontsize=7, ha="center", va="top", color="r")
        if panel.get("log"):
            ax.set_yscale("log")
        ax.set_title(panel["title"], fontsize=9)
        ax.set_xlabel(panel["xlabel"])
        ax.set_ylabel(panel["ylabel"])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(plt, fig, path, title)

"""Offline comparison of recorded runs: metrics.json, report.md and figures.

    python -m contibot_analysis.compare --out results/ BAG [BAG ...]

Each bag is one run; the controller comes from its /controller_switch record (last one
in charge), the disturbance level from the bag folder's ``run.yaml`` (written by
scripts/run.sh) or 0. Errors are one line on stderr and exit code 1.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from contibot_bag.bag import BagError, bag_file, one_line, read_messages
from contibot_sim.dynamics import JOINT_NAMES
from .metrics import joint_metrics

PAPER = {("pd", False): 7.8, ("pd_fsmc", False): 0.0, ("pd", True): 22.0, ("pd_fsmc", True): 1.3}
FORCE_ORDER = ("F11", "F21", "F12", "F22", "F13", "F23")


def read_yaml(path: Path, what: str):
    """A YAML file given to the comparison (run.yaml, --params); BagError when unreadable."""
    try:
        return yaml.safe_load(Path(path).read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise BagError(f"{path}: {what} is not a text file") from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise BagError(f"{path}: {what} is not valid YAML ({one_line(exc)})") from None


def run_info(path: Path) -> tuple[str | None, float]:
    """(controller, disturbance) from the bag's run.yaml (written by scripts/run.sh), if any."""
    meta_file = Path(path) / "run.yaml" if Path(path).is_dir() else Path(path).parent / "run.yaml"
    if not meta_file.exists():
        return None, 0.0
    meta = read_yaml(meta_file, "run.yaml") or {}
    if not isinstance(meta, dict):
        raise BagError(f"{meta_file}: expected a mapping (controller:, disturbance:), got {type(meta).__name__}")
    controller = meta.get("controller")
    if controller is not None and not isinstance(controller, str):
        raise BagError(f"{meta_file}: controller must be a name, got {controller!r}")
    try:
        disturbance = float(meta.get("disturbance", 0.0))
    except (TypeError, ValueError):
        raise BagError(f"{meta_file}: disturbance must be a number, got {meta.get('disturbance')!r}") from None
    if not np.isfinite(disturbance) or disturbance < 0:
        raise BagError(f"{meta_file}: disturbance must be finite and >= 0, got {disturbance}")
    return controller or None, disturbance


def load_run(path: Path) -> dict:
    bag_file(path)   # a clear error for a missing or empty bag
    controller, disturbance = run_info(path)
    names = None
    states, refs, forces, switches = [], {}, {}, []
    for topic, _, msg in read_messages(path):
        try:
            if topic.endswith("joint_states") and not topic.endswith("_controller/joint_states"):
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                states.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                               [float(x) for x in msg.position]))
                names = list(msg.name)
            elif topic.endswith("/reference"):
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                refs[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = [float(x) for x in msg.position]
            elif topic.endswith("/actuator_forces") and "_controller/" not in topic:
                forces[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = \
                    [float(x) for x in (msg.f1[0], msg.f2[0], msg.f1[1], msg.f2[1], msg.f1[2], msg.f2[2])]
            elif topic.endswith("/controller_switch"):
                switches.append(str(msg.active))
        except (AttributeError, TypeError, ValueError, IndexError) as exc:
            # a topic of the expected name with another type, or of the wrong size
            raise BagError(f"{path}: {topic}: not the message the comparison reads ({one_line(exc)})") from None
    missing = [n for n, x in (("joint_states", states), ("reference", refs),
                              ("actuator_forces", forces)) if not x]
    if missing:
        raise BagError(f"{path}: bag has no {', '.join(missing)} messages (needed for the comparison)")
    if names != list(JOINT_NAMES):
        raise BagError(f"{path}: joint_states names {names}, expected {list(JOINT_NAMES)}")
    rows = []
    seen = set()
    for t, q in states:
        key = (int(t), int(round((t - int(t)) * 1e9)))
        # A lockstep plant sends a state nobody answered again, with the same stamp: the
        # bag then holds it twice; it is one sample.
        if key in refs and key in forces and key not in seen:
            seen.add(key)
            rows.append((t, q, refs[key], forces[key]))
    if len(rows) < 10:
        raise BagError(f"{path}: fewer than 10 joint states with their reference and forces")
    rows.sort(key=lambda r: r[0])
    return {"path": str(path), "controller": controller or (switches[-1] if switches else "unknown"),
            "disturbance": disturbance,
            "t": np.array([r[0] for r in rows]), "q": np.array([r[1] for r in rows]),
            "ref": np.array([r[2] for r in rows]), "u": np.array([r[3] for r in rows])}


def metrics_rows(run: dict, period: float, amplitude: np.ndarray, center: np.ndarray) -> list[dict]:
    start = run["t"][0] + period
    rows = []
    for j, name in enumerate(JOINT_NAMES):
        m = joint_metrics(run["t"], run["q"][:, j], run["ref"][:, j], run["u"][:, j],
                          center[j], amplitude[j], period, start)
        # chattering and effort are of the forces of the joint's own module (both actuators)
        mod = j % 3
        u_mod = run["u"][:, 2 * mod:2 * mod + 2]
        m["effort"] = float(np.sqrt(np.mean(u_mod ** 2)))
        m["chattering"] = float(np.sum(np.abs(np.diff(u_mod, axis=0))) / max(np.ptp(run["t"]), 1e-9))
        rows.append({"controller": run["controller"], "disturbance": run["disturbance"],
                     "joint": name, **m})
    return rows


def figures(runs: list[dict], out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []
    for disturbed, label in ((False, "fig6_no_disturbance"), (True, "fig7_disturbance")):
        chosen = [r for r in runs if (r["disturbance"] > 0) == disturbed]
        if not chosen:
            continue
        fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
        for j, ax in enumerate(axes.T.flat):
            ax.plot(chosen[0]["t"], chosen[0]["ref"][:, j], "k--", lw=1.2, label="reference")
            for r in chosen:
                ax.plot(r["t"], r["q"][:, j], lw=1, label=r["controller"])
            ax.set_title(JOINT_NAMES[j])
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"Trajectories, {'with' if disturbed else 'without'} disturbance")
        fig.tight_layout()
        fig.savefig(out / f"{label}.png", dpi=90)
        plt.close(fig)
        made.append(f"{label}.png")
        for kind in ("errors", "forces"):
            fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
            for j, ax in enumerate(axes.T.flat):
                for r in chosen:
                    y = r["ref"][:, j] - r["q"][:, j] if kind == "errors" else r["u"][:, j]
                    ax.plot(r["t"], y, lw=0.8, label=r["controller"])
                ax.set_title(JOINT_NAMES[j] if kind == "errors" else FORCE_ORDER[j])
            axes[0, 0].legend(fontsize=7)
            fig.suptitle(f"{kind.capitalize()}, {'with' if disturbed else 'without'} disturbance")
            fig.tight_layout()
            name = f"{kind}_{'disturbance' if disturbed else 'no_disturbance'}.png"
            fig.savefig(out / name, dpi=90)
            plt.close(fig)
            made.append(name)
    return made


def _lag_and_reach(run: dict, j: int, center: float, amplitude: float, start: float) -> tuple[float, float]:
    """Delay [s] of q behind the reference (cross-correlation) and peak reach (fraction)."""
    m = run["t"] >= start
    q, r = run["q"][m, j] - center, run["ref"][m, j] - center
    dt = float(np.median(np.diff(run["t"][m]))) if m.sum() > 2 else 0.0
    corr = np.correlate(q - q.mean(), r - r.mean(), mode="full")
    lag = (np.argmax(corr) - (len(r) - 1)) * dt
    return lag, float(np.max(np.abs(q)) / abs(amplitude)) if amplitude else 1.0


def switch_figure(path: Path, out: Path) -> tuple[str, list[str]]:
    """Trajectories of a run with runtime switches, the switches marked. (file, notes)"""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    states, refs, switches = [], {}, []
    bag_file(path)
    for topic, _, msg in read_messages(path):
        try:
            if topic.endswith("joint_states"):
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                states.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                               [float(x) for x in msg.position]))
            elif topic.endswith("/reference"):
                if len(msg.position) != len(JOINT_NAMES):
                    raise ValueError(f"{len(msg.position)} positions")
                refs[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = [float(x) for x in msg.position]
            elif topic.endswith("/controller_switch") and msg.previous:
                switches.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, msg))
        except (AttributeError, TypeError, ValueError, IndexError) as exc:
            raise BagError(f"{path}: {topic}: not the message the comparison reads ({one_line(exc)})") from None
    if not states or not refs or not switches:
        raise BagError(f"{path}: no joint_states, reference or controller switch in this bag")
    t = np.array([s[0] for s in states])
    q = np.array([s[1] for s in states])
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    ref_t = sorted(refs)
    rt = np.array([a + b * 1e-9 for a, b in ref_t])
    rq = np.array([refs[k] for k in ref_t])
    for j, ax in enumerate(axes.T.flat):
        ax.plot(rt, rq[:, j], "k--", lw=1.0, label="reference")
        ax.plot(t, q[:, j], lw=1.0, label="robot")
        for ts, msg in switches:
            ax.axvline(ts, color="r", lw=0.8)
        ax.set_title(JOINT_NAMES[j])
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Runtime switch: " + ", ".join(f"{m.previous} -> {m.active} at {ts:.2f} s" for ts, m in switches))
    fig.tight_layout()
    fig.savefig(out / "switch_demo.png", dpi=90)
    plt.close(fig)
    notes = [f"- {m.previous} -> {m.active} ({m.reason}) at t = {ts:.3f} s: the two outputs were "
             f"{m.force_gap:.3f} N apart; over the {m.blend_time:g} s blend the relayed forces moved by at "
             f"most {m.force_jump:.3f} N per period." for ts, m in switches]
    return "switch_demo.png", notes


def findings(rows: list[dict], runs: list[dict], amplitude: np.ndarray, center: np.ndarray,
             period: float) -> list[str]:
    """What the numbers say against the paper's claims, computed from the runs."""
    from contibot_sim.dynamics import ContinuumParams
    p = ContinuumParams()
    out = []
    for d in sorted({r["disturbance"] for r in rows}):
        rel = {}
        for c in sorted({r["controller"] for r in rows if r["disturbance"] == d}):
            sel = [r for r in rows if r["controller"] == c and r["disturbance"] == d]
            rel[c] = float(np.mean([r["rms_error"] / abs(amplitude[JOINT_NAMES.index(r["joint"])]) for r in sel]))
        order = sorted(rel, key=rel.get)
        out.append(f"- Disturbance {d:g}: ranking by RMS error relative to the amplitude (mean over the "
                   f"joints): " + ", ".join(f"{c} {100 * rel[c]:.2f} %" for c in order) + ".")
        if "pd" in rel and "pd_fsmc" in rel:
            holds = rel["pd_fsmc"] < rel["pd"]
            out.append(f"  The paper's claim that PD+FSMC tracks better than PD "
                       f"{'holds' if holds else 'does not hold'} here "
                       f"({rel['pd_fsmc'] / rel['pd']:.2f} of PD's error).")
        for c, paper_key in (("pd", "pd"), ("pd_fsmc", "pd_fsmc")):
            paper = PAPER.get((paper_key, d > 0))
            run = next((x for x in runs if x["controller"] == c and x["disturbance"] == d), None)
            sel = [r for r in rows if r["controller"] == c and r["disturbance"] == d]
            if paper is None or run is None or not sel:
                continue
            ours = float(np.mean([r["overshoot_pct"] for r in sel]))
            lags, reach = zip(*(_lag_and_reach(run, j, center[j], amplitude[j], run["t"][0] + period)
                                for j in range(6)))
            if ours < paper:
                out.append(f"  {c}: overshoot {ours:.2f} % against the paper's {paper:g} %. Its peaks "
                           f"reach {100 * np.mean(reach):.0f} % of the amplitude (mean over the joints; lag "
                           f"{1e3 * np.mean(lags):.0f} ms): a tracker that stays inside the reference's "
                           f"extremes has little or no overshoot by the definition below. The paper prints no gains, so its figure cannot be matched without "
                           f"tuning for it, which this report does not do.")
            elif ours > paper:
                out.append(f"  {c}: overshoot {ours:.2f} % against the paper's {paper:g} % (peaks reach "
                           f"{100 * np.mean(reach):.0f} % of the amplitude, lag {1e3 * np.mean(lags):.0f} ms).")
        smc = next((x for x in runs if x["controller"] == "smc" and x["disturbance"] == d), None)
        if smc is not None and "smc" in rel and rel["smc"] > 0.5 and d > 0:
            early = smc["t"] < smc["t"][0] + 0.5
            u3 = smc["u"][early][:, 4:6]
            accel = 0.5 * p.l * d * float(np.sqrt(np.mean(np.sum(u3 ** 2, axis=1)))) / p.I[2]
            out.append(f"  smc loses its sliding surface under this disturbance: the relative noise on the "
                       f"module-3 forces puts about {accel:.0f} rad/s^2 (rms) on theta3 (torque (l/2) x "
                       f"noise on I3 = {p.I[2]:.2e} kg m^2), far beyond the reaching gain k (an acceleration, "
                       f"20 rad/s^2 by default), so S S' < -eta |S| fails; its equivalent control cancels "
                       f"the springs and dampers that would otherwise hold theta3, so nothing stops the "
                       f"divergence. PD and PD+FSMC keep their own stiffness and damping.")
    return out


def report(rows: list[dict], figs: list[str], params: dict, notes: list[str] | None = None) -> str:
    lines = ["# contibot: controller comparison", "",
             "Generated by `scripts/compare.sh` from recorded MCAP bags; nothing here is typed in.", ""]
    lines += ["## Paper vs contibot: overshoot (%), mean over the six coordinates", "",
              "| controller | disturbance | paper | contibot (mean) | contibot (worst joint) | RMS error (mean) | chattering (mean, N/s) |",
              "|---|---|---|---|---|---|---|"]
    keys = sorted({(r["controller"], r["disturbance"]) for r in rows}, key=lambda k: (k[1], k[0]))
    for c, d in keys:
        sel = [r for r in rows if r["controller"] == c and r["disturbance"] == d]
        paper = PAPER.get((c, d > 0))
        lines.append(f"| {c} | {d:g} | {'' if paper is None else f'{paper:g}'} | "
                     f"{np.mean([r['overshoot_pct'] for r in sel]):.2f} | "
                     f"{np.max([r['overshoot_pct'] for r in sel]):.2f} | "
                     f"{np.mean([r['rms_error'] for r in sel]):.4g} | "
                     f"{np.mean([r['chattering'] for r in sel]):.4g} |")
    if notes:
        lines += ["", "## Findings (computed from the runs above)", "", *notes]
    lines += ["", "## Every metric, per controller and coordinate", "",
              "| controller | dist. | joint | overshoot % | RMS | max abs | IAE | settling s | effort N | chattering N/s |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['disturbance']:g} | {r['joint']} | {r['overshoot_pct']:.2f} | "
                     f"{r['rms_error']:.4g} | {r['max_abs_error']:.4g} | {r['iae']:.4g} | "
                     f"{r['settling_time']:.3g} | {r['effort']:.4g} | {r['chattering']:.4g} |")
    lines += ["", "## Definitions", "", *[ln.strip() for ln in (
        __import__("contibot_analysis.metrics", fromlist=["x"]).__doc__ or "").splitlines()], ""]
    lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figs]
    if params:
        lines += ["", "## Parameters used", "", "```yaml", yaml.safe_dump(params, sort_keys=False).rstrip(), "```"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Compare controllers from recorded bags.")
    parser.add_argument("bags", nargs="+", help="bag folders or .mcap files")
    parser.add_argument("--out", default="results", help="output folder (default results/)")
    parser.add_argument("--period", type=float, default=2.0, help="reference period [s] (default 2)")
    parser.add_argument("--params", help="YAML of the parameters used, copied into the report")
    parser.add_argument("--switch-demo", help="bag of a run with runtime controller switches, plotted apart")
    args = parser.parse_args(argv)
    try:
        if not (args.period > 0):
            raise BagError(f"--period must be > 0, got {args.period}")
        runs = [load_run(Path(b)) for b in args.bags]
        from contibot_control.reference import DEFAULT_AMPLITUDE
        from contibot_sim.dynamics import ContinuumParams, rest_state
        amplitude, center = np.array(DEFAULT_AMPLITUDE), rest_state(ContinuumParams())
        rows = [row for run in runs for row in metrics_rows(run, args.period, amplitude, center)]
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(rows, indent=1))
        figs = figures(runs, out)
        params = read_yaml(Path(args.params), "--params") if args.params else {}
        notes = findings(rows, runs, amplitude, center, args.period)
        if args.switch_demo:
            fig, switch_notes = switch_figure(Path(args.switch_demo), out)
            figs.append(fig)
            notes += ["", "Runtime switching (switched through the SetParameters service while the arm "
                      "moved; figure `switch_demo.png`):", *switch_notes]
        (out / "report.md").write_text(report(rows, figs, params, notes))
    except (BagError, OSError) as exc:
        print(f"compare: {one_line(exc)}", file=sys.stderr)
        return 1
    print(f"compare: {len(runs)} runs -> {out}/report.md, metrics.json, {len(figs)} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())

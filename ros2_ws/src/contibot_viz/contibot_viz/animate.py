"""The arm's motion from recorded bags, side by side, as a GIF or an MP4.

    python -m contibot_viz.animate BAG [BAG ...] --out FILE.gif|FILE.mp4
        [--rate R] [--fps N] [--start S] [--end E] [--namespace NS] [--dpi D] [--stats]

One panel per bag, in the order given, all on the same sim-time axis and the same scale:
the arm (backbone, module ends, actuators 1 red and 2 blue, discs; ``geometry.arm_shape``
seen from the side, the x-z plane) with its reference pose as a translucent green ghost,
the sim time, and the controller in charge at that time. A panel is titled by the bag's
controller(s), read from the bag: the controller manager's ``controller_switch`` records
(or its ``active_controller`` strings), e.g. ``pd -> smc`` for a run with a switch.

Time: frame k shows sim time ``start + k rate / fps``; ``rate`` 1 is real speed, 0.5 slow
motion. Each panel shows its newest joint state and reference at or before that time.
Frames are drawn with matplotlib (Agg): the axes once, the moving artists per frame
(blitting). GIFs are written by Pillow (no encoder needed; one palette for all frames; GIF
delays are whole hundredths of a second, so ``fps`` must divide 100), MP4s (H.264) by
piping raw frames to the ffmpeg binary of the imageio-ffmpeg wheel.

Errors (a missing, empty or damaged bag, a bag without usable joint states, a bad output
path or extension, an empty time window) are one line on stderr and exit code 1; bad
arguments (argparse: a missing ``--out``, a rate or fps that is not a positive number)
exit with code 2 and argparse's usage line. ``render_animation`` is the same as a function.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contibot_bag.bag import BagError, one_line
from contibot_model.dynamics import ContinuumParams

from .geometry import arm_shape, side_view
from .motion import Motion, load_motion

FORMATS = (".gif", ".mp4")
MAX_FRAMES = 20000
GIF_PIXELS = 500 * 10**6     # a GIF's frames stay in memory (1 byte per pixel) until it is written
PANEL_INCHES = (3.6, 4.8)
COLORS = {"backbone": "#26263a", "ends": "#ff8c00", "actuator1": "#d92626", "actuator2": "#2659d9",
          "discs": "#666666", "ghost": "#1abf4d"}


class AnimationError(Exception):
    """Input that cannot be animated (one line: what is wrong and what is allowed)."""


def check_output(out: Path | str) -> Path:
    """The output path, checked before any work is done. Raises AnimationError."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise AnimationError(f"--out {out}: the extension must be .gif or .mp4, got {out.suffix or 'none'!r}")
    if out.is_dir():
        raise AnimationError(f"--out {out}: is a folder; give a file name ending in .gif or .mp4")
    parent = out.parent
    if not parent.is_dir():
        raise AnimationError(f"--out {out}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise AnimationError(f"--out {out}: folder {parent} is not writable")
    return out


@dataclass
class RenderStats:
    frames: int
    size: tuple[int, int]          # (width, height) [px]
    robot_seconds: float           # sim time covered
    read_seconds: float            # wall time reading the bags
    render_seconds: float          # wall time drawing and encoding

    def line(self, out: Path) -> str:
        per = self.render_seconds / self.robot_seconds if self.robot_seconds > 0 else float("nan")
        return (f"animate: {out}: {self.frames} frames of {self.size[0]}x{self.size[1]} px, "
                f"{self.robot_seconds:.3f} s of robot time rendered in {self.render_seconds:.2f} s "
                f"({per:.3f} s per second of robot time; bags read in {self.read_seconds:.2f} s)")


def _strokes(points: np.ndarray) -> np.ndarray:
    """(F, S, P, 3) base-frame polylines -> (F, S (P + 1), 2) side view, NaN between strokes."""
    view = side_view(points)
    gap = np.full(view.shape[:-2] + (1, 2), np.nan)
    return np.concatenate([view, gap], axis=-2).reshape(view.shape[0], -1, 2)


class _Panel:
    """One bag's artists; ``show(k)`` moves them to frame k (every frame's points computed at once).

    Only what changes is animated: the poses, and the panel's label when the controller
    changes within the window (or the bag starts later than the window)."""

    def __init__(self, ax, motion: Motion, times: np.ndarray, l: float) -> None:
        self.ax = ax
        idx = np.searchsorted(motion.t, times, side="right") - 1
        s = arm_shape(motion.q[np.clip(idx, 0, None)], l)
        self.extent = [side_view(s.actuators).reshape(-1, 2)]
        hide = idx < 0
        self.poses = {"backbone": side_view(s.backbone), "ends": side_view(s.module_ends),
                      "actuator1": _strokes(s.actuators[:, :, 0]), "actuator2": _strokes(s.actuators[:, :, 1]),
                      "discs": _strokes(s.discs)}
        if len(motion.ref_t):
            ref_idx = np.searchsorted(motion.ref_t, times, side="right") - 1
            r = arm_shape(motion.q_ref[np.clip(ref_idx, 0, None)], l)
            self.extent.append(side_view(r.actuators).reshape(-1, 2))
            self.poses["ref_backbone"], self.poses["ref_ends"] = side_view(r.backbone), side_view(r.module_ends)
            for key in ("ref_backbone", "ref_ends"):
                self.poses[key][ref_idx < 0] = np.nan
        for key in ("backbone", "ends", "actuator1", "actuator2", "discs"):
            self.poses[key][hide] = np.nan
        ghost = {"color": COLORS["ghost"], "alpha": 0.35}
        style = {"ref_backbone": {"lw": 6, "solid_capstyle": "round", **ghost},
                 "ref_ends": {"marker": "o", "ls": "", "ms": 7, **ghost},
                 "actuator1": {"lw": 1.4, "color": COLORS["actuator1"]},
                 "actuator2": {"lw": 1.4, "color": COLORS["actuator2"]},
                 "discs": {"lw": 2.0, "color": COLORS["discs"]},
                 "backbone": {"lw": 3.0, "color": COLORS["backbone"]},
                 "ends": {"marker": "o", "ls": "", "ms": 6, "color": COLORS["ends"], "mec": "k", "mew": 0.5}}
        self.lines = {key: ax.plot([], [], **kw)[0] for key, kw in style.items() if key in self.poses}
        names = [motion.controller_at(float(t)) for t in times]
        self.labels = ["not started" if h else (f"active: {n}" if n else "") for h, n in zip(hide, names)]
        self.label = ax.text(0.03, 0.97, self.labels[0], transform=ax.transAxes, fontsize=9, va="top")
        ax.set_title(f"{motion.title}\n{motion.label}", fontsize=9)
        self.artists = list(self.lines.values())
        if len(set(self.labels)) > 1:
            self.artists.append(self.label)

    def show(self, k: int) -> None:
        for key, line in self.lines.items():
            line.set_data(*self.poses[key][k].T)
        self.label.set_text(self.labels[k])


class _Mp4:
    """Raw RGB frames piped to imageio-ffmpeg's ffmpeg (H.264, yuv420p)."""

    def __init__(self, path: Path, size: tuple[int, int], fps: int) -> None:
        import imageio_ffmpeg
        w, h = size
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - ffmpeg writes to it until finish() closes it
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", str(fps), "-i", "-",
               "-an", "-vcodec", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
               "-f", "mp4", str(path)]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log)

    def abort(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._log.close()

    def add(self, rgb: np.ndarray) -> None:
        try:
            self._proc.stdin.write(rgb.tobytes())
        except BrokenPipeError:
            self.finish()

    def finish(self) -> None:
        if not self._proc.stdin.closed:
            try:
                self._proc.stdin.close()
            except BrokenPipeError:
                pass
        code = self._proc.wait()
        self._log.seek(0)
        text = one_line(self._log.read().decode(errors="replace"))
        self._log.close()
        if code != 0:
            raise AnimationError(f"ffmpeg failed (exit {code}): {text or 'no message'}")


class _Gif:
    """Frames in one palette (no colour flicker between frames), written by Pillow at the end.

    matplotlib's PillowWriter would redraw the whole figure for every frame (savefig); the
    frames here are blitted, so they are handed to Pillow, which PillowWriter also uses."""

    def __init__(self, path: Path, fps: int, palette_from: np.ndarray) -> None:
        from PIL import Image
        self._image = Image
        self._path, self._fps = path, fps
        self._palette = Image.fromarray(palette_from).quantize(255, dither=Image.Dither.NONE)
        self._frames: list = []

    def abort(self) -> None:
        self._frames.clear()

    def add(self, rgb: np.ndarray) -> None:
        im = self._image.fromarray(rgb)
        self._frames.append(im.quantize(palette=self._palette, dither=self._image.Dither.NONE))

    def finish(self) -> None:
        self._frames[0].save(self._path, format="GIF", save_all=True, append_images=self._frames[1:],
                             duration=1000 // self._fps, loop=0)


def _limits(panels: list[_Panel]) -> tuple[tuple[float, float], tuple[float, float]]:
    """One scale for every panel: the extent of every pose and ghost, plus a margin."""
    allp = np.concatenate([e for p in panels for e in p.extent] + [np.zeros((1, 2))])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05) * 1.1
    # keep the panel's aspect (width : height = PANEL_INCHES) with equal axis scales
    aspect = PANEL_INCHES[1] / PANEL_INCHES[0]
    hx, hz = (half, half * aspect) if aspect >= 1 else (half / aspect, half)
    return (centre[0] - hx, centre[0] + hx), (centre[1] - hz, centre[1] + hz)


def _blitter(fig, panels: list[_Panel], clock, times: np.ndarray):
    """frame(k) -> (H, W, 3) uint8: the static figure drawn once, only the moving artists per frame."""
    for a in [clock] + [a for p in panels for a in p.artists]:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def frame(k: int) -> np.ndarray:
        fig.canvas.restore_region(background)
        for p in panels:
            p.show(k)
            for a in p.artists:
                p.ax.draw_artist(a)
        clock.set_text(f"sim time {times[k]:7.3f} s")
        fig.draw_artist(clock)
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return frame


def render_animation(bags: Sequence[Path | str], out: Path | str, rate: float = 1.0, fps: int = 20,
                     start: float | None = None, end: float | None = None, namespace: str | None = None,
                     dpi: float = 80.0, l: float = ContinuumParams().l) -> RenderStats:
    """Animate the bags side by side into ``out`` (.gif or .mp4); see the module docstring.

    Parameters
    ----------
    bags : bag folders or .mcap files, one panel each, in this order
    out : output file, .gif or .mp4 (its folder must exist); written whole or not at all
    rate : sim seconds per second of video (> 0; 1 is real speed)
    fps : frames per second of the video (1..60; for a GIF it must divide 100)
    start, end : sim-time window [s] (default: from the earliest to the latest joint state)
    namespace : the namespace of the joint_states topic, where a bag holds several
    dpi : pixels per inch (a panel is 3.6 x 4.8 inches)
    l : actuator spacing drawn [m]

    Raises
    ------
    BagError, AnimationError, OSError
        With a one-line message.
    """
    out = check_output(out)
    if not bags:
        raise AnimationError("give at least one bag")
    if not (math.isfinite(rate) and rate > 0):
        raise AnimationError(f"rate must be a finite number > 0, got {rate}")
    if int(fps) != fps or not 1 <= fps <= 60:
        raise AnimationError(f"fps must be an integer from 1 to 60, got {fps}")
    gif = out.suffix.lower() == ".gif"
    if gif and 100 % fps:
        raise AnimationError(f"fps for a GIF must divide 100 (GIF delays are whole hundredths of a second): "
                             f"1, 2, 4, 5, 10, 20, 25 or 50; got {fps}")
    if not (math.isfinite(dpi) and 20 <= dpi <= 400):
        raise AnimationError(f"dpi must be from 20 to 400, got {dpi}")
    t0 = time.perf_counter()
    motions = [load_motion(Path(b), namespace) for b in bags]
    read_seconds = time.perf_counter() - t0
    lo = min(float(m.t[0]) for m in motions) if start is None else float(start)
    hi = max(float(m.t[-1]) for m in motions) if end is None else float(end)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise AnimationError(f"empty time window: start {lo} s, end {hi} s (start must be before end)")
    if lo > max(float(m.t[-1]) for m in motions) or hi < min(float(m.t[0]) for m in motions):
        raise AnimationError(f"no joint state between {lo} s and {hi} s in these bags")
    n = math.floor((hi - lo) * fps / rate + 1e-9) + 1
    if n > MAX_FRAMES:
        raise AnimationError(f"{n} frames is more than {MAX_FRAMES}: raise --rate, lower --fps or shorten the window")
    times = lo + np.arange(n) * rate / fps

    # A Figure on its own Agg canvas: no pyplot state, whatever backend the caller uses.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    t1 = time.perf_counter()
    fig = Figure(figsize=(PANEL_INCHES[0] * len(motions), PANEL_INCHES[1]), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(motions), squeeze=False)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    sink: _Gif | _Mp4 | None = None
    try:
        panels = [_Panel(ax, m, times, l) for ax, m in zip(axes[0], motions)]
        xlim, zlim = _limits(panels)
        for ax in axes[0]:
            ax.set_xlim(*xlim)
            ax.set_ylim(*zlim)
            ax.set_aspect("equal")
            ax.axhline(0.0, color="k", lw=3)            # the base the arm hangs from
            ax.set_xlabel("x [m]", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0][0].set_ylabel("z [m]", fontsize=8)
        fig.tight_layout(rect=(0, 0.04, 1, 1))
        clock = fig.text(0.5, 0.01, "", ha="center", fontsize=9, family="monospace")
        size = tuple(int(v) for v in fig.canvas.get_width_height())
        if gif and n * size[0] * size[1] > GIF_PIXELS:
            raise AnimationError(f"a GIF of {n} frames of {size[0]}x{size[1]} px is held in memory until it is "
                                 f"written (over {GIF_PIXELS // 10**6} MB): write an .mp4, or lower --fps or "
                                 "--dpi, or shorten the window")
        frame = _blitter(fig, panels, clock, times)
        sink = _Gif(tmp, fps, np.concatenate([frame(0), frame(n // 2)])) if gif else _Mp4(tmp, size, fps)
        for k in range(n):
            sink.add(frame(k))
        sink.finish()
        sink = None
        os.replace(tmp, out)
    finally:
        if sink is not None:
            sink.abort()
        tmp.unlink(missing_ok=True)
    return RenderStats(n, size, float(times[-1] - times[0]), read_seconds, time.perf_counter() - t1)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _time(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def main(argv: list[str] | None = None, prog: str = "animate") -> int:
    parser = argparse.ArgumentParser(prog=prog, description="Animate the arm from recorded bags, side by side.")
    parser.add_argument("bags", nargs="+", help="bag folders or .mcap files (one panel each)")
    parser.add_argument("--out", required=True, help="output file: .gif or .mp4")
    parser.add_argument("--rate", type=_positive, default=1.0, help="sim seconds per video second (default 1)")
    parser.add_argument("--fps", type=int, default=20, help="video frames per second (default 20)")
    parser.add_argument("--start", type=_time, help="first sim time shown [s]")
    parser.add_argument("--end", type=_time, help="last sim time shown [s]")
    parser.add_argument("--namespace", help="namespace of the joint_states topic (bags with several)")
    parser.add_argument("--dpi", type=_positive, default=80.0, help="pixels per inch (default 80)")
    parser.add_argument("--stats", action="store_true", help="print the render time per second of robot time")
    args = parser.parse_args(argv)
    try:
        stats = render_animation([Path(b) for b in args.bags], Path(args.out), args.rate, args.fps,
                                 args.start, args.end, args.namespace, args.dpi)
    except (BagError, AnimationError, OSError) as exc:
        print(f"animate: {one_line(exc)}", file=sys.stderr)
        return 1
    if args.stats:
        print(stats.line(Path(args.out)))
    else:
        print(f"animate: {args.out}: {stats.frames} frames of {stats.size[0]}x{stats.size[1]} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())

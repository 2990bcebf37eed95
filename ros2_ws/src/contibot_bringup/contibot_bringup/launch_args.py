"""launch.sh's command line: its parser, the checks made before anything starts, the
run's time base. ROS-free."""
from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

from contibot_bringup import run_report
from contibot_common.cli import number
from contibot_control.registry import LAW_NAMES as LAWS  # ROS-free: no rclpy before the spawns
from contibot_control.registry import law_list


def _namespace(text: str) -> str:
    ns = text.strip("/")
    if not text:
        return ""
    if not ns or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*", ns):
        raise argparse.ArgumentTypeError(
            f"must be a ROS namespace (letters, digits, _ and /, starting with a letter), got {text!r}")
    return ns


def _custom_item(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE with a non-empty key, got {text!r}")
    return key, value


def _laws(text: str) -> tuple[str, ...]:
    try:
        return law_list(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):   # one line, exit 2
        self.exit(2, f"launch.sh: {message} (see --help)\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="launch.sh", description="Start the whole contibot graph: plant, reference, "
                "the controllers (all four unless --controllers), controller_manager [, recorder], "
                "supervise it, stop it.",
                epilog=f"Exit code: {run_report.EXIT_OK} ok; {run_report.EXIT_FAILED} failed (a node "
                "exited, a plant fault or stall, the recorder lost messages, ...); 2 a bad argument "
                f"(nothing started); {run_report.EXIT_WARNINGS} finished with warnings (the summary's "
                "'warning:' lines): a switch that was not bumpless (a relayed force stepped by more "
                f"than {run_report.BUMPLESS_STEP:g} N between two commands), clamped commands in more "
                f"than {100 * run_report.CLAMPED_FRACTION:g} % of the periods, or a bag that misses "
                "messages of the loop; 128+N stopped by signal N before the end (Ctrl-C: 130).")
    p.add_argument("--controller", choices=LAWS, default=None,
                   help="initial controller (default smc, or the first of --controllers without "
                        "it: SMC holds a realtime loop's delay at the default rate; PD and PD+FSMC, "
                        "calibrated for 500 Hz, do not, README)")
    p.add_argument("--controllers", type=_laws, default=LAWS, metavar="LIST",
                   help=f"the controllers to start, comma-separated (default all: {','.join(LAWS)}); "
                   "only these can be switched to, as ros2_control switches only loaded controllers")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime",
                   help="plant mode (default realtime)")
    p.add_argument("--duration", type=number(float, 0, 1e7, "a number of seconds > 0", True),
                   help="stop after this many wall-clock seconds (default: until Ctrl-C)")
    p.add_argument("--sim-duration", type=number(float, 0, 1e7, "a number of seconds > 0", True),
                   help="stop when the plant's simulated time reaches this (e.g. in lockstep)")
    p.add_argument("--disturbance", type=number(float, 0, 10, "a number from 0 to 10"), default=0.0,
                   help="band-limited noise level relative to the input, e.g. 0.4 (default 0)")
    p.add_argument("--seed", type=number(int, 0, 2**31 - 1, "a whole number from 0 to 2147483647"),
                   default=1, help="disturbance seed (default 1)")
    p.add_argument("--rate", type=number(float, run_report.RATE_MIN, 1000, "a rate from 1 to 1000 Hz"),
                   help="plant publish (and control) rate [Hz] (default "
                   f"{run_report.DEFAULT_RATE['realtime']:g} in realtime, what two cores carry; "
                   f"{run_report.DEFAULT_RATE['lockstep']:g} in lockstep, the control period the "
                   "controllers are calibrated for, exact at any speed)")
    p.add_argument("--namespace", type=_namespace, default="", help="namespace of the robot")
    p.add_argument("--robots", type=number(int, 1, 32, "a whole number from 1 to 32"), default=0,
                   help="K robots robot1..robotK (under --namespace if given), one recorder for all")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve the graph to Foxglove (ws://127.0.0.1:8765) and the browser panel "
                        "(http://127.0.0.1:8080/), and publish arm_markers; robot k of --robots K on "
                        "ports 8765+k-1 and 8080+k-1")
    p.add_argument("--foxglove-port", type=number(int, 1024, 65000, "a port from 1024 to 65000"), default=8765,
                   help="WebSocket port of the first robot (default 8765)")
    p.add_argument("--panel-port", type=number(int, 1024, 65000, "a port from 1024 to 65000"), default=8080,
                   help="panel HTTP port of the first robot (default 8080)")
    p.add_argument("--composed", action="store_true",
                   help="each robot's nodes in one process and one executor (a component container)")
    p.add_argument("--params-file", type=Path, help="ROS parameters YAML passed to every node")
    p.add_argument("--record", type=Path, metavar="DIR", help="also run the recorder, into DIR")
    p.add_argument("--record-time", choices=("sim", "wall"),
                   help="with --record: the bag's log times, the graph's sim time from /clock (as ros2 bag "
                   "record --use-sim-time) or the wall clock (default: sim in lockstep, so that the bag "
                   "replays in robot time; wall in realtime, where the two run together)")
    p.add_argument("--custom-data", type=_custom_item, action="append", default=[], metavar="KEY=VALUE",
                   help="with --record: written into the bag's metadata.yaml custom_data (repeatable), "
                   "as ros2 bag record --custom-data does")
    p.add_argument("--logs", type=Path, metavar="DIR",
                   help="node logs, kept (default: a new temporary folder, removed after a run that "
                   "ended ok, kept and named in the summary otherwise)")
    p.add_argument("--ready-timeout", type=number(float, 0, 3600, "seconds > 0", True), default=60.0,
                   help="how long the graph may take to come up (default 60 s)")
    p.add_argument("--stall-timeout", type=number(float, 0, 3600, "seconds > 0", True), default=15.0,
                   help="stop the run when a running plant's time has not advanced for this long "
                   "(default 15 s)")
    p.add_argument("--status-interval", type=number(float, 0, 86400, "a number of seconds >= 0"),
                   default=5.0, metavar="SECONDS",
                   help="while the graph runs, a status line per plant every SECONDS (robot time, rate "
                   "or real-time factor, late cycles, clamped, latency, active controller); 0: none "
                   "(default 5)")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop everything when the calling process dies (used by run.sh)")
    return p


def check_args(args: argparse.Namespace) -> None:
    p = parser()
    if args.params_file is not None and not (args.params_file.is_file() and os.access(args.params_file, os.R_OK)):
        p.error(f"--params-file {str(args.params_file)!r} is not a readable file")
    if args.record is not None and args.record.exists() and (not args.record.is_dir() or any(args.record.iterdir())):
        p.error(f"--record {str(args.record)!r} exists and is not an empty folder")
    if args.controller is None:
        args.controller = "smc" if "smc" in args.controllers else args.controllers[0]
    if args.controller not in args.controllers:
        p.error(f"--controller {args.controller} is not among --controllers {','.join(args.controllers)}")
    if args.custom_data and args.record is None:
        p.error("--custom-data needs --record (it goes into the bag's metadata.yaml)")
    if args.record_time is not None and args.record is None:
        p.error("--record-time needs --record")
    if args.record_time == "sim" and args.robots > 1:
        p.error("--record-time sim needs /clock, which no plant publishes with --robots > 1 "
                "(each robot keeps its own time); use --record-time wall")


def record_time(args: argparse.Namespace) -> str:
    """The clock of the bag's log times: --record-time, else sim in lockstep with one plant."""
    if args.record_time is not None:
        return args.record_time
    return "sim" if args.mode == "lockstep" and args.robots <= 1 else "wall"

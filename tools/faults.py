#!/usr/bin/env python3
"""Fault campaign: kill and restart every node of a running robot; lossy transport.

Run through ``scripts/faults.sh`` (which sources scripts/env.sh); ``--help`` lists the
options. Three phases, each over real node processes on DDS (started here, each in its
own session, stopped here by pid: SIGINT, then SIGKILL, however this program ends):

``lockstep``  the plant in lockstep with a ``lossy_relay`` between the plant and the
              control side (joint_states) and another between the manager and the plant
              (actuator_forces), each dropping ``--drop`` of the messages and delaying
              ``--delay-fraction`` of the rest by ``--delay`` s (order kept). The run must
              reach its end_time with joint_states payloads bit-identical (CDR bytes, per
              stamp) to a clean run and no lockstep timeout: the plant re-sends every
              unanswered state, controllers and manager answer it again.
``realtime``  the same two relays in a realtime loop at ``--rate``: what was lost (relay
              counts, plant command timeouts, state-to-force latency, late cycles), and
              that the loop held (plant running, finite states, no spurious fallback).
``kills``     a realtime robot (plant at ``--rate``, reference, the four controllers,
              controller_manager with smc active and ctc as fallback, recorder
              writing a bag) in which each node in turn is SIGKILLed and restarted:

  - every node: the plant never publishes a non-finite state, never faults;
  - a standby controller: the loop goes on (no silence of the relayed forces as long as
    command_timeout, the active controller unchanged), it answers again when restarted;
  - the active controller: the manager falls back within fallback_timeout + 2 periods
    (the largest gap between the stamps of consecutive relayed /actuator_forces) of the
    plant time it had seen pass when it switched (its ControllerSwitch says how much: more than
    fallback_timeout only when the manager itself ran late, a figure of its own), plus
    the loop's latency p99 in whole periods (the fallback, a cold standby, answers as
    late as any answer of the loop), says so on controller_switch and in its own
    active_controller parameter (GetParameters);
    the plant zeroes its forces after command_timeout of that silence;
  - the manager and the reference: no commands, so the plant holds the last forces for
    command_timeout and then applies zero force (joint_states effort exactly 0, status
    command_timeouts up); when the node is back the loop resumes (relayed forces again
    and non-zero effort in the plant's states);
  - the recorder: the killed bag is recovered with ``python -m contibot_bag.bag_cli
    recover OLD NEW`` and compared with what a probe subscribed to the same topics had
    received; a new recorder writes a new bag (closed complete at the end);
  - the plant: the manager does not fall back while no state arrives; the restarted
    plant (from t = 0) is driven again.

What "acknowledged before the kill" means for the recorder check: a message the probe
(a reliable subscriber of the same topic, in this program) had received before SIGKILL
was sent. DDS hands each sample to each matched reader independently, so the recorder
may get it a moment later than the probe: messages the probe received less than
``GRACE`` s before the kill may still have been on their way (in flight) and are not
held against the recorder. The recorder's MCAP writer keeps the chunk it is filling in
memory (up to ``chunk_size`` bytes uncompressed, 262144 by default) and writes each
chunk when it is full; SIGKILL loses that unfinished chunk. So the check is: (1) per
topic, the recovered bag holds an unbroken prefix of what the probe received, byte for
byte (same CDR payload, same publisher source timestamp): nothing acknowledged is
missing before the last recovered message; (2) what is missing after that prefix and
was acknowledged more than GRACE s before the kill fits in one chunk (message record
bytes <= chunk_size + one message).

Every check is printed as it is made and again in a table at the end (also written to
OUT/faults.md and OUT/faults.json); the exit code is 0 when all pass, 1 when one fails
or a wait times out, 2 for bad arguments, 128+N on signal N.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from contibot_common.cli import number
from fault_common import PHASES, Report
from fault_kills import phase_kills
from fault_lossy import phase_lockstep, phase_realtime
from harness import (  # tools/ is on sys.path: the script's own folder
    Interrupted,
    WaitTimeout,
    close_all,
    dump_json,
    ignore_signals,
    install_signal_handlers,
)
from probe import Probe

# -- arguments --------------------------------------------------------------------------

class ArgumentError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):          # one clear line, not usage + error
        raise ArgumentError(message)




def parse_args(argv: list[str]) -> argparse.Namespace:
    p = Parser(prog="faults.sh", description="Fault campaign over a running contibot graph: "
               "kills and restarts of every node, lossy transport in lockstep and realtime. "
               "Prints every check (PASS/FAIL) and a table; exit 1 on any FAIL.")
    p.add_argument("--quick", action="store_true",
                   help="the short version (the test suite's): well under a minute of faults")
    p.add_argument("--out", metavar="DIR", help="logs, bags and the result table go here "
                   "(created; must be empty if it exists; default: a new folder in /tmp)")
    p.add_argument("--only", metavar="LIST", default=",".join(PHASES),
                   help=f"comma-separated phases among {','.join(PHASES)} (default: all)")
    p.add_argument("--rate", type=number(int, 50, 1000, "a whole number of Hz from 50 to 1000"),
                   default=200, help="realtime plant rate [Hz] (default 200)")
    p.add_argument("--rounds", type=number(int, 1, 5, "a whole number from 1 to 5"),
                   help="rounds of kills (default 1 with --quick, else 2)")
    p.add_argument("--drop", type=number(float, 0.0, 0.9, "a fraction from 0 to 0.9"), default=0.1,
                   help="relays: fraction of messages dropped (default 0.1)")
    p.add_argument("--delay-fraction", type=number(float, 0.0, 1.0, "a fraction from 0 to 1"),
                   default=0.1, help="relays: fraction of the rest delayed (default 0.1)")
    p.add_argument("--delay", type=number(float, 0.0, 1.0, "a number of seconds > 0 and <= 1",
                                          open_lo=True),
                   default=0.01, help="relays: delay of a delayed message [s] (default 0.01)")
    p.add_argument("--reorder", action="store_true",
                   help="relays let later messages overtake delayed ones (default: order kept)")
    p.add_argument("--seed", type=number(int, 0, 2**31 - 2, "a whole number >= 0"), default=1,
                   help="relays' seed (default 1; the forces relay uses seed + 1)")
    args = p.parse_args(argv)
    phases = [x.strip() for x in args.only.split(",") if x.strip()]
    bad = [x for x in phases if x not in PHASES]
    if not phases or bad:
        raise ArgumentError(f"--only takes phases among {', '.join(PHASES)}, got {args.only!r}")
    args.only = phases
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise ArgumentError(f"--out {args.out!r} exists and is not an empty folder")
    if args.rounds is None:
        args.rounds = 1 if args.quick else 2
    return args



# -- main -------------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
    except ArgumentError as exc:
        print(f"faults.sh: {exc} (see --help)", file=sys.stderr)
        return 2
    args.out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="contibot-faults-"))
    args.out.mkdir(parents=True, exist_ok=True)
    args.out = args.out.resolve()
    args.outage = 1.0 if args.quick else 2.0
    args.settle = 0.5 if args.quick else 2.0
    args.lockstep_rate = 500
    args.lockstep_end = 0.5 if args.quick else 2.0
    args.realtime_duration = 4.0 if args.quick else 15.0
    report = Report()
    install_signal_handlers()
    report.say(f"faults: {'quick' if args.quick else 'long'} campaign, phases {','.join(args.only)}, "
               f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, out {args.out}")
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    probe = Probe("faults_probe")
    code = 0
    try:
        for phase in args.only:
            report.say(f"phase {phase}")
            try:
                {"lockstep": phase_lockstep, "realtime": phase_realtime, "kills": phase_kills}[phase](
                    args, report, probe)
            except WaitTimeout as exc:
                report.add(phase, "phase", "completed", False, str(exc))
    except Interrupted as exc:
        ignore_signals()
        report.say(f"interrupted by {exc}: every process started was stopped")
        code = exc.code
    finally:
        ignore_signals()
        left = close_all()
        if left:
            report.add("all", "end", "every process stopped", False,
                       f"still there: {[f'{p.label} (pid {p.pid})' for p in left]}")
        probe.close()
        rclpy.try_shutdown()
    text = report.markdown()
    (args.out / "faults.md").write_text(text + "\n")
    dump_json(args.out / "faults.json", [r.__dict__ for r in report.rows])
    print("\n" + text)
    failed = report.failed
    print(f"\nfaults: {len(report.rows)} rows, {sum(r.ok is True for r in report.rows)} PASS, "
          f"{len(failed)} FAIL; logs and bags in {args.out}", flush=True)
    if code:
        return code
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

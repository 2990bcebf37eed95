#!/usr/bin/env bash
# Calibrates what the paper leaves unspecified, offline (about a minute): PD gains for the
# paper's 7.8 % start-up overshoot, PD+FSMC's lambda, adaptation gains and fuzzy span with
# that PD part, SMC's switching gain from the disturbance bound, the disturbance's
# reference force (contibot_analysis.calibrate says how). Writes calibrated.yaml (used by
# run.sh and the nodes' defaults) and calibration.yaml (the search) into
# ros2_ws/src/contibot_control/config, or --out DIR. --rate and --delay calibrate for
# another loop (default 500 Hz, actuation delay 1: a ros2_control loop's timing, the
# plant's default; 0 is the paper's idealised loop); a loop the paper's PD cannot be
# calibrated on ends with one line and exit 2.
#   ./scripts/calibrate.sh [--out DIR] [--check] [--rate HZ] [--delay PERIODS]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="$root/ros2_ws/src/contibot_control/config"
check=()
timing=()
out_given=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out)
      [ $# -ge 2 ] || { echo "calibrate.sh: --out needs a folder (see --help)" >&2; exit 2; }
      out="$2"; out_given=1; shift 2;;
    --check) check=(--check); shift;;
    --rate)
      [ $# -ge 2 ] || { echo "calibrate.sh: --rate needs a rate in Hz (see --help)" >&2; exit 2; }
      awk -v r="$2" 'BEGIN { if (r !~ /^[0-9]+([.][0-9]+)?$/ || r + 0 < 50 || r + 0 > 1000) exit 1; n = 1000 / r; d = n - int(n + 0.5); exit !(d < 1e-9 && d > -1e-9) }' || {
        echo "calibrate.sh: --rate must be a rate from 50 to 1000 Hz whose period is a whole number of the plant's 1 ms step (1000, 500, 250, 200, 125, 100 ... 50), got '$2'" >&2; exit 2; }
      timing+=(--rate "$2"); shift 2;;
    --delay)
      [ $# -ge 2 ] || { echo "calibrate.sh: --delay needs a number of periods (see --help)" >&2; exit 2; }
      case "$2" in ''|*[!0-9]*) echo "calibrate.sh: --delay must be a whole number of periods from 0 to 50, got '$2'" >&2; exit 2;; esac
      [ "$2" -le 50 ] || { echo "calibrate.sh: --delay must be a whole number of periods from 0 to 50, got '$2'" >&2; exit 2; }
      timing+=(--delay "$2"); shift 2;;
    -h|--help)
      printf '%s\n' "usage: calibrate.sh [--out DIR] [--check] [--rate HZ] [--delay PERIODS]" \
        "  --out DIR  where calibrated.yaml and calibration.yaml go (default: ros2_ws/src/contibot_control/config)" \
        "  --check    recompute and compare with the files there (exit 1 when they differ)" \
        "  --rate HZ  the control rate calibrated for (default 500; 50 to 1000 Hz, its period a whole" \
        "             number of ms); with --rate or --delay, --out is needed" \
        "  --delay D  the plant's actuation_delay calibrated for, periods (default 1, a ros2_control" \
        "             loop, the plant's default; 0: the paper's idealised loop). A loop the paper's PD" \
        "             cannot hold: one line, exit 2"
      exit 0;;
    *) echo "calibrate.sh: unknown argument '$1' (see --help)" >&2; exit 2;;
  esac
done
if [ ${#timing[@]} -gt 0 ] && [ -z "$out_given" ]; then
  echo "calibrate.sh: --rate or --delay needs --out DIR (the shipped gains in ros2_ws/src/contibot_control/config are for the default loop)" >&2
  exit 2
fi
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
exec python -m contibot_analysis.calibrate --out "$out" "${check[@]}" "${timing[@]}"

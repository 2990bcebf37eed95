#!/usr/bin/env bash
# Calibrates what the paper leaves unspecified, offline (about a minute): PD gains for the
# paper's 7.8 % start-up overshoot, PD+FSMC's lambda, adaptation gains and fuzzy span with
# that PD part, SMC's switching gain from the disturbance bound, the disturbance's
# reference force (contibot_analysis.calibrate says how). Writes calibrated.yaml (used by
# run.sh and the nodes' defaults) and calibration.yaml (the search) into
# ros2_ws/src/contibot_control/config, or --out DIR.
#   ./scripts/calibrate.sh [--out DIR] [--check]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="$root/ros2_ws/src/contibot_control/config"
check=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out)
      [ $# -ge 2 ] || { echo "calibrate.sh: --out needs a folder (see --help)" >&2; exit 2; }
      out="$2"; shift 2;;
    --check) check=(--check); shift;;
    -h|--help)
      printf '%s\n' "usage: calibrate.sh [--out DIR] [--check]" \
        "  --out DIR  where calibrated.yaml and calibration.yaml go (default: ros2_ws/src/contibot_control/config)" \
        "  --check    recompute and compare with the files there (exit 1 when they differ)"
      exit 0;;
    *) echo "calibrate.sh: unknown argument '$1' (see --help)" >&2; exit 2;;
  esac
done
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
exec python -m contibot_analysis.calibrate --out "$out" "${check[@]}"

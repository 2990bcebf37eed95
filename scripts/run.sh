#!/usr/bin/env bash
# The paper's experiment end to end: sets up and builds when needed, then runs PD, SMC
# and PD+FSMC on the sine reference, each without disturbance and with 40 % band-limited
# white noise, in lockstep mode (repeatable whatever the machine load), records every
# run as an MCAP bag, then runs the arm live (realtime) and switches the controller while
# it moves, and writes the comparison into results/<time>/.
#   ./scripts/run.sh [--sim-duration SECONDS]   (default 6 s of robot time per run)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
sim=6
if [ "${1:-}" = "--sim-duration" ]; then sim="${2:?--sim-duration needs a value}"; fi
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 1 + $$ % 100 ))}"
out="$root/results/$(date +%Y%m%d-%H%M%S)"
mkdir -p "$out/bags"
runs=()
n=0
for dist in 0.0 0.4; do
  for law in pd smc pd_fsmc; do
    n=$((n + 1))
    bag="$out/bags/${law}_dist${dist}"
    echo "run.sh: [$n/6] $law, disturbance $dist, $sim s of robot time (lockstep)"
    "$root/scripts/launch.sh" --mode lockstep --controller "$law" --disturbance "$dist" \
      --sim-duration "$sim" --record "$bag" --logs "$out/logs/${law}_dist${dist}" > "$out/logs-${n}.txt" 2>&1 \
      || { echo "run.sh: run $law/$dist failed; see $out/logs-${n}.txt" >&2; exit 1; }
    printf 'controller: %s\ndisturbance: %s\nmode: lockstep\nsim_duration: %s\n' "$law" "$dist" "$sim" > "$bag/run.yaml"
    runs+=("$bag")
  done
done
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
# Runtime switching while the arm moves: PD, switched to PD+FSMC after 3 s (wall time)
# through the standard SetParameters service, recorded. Lockstep like the runs above:
# in realtime on two cores the state-to-force delay reaches 2-3 periods at p99, and
# PD+FSMC with these gains does not tolerate 3 (see the README).
echo "run.sh: [switch] lockstep, pd, switched to pd_fsmc after 3 s (runtime switch), $sim s"
demo="$out/bags/switch_demo"
"$root/scripts/launch.sh" --mode lockstep --controller pd --sim-duration "$sim" --record "$demo" \
  --logs "$out/logs/switch_demo" > "$out/logs-switch.txt" 2>&1 &
launch_pid=$!
for _ in $(seq 600); do grep -q "running from" "$out/logs-switch.txt" 2>/dev/null && break; sleep 0.1; done
sleep 3
"$root/scripts/switch_controller.sh" pd_fsmc >> "$out/logs-switch.txt" 2>&1 || echo "run.sh: the switch was refused; see $out/logs-switch.txt" >&2
wait "$launch_pid" || { echo "run.sh: the switch run failed; see $out/logs-switch.txt" >&2; exit 1; }
python - "$out/parameters.yaml" <<'PY'
import sys, yaml
from contibot_sim.dynamics import ContinuumParams
from contibot_control import laws
params = {"plant": ContinuumParams().as_dict(), "mode": "lockstep", "publish_rate_hz": 500,
          "physics_dt_s": 0.001, "reference": {"kind": "sine", "frequency_hz": 0.5,
          "amplitude": [0.02, 0.02, 0.02, 0.2, 0.2, 0.2]},
          "disturbance": "band-limited white noise, level x |u|, held 0.01 s, seed 1",
          "controllers": {n: laws.defaults(n) for n in ("pd", "smc", "pd_fsmc")}}
open(sys.argv[1], "w").write(yaml.safe_dump(params, sort_keys=False))
PY
"$root/scripts/compare.sh" --out "$out" --params "$out/parameters.yaml" --switch-demo "$demo" "${runs[@]}"
echo "run.sh: results in $out (report.md, metrics.json, figures, bags/)"
sed -n "/## Paper vs contibot/,/## Every metric/p" "$out/report.md" | head -n 40

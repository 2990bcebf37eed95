#!/usr/bin/env bash
# The paper's experiment end to end: sets up and builds when needed, then runs PD, SMC
# and PD+FSMC on the sine reference, each without disturbance and with 40 % band-limited
# white noise, in lockstep mode (repeatable whatever the machine load), records every
# run as an MCAP bag, then runs the arm once more and switches the controller while
# it moves, and writes the comparison into results/<time>/.
#   ./scripts/run.sh [--sim-duration SECONDS] [--disturbance-mode additive|multiplicative]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
usage() {
  cat <<'USAGE'
usage: run.sh [--sim-duration SECONDS] [--disturbance-mode MODE]
  --sim-duration SECONDS   robot time per run (default 6)
  --disturbance-mode MODE  additive (default: level x a fixed force per actuator, the same
                           seeded sequence for every controller) or multiplicative
                           (level x |force|, the project's first reading)
  -h, --help               this text
Runs the paper's experiment (PD, SMC, PD+FSMC, without and with 40 % noise, lockstep,
recorded) and a runtime-switch run, then writes results/<time>/report.md.
USAGE
}
sim=6
mode=additive
while [ $# -gt 0 ]; do
  case "$1" in
    --sim-duration)
      [ $# -ge 2 ] || { echo "run.sh: --sim-duration needs a number of seconds (see --help)" >&2; exit 2; }
      sim="$2"; shift 2;;
    --disturbance-mode)
      [ $# -ge 2 ] || { echo "run.sh: --disturbance-mode needs additive or multiplicative (see --help)" >&2; exit 2; }
      mode="$2"; shift 2
      case "$mode" in additive|multiplicative) ;; *)
        echo "run.sh: --disturbance-mode must be additive or multiplicative, got '$mode'" >&2; exit 2;; esac;;
    -h|--help) usage; exit 0;;
    *) echo "run.sh: unknown argument '$1' (see --help)" >&2; exit 2;;
  esac
done
if ! [[ "$sim" =~ ^[0-9]+([.][0-9]+)?$ ]] || ! awk -v s="$sim" 'BEGIN { exit !(s >= 3 && s <= 3600) }'; then
  echo "run.sh: --sim-duration must be a number of seconds from 3 (the comparison starts after the reference's first 2 s period) to 3600, got '$sim'" >&2; exit 2
fi
# Every step runs in the background, in a process group of its own, and is waited for,
# so that a signal to this script is handled at once: the step's group gets SIGTERM (a
# launch then stops its nodes) before run.sh exits. --exit-with-parent makes a launch
# stop even if this script is killed outright.
child="" launch_pid="" study_pid="" anim1="" anim2=""
stop_group() {  # stop_group PID: SIGTERM to its group, SIGKILL after 15 s
  local pid="$1"
  [ -n "$pid" ] || return 0
  kill -TERM -- "-$pid" 2>/dev/null || true
  for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then kill -KILL -- "-$pid" 2>/dev/null || true; fi
  wait "$pid" 2>/dev/null || true
}
stop_all() {
  stop_group "$child"; child=""; stop_group "$launch_pid"; launch_pid=""; stop_group "$study_pid"; study_pid=""
  stop_group "$anim1"; anim1=""; stop_group "$anim2"; anim2=""
}
on_signal() { echo "run.sh: $1: stopping" >&2; stop_all; exit "$2"; }
trap 'on_signal SIGINT 130' INT
trap 'on_signal SIGTERM 143' TERM
trap 'on_signal SIGHUP 129' HUP
trap 'stop_all' EXIT
step() {  # step CMD...: run in its own process group, wait; returns its exit code
  setsid "$@" &
  child=$!
  local rc=0
  wait "$child" || rc=$?
  child=""
  return "$rc"
}

step "$root/scripts/setup.sh"
step "$root/scripts/build.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Domains 1..99 (the test suite takes 100..199).
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 1 + $$ % 99 ))}"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"

failed_run() {  # failed_run LOG WHAT
  echo "run.sh: $2 failed:" >&2
  grep -E '^launch.sh: ' "$1" | grep -v -e ': summary' -e '^launch.sh: status ' | head -n 5 >&2 || true
  sed -n '/^  result:/p' "$1" >&2 || true
  echo "run.sh: the whole launch output is in $1" >&2
  exit 1
}
launch() {  # launch LOG ARGS...: start launch.sh in the background
  local log="$1"; shift
  # (--ready-timeout: on a loaded two-core machine 24 processes may need more than 60 s.)
  setsid "$root/scripts/launch.sh" --exit-with-parent --ready-timeout 180 "$@" > "$log" 2>&1 &
  launch_pid=$!
}
wait_launch() {  # wait_launch LOG WHAT [faults-ok]
  local rc=0
  wait "$launch_pid" || rc=$?
  launch_pid=""
  [ "$rc" = 0 ] && return 0
  # 3: finished with warnings (a switch that was not bumpless, clamping, a bag short of
  # messages of the loop): the run is complete; say the warnings and go on.
  if [ "$rc" = 3 ]; then
    echo "run.sh: $2 finished with warnings:"
    sed -n 's/^  warning: /  /p' "$1"
    return 0
  fi
  # A controller that drives the arm out of its physical range is a result, not a broken
  # experiment: the plant stops, the recorder closes the bag up to there, and the report
  # shows the fault. Any other failure stops run.sh.
  if [ "${3:-}" = faults-ok ] && only_plant_faults "$1"; then
    echo "run.sh: $2: the plant faulted (the controller diverged); its bag covers the run up to the fault"
    return 0
  fi
  failed_run "$1" "$2"
}
only_plant_faults() {  # only_plant_faults LOG: every failure of the launch is a plant fault
  local result
  result="$(sed -n 's/^  result: FAILED: //p' "$1")"
  [ -n "$result" ] || return 1
  awk -v r="$result" 'BEGIN { n = split(r, f, "; "); for (i = 1; i <= n; i++)
    if (f[i] !~ /^([A-Za-z0-9_\/]+\/)?plant fault at t=/) exit 1; exit 0 }'
}

out="$root/results/$(date +%Y%m%d-%H%M%S)"
mkdir -p "$out/bags" "$out/logs"
echo "run.sh: results go to $out (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
# What every node of every run starts with: the calibrated gains and disturbance reference
# (scripts/calibrate.sh writes them), the plant's disturbance mode.
calibrated="$root/ros2_ws/src/contibot_control/config/calibrated.yaml"
[ -f "$calibrated" ] || { echo "run.sh: $calibrated is missing: run ./scripts/calibrate.sh" >&2; exit 1; }
ros_params="$out/ros_params.yaml"
params_hash="$(python - "$calibrated" "$ros_params" "$mode" <<'PY'
import sys, yaml
from contibot_analysis.calibrate import params_hash
params = yaml.safe_load(open(sys.argv[1]))
print(params_hash(params))
params["/**/plant"]["ros__parameters"]["disturbance_mode"] = sys.argv[3]
open(sys.argv[2], "w").write(yaml.safe_dump(params, sort_keys=False, default_flow_style=None))
PY
)"
# The offline study (seeds 1..5 per disturbed case, sensitivity, model error, sweep) runs
# beside the graph runs, at low priority (--background: its session's scheduling group at
# nice 10, as sessions are scheduled apart and a plain nice does not reach across them): it
# needs no bags, and lockstep runs are exact whatever the load.
setsid python -m contibot_analysis.study --params "$ros_params" --out "$out" --workers 2 --background \
  > "$out/logs-study.txt" 2>&1 &
study_pid=$!
seed=1
runs=()
started=$SECONDS
progress() {  # progress N: run N of 7 is done; the time so far and an estimate of what is left
  local spent=$(( SECONDS - started ))
  echo "run.sh: [$1/7] done, ${spent} s so far; about $(( spent * (7 - $1) / $1 )) s of runs left, then the report"
}
paper_run() {  # paper_run N LAW DIST: run N, recorded, and its run.yaml
  local n="$1" law="$2" dist="$3" bag="$out/bags/${2}_dist${3}"
  echo "run.sh: [$n/7] $law, disturbance $dist ($mode, seed $seed), $sim s of robot time (lockstep)"
  # Each run's robot is one process (--composed) with only its controller (--controllers):
  # the same bag as the full graph of separate processes (tested), in a fraction of the
  # time. The bag explains itself: what the run was started with goes into its metadata.yaml.
  # (One run at a time: two side by side were no faster on two cores, and a recorder
  # starved of its core falls behind a lockstep robot.)
  launch "$out/logs-${n}.txt" --mode lockstep --composed --controllers "$law" --controller "$law" \
    --disturbance "$dist" --seed "$seed" \
    --params-file "$ros_params" --sim-duration "$sim" --record "$bag" --logs "$out/logs/${law}_dist${dist}" \
    --custom-data "controller=$law" --custom-data "disturbance_level=$dist" \
    --custom-data "disturbance_mode=$mode" --custom-data "seed=$seed" --custom-data "mode=lockstep" \
    --custom-data "sim_duration=$sim" --custom-data "parameters_hash=$params_hash"
  wait_launch "$out/logs-${n}.txt" "run $law/$dist" faults-ok
  printf 'controller: %s\ndisturbance: %s\ndisturbance_mode: %s\nseed: %s\nmode: lockstep\nsim_duration: %s\nparameters_hash: %s\n' \
    "$law" "$dist" "$mode" "$seed" "$sim" "$params_hash" > "$bag/run.yaml"
  runs+=("$bag")
  progress "$n"
}
n=0
for dist in 0.0 0.4; do
  for law in pd smc pd_fsmc; do
    n=$((n + 1))
    paper_run "$n" "$law" "$dist"
  done
done
# Runtime switching while the arm moves: PD, switched to PD+FSMC when the robot's clock
# reaches half the run, recorded. The switch is scheduled in the graph (the manager's
# scheduled_controller / scheduled_time, from the run's parameters file), so that it lands
# on the state of that time whatever the load; a client racing a lockstep clock cannot.
at="$(awk -v s="$sim" 'BEGIN { printf "%g", s / 2 }')"
echo "run.sh: [7/7] switch run: lockstep, pd, switched to pd_fsmc at robot time $at s, $sim s"
demo="$out/bags/switch_demo"
switch_log="$out/logs-switch.txt"
switch_params="$out/ros_params_switch.yaml"
python - "$ros_params" "$switch_params" "$at" <<'PY'
import sys, yaml
params = yaml.safe_load(open(sys.argv[1]))
manager = params.setdefault("/**/controller_manager", {}).setdefault("ros__parameters", {})
manager.update(scheduled_controller="pd_fsmc", scheduled_time=float(sys.argv[3]))
open(sys.argv[2], "w").write(yaml.safe_dump(params, sort_keys=False, default_flow_style=None))
PY
launch "$switch_log" --mode lockstep --composed --controllers pd,pd_fsmc --controller pd --params-file "$switch_params" \
  --sim-duration "$sim" --record "$demo" --logs "$out/logs/switch_demo"
wait_launch "$switch_log" "the switch run"
grep -q 'pd -> pd_fsmc (scheduled)' "$switch_log" ||
  failed_run "$switch_log" "the switch run (no scheduled switch to pd_fsmc in its summary)"
progress 7
# The runs are over: the study's session back to the normal priority (see --background).
if [ -w "/proc/$study_pid/autogroup" ]; then echo 0 > "/proc/$study_pid/autogroup" 2>/dev/null || true; fi
# What the runs started with, for the report: from the nodes' parameter specs and the
# parameters file the runs used (contibot_bringup.params_doc.run_parameters), no literals.
parameters_py="$(cat <<'PY'
import sys, yaml
from contibot_bringup.params_doc import run_parameters
out, params_file, disturbance_mode, seed = sys.argv[1:]
params = run_parameters(yaml.safe_load(open(params_file)), disturbance_mode, int(seed), mode="lockstep")
open(out, "w").write(yaml.safe_dump(params, sort_keys=False))
PY
)"
step python -c "$parameters_py" "$out/parameters.yaml" "$ros_params" "$mode" "$seed"
# The two animations read only the bags: drawn while the study finishes, beside it.
setsid "$root/scripts/animate.sh" "$out/bags/pd_dist0.4" "$out/bags/smc_dist0.4" "$out/bags/pd_fsmc_dist0.4" \
  --out "$out/animation_disturbance.gif" --fps 10 --stats > "$out/logs-animate-1.txt" 2>&1 &
anim1=$!
setsid "$root/scripts/animate.sh" "$demo" --out "$out/animation_switch_demo.gif" --fps 10 --stats \
  > "$out/logs-animate-2.txt" 2>&1 &
anim2=$!
echo "run.sh: animations, and waiting for the offline study (seeds, sensitivity, model error, sweep)"
rc=0
wait "$study_pid" || rc=$?
study_pid=""
if [ "$rc" != 0 ]; then
  echo "run.sh: the offline study failed (exit $rc):" >&2
  tail -n 5 "$out/logs-study.txt" >&2
  exit 1
fi
echo "run.sh: comparison"
step "$root/scripts/compare.sh" --jobs 2 --out "$out" --params "$out/parameters.yaml" --switch-demo "$demo" \
  --calibration "${calibrated%/*}/calibration.yaml" --offline "$out/study.json" "${runs[@]}"
for k in 1 2; do
  pid=$anim1; [ "$k" = 2 ] && pid=$anim2
  rc=0; wait "$pid" || rc=$?
  if [ "$k" = 1 ]; then anim1=""; else anim2=""; fi
  cat "$out/logs-animate-$k.txt"
  [ "$rc" = 0 ] || { echo "run.sh: the animation failed (exit $rc); see $out/logs-animate-$k.txt" >&2; exit 1; }
done
cat >> "$out/report.md" <<'MD'

## Animations

The arm's motion (side view, the reference as a translucent ghost, sim time and the
active controller in each panel), drawn from the bags by `scripts/animate.sh`.

PD, SMC and PD+FSMC under the disturbance:

![PD, SMC and PD+FSMC under the disturbance](animation_disturbance.gif)

The switch run (PD, switched to PD+FSMC while the arm moves):

![The switch run](animation_switch_demo.gif)
MD
echo "run.sh: results in $out (report.md, metrics.json, figures, animations, bags/)"
sed -n "/^## Claims of the paper/,/^## The recorded runs/p" "$out/report.md" | sed '$d' | head -n 40

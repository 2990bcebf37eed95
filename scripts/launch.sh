#!/usr/bin/env bash
# Starts the whole contibot graph and stops every process it started on Ctrl-C, on
# SIGTERM, or when --duration ends. Run ./scripts/launch.sh --help for the options.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
usage() {
  cat <<'USAGE'
usage: launch.sh [options]
  --controller NAME     initial controller: pd, smc, pd_fsmc, ctc (default pd)
  --mode MODE           plant mode: realtime or lockstep (default realtime)
  --duration SECONDS    stop after this many wall-clock seconds (default: run until Ctrl-C)
  --sim-duration SECONDS  stop when the plant's simulated time reaches this (e.g. in lockstep)
  --disturbance LEVEL   band-limited noise level relative to the input, e.g. 0.4 (default 0)
  --seed N              disturbance seed (default 1)
  --rate HZ             plant publish (and control) rate (default 500)
  --namespace NS        namespace of the robot, e.g. robot1 (default: none)
  --robots K            K robots, each with plant, reference, controllers and manager in
                        its own namespace robot1..robotK (under NS if given), one recorder
                        for all; default: one robot in NS
  --params-file FILE    ROS parameters YAML passed to every node (--ros-args --params-file)
  --record DIR          also run the recorder, writing the bag into DIR
  --logs DIR            where node logs go (default: a new temporary folder)
  -h, --help            this text
USAGE
}
robots=0 sim_duration=0 controller=pd rate=500 mode=realtime duration="" disturbance=0.0 seed=1 ns="" params_file="" record="" logs=""
while [ $# -gt 0 ]; do
  case "$1" in
    --controller) controller="${2:?--controller needs a value}"; shift 2;;
    --mode) mode="${2:?--mode needs a value}"; shift 2;;
    --sim-duration) sim_duration="${2:?--sim-duration needs a value}"; shift 2;;
    --duration) duration="${2:?--duration needs a value}"; shift 2;;
    --disturbance) disturbance="${2:?--disturbance needs a value}"; shift 2;;
    --rate) rate="${2:?--rate needs a value}"; shift 2;;
    --seed) seed="${2:?--seed needs a value}"; shift 2;;
    --namespace) ns="${2:?--namespace needs a value}"; shift 2;;
    --robots) robots="${2:?--robots needs a value}"; shift 2;;
    --params-file) params_file="${2:?--params-file needs a value}"; shift 2;;
    --record) record="${2:?--record needs a value}"; shift 2;;
    --logs) logs="${2:?--logs needs a value}"; shift 2;;
    -h|--help) usage; exit 0;;
    *) echo "launch.sh: unknown option '$1' (see --help)" >&2; exit 2;;
  esac
done
case "$controller" in pd|smc|pd_fsmc|ctc) ;; *) echo "launch.sh: --controller must be pd, smc, pd_fsmc or ctc, got '$controller'" >&2; exit 2;; esac
case "$mode" in realtime|lockstep) ;; *) echo "launch.sh: --mode must be realtime or lockstep, got '$mode'" >&2; exit 2;; esac
if [ -n "$duration" ] && ! [[ "$duration" =~ ^[0-9]+([.][0-9]+)?$ ]]; then
  echo "launch.sh: --duration must be a positive number of seconds, got '$duration'" >&2; exit 2
fi
if ! [[ "$sim_duration" =~ ^[0-9]+([.][0-9]+)?$ ]]; then
  echo "launch.sh: --sim-duration must be a number of seconds, got '$sim_duration'" >&2; exit 2
fi
if ! [[ "$robots" =~ ^[0-9]+$ ]] || { [ "$robots" != 0 ] && { [ "$robots" -lt 1 ] || [ "$robots" -gt 32 ]; }; }; then
  echo "launch.sh: --robots must be a whole number from 1 to 32, got '$robots'" >&2; exit 2
fi
if ! [[ "$rate" =~ ^[0-9]+$ ]]; then
  echo "launch.sh: --rate must be a whole number of Hz, got '$rate'" >&2; exit 2
fi
if ! [[ "$disturbance" =~ ^[0-9]+([.][0-9]+)?$ ]]; then
  echo "launch.sh: --disturbance must be a number >= 0, got '$disturbance'" >&2; exit 2
fi
if [ -n "$params_file" ] && [ ! -r "$params_file" ]; then
  echo "launch.sh: --params-file '$params_file' is not a readable file" >&2; exit 2
fi
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
install="$root/ros2_ws/install"
[ -d "$install/contibot_sim" ] || { echo "launch.sh: not built yet: run ./scripts/build.sh" >&2; exit 1; }
logs="${logs:-$(mktemp -d -t contibot-logs.XXXXXX)}"
mkdir -p "$logs"

pids=() names=()
stop_all() {
  local i
  for ((i=${#pids[@]}-1; i>=0; i--)); do kill -INT "${pids[$i]}" 2>/dev/null || true; done
  for i in "${!pids[@]}"; do
    for _ in $(seq 50); do kill -0 "${pids[$i]}" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "${pids[$i]}" 2>/dev/null || true
  done
}
trap 'stop_all; exit 130' INT
trap 'stop_all; exit 143' TERM

logfiles=()
start() {  # start PACKAGE EXECUTABLE [ros args...]  (in namespace $ns)
  local pkg="$1" exe="$2"; shift 2
  local args=(--ros-args)
  [ -n "$ns" ] && args+=(-r "__ns:=/$ns")
  [ -n "$params_file" ] && args+=(--params-file "$params_file")
  local log="$logs/${ns:+$ns-}$exe.log"
  "$install/$pkg/lib/$pkg/$exe" "${args[@]}" "$@" > "$log" 2>&1 &
  pids+=($!) names+=("${ns:+$ns/}$exe") logfiles+=("$log")
}

# One robot in --namespace (or none), or K robots in robot1..robotK.
namespaces=("$ns")
if [ "$robots" -ge 1 ]; then
  namespaces=()
  for ((r=1; r<=robots; r++)); do namespaces+=("${ns:+$ns/}robot$r"); done
fi
paused=false
if [ -n "$record" ]; then
  # The recorder comes first and the plants start paused: time starts only once the
  # recorder listens to every topic, so the bag holds the run from t = 0.
  # One recorder for all robots.
  rec_ns="$ns"; ns=""
  start contibot_sim recorder -p "output:=$record" ${rec_ns:+-p "namespace:=/$rec_ns"}
  ns="$rec_ns"
  paused=true
fi
# With several robots each has its own time (in its joint_states stamps): no /clock.
clock=true; [ "$robots" -gt 1 ] && clock=false
plant_pids=()
for ns in "${namespaces[@]}"; do
  start contibot_sim plant -p "start_paused:=$paused" -p "publish_clock:=$clock" -p "mode:=$mode" \
    -p "publish_rate:=$rate.0" -p "end_time:=$(printf %.6f "$sim_duration")" \
    -p "disturbance_level:=$(printf %.6f "$disturbance")" -p "disturbance_seed:=$seed"
  plant_pids+=("${pids[-1]}")
  start contibot_control reference
  for law in pd smc pd_fsmc ctc; do start contibot_control "${law}_controller"; done
  start contibot_control controller_manager -p "active_controller:=$controller" -p "fallback_controller:=$controller"
done
sleep $(( 2 + robots / 2 ))
for i in "${!pids[@]}"; do
  if ! kill -0 "${pids[$i]}" 2>/dev/null; then
    echo "launch.sh: node ${names[$i]} failed to start; its log (${logfiles[$i]}):" >&2
    tail -n 20 "${logfiles[$i]}" >&2 || true
    stop_all; exit 1
  fi
done
echo "launch.sh: started ${#pids[@]} nodes for ${#namespaces[@]} robot(s) (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, logs in $logs)"
if [ "$paused" = true ]; then
  subs=()
  for ns in "${namespaces[@]}"; do
    p="${ns:+/$ns}"
    subs+=("$p/joint_states=6" "$p/reference=5" "$p/actuator_forces=2" "$p/controller_switch=1"
           "$p/status=1" "$p/active_controller=5")
    for law in pd smc pd_fsmc ctc; do subs+=("$p/${law}_controller/actuator_forces=2" "$p/${law}_controller/state=1"); done
  done
  [ "$clock" = true ] && subs+=("/clock=1")
  python -m contibot_sim.ros_cli --timeout 60 wait-subscribed "${subs[@]}" \
    || { echo "launch.sh: the recorder did not subscribe to the graph; stopping" >&2; stop_all; exit 1; }
  for ns in "${namespaces[@]}"; do
    python -m contibot_sim.ros_cli trigger "${ns:+/$ns}/plant/resume" || { stop_all; exit 1; }
  done
fi
if [ "$sim_duration" != 0 ]; then
  for pid in "${plant_pids[@]}"; do wait "$pid" || true; done   # plants exit at their end_time
  stop_all
elif [ -n "$duration" ]; then
  sleep "$duration" & wait $! || true
  stop_all
else
  wait
fi

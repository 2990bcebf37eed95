#!/usr/bin/env bash
# Fault campaign over a running contibot graph: kills and restarts every node (each
# controller, the manager, the reference, the recorder, the plant) of a realtime robot,
# and runs lockstep and realtime loops through lossy relays. Prints every check and a
# table; exits 1 on any FAIL. Every process it starts is stopped however it ends.
#   ./scripts/faults.sh --help
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
[ -x "$root/ros2_ws/install/contibot_sim/lib/contibot_sim/lossy_relay" ] \
  || { echo "faults.sh: not built yet (no lossy_relay): run ./scripts/build.sh" >&2; exit 1; }
exec python "$root/tools/faults.py" "$@"

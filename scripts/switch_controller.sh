#!/usr/bin/env bash
# Switches the active controller at runtime through the standard SetParameters service
# (what `ros2 param set /controller_manager active_controller NAME` does).
#   ./scripts/switch_controller.sh NAME [--namespace NS]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  echo "usage: switch_controller.sh NAME [--namespace NS]   (NAME: pd, smc, pd_fsmc, ctc)"; exit 2
fi
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
ns=""
[ "${2:-}" = "--namespace" ] && ns="/${3:?--namespace needs a value}"
exec python -m contibot_sim.ros_cli param-set "$ns/controller_manager" active_controller "$1"

#!/usr/bin/env bash
# Switches the active controller at runtime through the standard SetParameters service
# (what `ros2 param set /controller_manager active_controller NAME` does in a full ROS
# install).
#   ./scripts/switch_controller.sh NAME [--namespace NS]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
usage() { echo "usage: switch_controller.sh NAME [--namespace NS]   (NAME: pd, smc, pd_fsmc, ctc)"; }
[ $# -ge 1 ] || { usage >&2; exit 2; }
case "$1" in -h|--help) usage; exit 0;; esac
name="$1"; shift
case "$name" in pd|smc|pd_fsmc|ctc) ;; *) echo "switch_controller.sh: NAME must be pd, smc, pd_fsmc or ctc, got '$name'" >&2; exit 2;; esac
ns=""
while [ $# -gt 0 ]; do
  case "$1" in
    --namespace) [ $# -ge 2 ] || { echo "switch_controller.sh: --namespace needs a value" >&2; exit 2; }
                 ns="/${2#/}"; shift 2;;
    *) echo "switch_controller.sh: unknown argument '$1' (see --help)" >&2; exit 2;;
  esac
done
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
exec python -m contibot_common.ros_cli param-set "$ns/controller_manager" active_controller "$name"

#!/usr/bin/env bash
# Soak: the realtime graph (plant, reference, four controllers, manager) with the
# recorder for N minutes; prints late cycles, losses, RSS and open fds of every node at
# the start, every minute and at the end, then a summary table. Exits 1 if a node died,
# the arm faulted or the recorder lost messages. Stops every process it started however
# it ends.
#   ./scripts/soak.sh --minutes N [--rate HZ] [--out DIR]     (--help for all options)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
[ -d "$root/ros2_ws/install/contibot_sim" ] \
  || { echo "soak.sh: not built yet: run ./scripts/build.sh" >&2; exit 1; }
exec python "$root/tools/soak.py" "$@"

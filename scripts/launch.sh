#!/usr/bin/env bash
# Starts the whole contibot graph (plant, reference, the four controllers,
# controller_manager, and the recorder with --record), supervises it, and stops every
# process it started on Ctrl-C, on SIGTERM, when --duration ends or --sim-duration is
# reached, or when a node fails. Prints "launch.sh: ready" once every node answers and
# time runs, and a summary at the end. Run ./scripts/launch.sh --help for the options.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
exec python -m contibot_bringup.launcher "$@"

#!/usr/bin/env bash
# Animates the arm from recorded bags, one panel per bag side by side, as a GIF or MP4.
#   ./scripts/animate.sh BAG [BAG ...] --out FILE.gif|FILE.mp4 [--rate R] [--fps N]
#                        [--start S] [--end E] [--namespace NS] [--dpi D] [--stats]
# Bad input: one line on stderr, exit 1 (bad arguments: argparse's usage, exit 2).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
# (python -c: so that the usage names this script, not the module's file)
exec python -c 'import sys; from contibot_viz.animate import main; sys.exit(main(prog="animate.sh"))' "$@"

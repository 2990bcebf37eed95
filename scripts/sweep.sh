#!/usr/bin/env bash
# Sets up and builds when needed, then runs the Monte Carlo robustness sweep
# (contibot_analysis.sweep) on every core. Arguments go to it, e.g.
#   ./scripts/sweep.sh --plants 200 --spread 0.2 --disturbance 0.4 --out results/sweep
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
case " $* " in
  *" -h "*|*" --help "*) . "$root/scripts/env.sh";;   # the usage only: no set-up, no build
  *) . "$root/scripts/prepare.sh";;
esac
cd "$root"
# (python -c: so that the usage names this script, not the module's file)
exec python -c 'import sys; from contibot_analysis.sweep import main; sys.exit(main(prog="sweep.sh"))' "$@"

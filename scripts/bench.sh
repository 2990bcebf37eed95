#!/usr/bin/env bash
# Sets up and builds when needed, then runs the benchmark suite (bench/bench.py):
# prints a table and writes results/bench-<time>.json. Arguments go to bench.py, e.g.
#   ./scripts/bench.sh --only dynamics,offline,batched
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 200 + $$ % 30 ))}"
# shellcheck disable=SC1091
case " $* " in
  *" -h "*|*" --help "*) . "$root/scripts/env.sh";;   # the usage only: no set-up, no build
  *) . "$root/scripts/prepare.sh";;
esac
exec python "$root/bench/bench.py" "$@"

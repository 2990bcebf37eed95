#!/usr/bin/env bash
# Compares controllers offline from recorded bags (no running graph needed). Without
# --out it writes into a new results/<time>/ of this workspace (beside run.sh's), or of
# --results-root DIR, and prints where.
#   ./scripts/compare.sh [--out DIR | --results-root DIR] [--params FILE] BAG [BAG ...]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
# (python -c: so that the usage names this script, not the module's file)
# (--results-root first: a --results-root of the caller's comes later and wins.)
exec python -c 'import sys; from contibot_analysis.compare import main; sys.exit(main(prog="compare.sh"))' \
  --results-root "$root/results" "$@"

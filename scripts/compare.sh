#!/usr/bin/env bash
# Compares controllers offline from recorded bags (no running graph needed).
#   ./scripts/compare.sh [--out DIR] [--params FILE] BAG [BAG ...]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
# (python -c: so that the usage names this script, not the module's file)
exec python -c 'import sys; from contibot_analysis.compare import main; sys.exit(main(prog="compare.sh"))' "$@"

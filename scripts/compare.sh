#!/usr/bin/env bash
# Compares controllers offline from recorded bags (no running graph needed).
#   ./scripts/compare.sh [--out DIR] [--params FILE] BAG [BAG ...]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
exec python -m contibot_analysis.compare "$@"

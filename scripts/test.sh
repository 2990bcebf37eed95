#!/usr/bin/env bash
# Sets up and builds when needed, then runs every test: each package's unit tests and
# the cross-package graph tests, on a DDS domain of this run's own.
# --quick first: the unit and graph tiers only (tests/tiers.py), not the end-to-end one.
# Extra arguments go to pytest (e.g. -k plant, -m e2e).
set -euo pipefail
tiers=()
if [ "${1:-}" = "--quick" ]; then
  shift
  tiers=(-m "unit or graph")
fi
root="$(cd "$(dirname "$0")/.." && pwd)"
export ROS_DOMAIN_ID="${CONTIBOT_TEST_DOMAIN:-$(( 100 + $$ % 100 ))}"
# Chromium for the panel's browser test (tests/test_panel_browser.py skips without it).
"$root/scripts/setup.sh" --with-browser ||
  echo "test.sh: Chromium could not be installed: the panel's browser test will skip" >&2
# shellcheck disable=SC1091
. "$root/scripts/prepare.sh"
cd "$root"
echo "test.sh: ruff check (lint and import order, ruff.toml)"
ruff check --quiet .
echo "test.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
python -m pytest -p no:cacheprovider -q ${tiers[@]+"${tiers[@]}"} \
  ros2_ws/src/*/test tests "$@"

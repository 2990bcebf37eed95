#!/usr/bin/env bash
# Creates .venv (Python 3.11) and installs requirements.txt into it, then repairs the
# CMake export files of the ROS wheels. Idempotent: does nothing when nothing changed.
#   --with-browser  also install Chromium and its WebDriver with apt-get (as root), for the
#                   panel's browser test; a failure is one line and exit code 1.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
with_browser=0
for arg in "$@"; do
  case "$arg" in
    --with-browser) with_browser=1 ;;
    *) echo "setup.sh: unknown option $arg (allowed: --with-browser)" >&2; exit 2 ;;
  esac
done
# Debian's chromium and chromium-driver (a browser cannot be downloaded at test time).
install_browser() {
  if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then
    return 0
  fi
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "setup.sh: --with-browser needs root and apt-get (apt-get install -y chromium chromium-driver)" >&2
    return 1
  fi
  echo "setup.sh: installing chromium and chromium-driver with apt-get (at most 15 min)"
  export DEBIAN_FRONTEND=noninteractive
  if ! { timeout 300 apt-get update -qq &&
         timeout 600 apt-get install -y -qq --no-install-recommends chromium chromium-driver >/dev/null; }; then
    echo "setup.sh: apt-get could not install chromium and chromium-driver (no package source or timed out)" >&2
    return 1
  fi
}
browser_status=0
if [ "$with_browser" = 1 ]; then
  install_browser || browser_status=1
fi
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null || py=python3
if ! "$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup.sh: Python 3.11 is required (the ROS 2 Jazzy wheels are cp311); found $("$py" --version)" >&2
  exit 1
fi
stamp=.venv/.contibot-requirements
want="$(sha256sum requirements.txt scripts/setup.sh | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit "$browser_status"
fi
echo "setup.sh: installing the workspace's Python packages into .venv"
[ -x .venv/bin/python ] || "$py" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
# The wheels' CMake exports name include dirs of the machine that built them; point
# them at this venv's Python and numpy headers, or CMake refuses them.
.venv/bin/python - <<'PY'
import pathlib, sys, sysconfig
import numpy
prefix = pathlib.Path(sys.prefix)
repl = {
    "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include": numpy.get_include(),
    "/opt/python/cp311-cp311/include/python3.11": sysconfig.get_paths()["include"],
}
fixed = 0
for path in (prefix / "share").rglob("*.cmake"):
    text = path.read_text(errors="surrogateescape")
    new = text
    for old, good in repl.items():
        new = new.replace(old, good)
    if new != text:
        path.write_text(new, errors="surrogateescape")
        fixed += 1
print(f"setup.sh: repaired {fixed} CMake export files")
PY
echo "$want" > "$stamp"
exit "$browser_status"

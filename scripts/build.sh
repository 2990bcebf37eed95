#!/usr/bin/env bash
# Builds the packages of ros2_ws with colcon, when their sources changed since the
# last build. Extra arguments go to colcon build (and force a build).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
cd "$root/ros2_ws"
stamp=install/.contibot-sources
want="$(find src -type f -not -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ $# -eq 0 ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
# ros2_ws/src/tf2_msgs stands in for the official tf2_msgs where none is installed: an
# installed one (outside this workspace's own install) is used instead.
skip=()
IFS=: read -r -a prefixes <<< "${AMENT_PREFIX_PATH:-}"
for prefix in "${prefixes[@]}"; do
  case "$prefix" in "$root/ros2_ws/install"*|"") continue ;; esac
  if [ -e "$prefix/share/ament_index/resource_index/packages/tf2_msgs" ]; then
    skip=(--packages-skip tf2_msgs)
    echo "build.sh: using the installed tf2_msgs ($prefix)"
  fi
done
echo "build.sh: colcon build"
colcon --log-base log build --event-handlers console_direct- --parallel-workers 2 \
  --cmake-args -DPython3_EXECUTABLE="$(command -v python)" -DBUILD_TESTING=OFF \
  ${skip[@]+"${skip[@]}"} "$@"
# Compile the numba kernels into their cache now, not at a node's first start.
( . "$root/scripts/env.sh" && python -m contibot_model.warm --warm && python -m contibot_analysis.sweep_kernels )
echo "$want" > "$stamp"

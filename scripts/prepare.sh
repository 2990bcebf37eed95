# Sourced by the scripts that run something: sets up and builds when needed, then sets
# the environment (env.sh). The caller may export ROS_DOMAIN_ID first.
#   . "$root/scripts/prepare.sh"
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# shellcheck disable=SC1091
. "$root/scripts/env.sh"

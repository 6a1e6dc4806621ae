#!/usr/bin/env bash
# The test command: prepares the environment (first use only) and runs the whole suite.
# Each run gets its own ROS_DOMAIN_ID so parallel runs on one machine never hear each other.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$VSA_ROOT"
# (test runs take IDs 50..99, paper runs 10..49: both inside the 0..101 range that is
# safe with Fast DDS's port mapping on Linux)
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  export ROS_DOMAIN_ID=$(( ( $$ % 50 ) + 50 ))
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg PYTHONDONTWRITEBYTECODE=1
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
exec "$VSA_PY" -m pytest "$@"

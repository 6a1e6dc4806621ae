#!/usr/bin/env bash
# Reproduce the paper's Section 4 (Yao, Chan, Wang 1994): cases 1-3 through both nodes over
# DDS in lockstep, then figures (Figs 2-6), the results table and the claims checked.
# Options go to vsa_tools.paper: --fast (ROS-free runner), --duration S, --out DIR, --docs.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$VSA_ROOT"
# A fresh domain for this run, so that other runs on the machine never hear its nodes.
export ROS_DOMAIN_ID=$(( ( $$ % 40 ) + 10 ))   # 10..49 (tests take 50..99): safe DDS port range
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg PYTHONDONTWRITEBYTECODE=1
echo "[paper] ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
exec "$VSA_PY" -m vsa_tools.paper "$@"

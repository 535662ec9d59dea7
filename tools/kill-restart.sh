#!/usr/bin/env bash
# Long form of tests/restart.rs: N trials per service (plant, planner, dynamics, bridge), each
# killed with SIGKILL at a seeded random step and restarted; every record must be identical to
# the uninterrupted run's (wmra diff). Usage: tools/kill-restart.sh [TRIALS=20] [SEED=14]
set -euo pipefail
trials=${1:-20}
seed=${2:-14}
cd "$(dirname "$0")/.."
start=$(date +%s)
WMRA_KILL_TRIALS=$trials WMRA_KILL_SEED=$seed \
  cargo test --release --test restart -- --nocapture 2>&1 | grep -E "records identical|trials in|test result|panicked|FAILED"
echo "wall: $(( $(date +%s) - start )) s (build included)"

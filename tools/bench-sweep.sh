#!/usr/bin/env bash
# The sweep benchmark next to MuJoCo's batched rollout, in one invocation. Builds nothing:
#
#   CARGO_TARGET_DIR=$HOME/.cache/wmra-release cargo build --release -p wmra
#   tools/bench-sweep.sh [--jobs N]
#
# 1. `wmra sweep` on a grid of 2048 closed-loop runs (32 reachable goals x 64 natural
#    frequencies 30..61.5 rad/s; each a 2 s planned motion from the home pose, then the
#    plant's stop at rest: 2.00-2.04 s of sim, ~2010 steps at dt = 1 ms), fused, on N threads,
#    --out a temporary folder (results.csv and summary.png are written, no records).
# 2. tools/mujoco_rollout.py on the URDF of `wmra urdf`: the same number of rollouts and of
#    steps per rollout (the sweep's mean), RK4, dt = 1 ms, open loop (constant
#    gravity-compensating force), on N threads.
# Then both lines side by side: runs/s, steps/s, µs/step.
#
# Environment: WMRA (default $HOME/.cache/wmra-release/release/wmra), PYTHON (python3),
# KEEP=1 keeps the temporary folder.

set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
wmra="${WMRA:-$HOME/.cache/wmra-release/release/wmra}"
python="${PYTHON:-python3}"
jobs="$(nproc)"
while [[ $# -gt 0 ]]; do
    case "$1" in
        --jobs) jobs="$2"; shift 2 ;;
        -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
if [[ ! -x "$wmra" ]]; then
    echo "no wmra binary at $wmra: build it first (CARGO_TARGET_DIR=\$HOME/.cache/wmra-release cargo build --release -p wmra) or set WMRA" >&2
    exit 2
fi

tmp="$(mktemp -d -t wmra-bench-sweep.XXXXXX)"
if [[ "${KEEP:-0}" != 1 ]]; then
    trap 'rm -rf "$tmp"' EXIT
fi

"$here/bench-grid.sh" > "$tmp/bench.toml"

"$wmra" sweep "$tmp/bench.toml" --out "$tmp/out" --jobs "$jobs" > "$tmp/sweep.txt"
cat "$tmp/sweep.txt" >&2
read -r runs failed steps seconds rps sps us < <("$python" - "$tmp/out/summary.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
print(s["runs"], s["failed"], s["steps"], s["seconds"], s["runs_per_s"], s["steps_per_s"], s["us_per_step"])
EOF
)
per_run=$(( (steps + runs - 1) / runs ))

"$wmra" urdf > "$tmp/wmra.urdf"
"$python" "$here/mujoco_rollout.py" --urdf "$tmp/wmra.urdf" --runs "$runs" --steps "$per_run" \
    --threads "$jobs" --json > "$tmp/mujoco.json"
read -r mruns msteps mseconds mrps msps mus < <("$python" - "$tmp/mujoco.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
print(s["rollouts"], s["steps"], s["seconds"], s["rollouts_per_s"], s["steps_per_s"], s["us_per_step"])
EOF
)

printf '\n%s threads (%s cores), %s runs x ~%s steps (dt 1 ms)\n' "$jobs" "$(nproc)" "$runs" "$per_run"
printf '%-44s %10s %12s %14s %10s %9s\n' "" "runs" "runs/s" "steps/s" "µs/step" "wall s"
printf '%-44s %10d %12.0f %14.0f %10.3f %9.3f\n' "wmra sweep (closed loop, fused, $failed failed)" \
    "$runs" "$rps" "$sps" "$us" "$seconds"
printf '%-44s %10d %12.0f %14.0f %10.3f %9.3f\n' "mujoco.rollout (open loop, RK4, URDF)" \
    "$mruns" "$mrps" "$msps" "$mus" "$mseconds"

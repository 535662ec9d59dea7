#!/usr/bin/env bash
# The four services as separate processes on one machine, as peers on loopback (full mesh),
# then a goal: the same run as `wmra run --goal X,Y,Z --duration T --record FILE`.
# Usage: deploy/run-distributed.sh X,Y,Z T FILE.jsonl   (wmra on PATH or WMRA=path/to/wmra)
set -euo pipefail
goal=${1:-0.20,0.30,0.25}; duration=${2:-2}; record=${3:-distributed.jsonl}
wmra=${WMRA:-wmra}
here=$(cd "$(dirname "$0")" && pwd)
cfg="$here/peer-loopback.json5"
base=${WMRA_PORT:-17447}
p=( $base $((base+1)) $((base+2)) $((base+3)) $((base+4)) )
ep() { echo "tcp/127.0.0.1:$1"; }
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true' EXIT
"$wmra" planner  --config "$cfg" --run dist -l "$(ep ${p[0]})" & pids+=($!)
"$wmra" dynamics --config "$cfg" --run dist -l "$(ep ${p[1]})" -e "$(ep ${p[0]})" & pids+=($!)
"$wmra" bridge   --config "$cfg" --run dist -l "$(ep ${p[2]})" -e "$(ep ${p[0]})" -e "$(ep ${p[1]})" --record "$record" & pids+=($!)
"$wmra" plant    --config "$cfg" --run dist -l "$(ep ${p[3]})" -e "$(ep ${p[0]})" -e "$(ep ${p[1]})" -e "$(ep ${p[2]})" --start on-goal --stop-at-rest --wait-for bridge & pids+=($!)
"$wmra" goal "$goal" --duration "$duration" --start-time 0 --id 1 --wait 600 \
  --config "$cfg" --run dist -l "$(ep ${p[4]})" -e "$(ep ${p[0]})" -e "$(ep ${p[1]})" -e "$(ep ${p[2]})" -e "$(ep ${p[3]})"

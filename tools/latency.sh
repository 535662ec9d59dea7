#!/usr/bin/env bash
# What latency costs a lockstep run: router, plant, planner and bridge on this machine, the
# dynamics service behind tools/delay_relay.py (DELAY_MS each way). One lockstep step is one
# round trip plant -> dynamics -> plant, so at 2 ms each way a step costs at least 4 ms.
# Usage: tools/latency.sh DELAY_MS [WMRA_BINARY]   -> one JSON line {delay_ms, steps, seconds, steps_per_s}
set -euo pipefail
delay=${1:?usage: tools/latency.sh DELAY_MS [WMRA]}
wmra=${2:-wmra}
here=$(cd "$(dirname "$0")" && pwd)
dir=$(mktemp -d)
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; rm -rf "$dir"' EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
relay=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
R=tcp/127.0.0.1:$port
c() { echo --mode client --no-multicast-scouting --run lat -e "$1"; }
"$wmra" router --no-multicast-scouting -l "$R" >"$dir/router.log" 2>&1 & pids+=($!)
python3 "$here/delay_relay.py" --listen 127.0.0.1:$relay --to 127.0.0.1:$port --delay-ms "$delay" >"$dir/relay.log" 2>&1 & pids+=($!)
"$wmra" planner $(c "$R") >"$dir/planner.log" 2>&1 & pids+=($!)
"$wmra" dynamics $(c tcp/127.0.0.1:$relay) >"$dir/dynamics.log" 2>&1 & pids+=($!)
"$wmra" bridge $(c "$R") --record "$dir/rec.jsonl" >"$dir/bridge.log" 2>&1 & pids+=($!)
"$wmra" plant $(c "$R") --start on-goal --stop-at-rest --wait-for bridge >"$dir/plant.log" 2>&1 & pids+=($!)
sleep 1
t0=$(date +%s.%N)
"$wmra" goal 0.20,0.30,0.25 --duration 3 --start-time 0 --id 1 --wait 600 $(c "$R") >"$dir/goal.log" 2>&1 \
  || { cat "$dir"/*.log >&2; exit 1; }
t1=$(date +%s.%N)
steps=$(wc -l <"$dir/rec.jsonl")
python3 -c "import json; s=$steps; t=$t1-$t0; print(json.dumps({'delay_ms': $delay, 'steps': s, 'seconds': round(t, 2), 'steps_per_s': round(s / t)}))"

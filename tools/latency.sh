#!/usr/bin/env bash
# What latency costs a lockstep run: router, plant, planner and bridge on this machine, the
# dynamics service behind tools/delay_relay.py (DELAY_MS each way). One lockstep step is one
# round trip plant -> dynamics -> plant, so at 2 ms each way a step costs at least 4 ms.
# Usage: tools/latency.sh DELAY_MS [WMRA_BINARY] [tcp|tls]
#   -> one JSON line {delay_ms, link, steps, seconds, steps_per_s}
# tls: mutual TLS and the access control of `wmra pki init` (a fresh PKI in a scratch folder).
set -euo pipefail
delay=${1:?usage: tools/latency.sh DELAY_MS [WMRA] [tcp|tls]}
wmra=${2:-wmra}
link=${3:-tcp}
case "$link" in tcp|tls) ;; *) echo "link $link: must be tcp or tls" >&2; exit 2;; esac
here=$(cd "$(dirname "$0")" && pwd)
dir=$(mktemp -d)
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; rm -rf "$dir"' EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
relay=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
R=$link/127.0.0.1:$port
if [ "$link" = tls ]; then
  "$wmra" pki init "$dir/pki" --host 127.0.0.1 >/dev/null
  c() { echo --config "$dir/pki/$2.json5" --run lat -e "$1"; }
  "$wmra" router --config "$dir/pki/router.json5" -l "$R" >"$dir/router.log" 2>&1 & pids+=($!)
else
  c() { echo --mode client --no-multicast-scouting --run lat -e "$1"; }
  "$wmra" router --no-multicast-scouting -l "$R" >"$dir/router.log" 2>&1 & pids+=($!)
fi
python3 "$here/delay_relay.py" --listen 127.0.0.1:$relay --to 127.0.0.1:$port --delay-ms "$delay" >"$dir/relay.log" 2>&1 & pids+=($!)
"$wmra" planner $(c "$R" planner-default) >"$dir/planner.log" 2>&1 & pids+=($!)
"$wmra" dynamics $(c "$link/127.0.0.1:$relay" dynamics) >"$dir/dynamics.log" 2>&1 & pids+=($!)
"$wmra" bridge $(c "$R" bridge) --record "$dir/rec.jsonl" >"$dir/bridge.log" 2>&1 & pids+=($!)
"$wmra" plant $(c "$R" plant) --start on-goal --stop-at-rest --wait-for bridge >"$dir/plant.log" 2>&1 & pids+=($!)
sleep 1
t0=$(date +%s.%N)
"$wmra" goal 0.20,0.30,0.25 --duration 3 --start-time 0 --id 1 --wait 600 $(c "$R" operator) >"$dir/goal.log" 2>&1 \
  || { cat "$dir"/*.log >&2; exit 1; }
t1=$(date +%s.%N)
steps=$(wc -l <"$dir/rec.jsonl")
python3 -c "import json; s=$steps; t=$t1-$t0; print(json.dumps({'delay_ms': $delay, 'link': '$link', 'steps': s, 'seconds': round(t, 2), 'steps_per_s': round(s / t)}))"

#!/usr/bin/env bash
# Sharded sweeps on this machine (BENCHMARKS.md, "Sharded sweeps"). Builds nothing:
#
#   CARGO_TARGET_DIR=$HOME/.cache/wmra-release cargo build --release -p wmra
#   tools/bench-shards.sh [--rows N]
#
# 1. The 2048-run grid of tools/bench-sweep.sh (2 s closed-loop motions): one `wmra sweep
#    --jobs 2`, then two shards `--shard 0/2` and `--shard 1/2` (`--jobs 1` each) at once as
#    two processes and `wmra sweep merge`; runs/s of each (wall time of the processes), and
#    the merged results.csv against the unsharded one without the wall-clock column.
# 2. The merge of about N rows (default 1 000 000): a grid of 4 goals x payloads x gains of very
#    short runs (a 0.01 s motion, `max_steps = 20`: most end failing, each is still a row) in
#    two shards, then
#    `wmra sweep merge` timed (reading and checking the shards, writing results.csv,
#    summary.json and summary.png).
#
# Environment: WMRA (default $HOME/.cache/wmra-release/release/wmra), KEEP=1 keeps the
# temporary folder.

set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
wmra="${WMRA:-$HOME/.cache/wmra-release/release/wmra}"
rows=1000000
while [[ $# -gt 0 ]]; do
    case "$1" in
        --rows) rows="$2"; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
if [[ ! -x "$wmra" ]]; then
    echo "no wmra binary at $wmra: build it first (CARGO_TARGET_DIR=\$HOME/.cache/wmra-release cargo build --release -p wmra) or set WMRA" >&2
    exit 2
fi
if ! [[ "$rows" =~ ^[0-9]+$ ]] || (( rows < 4 || rows > 10000000 )); then
    echo "--rows $rows: must be an integer in [4, 10000000]" >&2
    exit 2
fi

tmp="$(mktemp -d -t wmra-bench-shards.XXXXXX)"
if [[ "${KEEP:-0}" != 1 ]]; then
    trap 'rm -rf "$tmp"' EXIT
fi
now() { date +%s.%N; }
secs() { python3 -c "print(f'{$2 - $1:.2f}')"; }

# 1. The 2048-run grid (tools/bench-grid.sh, as tools/bench-sweep.sh).
"$here/bench-grid.sh" > "$tmp/grid.toml"

# `two_shards FILE PREFIX`: shards 0/2 and 1/2 of FILE at once, `--jobs 1` each, into
# PREFIX0 and PREFIX1.
two_shards() {
    "$wmra" sweep "$1" --jobs 1 --shard 0/2 --out "${2}0" >/dev/null &
    local p0=$!
    "$wmra" sweep "$1" --jobs 1 --shard 1/2 --out "${2}1" >/dev/null &
    local p1=$!
    wait "$p0"
    wait "$p1"
}

t0="$(now)"
"$wmra" sweep "$tmp/grid.toml" --jobs 2 --out "$tmp/one" >/dev/null
t1="$(now)"
two_shards "$tmp/grid.toml" "$tmp/s"
t2="$(now)"
"$wmra" sweep merge "$tmp/s0" "$tmp/s1" --out "$tmp/merged" >/dev/null
t3="$(now)"
one="$(secs "$t0" "$t1")"
two="$(secs "$t1" "$t2")"
merge="$(secs "$t2" "$t3")"
python3 - "$tmp" "$one" "$two" "$merge" <<'PY'
import csv, sys
tmp, one, two, merge = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
def rows(p):
    with open(p) as f:
        r = list(csv.reader(f))
    i = r[0].index("wall_ms")
    return [row[:i] + row[i + 1:] for row in r]
a, b = rows(f"{tmp}/one/results.csv"), rows(f"{tmp}/merged/results.csv")
n = len(a) - 1
print(f"2048-run grid: one sweep --jobs 2: {one:.2f} s ({n / one:.0f} runs/s); "
      f"2 shards --jobs 1 at once: {two:.2f} s ({n / two:.0f} runs/s); merge {merge:.2f} s; "
      f"results.csv {'identical' if a == b else 'DIFFERENT'} but for wall_ms")
sys.exit(0 if a == b else 1)
PY

# 2. The merge of `rows` rows.
side=$(python3 -c "import math; print(math.ceil(math.sqrt($rows / 4)))")
ws="$(python3 -c "print(', '.join(f'{30 + 30 * i / max($side - 1, 1):.6f}' for i in range($side)))")"
cat > "$tmp/many.toml" <<EOF
[base]
duration = 0.01
dt = 0.001
max_steps = 20

[grid]
goal = [[0.20, 0.30, 0.25], [0.15, 0.25, 0.20], [0.18, 0.15, 0.26], [0.22, 0.35, 0.30]]
payload = [$(python3 -c "print(', '.join(f'{0.1 * i / max($side - 1, 1):.6f}' for i in range($side)))")]
natural_frequency = [$ws]
EOF
runs=$((4 * side * side))
t4="$(now)"
two_shards "$tmp/many.toml" "$tmp/m"
t5="$(now)"
"$wmra" sweep merge "$tmp/m0" "$tmp/m1" --out "$tmp/mmerged" | tail -1
t6="$(now)"
echo "$runs rows: 2 shards in $(secs "$t4" "$t5") s; merge $(secs "$t5" "$t6") s (wall, the whole command)"

#!/usr/bin/env bash
# The long form of tests/contract.rs's consecutive-runs test, with the CLI a user runs:
# N `wmra run --record` runs in a row (default 200), each of which must exit 0 and write every
# step from 0 (the plant waits for the bridge on its own session). Prints the counts; exits
# non-zero on the first bad run.
#   tools/consecutive-runs.sh [N] [WMRA_BINARY]
set -euo pipefail
n=${1:-200}
wmra=${2:-target/release/wmra}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
ok=0
for i in $(seq 1 "$n"); do
  rec="$dir/r$i.jsonl"
  if ! out=$("$wmra" run --goal 0.20,0.30,0.25 --duration 0.05 --record "$rec" --run "consecutive-$i" 2>"$dir/err"); then
    echo "run $i failed:"; cat "$dir/err"; exit 1
  fi
  steps=$(sed -n 's/^reached after \([0-9]*\) steps.*/\1/p' <<<"$out")
  lines=$(wc -l <"$rec")
  first=$(head -c 11 "$rec")
  if [[ "$first" != '{"step":0,"' || "$lines" -ne $((steps + 1)) ]]; then
    echo "run $i: $lines lines for $steps steps, first line starts ${first}"; exit 1
  fi
  ok=$((ok + 1))
done
echo "$ok of $n runs: every record complete from step 0"

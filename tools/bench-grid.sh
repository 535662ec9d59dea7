#!/usr/bin/env bash
# Print the benchmark sweep file of tools/bench-sweep.sh and tools/bench-shards.sh: 32 goals
# x 64 natural frequencies of the controller (30..61.5 rad/s) = 2048 runs of a 2 s motion,
# every goal reachable under Table 2's limits from the home pose.
set -euo pipefail
freqs="$(seq 30 0.5 61.5 | paste -sd, -)"
goals=""
for x in 0.10 0.14 0.18 0.22; do
    for y in 0.05 0.15 0.25 0.35; do
        for z in 0.26 0.30; do
            goals+="[$x, $y, $z], "
        done
    done
done
cat <<TOML
# tools/bench-grid.sh: 32 goals x 64 gains = 2048 runs of a 2 s motion.
[base]
duration = 2.0
dt = 0.001

[grid]
goal = [${goals%, }]
natural_frequency = [$freqs]
TOML

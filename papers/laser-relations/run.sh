#!/usr/bin/env bash
# Kümmerle et al. 2009's table (scan matching, RBPF, graph mapping on logs
# with relations) with diptych's scan-matching odometry, grid FastSLAM and
# laser pose graph in the same columns.
# usage: papers/laser-relations/run.sh [LOG RELATIONS]... > log.jsonl
# ($DIPTYCH names the binary, default target/release/diptych; $SEEDS the
# grid FastSLAM seeds, default "1 2 3".)
# It runs `diptych compare` on the embedded Intel log (scored against its
# embedded relations) and on every LOG given with its RELATIONS file, once
# per seed, the pose graph searching for loop closures at every fifth
# node. Each output line is one JSON object: the log, the seed and the
# comparison's metrics (every estimator's relations error and time), the
# log's path shortened to its file name.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin="${DIPTYCH:-target/release/diptych}"
seeds="${SEEDS:-1 2 3}"
run() {
    local name="$1" seed="$2" log="$3"
    shift 2
    local out
    out=$("$bin" compare "$@" --closure-every 5 --seed "$seed" --json --quiet)
    out="${out//"$log"/$(basename "$log")}"
    echo "{\"log\": \"$name\", \"seed\": $seed, \"result\": $(echo "$out" | tr -d '\n')}"
}
for seed in $seeds; do
    run intel "$seed" intel
done
while [ "$#" -ge 2 ]; do
    log="$1" relations="$2"
    shift 2
    name="$(basename "$log")"
    for seed in $seeds; do
        run "${name%%.*}" "$seed" "$log" --relations "$relations"
    done
done

#!/usr/bin/env bash
# SE-Sync's table beside diptych's certified solutions and GTSAM's LM.
# usage: papers/se-sync/run.sh DATA_DIR > log.jsonl
# ($DIPTYCH names the binary, default target/release/diptych.)
# For every graph (in DATA_DIR) it runs, one after the other so the load is
# the same for both: `diptych certify` from the file's values, odometry
# chaining and random rotations (seed 1), then GTSAM's batch LM
# (benches/peers/gtsam_peer.py; needs a Python with gtsam as $PYTHON).
# Each output line is one JSON object tagged with the graph and the run.
set -euo pipefail
cd "$(dirname "$0")/../.."
data="${1:?usage: run.sh DATA_DIR}"
python="${PYTHON:-python3}"
bin="${DIPTYCH:-target/release/diptych}"
for graph in parking-garage.g2o sphere2500.sesync.g2o smallGrid3D.g2o tinyGrid3D.g2o \
    input_INTEL_g2o.g2o input_M3500_g2o.g2o; do
    for init in file odometry random; do
        out=$("$bin" certify "$data/$graph" --init "$init" --seed 1 --json --quiet)
        echo "{\"graph\": \"$graph\", \"run\": \"certify-$init\", \"result\": $(echo "$out" | tr -d '\n')}"
    done
    out=$("$python" benches/peers/gtsam_peer.py solve "$data/$graph")
    echo "{\"graph\": \"$graph\", \"run\": \"gtsam-lm\", \"result\": $(echo "$out" | tr -d '\n')}"
done

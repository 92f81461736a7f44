#!/usr/bin/env bash
# Reads run.sh's output (JSON lines) and prints, per log and estimator, the
# mean over the seeds of the relations errors (translation m, rotation deg)
# with their spread (minimum and maximum over the seeds), and the mean time.
# usage: papers/laser-relations/summarise.sh log.jsonl   (needs jq)
set -euo pipefail
jq -rs '
  [ .[] | .log as $log | .seed as $seed | .result.entries[]
    | select(.relations != null)
    | {log: $log, seed: $seed, estimator: .estimator,
       t: .relations.abs_translation_m.mean, r: .relations.abs_rotation_deg.mean,
       time: .time_s} ]
  | group_by([.log, .estimator])[]
  | (map(.t)) as $t | (map(.r)) as $r
  | "\(.[0].log)\t\(.[0].estimator)\t\(length) seeds\ttrans \($t | add / length | . * 10000 | round / 10000) m [\($t | min | . * 10000 | round / 10000), \($t | max | . * 10000 | round / 10000)]\trot \($r | add / length | . * 100 | round / 100) deg [\($r | min | . * 100 | round / 100), \($r | max | . * 100 | round / 100)]\ttime \(map(.time) | add / length | . * 10 | round / 10) s"
' "${1:?usage: summarise.sh log.jsonl}"

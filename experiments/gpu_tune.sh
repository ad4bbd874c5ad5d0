#!/usr/bin/env bash
# The GPU batch of issue 17 (branch tune), under hard time caps (≤ 470 s in all); results under $OUT (default results/).
#   1. experiments/tune_at_scale.py: 10^5-draw certification throughput, 10^4-draw Adam steps, then (if time) a whole run;
#   2. experiments/prop7_check.py --certify 0.01: analytic / empirical / certified r of cases A, B, C side by side.
# Each script writes its JSON as each phase or case ends, so a cap keeps what finished.
set -u
OUT=${OUT:-results}
timeout 210 python experiments/tune_at_scale.py --out "$OUT/scale" --budget 110 --steps 8
echo "tune_at_scale rc=$?"
timeout 255 python experiments/prop7_check.py --certify 0.01 --train-draws 500 --steps 15 --certify-draws 1000 \
  --test-draws 5000 --chunk 500 --out "$OUT/prop7"
echo "prop7_check --certify rc=$?"

#!/usr/bin/env bash
set -u
export PYTHONUNBUFFERED=1 PYTHONPATH=$PWD
d=/tmp/p20; mkdir -p $d; t0=$(date +%s)
{ date -u; nvidia-smi --query-gpu=name --format=csv,noheader; cat .gpu/commit.txt; } > $d/env.txt
for sc in afp basic; do
timeout 110 python3 experiments/benchmarks/kernel_profile.py --gpu --no-split --closed-loop 16384 --scheme $sc --top 40 --out $d/kernels_$sc.md > $d/$sc.out 2>&1; echo "$sc rc $? at $(( $(date +%s) - t0 ))s"
done
tar -czf $OUT/p20.tar.gz -C /tmp p20
grep -h "Wall per call" $d/kernels_*.md

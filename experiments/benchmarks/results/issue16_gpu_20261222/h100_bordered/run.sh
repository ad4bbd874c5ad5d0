#!/usr/bin/env bash
set -u
export PYTHONUNBUFFERED=1
d=/tmp/p21; mkdir -p $d; t0=$(date +%s)
{ date -u; nvidia-smi --query-gpu=name --format=csv,noheader; cat .gpu/commit.txt; } > $d/env.txt
B="--gpu --repeats 3 --budget 8 --batch-sizes 16384 --schemes afp --qp-batch 0"
run() { local name=$1 dir=$2 cap=$3; shift 3; ( cd $dir && PYTHONPATH=$PWD timeout --kill-after=5 $cap python3 experiments/benchmarks/branch_compare.py measure $B "$@" --out $d/$name.json > $d/$name.out 2>&1 ); echo "$name rc $? at $(( $(date +%s) - t0 ))s"; }
run eigen .base 95
run small . 95
PYTHONPATH=$PWD python3 experiments/benchmarks/branch_compare.py report $d/eigen.json $d/small.json --out $d/perf.md > $d/report.out 2>&1
tar -czf $OUT/p21.tar.gz -C /tmp p21
cut -c1-300 $d/perf.md | tail -3

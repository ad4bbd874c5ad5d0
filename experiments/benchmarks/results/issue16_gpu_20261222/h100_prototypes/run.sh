#!/usr/bin/env bash
# prototypes of ADMM speed-ups, cold QP C=100 B=32768, each its own process (patches in .gpu/proto.py)
set -u
export PYTHONPATH=$PWD PYTHONUNBUFFERED=1
d=/tmp/p18; mkdir -p $d; t0=$(date +%s)
nvidia-smi --query-gpu=name --format=csv,noheader > $d/env.txt
for v in base alg=bf16x6 alg=tf32x3 alg=bf16x3 alg=bf16x9 checks nodual checks,nodual; do
  p=$v; [ $v = base ] && p=""
  PROTO=$p timeout --kill-after=5 70 python3 .gpu/proto.py $d/${v//[=,]/_}.json > $d/${v//[=,]/_}.out 2>&1
  echo "$v rc $? at $(( $(date +%s) - t0 ))s: $(tail -1 $d/${v//[=,]/_}.out | cut -c1-250)"
done
python3 - <<'PY'
import numpy as np, glob
b = np.load("/tmp/p18/base.x.npy")
for f in sorted(glob.glob("/tmp/p18/*.x.npy")):
    print(f, float(np.abs(np.load(f) - b).max()))
PY
tar -czf $OUT/p18.tar.gz -C /tmp p18

#!/usr/bin/env bash
# The GPU benchmarks of issues 2, 3, 4, 6 and 7 in one or two device calls, each step under its own time cap.
#
#   bash experiments/benchmarks/gpu_suite.sh a   # prop7_sweep --gpu, qp_solvers --gpu, closed_loop --gpu
#   bash experiments/benchmarks/gpu_suite.sh b   # sweep --gpu, mjx_coupled --gpu
#   bash experiments/benchmarks/gpu_suite.sh c   # stragglers --gpu (solver.inaccurate_after at B = 16384)
#   bash experiments/benchmarks/gpu_suite.sh coupled  # issue 12: mjx_coupled --gpu, main (.base/) then this tree,
#        B = 1024, then mjx_substep_profile --gpu (the physics step's parts and the MPC step, B = 1024)
#   bash experiments/benchmarks/gpu_suite.sh walks  # issue 12's 10 s walks (mjx_walks_10s.py), both robots
#   bash experiments/benchmarks/gpu_suite.sh compile  # issue 16: compile_time.py, main (.base/) then this tree
#   bash experiments/benchmarks/gpu_suite.sh perf  # issue 16: main (.base/, a git archive of main) against this
#        tree, same call: branch_compare.py (closed loop nao basic/AFP at B = 1024, 16384; cold QP C = 100, B = 32768)
#
# Run from the repository root (of this checkout) on the device machine. Outputs go under $OUT/<phase>/ and are
# packed into $OUT/<phase>.tar.gz at the end (the device tool returns at most 8 files); logs stay readable as
# $OUT/<phase>.log. WHEELS (default .whl) holds wheels for osqp, mujoco, mjx, …, installed into /tmp/site.
# BUDGET (seconds, default 540) caps the whole phase: each step gets min(its cap, what is left - 15 s).
set -u
phase=${1:?phase a, b, c, coupled, walks, compile or perf}
OUT=${OUT:-results/gpu}
WHEELS=${WHEELS:-.whl}
BUDGET=${BUDGET:-540}
dir=$OUT/$phase
mkdir -p "$dir"
log=$OUT/$phase.log
start=$(date +%s)
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD:${PYTHONPATH:-}
if ls "$WHEELS"/*.whl >/dev/null 2>&1; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site "$WHEELS"/*.whl \
    >>"$log" 2>&1 || echo "wheel install failed" >>"$log"
fi

step() {  # step NAME CAP_SECONDS COMMAND...
  local name=$1 cap=$2; shift 2
  local left=$((BUDGET - ($(date +%s) - start) - 15))
  ((cap > left)) && cap=$left
  if ((cap < 20)); then echo "== $name: skipped (no time left)" | tee -a "$log"; return; fi
  echo "== $name (cap ${cap}s): $*" | tee -a "$log"
  local t0=$(date +%s)
  timeout --signal=INT --kill-after=10 "$cap" "$@" >"$dir/$name.out" 2>&1
  local rc=$?
  echo "== $name: rc $rc after $(($(date +%s) - t0))s" | tee -a "$log"
  tail -n 25 "$dir/$name.out" >>"$log"
}

{
  date -u; nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, jaxlib, sys; print('python', sys.version.split()[0], 'jax', jax.__version__, jax.devices())"
  python3 -c "import osqp, scipy, mujoco; print('osqp', osqp.__version__, 'scipy', scipy.__version__, 'mujoco', mujoco.__version__)"
} >>"$log" 2>&1
cat "$log"

case $phase in
a)
  step prop7_sweep 90 python3 experiments/benchmarks/prop7_sweep.py --gpu --instances 100000 --chunk 25000 \
    --out "$dir/prop7_sweep.md"
  step qp_solvers 120 python3 experiments/benchmarks/qp_solvers.py --gpu --C 100 --batch-sizes 1 1024 8192 32768 \
    --batched-variants adaptive --matmul-precision default --osqp-loop-max 256 --repeats 3 --workers 8 --out "$dir/qp_solvers.md"
  step closed_loop 300 python3 experiments/benchmarks/closed_loop.py --gpu --batch-sizes 1024 16384 \
    --batch-duration 2 --matmul-precision default --osqp-instances 1 --repeats 3 --budget 15 --out "$dir/closed_loop.md"
  ;;
b)
  step sweep 220 python3 experiments/benchmarks/sweep.py --gpu --batches 1024,8192,32768 --horizons 0.5,2.0 \
    --steps 100 --repeats 2 --osqp-instances 1 --out "$dir/sweep"
  step mjx_coupled 280 python3 experiments/benchmarks/mjx_coupled.py --gpu --batch 1024 4096 64 --periods 50 \
    --repeats 3 --out "$dir/mjx_coupled.md"
  ;;
c)
  step stragglers 240 python3 experiments/benchmarks/stragglers.py --gpu --B 16384 --duration 2 --repeats 1 \
    --variants default "inaccurate after 50" "inaccurate after 25" --out "$dir/stragglers.md"
  ;;
perf)
  # PERF_ARGS replaces the device and sizes (a CPU dry run: PERF_ARGS="--batch-sizes 8 --duration 0.1 --qp-batch 16 --C 20")
  read -r -a perf_args <<<"${PERF_ARGS:---gpu}"
  [ -d .base/ismpc_jax ] || echo "no .base/ (main's tree): the main rows are missing" | tee -a "$log"
  step main 210 env PYTHONPATH=/tmp/site:$PWD/.base python3 experiments/benchmarks/branch_compare.py measure \
    --repeats 3 --budget 15 "${perf_args[@]}" --out "$dir/main.json"
  step branch 210 env PYTHONPATH=/tmp/site:$PWD python3 experiments/benchmarks/branch_compare.py measure \
    --repeats 3 --budget 15 "${perf_args[@]}" --out "$dir/branch.json"
  # a variant of this tree's compaction (two levels) on the largest batches
  step branch_levels2 100 env PYTHONPATH=/tmp/site:$PWD python3 experiments/benchmarks/branch_compare.py measure \
    --repeats 3 --budget 10 --batch-sizes 16384 "${perf_args[@]}" --schemes basic --qp-batch 0 --solver compaction_levels=2 \
    --out "$dir/branch_levels2.json"
  # float64 references of instance 0 on the CPU, both trees at once, after the timed runs (no CPU contention there)
  cap=$((BUDGET - ($(date +%s) - start) - 20)); ((cap > 150)) && cap=150
  echo "== float64 references (cap ${cap}s)" | tee -a "$log"
  PYTHONPATH=/tmp/site:$PWD/.base timeout "$cap" python3 experiments/benchmarks/branch_compare.py reference "${perf_args[@]}" \
    --out "$dir/main_f64.json" >"$dir/main_f64.out" 2>&1 &
  PYTHONPATH=/tmp/site:$PWD timeout "$cap" python3 experiments/benchmarks/branch_compare.py reference "${perf_args[@]}" \
    --out "$dir/branch_f64.json" >"$dir/branch_f64.out" 2>&1 &
  wait
  tail -n 3 "$dir"/*_f64.out >>"$log"
  python3 experiments/benchmarks/branch_compare.py report "$dir/main.json" "$dir/branch.json" "$dir/branch_levels2.json" \
    --out "$dir/perf.md" \
    >>"$log" 2>&1
  ;;
coupled)
  # COUPLED_ARGS replaces the device and sizes (a CPU dry run: COUPLED_ARGS="--batch 2 --periods 2 --repeats 1",
  # PROFILE_ARGS="--batch 2 --repeats 1"); the raw loop's program is the same in both trees: a persistent
  # compilation cache lets the second tree load it (its "raw compile" column then reads the load)
  # one B per tree by default: the coupled loop compiles in 120-150 s on an H100 (2026-12-22), so two B do not fit
  read -r -a coupled_args <<<"${COUPLED_ARGS:---gpu --batch 1024 --periods 50 --repeats 3}"
  read -r -a profile_args <<<"${PROFILE_ARGS:---gpu --batch 1024 --repeats 20}"
  export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jax_cache_coupled}
  [ -d .base/ismpc_jax ] || echo "no .base/ (main's tree): the main rows are missing" | tee -a "$log"
  step coupled_main 230 env PYTHONPATH=/tmp/site:$PWD/.base python3 .base/experiments/benchmarks/mjx_coupled.py \
    "${coupled_args[@]}" --budget 1000 --out "$dir/mjx_coupled_main.md"
  step coupled_branch 230 env PYTHONPATH=/tmp/site:$PWD python3 experiments/benchmarks/mjx_coupled.py \
    "${coupled_args[@]}" --budget 1000 --out "$dir/mjx_coupled_branch.md"
  step substep_profile 200 python3 experiments/benchmarks/mjx_substep_profile.py "${profile_args[@]}" --skip-checks \
    --out "$dir/substep_profile.md"
  ;;
walks)
  # WALKS_ARGS: e.g. "--duration 0.2" for a CPU dry run
  read -r -a walks_args <<<"${WALKS_ARGS:-}"
  step mjx_walks_10s 420 python3 experiments/mjx_walks_10s.py "${walks_args[@]}" --out "$dir"
  ;;
compile)
  # issue 16's compile time: compile_time.py (nao basic, AFP, vmapped B = 4; float32), main (.base/) then this tree
  step compile_main 200 env PYTHONPATH=/tmp/site:$PWD/.base python3 experiments/benchmarks/compile_time.py --clock wall \
    --out "$dir/compile_main.md"
  step compile_branch 200 env PYTHONPATH=/tmp/site:$PWD python3 experiments/benchmarks/compile_time.py --clock wall \
    --out "$dir/compile_branch.md" --compare "$dir/compile_main.json"
  ;;
*) echo "unknown phase $phase" >&2; exit 2 ;;
esac
tar -czf "$OUT/$phase.tar.gz" -C "$OUT" "$phase"
echo "== phase $phase done after $(($(date +%s) - start))s" | tee -a "$log"
# the reports' tables last, so that they are in the tool's output tail
for f in "$dir"/*.md "$dir"/*/table.md; do [ -f "$f" ] && { echo "### $f"; grep -E '^\||^- \*\*(device|jax)|Target|target|met|missed|FAIL|OSQP|Ratio|At ' "$f" | cut -c1-400; }; done

"""Prototype patches (not committed): measure candidate ADMM speed-ups on the GPU before building them properly.
PROTO=alg=bf16x6,checks  python .gpu/proto.py OUT_JSON"""
import json, os, sys, time
from pathlib import Path
sys.path.insert(0, os.getcwd())
import jax, jax.numpy as jnp, numpy as np
from ismpc_jax.qp import structured, bordered, admm
opts = dict(kv.split("=") if "=" in kv else (kv, "1") for kv in os.environ.get("PROTO", "").split(",") if kv)
P = jax.lax.DotAlgorithmPreset
ALG = {"highest": jax.lax.Precision.HIGHEST, "bf16x3": P.BF16_BF16_F32_X3, "bf16x6": P.BF16_BF16_F32_X6,
       "bf16x9": P.BF16_BF16_F32_X9, "tf32x3": P.TF32_TF32_F32_X3}
if "alg" in opts:
    a = ALG[opts["alg"]]
    def cs(U):
        C = U.shape[-1]; return jnp.matmul(U, jnp.asarray(structured._ones_lower(C), U.dtype).T, precision=a)
    def rcs(G):
        C = G.shape[-1]; return jnp.matmul(G, jnp.asarray(structured._ones_lower(C), G.dtype), precision=a)
    def solve_with(self, rhs, factors):
        d, dv, gamma = factors
        R = rhs.reshape(self.k, self.C)
        S = jnp.matmul(R, self.V, precision=a)
        T = d * S
        if self.stability:
            T = T - (gamma * jnp.sum(dv * S, axis=-1))[:, None] * dv
        return jnp.matmul(T, self.VT, precision=a).reshape(-1)
    structured._cumsum, structured._rcumsum, bordered._cumsum, bordered._rcumsum = cs, rcs, cs, rcs
    structured.ZmpOperator.solve_with = solve_with
if "checks" in opts:
    admm._inf_norms = lambda *v: tuple(jnp.max(jnp.abs(x), initial=0.0) for x in v)
    admm._finite = lambda *arrs: jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in arrs]))
if "nodual" in opts:  # exact for strictly convex QPs (IS-MPC's identity cost): the certificate cannot fire
    admm._dual_certificate = lambda op, q, l, u, dx: (jnp.zeros((), dx.dtype),) * 4
def main():
    from experiments.benchmarks import kernel_profile, qp_solvers, common
    out = Path(sys.argv[1]); dev = jax.devices()[0]
    class A: pass
    args = A(); args.C = 100; args.B = int(os.environ.get("B", 32768)); args.iterations = 50; args.repeats = 5; args.workers = 8
    res = dict(proto=opts, split=kernel_profile.iteration_split(args, dev))
    v = qp_solvers.our_variants(qp_solvers.parse_args(["--C", "100"]))[0]
    arrays = qp_solvers.batch_arrays(100, args.B, 0, 8)
    batch = tuple(jax.device_put(jnp.asarray(arrays[k], jnp.float32), dev) for k in ("angles", "weights", "q", "l", "u"))
    compiled, cs_ = common.compile_timed(qp_solvers.batched_function(v), *batch)
    sec, _, sol = common.median_time(compiled, *batch, repeats=5)
    its, st = np.asarray(sol.iterations), np.asarray(sol.status)
    res["cold"] = dict(seconds=sec, qps=args.B / sec, compile=cs_, iters_mean=float(its.mean()), iters_max=int(its.max()),
                       status_counts=np.bincount(st).tolist())
    np.save(out.with_suffix(".x.npy"), np.asarray(sol.x)[:512])
    out.write_text(json.dumps(res, indent=1))
    print(opts, f"iter {res['split']['iteration_s']*1e6:.1f} us check {res['split']['check_s']*1e6:.1f} us; cold {args.B/sec:,.0f} QP/s "
          f"iters {its.mean():.1f}/{its.max()} status {np.bincount(st).tolist()}", flush=True)

if __name__ == '__main__':
    main()

"""QP-solver benchmark: our ADMM against OSQP (and ProxQP, quadprog when installed) on IS-MPC QPs.

The problems are the IS-MPC-shaped family (``qp.families.ismpc_shaped``): n = 2C ZMP velocities,
m = 2C + 2 rows (rotated cumulative-sum ZMP boxes and two stability equalities), at C = 50, 100, 160.
Every solver is asked for the same accuracy, eps_abs = eps_rel = 1e-4 (OSQP's ∞-norm criteria, which
ours implements too), and the accuracy each one reaches is measured, not assumed: max |x − x*| and the
largest constraint violation, against a reference solved by OSQP at 1e-9 with polishing.

Sections (``--sections``):

* ``cold``: one instance from zero. N instances of the family; per instance the median of R calls, then
  the median over instances. OSQP is timed as setup + solve (a new problem needs a new factorization;
  its setup share is reported), ProxQP as init + solve, quadprog as one call.
* ``warm``: a receding horizon. A walk is planned, and at each control step the QP of the next C samples
  is built at the current LIP state (the family's rows; the stability row with an anticipative tail, which
  keeps the loop feasible); the state then moves by the reference solution's first input through the exact
  discretization (5.7), so the sequence is the one a closed loop would see. Each solve is warm-started
  from the previous solution shifted by one sample (x and the ZMP-row duals y: each coordinate block
  drops its first sample and repeats its last; the stability duals are kept; z = A x, as OSQP derives z
  from a warm x). OSQP gets the same warm start through ``update(q, l, u[, Ax])`` + ``warm_start(x, y)``.
  Two cases: footsteps that turn (A changes every step, so OSQP refactors in ``update``) and a straight
  walk (A constant, OSQP updates vectors only; our dense path can then use one prebuilt factor).
  Time per step: median over the steps after the first, over P passes; compile time is reported apart.
* ``batched``: throughput of B independent instances, vmapped and jit-compiled once per B, B / median
  wall time of one call. The structured operator is built inside the vmapped function from batched
  angles, so its constant eigenbasis V is shared by the batch. Compared with OSQP solving the same B
  problems cold in a Python loop (each timed once, setup + solve; solve alone is given too). A vmapped
  while-loop runs until its slowest instance converges, so mean and max iterations are both reported.
  With ``--gpu`` this runs on the first CUDA device for B up to 32768, once per matmul precision.

Timing: ``time.perf_counter`` around each call, ``jax.block_until_ready`` on its outputs, medians.
Compile time is ahead-of-time ``jit(...).lower(...).compile()``, excluded from the solve times. The
default dtype is float32 (JAX's default); ``--x64`` uses float64. No target is asserted: the script
reports what it measures, the "Targets" section compares the numbers with the issue's targets.

``OPENBLAS_NUM_THREADS`` is set to 1 unless given: XLA's CPU Cholesky calls LAPACK, and a multithreaded
OpenBLAS potrf inside XLA's own thread pool takes ~300× longer for n ≥ 256 on a 2-core machine.
``OMP_NUM_THREADS`` is set to 1 unless given, so that the peers run single-threaded (OSQP is anyway);
XLA keeps its own thread pool over all cores.

Usage::

    PYTHONPATH=. python experiments/benchmarks/qp_solvers.py            # full CPU run (minutes)
    PYTHONPATH=. python experiments/benchmarks/qp_solvers.py --quick    # smoke run (< 1 min)
    PYTHONPATH=. python experiments/benchmarks/qp_solvers.py --gpu      # batched throughput on CUDA

Writes ``results/benchmarks/qp_solvers.md`` (``--out``) and the raw numbers in a .json beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see the module docstring; must precede numpy
os.environ.setdefault("OMP_NUM_THREADS", "1")  # peers single-threaded, no spinning OpenMP workers

import argparse  # noqa: E402
import contextlib  # noqa: E402
import dataclasses  # noqa: E402
import importlib  # noqa: E402
import importlib.metadata  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from multiprocessing import get_context  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

try:
    from experiments.benchmarks import common
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import common

from ismpc_jax import lip, qp  # noqa: E402
from ismpc_jax.config import Solver  # noqa: E402
from ismpc_jax.qp import families, structured  # noqa: E402

DELTA = 0.01  # sampling time δ [s] of the family (its default)
COM_HEIGHT = 0.78  # [m], the family's default
REFERENCE_EPS = 1e-9
ACCURACY_SAMPLE = 16  # batched: instances compared with the reference


# ----------------------------------------------------------------------------------------
# problems
# ----------------------------------------------------------------------------------------
def instance(C: int, seed: int, index: int) -> dict:
    """Instance ``index`` of the family at C; the same (seed, C, index) always gives the same QP."""
    return families.ismpc_shaped(np.random.default_rng((seed, C, index)), C, delta=DELTA, com_height=COM_HEIGHT)


def _small_arrays(C: int, seed: int, indices: range) -> dict:
    """Stacked (angles, weights, q, l, u) of some instances: what the structured solver needs."""
    probs = [instance(C, seed, i) for i in indices]
    out = {k: np.stack([p["structure"][k] for p in probs]) for k in ("angles", "weights")}
    out.update({k: np.stack([p[k] for p in probs]) for k in ("q", "l", "u")})
    return out


def batch_arrays(C: int, count: int, seed: int, workers: int) -> dict:
    """(angles, weights, q, l, u) of instances 0…count−1, stacked; many instances are built in processes."""
    chunk = 2048
    if count <= 2 * chunk or workers <= 1:
        return _small_arrays(C, seed, range(count))
    ranges = [range(s, min(s + chunk, count)) for s in range(0, count, chunk)]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        parts = list(pool.map(_small_arrays, [C] * len(ranges), [seed] * len(ranges), ranges))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _footstep_plan(rng: np.random.Generator, count: int, turn: float, length: float = 0.1,
                   width: float = 0.2) -> np.ndarray:
    """Footstep centres and orientations (count, 3) [m, m, rad], alternating feet, as the family's walk."""
    theta = np.cumsum(np.concatenate([[0.0], rng.uniform(-turn, turn, count - 1)]))
    steps = np.zeros((count, 3))
    for j in range(1, count):
        side = 1.0 if j % 2 else -1.0
        c, s = np.cos(theta[j - 1]), np.sin(theta[j - 1])
        dx, dy = length * rng.uniform(0.5, 1.0), side * width
        steps[j, :2] = steps[j - 1, :2] + np.array([c * dx - s * dy, s * dx + c * dy])
    steps[:, 2] = theta
    return steps


def _box_path(plan: np.ndarray, first: int, count: int, step_samples: int = 50,
              ds_samples: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Box centres (count, 2) [m] and orientations (count,) [rad] of samples first…first+count−1, as in the family:
    the box stays on a footstep in single support and slides to the next one in double support (5.12)."""
    centers, angles = np.zeros((count, 2)), np.zeros(count)
    single = step_samples - ds_samples
    for i in range(count):
        j, phase = divmod(first + i, step_samples)
        if phase < single:
            centers[i], angles[i] = plan[j, :2], plan[j, 2]
        else:
            s = (phase - single + 1) / (ds_samples + 1)
            centers[i] = (1 - s) * plan[j, :2] + s * plan[j + 1, :2]
            angles[i] = (1 - s) * plan[j, 2] + s * plan[j + 1, 2]
    return centers, angles


TAIL_SAMPLES = 200  # anticipative tail length; e^{-ηδ·200} ≈ 1e-3 of the first weight


def _tail_weights(eta: float, C: int) -> tuple[np.ndarray, np.ndarray]:
    """e^{-iηδ} for the horizon (i < C) and for the tail (C ≤ i < C + TAIL_SAMPLES)."""
    w = np.exp(-np.arange(C + TAIL_SAMPLES) * eta * DELTA)
    return w[:C], w[C:]


def _horizon_qp(plan: np.ndarray, k: int, C: int, zmp0: np.ndarray, xu: np.ndarray, eta: float,
                box: float = 0.04) -> dict:
    """IS-MPC QP at control step k over samples k+1…k+C, in the row layout of ``families.ismpc_shaped``.

    The ZMP rows and A are the family's; the stability row uses an anticipative tail (beyond the horizon the
    ZMP velocity is conjectured from the plan's box centres), so that the closed loop stays feasible where
    the truncated tail of a 0.5 s horizon would not.

    Args:
        plan: footsteps (F, 3); k: control step (samples since the walk began); zmp0, xu: (2,) current ZMP
            and unstable component [m]; eta: LIP frequency η [1/s].
    """
    centers, angles = _box_path(plan, k + 1, C)
    tail_centers, _ = _box_path(plan, k + C, TAIL_SAMPLES + 1)
    weights, tail_weights = _tail_weights(eta, C)
    cum = DELTA * np.tril(np.ones((C, C)))
    c, s = np.cos(angles), np.sin(angles)
    rel = centers - zmp0
    gain = eta / (1 - np.exp(-eta * DELTA))
    stab = np.zeros((2, 2 * C))
    stab[0, :C], stab[1, C:] = weights, weights
    A = np.vstack([np.hstack([c[:, None] * cum, s[:, None] * cum]), np.hstack([-s[:, None] * cum, c[:, None] * cum]),
                   stab])
    r = np.concatenate([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
    # stability (5.19) with the tail: Σ_{i<C} e^{-iηδ} u_i = gain (x_u − x_z) − Σ_{i≥C} e^{-iηδ} ũ_i
    b = gain * (xu - zmp0) - tail_weights @ (np.diff(tail_centers, axis=0) / DELTA)
    lo = np.concatenate([r - box / 2, b])
    hi = np.concatenate([r + box / 2, b])
    return dict(P=np.eye(2 * C), q=np.zeros(2 * C), A=A, l=lo, u=hi,
                structure=dict(angles=angles, weights=weights, delta=DELTA))


def receding_horizon(C: int, steps: int, turn: float, seed: int) -> list[dict]:
    """Closed-loop sequence of IS-MPC QPs; each carries the reference solution ``x_ref`` that drives the loop.

    The ZMP starts on the first footstep and the CoM at rest at the x_u of a ZMP path through the box
    centres (feasible, as the family draws it); after each QP the LIP state moves by the reference's first
    ZMP velocities through the exact discretization (5.7). Needs OSQP (the reference solver).
    """
    rng = np.random.default_rng((seed, C, 7919))
    eta = float(np.sqrt(9.81 / COM_HEIGHT))
    a, b = (np.asarray(v, np.float64) for v in lip.discrete_model(eta, DELTA))
    plan = _footstep_plan(rng, (steps + C + TAIL_SAMPLES) // 50 + 3, turn)
    path, _ = _box_path(plan, 0, C + TAIL_SAMPLES + 1)
    zmp0 = path[0]
    xu = zmp0 + np.concatenate(_tail_weights(eta, C)) @ (np.diff(path, axis=0) / DELTA) * (1 - np.exp(-eta * DELTA)) / eta
    state = np.stack([xu, np.zeros(2), zmp0], axis=1)  # per axis (x_c, ẋ_c, x_z)
    mask = zmp_mask(C, rotating=turn > 0)
    index = mask.T.nonzero()[::-1]  # A's entries in CSC order
    ref = None
    seq = []
    for k in range(steps):
        prob = _horizon_qp(plan, k, C, state[:, 2], state[:, 0] + state[:, 1] / eta, eta)
        if ref is None:
            ref = Osqp.setup(prob, REFERENCE_EPS, mask=mask, polishing=True, max_iter=400_000)
        elif turn > 0:
            ref.update(q=prob["q"], l=prob["l"], u=prob["u"], Ax=prob["A"][index])
        else:
            ref.update(q=prob["q"], l=prob["l"], u=prob["u"])
        res = ref.solve()
        if res.info.status != "solved":
            raise RuntimeError(f"reference failed at step {k} of the C={C} sequence: {res.info.status}")
        prob["x_ref"] = res.x.copy()
        seq.append(prob)
        state = state @ a.T + res.x[[0, C]][:, None] * b[None, :]
    return seq


def zmp_mask(C: int, rotating: bool) -> np.ndarray:
    """Sparsity (m, n) of A over a sequence: rotated boxes fill all four cumsum blocks, straight ones two."""
    L = np.tril(np.ones((C, C), bool))
    Z = np.zeros((C, C), bool)
    top = np.hstack([L, L if rotating else Z])
    bottom = np.hstack([L if rotating else Z, L])
    stab = np.zeros((2, 2 * C), bool)
    stab[0, :C], stab[1, C:] = True, True
    return np.vstack([top, bottom, stab])


def shift(x, y, C: int, xp=jnp):
    """Warm start for the next step: each coordinate block drops its first sample and repeats its last.

    x (2C,); y (2C + 2,): ZMP-row duals shifted per block, the two stability duals kept.
    """
    def roll(v):
        v = v.reshape(2, C)
        return xp.concatenate([v[:, 1:], v[:, -1:]], axis=1).reshape(-1)

    return roll(x), xp.concatenate([roll(y[: 2 * C]), y[2 * C:]])


def accuracy(prob: dict, x) -> tuple[float | None, float]:
    """(max |x − x*| or None without a reference, max constraint violation max(l − Ax, Ax − u, 0))."""
    x = np.asarray(x, np.float64)
    Ax = prob["A"] @ x
    viol = float(np.max(np.maximum(np.maximum(prob["l"] - Ax, Ax - prob["u"]), 0.0)))
    ref = prob.get("x_ref")
    return (None if ref is None else float(np.max(np.abs(x - ref)))), viol


def add_references(probs: list[dict]) -> None:
    """Attach ``x_ref`` (OSQP at 1e-9 with polishing) when OSQP is installed."""
    if not Osqp.available():
        return
    for p in probs:
        res = Osqp.setup(p, REFERENCE_EPS, polishing=True, max_iter=400_000).solve()
        if res.info.status == "solved":
            p["x_ref"] = res.x.copy()


# ----------------------------------------------------------------------------------------
# our solver
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Variant:
    """One configuration of our solver: path ("structured", "dense", "factored"), ρ rule and settings."""

    path: str
    rule: str  # "adaptive", "fixed" or "tight" (adaptive at the tighter --eps-tight)
    settings: Solver

    @property
    def name(self) -> str:
        path = {"structured": "structured", "dense": "dense solve", "factored": "solve_factored"}[self.path]
        rule = {"adaptive": "adaptive ρ", "fixed": "fixed ρ"}.get(self.rule, f"adaptive ρ, eps {self.settings.eps_abs:g}")
        return f"ours {path}, {rule}"


DEFAULT = "ours structured, adaptive ρ"


def our_variants(args) -> list[Variant]:
    """Our solver's configurations; the first is the default the targets are judged on."""
    limits = dict(max_iter=args.max_iter)
    tol = dict(eps_abs=args.eps, eps_rel=args.eps)
    adaptive = dict(rho=args.rho, adaptive_rho=True, adaptive_rho_interval=args.rho_interval)
    variants = [
        Variant("structured", "adaptive", Solver(**adaptive, **tol, **limits)),
        Variant("structured", "fixed", Solver(rho=args.rho_fixed, adaptive_rho=False, **tol, **limits)),
    ]
    if args.eps_tight:
        tight = dict(eps_abs=args.eps_tight, eps_rel=args.eps_tight)
        variants.append(Variant("structured", "tight", Solver(**adaptive, **tight, **limits)))
    variants += [
        Variant("dense", "adaptive", variants[0].settings),
        Variant("dense", "fixed", variants[1].settings),
        Variant("factored", "fixed", variants[1].settings),
    ]
    return variants


def step_function(v: Variant, C: int) -> Callable:
    """f(x_prev, y_prev, *data) → Solution, warm-started from the shifted previous solution (zeros: cold)."""
    s = v.settings
    if v.path == "structured":
        def f(x_prev, y_prev, angles, weights, q, l, u):
            op = structured.zmp_operator(angles, DELTA, weights, s)
            x0, y0 = shift(x_prev, y_prev, C)
            z0 = op.matvec(x0 / op.D) / op.E  # unscaled A x0
            return qp.solve_operator(op, q, l, u, s, qp.WarmStart(x0, z0, y0))
    elif v.path == "dense":
        def f(x_prev, y_prev, P, q, A, l, u):
            x0, y0 = shift(x_prev, y_prev, C)
            return qp.solve(P, q, A, l, u, s, qp.WarmStart(x0, A @ x0, y0))
    else:
        def f(x_prev, y_prev, fac, A, q, l, u):
            x0, y0 = shift(x_prev, y_prev, C)
            return qp.solve_factored(fac, q, l, u, s, qp.WarmStart(x0, A @ x0, y0))
    return f


def step_data(v: Variant, prob: dict, dtype, device, fac=None) -> tuple:
    """The arrays after (x_prev, y_prev) that ``step_function(v)`` takes, on ``device``."""
    put = lambda a: jax.device_put(jnp.asarray(a, dtype), device)  # noqa: E731
    st = prob["structure"]
    if v.path == "structured":
        return tuple(put(a) for a in (st["angles"], st["weights"], prob["q"], prob["l"], prob["u"]))
    if v.path == "dense":
        return tuple(put(prob[k]) for k in "PqAlu")
    return (fac, *(put(prob[k]) for k in "Aqlu"))


def build_factor(v: Variant, prob: dict, dtype, device):
    """A prebuilt ``qp.factor`` for a constant A; returns (factor, seconds incl. compile, seconds steady)."""
    put = lambda a: jax.device_put(jnp.asarray(a, dtype), device)  # noqa: E731
    P, A, l, u = (put(prob[k]) for k in "PAlu")
    fn = lambda P, A, l, u: qp.factor(P, A, l, u, v.settings)  # noqa: E731
    compiled, compile_s = common.compile_timed(fn, P, A, l, u)
    steady, _, fac = common.median_time(compiled, P, A, l, u, repeats=3)
    return fac, compile_s, steady


def zeros_like_solution(C: int, dtype, device) -> tuple:
    put = lambda a: jax.device_put(a, device)  # noqa: E731
    return put(jnp.zeros(2 * C, dtype)), put(jnp.zeros(2 * C + 2, dtype))


def batched_function(v: Variant) -> Callable:
    """vmapped cold structured solve over (angles, weights, q, l, u), each (B, ·)."""
    s = v.settings

    def one(angles, weights, q, l, u):
        op = structured.zmp_operator(angles, DELTA, weights, s)
        return qp.solve_operator(op, q, l, u, s)

    return jax.vmap(one)


# ----------------------------------------------------------------------------------------
# peers (imported lazily: a GPU machine may have none of them)
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass
class PeerResult:
    seconds: float  # the whole call: setup + solve (cold), or update + warm start + solve
    setup: float | None  # setup share (cold) / one-off setup of the sequence (warm); None: no separate setup
    x: np.ndarray
    iterations: int
    solved: bool


def _module(name: str):
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


class Peer:
    """A peer solver. ``prepare`` converts a problem to the peer's input format outside the timed region;
    ``cold`` times one solve from scratch; ``sequence`` times a warm-started receding horizon."""

    name = ""
    module = ""

    @classmethod
    def available(cls) -> bool:
        return _module(cls.module) is not None

    @classmethod
    def version(cls) -> str:
        try:
            return importlib.metadata.version(cls.module)
        except importlib.metadata.PackageNotFoundError:
            return getattr(_module(cls.module), "__version__", "installed")

    def __init__(self, eps: float):
        self.eps = eps

    def prepare(self, prob: dict, mask: np.ndarray | None = None) -> dict:
        raise NotImplementedError

    def cold(self, data: dict) -> PeerResult:
        raise NotImplementedError

    def sequence(self, datas: list[dict], C: int, rotating: bool) -> list[PeerResult]:
        raise NotImplementedError


class Osqp(Peer):
    """OSQP 1.x with eps_abs = eps_rel = eps, polishing off, its default adaptive ρ and check interval."""

    name, module = "OSQP", "osqp"

    @staticmethod
    def matrices(prob: dict, mask: np.ndarray | None = None) -> tuple:
        """(upper-triangular P, A) in CSC; ``mask`` fixes A's sparsity (explicit zeros kept) for ``update(Ax=)``."""
        sp = importlib.import_module("scipy.sparse")
        A = prob["A"]
        mask = A != 0 if mask is None else mask
        cols, rows = np.nonzero(mask.T)  # CSC order: by column, then row
        indptr = np.concatenate([[0], np.cumsum(mask.sum(axis=0))])
        return sp.csc_matrix(np.triu(prob["P"])), sp.csc_matrix((A[rows, cols], rows, indptr), shape=A.shape)

    @classmethod
    def setup(cls, prob: dict, eps: float, mask: np.ndarray | None = None, polishing: bool = False,
              max_iter: int = 4000, matrices: tuple | None = None):
        """A set-up OSQP object for ``prob``."""
        P, A = matrices or cls.matrices(prob, mask)
        solver = importlib.import_module("osqp").OSQP()
        solver.setup(P, prob["q"], A, prob["l"], prob["u"], eps_abs=eps, eps_rel=eps, polishing=polishing,
                     max_iter=max_iter, verbose=False)
        return solver

    def prepare(self, prob: dict, mask: np.ndarray | None = None) -> dict:
        P, A = self.matrices(prob, mask)
        return dict(prob=prob, matrices=(P, A), Ax=A.data.copy())

    def cold(self, data: dict) -> PeerResult:
        start = time.perf_counter()
        solver = self.setup(data["prob"], self.eps, matrices=data["matrices"])
        mid = time.perf_counter()
        res = solver.solve()
        end = time.perf_counter()
        return PeerResult(end - start, mid - start, res.x, res.info.iter, res.info.status == "solved")

    def sequence(self, datas: list[dict], C: int, rotating: bool) -> list[PeerResult]:
        start = time.perf_counter()
        solver = self.setup(datas[0]["prob"], self.eps, matrices=datas[0]["matrices"])
        setup = time.perf_counter() - start
        res = solver.solve()
        out = [PeerResult(time.perf_counter() - start, setup, res.x, res.info.iter, res.info.status == "solved")]
        for d in datas[1:]:
            p = d["prob"]
            start = time.perf_counter()
            x0, y0 = shift(res.x, res.y, C, np)
            if rotating:  # new matrix values: OSQP refactors its KKT matrix
                solver.update(q=p["q"], l=p["l"], u=p["u"], Ax=d["Ax"])
            else:
                solver.update(q=p["q"], l=p["l"], u=p["u"])
            solver.warm_start(x=x0, y=y0)
            res = solver.solve()
            out.append(PeerResult(time.perf_counter() - start, setup, res.x, res.info.iter, res.info.status == "solved"))
        return out


class Proxqp(Peer):
    """ProxQP (proxsuite, dense backend) with eps_abs = eps_rel = eps; l = u rows go in as equalities."""

    name, module = "ProxQP", "proxsuite"

    def __init__(self, eps: float):
        super().__init__(eps)
        self.px = importlib.import_module("proxsuite").proxqp

    def prepare(self, prob: dict, mask: np.ndarray | None = None) -> dict:
        eq = prob["l"] == prob["u"]
        return dict(eq=eq, H=prob["P"], g=prob["q"], A=prob["A"][eq], b=prob["l"][eq], C=prob["A"][~eq],
                    l=prob["l"][~eq], u=prob["u"][~eq])

    def _new(self, d: dict):
        solver = self.px.dense.QP(d["g"].size, int(d["eq"].sum()), int((~d["eq"]).sum()))
        solver.settings.eps_abs = self.eps
        solver.settings.eps_rel = self.eps
        solver.settings.verbose = False
        solver.init(d["H"], d["g"], d["A"], d["b"], d["C"], d["l"], d["u"])
        return solver

    def _result(self, solver, seconds: float, setup: float) -> PeerResult:
        info = solver.results.info
        return PeerResult(seconds, setup, np.array(solver.results.x), info.iter,
                          info.status == self.px.QPSolverOutput.PROXQP_SOLVED)

    def cold(self, data: dict) -> PeerResult:
        start = time.perf_counter()
        solver = self._new(data)
        mid = time.perf_counter()
        solver.solve()
        end = time.perf_counter()
        return self._result(solver, end - start, mid - start)

    def sequence(self, datas: list[dict], C: int, rotating: bool) -> list[PeerResult]:
        start = time.perf_counter()
        solver = self._new(datas[0])
        setup = time.perf_counter() - start
        solver.solve()
        out = [self._result(solver, time.perf_counter() - start, setup)]
        solver.settings.initial_guess = self.px.InitialGuess.WARM_START
        eq = datas[0]["eq"]
        for d in datas[1:]:
            start = time.perf_counter()
            y = np.zeros(eq.size)
            y[eq], y[~eq] = solver.results.y, solver.results.z
            x0, y0 = shift(np.array(solver.results.x), y, C, np)
            if rotating:
                solver.update(g=d["g"], A=d["A"], b=d["b"], C=d["C"], l=d["l"], u=d["u"])
            else:
                solver.update(g=d["g"], b=d["b"], l=d["l"], u=d["u"])
            solver.solve(x0, y0[eq], y0[~eq])
            out.append(self._result(solver, time.perf_counter() - start, setup))
        return out


class Quadprog(Peer):
    """quadprog (Goldfarb–Idnani dual active set, dense): exact, no tolerance, no warm start."""

    name, module = "quadprog", "quadprog"

    def __init__(self, eps: float):
        super().__init__(eps)
        self.solve_qp = importlib.import_module("quadprog").solve_qp

    def prepare(self, prob: dict, mask: np.ndarray | None = None) -> dict:
        eq = prob["l"] == prob["u"]
        A = prob["A"]
        G = np.vstack([A[eq], A[~eq], -A[~eq]]).T  # quadprog: Gᵀx ≥ h, the first meq rows equalities
        h = np.concatenate([prob["l"][eq], prob["l"][~eq], -prob["u"][~eq]])
        return dict(P=prob["P"], a=-prob["q"], G=G, h=h, meq=int(eq.sum()))

    def cold(self, data: dict) -> PeerResult:
        start = time.perf_counter()
        x, _f, _xu, (iters, _), _lagr, _act = self.solve_qp(data["P"], data["a"], data["G"], data["h"], data["meq"])
        return PeerResult(time.perf_counter() - start, None, x, int(iters), True)

    def sequence(self, datas: list[dict], C: int, rotating: bool) -> list[PeerResult]:
        return [self.cold(d) for d in datas]


PEERS = (Osqp, Proxqp, Quadprog)


def available_peers(eps: float) -> tuple[list, list[str]]:
    """Instances of the installed peers, and a note for each missing one."""
    peers, notes = [], []
    for cls in PEERS:
        if cls.available():
            peers.append(cls(eps))
        else:
            notes.append(f"{cls.name} is not installed: its rows are left out.")
    return peers, notes


# ----------------------------------------------------------------------------------------
# measurements
# ----------------------------------------------------------------------------------------
def _accuracy_fields(probs: list[dict], xs: list) -> dict:
    errs, viols = zip(*(accuracy(p, x) for p, x in zip(probs, xs, strict=True)), strict=True)
    errs = [e for e in errs if e is not None]
    return dict(err_max=max(errs) if errs else None, err_median=float(np.median(errs)) if errs else None,
                viol_max=max(viols))


def _summary(section: str, C: int, solver: str, times: list[float], probs: list[dict], iterations: list[int],
             solved: list[bool], xs: list, **extra) -> dict:
    """One table row: the median of ``times`` [s], iteration and status statistics, accuracy; raw samples kept."""
    return dict(section=section, C=C, solver=solver, seconds=float(np.median(times)),
                iters_mean=float(np.mean(iterations)), iters_max=int(np.max(iterations)),
                solved=float(np.mean(solved)), **_accuracy_fields(probs, xs), **extra,
                samples=[float(t) for t in times], iterations=[int(i) for i in iterations])


def _ours(sols: list) -> tuple[list[int], list[bool], list]:
    return ([int(s.iterations) for s in sols], [int(s.status) == qp.Status.SOLVED for s in sols], [s.x for s in sols])


def _theirs(results: list[PeerResult]) -> tuple[list[int], list[bool], list]:
    return [r.iterations for r in results], [r.solved for r in results], [r.x for r in results]


def compiled_step(cache: dict, v: Variant, C: int, *example) -> tuple[Callable, float]:
    """``step_function(v, C)`` compiled for these argument shapes, once per (variant, C): cold and warm share it."""
    key = (v.name, C)
    if key not in cache:
        cache[key] = common.compile_timed(step_function(v, C), *example)
    return cache[key]


def measure_cold(C: int, variants: list[Variant], peers: list, args, dtype, device, cache: dict) -> list[dict]:
    """One instance from zero: per-instance median of R calls; the row's time is the median over instances."""
    probs = [instance(C, args.seed, i) for i in range(args.instances)]
    add_references(probs)
    rows = []
    x0, y0 = zeros_like_solution(C, dtype, device)
    for v in variants:
        if v.path == "factored":  # A differs between instances: no prebuilt factor to share
            continue
        compiled, compile_s = compiled_step(cache, v, C, x0, y0, *step_data(v, probs[0], dtype, device))
        times, sols = [], []
        for p in probs:
            med, _, sol = common.median_time(compiled, x0, y0, *step_data(v, p, dtype, device), repeats=args.repeats)
            times.append(med)
            sols.append(sol)
        rows.append(_summary("cold", C, v.name, times, probs, *_ours(sols), compile=compile_s))
    for peer in peers:
        results = []
        for p in probs:
            data = peer.prepare(p)
            reps = sorted((peer.cold(data) for _ in range(args.repeats)), key=lambda r: r.seconds)
            results.append(reps[len(reps) // 2])  # the median call
        setup = None if results[0].setup is None else float(np.median([r.setup for r in results]))
        rows.append(_summary("cold", C, peer.name, [r.seconds for r in results], probs, *_theirs(results), setup=setup))
    return rows


def measure_warm(C: int, rotating: bool, variants: list[Variant], peers: list, args, dtype, device,
                 cache: dict) -> list[dict]:
    """A receding-horizon sequence, each solve warm-started from the shifted previous one; the first step is cold
    and left out. Times of every pass are pooled; iterations and accuracy are those of the last pass."""
    probs = receding_horizon(C, args.steps, args.turn if rotating else 0.0, args.seed)
    case = TURNING if rotating else STRAIGHT
    rows = []
    for v in variants:
        if v.path == "factored" and rotating:  # A changes: a prebuilt factor does not apply
            continue
        fac, setup = None, None
        if v.path == "factored":
            fac, _, setup = build_factor(v, probs[0], dtype, device)
        data = [step_data(v, p, dtype, device, fac) for p in probs]
        x0, y0 = zeros_like_solution(C, dtype, device)
        compiled, compile_s = compiled_step(cache, v, C, x0, y0, *data[0])
        times = []
        for _ in range(args.passes):
            x_prev, y_prev, sols = x0, y0, []
            for d in data:
                seconds, sol = common.timed(compiled, x_prev, y_prev, *d)
                times.append(seconds)
                sols.append(sol)
                x_prev, y_prev = sol.x, sol.y
            del times[-len(data)]  # the cold first step
        rows.append(_summary(case, C, v.name, times, probs[1:], *_ours(sols[1:]), compile=compile_s, setup=setup))
    mask = zmp_mask(C, rotating)
    for peer in peers:
        datas = [peer.prepare(p, mask) for p in probs]
        times = []
        for _ in range(args.passes):
            results = peer.sequence(datas, C, rotating)
            times += [r.seconds for r in results[1:]]
        rows.append(_summary(case, C, peer.name, times, probs[1:], *_theirs(results[1:]), setup=results[0].setup))
    return rows


def osqp_loop_times(C: int, count: int, eps: float, seed: int, repeat_first: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """OSQP cold (setup + solve; solve alone) on instances 0…count−1, each timed once (the first ones 3×, median)."""
    peer = Osqp(eps)
    total, solve = np.zeros(count), np.zeros(count)
    for i in range(count):
        data = peer.prepare(instance(C, seed, i))  # built outside the timed region
        reps = [peer.cold(data) for _ in range(3 if i < repeat_first else 1)]
        total[i] = np.median([r.seconds for r in reps])
        solve[i] = np.median([r.seconds - r.setup for r in reps])
    return total, solve


def measure_batched(C: int, variants: list[Variant], args, dtype, device, precisions: list[str]) -> list[dict]:
    """Throughput of B independent cold solves, vmapped, against OSQP in a Python loop over the same problems.

    OSQP's loop over the first min(B, --osqp-loop-max) instances is timed right after our solves of that B, so
    that both see the same load on a shared machine.
    """
    sizes = args.batch_sizes
    arrays = batch_arrays(C, max(sizes), args.seed, args.workers)
    probs = [instance(C, args.seed, i) for i in range(min(ACCURACY_SAMPLE, max(sizes)))]
    add_references(probs)
    functions = {v.name: batched_function(v) for v in variants}
    loops: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    rows = []
    for precision in precisions:
        for B in sizes:
            batch = tuple(jax.device_put(jnp.asarray(arrays[k][:B], dtype), device)
                          for k in ("angles", "weights", "q", "l", "u"))
            new = []
            for v in variants:
                with jax.default_matmul_precision(precision) if precision != "default" else contextlib.nullcontext():
                    compiled, compile_s = common.compile_timed(functions[v.name], *batch)
                first, _ = common.timed(compiled, *batch)
                repeats = args.repeats if first < 1.0 else min(args.repeats, 3)  # long calls: fewer repeats
                med, samples, sol = common.median_time(compiled, *batch, repeats=repeats, warmup=0)
                its, status = np.asarray(sol.iterations), np.asarray(sol.status)
                xs = np.asarray(sol.x[: len(probs)])
                new.append(dict(section="batched", C=C, solver=v.name, seconds=med, B=B, precision=precision,
                                compile=compile_s, throughput=B / med, samples=samples,
                                iters_mean=float(its.mean()), iters_max=int(its.max()),
                                solved=float(np.mean(status == qp.Status.SOLVED)),
                                iterations_histogram=np.bincount(its // 10).tolist(),
                                **_accuracy_fields(probs[:B], list(xs[:B]))))
                print(f"  batched C={C} {v.name} [{precision}] B={B}: {med * 1e3:.2f} ms, {B / med:.0f} QP/s, "
                      f"iterations {its.mean():.0f}/{its.max()}, compile {compile_s:.1f} s", flush=True)
            n = min(B, args.osqp_loop_max)
            if Osqp.available():
                if n not in loops:
                    loops[n] = osqp_loop_times(C, n, args.eps, args.seed)
                total, solve = loops[n]
                for r in new:
                    r.update(osqp_throughput=n / total.sum(), osqp_solve_throughput=n / solve.sum(), osqp_loop_count=n,
                             speedup=r["throughput"] * total.sum() / n)
            rows += new
    order = {v.name: i for i, v in enumerate(variants)}
    return sorted(rows, key=lambda r: (precisions.index(r["precision"]), order[r["solver"]], r["B"]))


# ----------------------------------------------------------------------------------------
# report
# ----------------------------------------------------------------------------------------
def _sci(v) -> str:
    return "–" if v is None else f"{v:.1e}"


def _speedup(rows: list[dict]) -> None:
    """Add ``speedup`` = OSQP's time / this row's time, against OSQP of the same section and C."""
    for r in rows:
        if r["section"] == "batched":
            continue
        ref = [o for o in rows if o["section"] == r["section"] and o["C"] == r["C"] and o["solver"] == "OSQP"]
        r["speedup"] = ref[0]["seconds"] / r["seconds"] if ref else None


def single_table(rows: list[dict]) -> str:
    headers = ["C", "solver", "median time", "speed-up vs OSQP", "compile / setup", "iterations mean / max",
               "solved", "max ‖x − x*‖∞ (median)", "max violation"]
    body = []
    for r in rows:
        extra = []
        if r.get("compile") is not None:
            extra.append(f"compile {r['compile']:.2f} s")
        if r.get("setup") is not None:
            extra.append(f"setup {common.format_time(r['setup'])}")
        body.append([r["C"], r["solver"], common.format_time(r["seconds"]), common.format_ratio(r.get("speedup")),
                     ", ".join(extra) or "–", f"{r['iters_mean']:.0f} / {r['iters_max']}", f"{r['solved']:.0%}",
                     f"{_sci(r['err_max'])} ({_sci(r['err_median'])})", _sci(r["viol_max"])])
    return common.markdown_table(headers, body)


def batched_table(rows: list[dict]) -> str:
    headers = ["C", "solver", "precision", "B", "time per batch", "QP/s", "iterations mean / max", "solved",
               "OSQP loop QP/s (setup+solve; solve only)", "speed-up vs OSQP loop", "compile",
               f"max ‖x − x*‖∞ (first {ACCURACY_SAMPLE})", "max violation"]
    body = []
    for r in rows:
        osqp = "–"
        if r.get("osqp_throughput") is not None:
            osqp = f"{r['osqp_throughput']:.0f}; {r['osqp_solve_throughput']:.0f}"
            if r["osqp_loop_count"] < r["B"]:
                osqp += f" (first {r['osqp_loop_count']})"
        body.append([r["C"], r["solver"], r["precision"], r["B"], common.format_time(r["seconds"]),
                     f"{r['throughput']:.3g}", f"{r['iters_mean']:.0f} / {r['iters_max']}", f"{r['solved']:.1%}", osqp,
                     common.format_ratio(r.get("speedup")), f"{r['compile']:.2f} s", _sci(r["err_max"]),
                     _sci(r["viol_max"])])
    return common.markdown_table(headers, body)


TURNING, STRAIGHT = "warm, turning (A changes)", "warm, straight (A constant)"
TITLES = {
    "cold": "One instance, cold",
    TURNING: "One instance, warm-started receding horizon: turning walk (A changes every step)",
    STRAIGHT: "One instance, warm-started receding horizon: straight walk (A constant)",
}


def targets(rows: list[dict], gpu: bool) -> list[str]:
    """The issue's targets against what this run measured (a report, not an assertion); judged on DEFAULT."""
    lines = []
    ratio, ftime = common.format_ratio, common.format_time

    def pick(section, C, pred=lambda r: True):
        return [r for r in rows if r["section"] == section and r["C"] == C and pred(r)]

    for case in (TURNING, STRAIGHT):
        ours = pick(case, 100, lambda r: r["solver"] == DEFAULT and r.get("speedup") is not None)
        if not ours:
            continue
        r = ours[0]
        others = "; ".join(f"{o['solver']} {ratio(o['speedup'])}"
                           for o in pick(case, 100, lambda o: o["solver"].startswith("ours") and o["solver"] != DEFAULT))
        verdict = "met" if r["speedup"] >= 1 else "missed"
        lines.append(f"- One warm-started instance at C = 100 at least as fast as OSQP warm-started, {case}: "
                     f"**{verdict}**: {DEFAULT} {ftime(r['seconds'])} per step vs OSQP "
                     f"{ftime(r['seconds'] * r['speedup'])}, {ratio(r['speedup'])}. Other variants: {others}.")
    for C in sorted({r["C"] for r in rows if r["section"] == "batched"}):
        sel = pick("batched", C, lambda r: r.get("speedup") is not None)
        if gpu or not sel:
            continue
        # judged at the largest B (the throughput regime); the best B is quoted, as small-B ratios are noisy
        largest = max(r["B"] for r in sel)
        at = {r["solver"]: r for r in sel if r["B"] == largest}
        if DEFAULT not in at:
            continue
        r = at.pop(DEFAULT)
        best = max((o for o in sel if o["solver"] == DEFAULT), key=lambda o: o["speedup"])
        verdict = "met" if r["speedup"] >= 10 else "missed"
        others = "; ".join(f"{o['solver']} {ratio(o['speedup'])}" for o in at.values())
        lines.append(f"- Batched CPU throughput ≥ 10× OSQP in a loop, C = {C}: **{verdict}** at B = {largest}: "
                     f"{ratio(r['speedup'])} ({r['throughput']:.0f} vs {r['osqp_throughput']:.0f} QP/s, OSQP cold setup + "
                     f"solve; best B: {ratio(best['speedup'])} at B = {best['B']}). Other variants at B = {largest}: "
                     f"{others or '–'}.")
    gpu_rows = pick("batched", 100)
    if gpu and gpu_rows:
        b = max(gpu_rows, key=lambda r: r["throughput"] * (r["solved"] >= 0.99))
        verdict = "met" if b["throughput"] >= 1e6 and b["solved"] >= 0.99 else "missed"
        lines.append(f"- ≥ 10⁶ QP solves/s at C = 100 on the GPU: **{verdict}**: best {b['throughput']:.3g} QP/s "
                     f"({b['solver']}, {b['precision']} matmul precision, B = {b['B']}, {b['solved']:.1%} solved).")
    elif not gpu:
        lines.append("- ≥ 10⁶ QP solves/s at C = 100 on one H100: not measured by a CPU run (`--gpu`).")
    return lines


def report(info: dict, settings_lines: list[str], notes: list[str], rows: list[dict], gpu: bool) -> str:
    parts = ["# QP solvers on the IS-MPC-shaped family", "", *common.header_lines(info), "", "## Settings", "",
             *settings_lines, ""]
    for section, title in TITLES.items():
        sel = [r for r in rows if r["section"] == section]
        if sel:
            parts += [f"## {title}", "", single_table(sel), ""]
    sel = [r for r in rows if r["section"] == "batched"]
    if sel:
        parts += [f"## Batched throughput ({info['device']})", "", batched_table(sel), ""]
    parts += ["## Targets", "", *targets(rows, gpu), ""]
    if notes:
        parts += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    return "\n".join(parts)


# ----------------------------------------------------------------------------------------
# main
# ----------------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    add = p.add_argument
    add("--quick", action="store_true", help="smoke run: C = 50, 100; B ≤ 64; few repeats (< 1 min)")
    add("--gpu", action="store_true", help="batched throughput on the first CUDA device, B up to 32768")
    add("--sections", default=None, help="comma list of cold,warm,batched (default: all; with --gpu: batched)")
    add("--C", type=int, nargs="+", default=None, help="control horizons (default 50 100 160; quick 50 100)")
    add("--batch-sizes", type=int, nargs="+", default=None, help="B values (default CPU 1…1024, GPU 1…32768)")
    add("--eps", type=float, default=1e-4, help="eps_abs = eps_rel for every solver (default 1e-4)")
    add("--eps-tight", type=float, default=None,
        help="also run the structured adaptive solver at this tighter eps, nearer OSQP's achieved accuracy at --eps "
             "(default 3e-5; 0: off; quick: off)")
    add("--rho", type=float, default=0.1, help="initial ρ of the adaptive variants (default 0.1)")
    add("--rho-interval", type=int, default=20, help="iterations between ρ updates (default 20)")
    add("--rho-fixed", type=float, default=0.03, help="ρ of the fixed-ρ variants (default 0.03)")
    add("--max-iter", type=int, default=4000, help="iteration cap, ours and OSQP's default (4000)")
    add("--instances", type=int, default=None, help="cold: instances (default 20; quick 3)")
    add("--steps", type=int, default=None, help="warm: receding-horizon steps (default 150; quick 25)")
    add("--passes", type=int, default=None, help="warm: passes over the sequence (default 3; quick 1)")
    add("--repeats", type=int, default=None, help="timed repeats per call (default 5; quick 2)")
    add("--turn", type=float, default=0.2, help="turning walk: footstep rotation range [rad] (default 0.2)")
    add("--osqp-loop-max", type=int, default=1024, help="batched: OSQP loop over at most this many instances")
    add("--batched-variants", default=None,
        help="batched: comma list of adaptive,fixed,tight (default CPU all three, GPU adaptive,tight; quick adaptive)")
    add("--matmul-precision", default=None,
        help="batched: comma list of default,high,highest (default: default; GPU: highest,default)")
    add("--workers", type=int, default=os.cpu_count() or 1, help="processes that build batches of > 4096 instances")
    add("--x64", action="store_true", help="float64 for our solver (default float32)")
    add("--seed", type=int, default=0)
    add("--out", type=Path, default=Path("results/benchmarks/qp_solvers.md"), help="Markdown report; .json beside it")
    args = p.parse_args(argv)
    q = args.quick
    args.sections = (args.sections or ("batched" if args.gpu else "cold,warm,batched")).split(",")
    bad = set(args.sections) - {"cold", "warm", "batched"}
    if bad:
        p.error(f"--sections: unknown {sorted(bad)}; valid: cold, warm, batched")
    args.C = args.C or ([50, 100] if q else [50, 100, 160])
    if args.batch_sizes is None:
        args.batch_sizes = [1, 4, 16, 64] if q else [1, 4, 16, 64, 256, 1024] + ([4096, 16384, 32768] if args.gpu else [])
    args.instances = args.instances or (3 if q else 20)
    args.steps = args.steps or (25 if q else 150)
    args.passes = args.passes or (1 if q else 3)
    args.repeats = args.repeats or (2 if q else 5)
    if args.eps_tight is None:
        args.eps_tight = 0.0 if q else 3e-5
    default_batched = "adaptive" if q else ("adaptive,tight" if args.gpu else "adaptive,fixed,tight")
    args.batched_variants = (args.batched_variants or default_batched).split(",")
    args.matmul_precision = (args.matmul_precision or ("highest,default" if args.gpu else "default")).split(",")
    return args


def settings_notes(args, variants: list[Variant]) -> list[str]:
    """The 'Settings' section: what every solver was asked for and how each measurement was taken."""
    a, f = variants[0].settings, variants[1].settings
    lines = [
        f"- Family: `families.ismpc_shaped`, δ = {DELTA} s, n = 2C, m = 2C + 2. Tolerance eps_abs = eps_rel = {args.eps:g} "
        "for every solver; achieved accuracy against x* in the last columns.",
        f"- Ours, adaptive ρ: ρ₀ = {a.rho:g}, updated every {a.adaptive_rho_interval} iterations when it moves by more "
        f"than ×{a.adaptive_rho_tolerance:g}; fixed ρ: ρ = {f.rho:g}. Both: σ = {a.sigma:g}, α = {a.alpha:g}, "
        f"ρ_eq = {a.rho_eq_scale:g}·ρ, termination checked every {a.check_every} iterations, at most {a.max_iter}.",
        "- Ours, dense path: Ruiz scaling and Cholesky; `qp.solve` scales and factors inside every call (adaptive ρ "
        "refactors); `solve_factored` reuses one factor built before the sequence (its build time is the setup).",
    ]
    if args.eps_tight:
        lines.append(f"- Tighter-tolerance variant: the adaptive one at eps {args.eps_tight:g}. At the same eps our "
                     "solves may stop nearer the tolerance than OSQP's, which checks only every 25 iterations, so "
                     "‖x − x*‖ can differ at equal eps; this row shows what more accuracy costs us (compare the "
                     "accuracy columns).")
    lines += [
        f"- OSQP: eps_abs = eps_rel = {args.eps:g}, **polishing off**, its default adaptive ρ (ρ₀ = 0.1, interval 50), "
        "termination every 25 iterations, QDLDL, at most 4000 iterations.",
        f"- Reference x*: OSQP at {REFERENCE_EPS:g} with polishing. Violation: max(l − Ax, Ax − u, 0) over the rows.",
        "- ProxQP (when installed): dense backend, eps_abs = eps_rel = the same tolerance, stability rows as "
        "equalities. quadprog (when installed): exact dual active set, no warm start (cold at every step).",
        f"- Cold: {args.instances} instances × {args.repeats} calls. Warm: {args.steps} steps × {args.passes} passes; "
        f"the turning walk's footstep rotations are uniform in ±{args.turn} rad.",
        "- Batched: cold solves, OSQP loop cold too (independent problems; setup + solve), each instance timed once, "
        "the first 64 the median of 3, right after our solves of the same B. Matmul precision under jit: "
        f"{', '.join(args.matmul_precision)} (CPU: no effect).",
    ]
    return lines


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.x64:
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float64 if args.x64 else jnp.float32
    cpu = jax.devices("cpu")[0]
    batch_device = common.bench_device(args.gpu)
    variants = our_variants(args)
    peers, notes = available_peers(args.eps)
    if not Osqp.available():
        notes.append("OSQP is missing: no speed-ups, no reference solutions (‖x − x*‖ is '–'), no warm section.")
    versions = ", ".join(f"{cls.name} {cls.version()}" for cls in PEERS if cls.available())
    info = common.machine_info(batch_device, dtype, {"peers": versions or "none"})
    if args.gpu and {"cold", "warm"} & set(args.sections):
        info["single-instance sections on"] = f"{cpu.platform} ({common.cpu_model()})"
    rows: list[dict] = []
    cache: dict = {}

    def save():
        _speedup(rows)
        text = report(info, settings_notes(args, variants), notes, rows, args.gpu)
        raw = {"info": info, "args": {k: str(v) for k, v in vars(args).items()}, "rows": rows, "notes": notes}
        return (text, *common.write_report(args.out, text, raw))

    load_start = os.getloadavg()
    started = time.perf_counter()
    for C in args.C:
        if "cold" in args.sections:
            print(f"cold C={C} …", flush=True)
            rows += measure_cold(C, variants, peers, args, dtype, cpu, cache)
            save()
        if "warm" in args.sections and Osqp.available():
            for rotating in (True, False):
                print(f"warm C={C} {'turning' if rotating else 'straight'} …", flush=True)
                rows += measure_warm(C, rotating, variants, peers, args, dtype, cpu, cache)
                save()
        if "batched" in args.sections:
            print(f"batched C={C} on {batch_device} …", flush=True)
            chosen = [v for v in variants if v.path == "structured" and v.rule in args.batched_variants]
            rows += measure_batched(C, chosen, args, dtype, batch_device, args.matmul_precision)
            save()
    info["wall time of the run"] = f"{time.perf_counter() - started:.0f} s"
    info["load average at end (1, 5, 15 min)"] = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    notes += common.contention_notes(load_start, os.getloadavg())
    text, md, js = save()
    print(text)
    print(f"\nwrote {md} and {js}")


if __name__ == "__main__":
    main()

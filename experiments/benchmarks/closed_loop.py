"""Closed-loop benchmark: IS-MPC steps per second, ours (``ismpc.simulate``) beside OSQP driving the same loop.

What runs (issues 3 and 4):

* ``single``: one instance on the CPU, per preset (``nao``: C = 100, δ = 0.01 s; ``hrp4``: C = 320,
  δ = 0.005 s) and scheme (``basic``: the IS-MPC QP in the ZMP velocities; ``afp``: automatic footstep
  placement, Ch. 6, footstep positions as QP variables). Ours is ``jax.jit(ismpc.simulate)`` (one
  ``lax.scan`` over the MPC steps); steps/s = K / median wall time of one call, compile time apart.
* ``batched``: ``jax.jit(jax.vmap(simulate))`` over B distinct instances (``config.stack``), B = 1…1024 on
  the CPU and, with ``--gpu``, 1…16384 on the first CUDA device. ``mpc_step`` is traced under
  ``qp.full_precision`` (TF32 products break ADMM), so ``--matmul-precision`` only changes the code around
  it; the default runs JAX's default once. Instance-steps/s = B·K / median wall time of one call. A vmapped while-loop runs until its
  slowest instance converges, so the iterations are reported as the mean, the mean over steps of the
  batch's largest (what a plain batched loop runs; straggler compaction, ``solver.compaction_levels``, runs
  only a sub-batch that long) and the largest.
* OSQP drives the same closed loop in a Python loop, one MPC step at a time: a jit-compiled JAX function
  builds the step's QP exactly as ``mpc_step`` does (plan → timeline → ``build_qp`` or
  ``build_placement_qp`` → ``op.dense()``, unscaled P, q, A, l, u) and the shifted warm start
  (``ismpc._warm_start``; under AFP the footstep part is the last chosen footsteps); OSQP solves it
  warm-started (``update`` + ``warm_start``, eps_abs = eps_rel = 1e-4, polishing off, its default adaptive
  ρ); a second jit-compiled function applies the first input, integrates the LIP exactly (``lip.step``) and
  advances the gait and the chosen footsteps as ``mpc_step`` does. ``update(Ax=)`` is called only on steps
  where A's values changed (OSQP then refactors); A's sparsity pattern is fixed at setup (under AFP the
  footstep columns are kept dense, explicit zeros included), and a new nonzero outside it re-runs the setup.
  Times: **OSQP per step** = Ax gather + ``update`` + ``warm_start`` + ``solve`` (the work the solver
  adds); **solve** = ``solve()`` alone; **JAX build** = the two JAX calls and the A comparison (shared by
  any driver, timed apart). The first step (OSQP setup) is left out of the per-step figures.
* The same Python loop with our solver in place of OSQP (``--replay``, nao) checks that the driver
  reproduces ``simulate``: max |ΔCoM| replay vs simulate.
* Checks ("Checks" section; the script exits 1 after writing the report if one fails): feasibility (every
  step solved, SOLVED or SOLVED_INACCURATE as ``mpc_step`` accepts, ``failed_step`` = −1) of both loops, and
  max |ΔCoM| of our trajectory against OSQP's, of the replay against ``simulate`` and of instance 0 on the
  accelerator against the CPU, within ``COM_TOLERANCE``.

Batches: instance 0 is the preset; instance i ≥ 1 scales the reference v_x by U(0.8, 1.2) and the CoM
height by U(0.95, 1.05) and offsets the initial CoM by U(±2 mm) per axis (rng seeded by (seed, i), so the
first instances are the same for every B). All walks are straight (ω = 0): footstep orientations and so the
basic scheme's A are constant, OSQP updates vectors only; under AFP A (the footstep weights of the ZMP boxes
and the fixed-slot masks) changes on most steps.

Timing: ``common.now()`` (wall clock; ``--clock process``: process CPU time, OSQP's too) around each call, ``jax.block_until_ready`` on its outputs; one untimed
warm-up call, then the median of ``--repeats`` calls, fewer when a call is long (``--budget``). Compile time
is ahead-of-time ``jit(...).lower(...).compile()``. Default dtype float32 (JAX's default), ``--x64`` float64.
No target is asserted: the "Targets" section compares the numbers with the issues' targets.

``OPENBLAS_NUM_THREADS`` and ``OMP_NUM_THREADS`` are set to 1 unless given, before JAX is imported (see
qp_solvers.py: a multithreaded OpenBLAS inside XLA's thread pool makes LAPACK calls slow; OSQP runs on one
thread).

Usage::

    PYTHONPATH=. python experiments/benchmarks/closed_loop.py            # full CPU run (~10 min)
    PYTHONPATH=. python experiments/benchmarks/closed_loop.py --quick    # smoke run (~1 min)
    PYTHONPATH=. python experiments/benchmarks/closed_loop.py --gpu      # batches 1…16384 on CUDA

Writes ``results/benchmarks/closed_loop.md`` (``--out``) and the raw numbers in a .json beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see the module docstring; must precede numpy and JAX
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import importlib  # noqa: E402
import importlib.metadata  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

try:
    from experiments.benchmarks import common
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import common

from ismpc_jax import config, footsteps, ismpc, lip, placement, qp  # noqa: E402
from ismpc_jax._pytree import replace as _replace  # noqa: E402
from ismpc_jax.qp.problem import Status  # noqa: E402
from ismpc_jax.timeline import timeline  # noqa: E402

SCHEMES = ("basic", "afp")
OSQP_INFINITY = 1e30  # OSQP treats |bound| ≥ 1e30 as infinite


# ----------------------------------------------------------------------------------------
# configs
# ----------------------------------------------------------------------------------------
def scheme_config(preset: str, scheme: str, duration: float) -> config.Config:
    """The preset with a walk of ``duration`` s, basic or with automatic footstep placement."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme {scheme!r}: valid: {', '.join(SCHEMES)}")
    return config.override(config.preset(preset), {"simulation.duration": duration,
                                                    "footstep_placement.automatic": scheme == "afp"})


def batch_parameters(cfg: config.Config, B: int, seed: int) -> dict[str, np.ndarray]:
    """Per-instance v_x (B,), CoM height (B,) and initial CoM (B, 2); instance 0 is ``cfg`` itself."""
    vx0 = float(np.asarray(cfg.reference.vx)[0])
    h0 = float(cfg.robot.com_height)
    com0 = np.asarray(cfg.simulation.initial_com, float)
    vx, h, com = np.full(B, vx0), np.full(B, h0), np.tile(com0, (B, 1))
    for i in range(1, B):
        rng = np.random.default_rng((seed, i))
        vx[i] = vx0 * rng.uniform(0.8, 1.2)
        h[i] = h0 * rng.uniform(0.95, 1.05)
        com[i] = com0 + rng.uniform(-0.002, 0.002, 2)
    return {"vx": vx, "com_height": h, "initial_com": com}


def batch_config(cfg: config.Config, B: int, seed: int) -> config.Config:
    """B stacked instances (leading axis) that differ in v_x, CoM height and initial CoM.

    Built by broadcasting ``cfg``'s leaves (fast for B = 16384); the extreme parameter values are validated
    once through ``config.override``, so every instance is a valid config.
    """
    p = batch_parameters(cfg, B, seed)
    vx_all = np.asarray(cfg.reference.vx, float)
    for vx, h in ((p["vx"].max(), p["com_height"].min()), (p["vx"].min(), p["com_height"].max())):
        config.override(cfg, {"reference.vx": [float(vx), *vx_all[1:].tolist()], "robot.com_height": float(h)})
    tiled = jax.tree.map(lambda v: np.broadcast_to(np.asarray(v, float), (B, *np.shape(v))).copy(), cfg)
    vx_b = np.array(tiled.reference.vx)
    vx_b[:, 0] = p["vx"]
    return _replace(tiled, reference=_replace(tiled.reference, vx=vx_b),
                    robot=_replace(tiled.robot, com_height=p["com_height"]),
                    simulation=_replace(tiled.simulation, initial_com=p["initial_com"]))


def instance(stacked: config.Config, i: int) -> config.Config:
    """Instance ``i`` of a stacked config."""
    return jax.tree.map(lambda v: np.asarray(v)[i], stacked)


def _loop_config(cfg: config.Config) -> config.Config:
    """The config with a canonical (static) duration: the per-step functions do not read it, so one compile
    serves walks of any length."""
    return _replace(cfg, simulation=_replace(cfg.simulation, duration=1.0))


# ----------------------------------------------------------------------------------------
# ours: the whole closed loop in one call
# ----------------------------------------------------------------------------------------
def summary(cfg: config.Config) -> dict:
    """``simulate`` reduced to what the benchmark reads (iterations, status (K,), failed_step, CoM (K, 2))."""
    traj = ismpc.simulate(cfg)
    return dict(iterations=traj.steps.iterations, status=traj.steps.status, failed_step=traj.final.failed_step,
                com=traj.steps.com[:, :2])


def batched_summary(cfg: config.Config) -> dict:
    """The vmapped ``summary``; the CoM only of instance 0 (the others are not read)."""
    out = jax.vmap(summary)(cfg)
    out["com"] = out["com"][0]
    return out


def timed_calls(fn, arg, repeats: int, budget: float) -> tuple[float, list[float], object]:
    """Median seconds of ``fn(arg)``: one warm-up call, then up to ``repeats`` timed calls while their total stays
    under ``budget`` seconds (at least one). A warm-up longer than half the budget is the only sample."""
    first, out = common.timed(fn, arg)
    if first > budget / 2:
        return first, [first], out
    samples: list[float] = []
    while len(samples) < repeats and (not samples or sum(samples) + samples[-1] <= budget):
        seconds, out = common.timed(fn, arg)
        samples.append(seconds)
    return float(np.median(samples)), samples, out


def iteration_stats(iterations: np.ndarray, status: np.ndarray, failed_step: np.ndarray) -> dict:
    """Iteration and feasibility figures of a run; arrays (K,) or (B, K)."""
    it = np.atleast_2d(iterations)
    st = np.atleast_2d(status)
    solved = (st == Status.SOLVED) | (st == Status.SOLVED_INACCURATE)  # what mpc_step accepts (Solution.solved)
    return dict(iters_mean=float(it.mean()), iters_batch_max=float(it.max(axis=0).mean()), iters_max=int(it.max()),
                solved=float(np.mean(solved)), inaccurate=float(np.mean(st == Status.SOLVED_INACCURATE)),
                failed=int(np.sum(np.atleast_1d(failed_step) >= 0)))


# ----------------------------------------------------------------------------------------
# the closed loop driven from Python, one MPC step at a time (OSQP, or ours as a check)
# ----------------------------------------------------------------------------------------
def _plan(cfg, model, state):
    t = state.time
    plan = footsteps.plan(cfg, state.gait, t, given=ismpc._given(cfg, model))
    return plan, timeline(plan, t, cfg.mpc.sampling_time, cfg.mpc.preview_samples)


def _qp_and_warm(cfg, model, state):
    """(operator, q, l, u, reference point, warm start) exactly as ``mpc_step`` builds them."""
    C = cfg.mpc.control_samples
    plan, tl = _plan(cfg, model, state)
    ref = ismpc.reference_velocities(tl, state.lip[:, 2], cfg.mpc.sampling_time, C)
    warm = ismpc._warm_start(cfg, state)
    if cfg.footstep_placement.automatic:
        built = ismpc.build_placement_qp(cfg, model, state, plan, tl)
        v0 = jnp.where(state.step > 0, placement.variables(cfg, state.footsteps), built.reference)
        warm = qp.WarmStart(jnp.concatenate([warm.x[: 2 * C], v0]), None, warm.y)
        return built.op, built.q, built.l, built.u, jnp.concatenate([ref, built.reference]), warm
    op, q, l, u = ismpc.build_qp(cfg, model, state, tl)
    return op, q, l, u, ref, warm


def dense_problem(cfg, model, state):
    """Unscaled dense (P, q, A, l, u) of the step's QP and the shifted warm start (x0, y0)."""
    op, q, l, u, _, warm = _qp_and_warm(cfg, model, state)
    P, A = op.dense()
    return P, q, A, l, u, warm.x, warm.y


def our_solve(cfg, model, state):
    """Our solve of the step's QP, as in ``mpc_step``: (x, y, ok, iterations, adapted ρ)."""
    op, q, l, u, ref, warm = _qp_and_warm(cfg, model, state)
    skip = jnp.where(state.failed, Status.SKIPPED, Status.UNSOLVED).astype(jnp.int32)
    sol, op_final = qp.solve_operator(op, q, l, u, cfg.solver, warm, status0=skip, return_operator=True, shift=ref)
    rho = op_final.step if hasattr(op_final, "step") else state.rho
    return sol.x, sol.y, sol.solved, sol.iterations, jnp.asarray(rho, state.rho.dtype)


def advance(cfg, model, state, x, y, ok, rho):
    """The rest of ``mpc_step`` given the step's solution: first input, exact LIP step, gait and footsteps.

    Returns the next state and the CoM (2,) at this step (``StepOutput.com``).
    """
    C, M, period = cfg.mpc.control_samples, cfg.footstep_placement.max_moving, cfg.mpc.period
    dtype = state.lip.dtype
    x, y = x.astype(dtype), y.astype(dtype)
    t = state.time
    plan, _ = _plan(cfg, model, state)
    chosen = state.footsteps
    if cfg.footstep_placement.automatic:
        chosen = jnp.where(ok, placement.chosen_footsteps(cfg, plan, x), plan.pose[1:M + 1])
        plan = _replace(plan, pose=plan.pose.at[1:M + 1].set(chosen))
    u0 = jnp.stack([x[0], x[C]])
    new_lip = jax.vmap(lambda s, v: lip.step(s, v, model.eta, period))(state.lip, u0)
    new_gait = footsteps.advance(state.gait, plan, t + period)
    switched = new_gait.step_count != state.gait.step_count
    next_chosen = jnp.where(switched, jnp.concatenate([chosen[1:], plan.pose[M + 1:M + 2]]), chosen)
    failed = state.failed | ~ok
    keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(failed, b, a), new, old)  # noqa: E731
    # every other field (the observer state, …) is carried over unchanged, as mpc_step does without compensation
    nxt = _replace(state, lip=keep(new_lip, state.lip), gait=keep(new_gait, state.gait), time=t + period,
                   warm_x=keep(x, state.warm_x), warm_y=keep(y, state.warm_y), rho=keep(rho, state.rho), failed=failed,
                   failed_step=jnp.where(failed & ~state.failed, state.step, state.failed_step).astype(jnp.int32),
                   step=state.step + 1, footsteps=keep(next_chosen, state.footsteps))
    return nxt, state.lip[:, 0]


class Stepper:
    """The per-step JAX functions of one config structure, compiled once (any instance of that structure)."""

    def __init__(self, cfg: config.Config, device: jax.Device, replay: bool):
        self.device = device
        start = common.now()
        with jax.default_device(device):
            cfg = _loop_config(config.cast(cfg))
            model, state = jax.jit(ismpc.prepare)(cfg), jax.jit(ismpc.initial_state)(cfg)
            n, m = ismpc.qp_size(cfg)
            dtype = state.lip.dtype
            xs, ys, ok, rho = jnp.zeros(n, dtype), jnp.zeros(m, dtype), jnp.asarray(True), state.rho
            self.problem = jax.jit(dense_problem).lower(cfg, model, state).compile()
            self.advance = jax.jit(advance).lower(cfg, model, state, xs, ys, ok, rho).compile()
            self.solve = jax.jit(our_solve).lower(cfg, model, state).compile() if replay else None
        self.compile_seconds = common.now() - start
        self.n, self.m, self.dtype = n, m, np.dtype(dtype)

    def start(self, cfg: config.Config):
        """(config, model, initial state) of an instance, on the stepper's device."""
        with jax.default_device(self.device):
            cfg = _loop_config(config.cast(cfg))
            return cfg, jax.jit(ismpc.prepare)(cfg), jax.jit(ismpc.initial_state)(cfg)


class OsqpDriver:
    """OSQP 1.x, eps_abs = eps_rel = eps, polishing off, warm-started; one object for the whole walk."""

    def __init__(self, eps: float, max_iter: int, dense_columns: slice | None):
        self.osqp = importlib.import_module("osqp")
        self.sparse = importlib.import_module("scipy.sparse")
        self.eps, self.max_iter, self.dense_columns = eps, max_iter, dense_columns
        self.solver = None
        self.mask = None
        self.setups = self.a_updates = 0
        self.setup_seconds = 0.0

    def _pattern(self, A: np.ndarray) -> np.ndarray:
        mask = A != 0
        if self.dense_columns is not None:
            mask[:, self.dense_columns] = True
        return mask if self.mask is None else mask | self.mask

    def _setup(self, P, q, A, l, u):
        start = common.now()
        self.mask = self._pattern(A)
        cols, rows = np.nonzero(self.mask.T)  # CSC order: by column, then row
        self.rows, self.cols = rows, cols
        indptr = np.concatenate([[0], np.cumsum(self.mask.sum(axis=0))])
        A_csc = self.sparse.csc_matrix((A[rows, cols], rows, indptr), shape=A.shape)
        self.solver = self.osqp.OSQP()
        self.solver.setup(self.sparse.csc_matrix(np.triu(P)), q, A_csc, l, u, eps_abs=self.eps, eps_rel=self.eps,
                          polishing=False, warm_starting=True, max_iter=self.max_iter, verbose=False)
        self.setups += 1
        self.setup_seconds += common.now() - start

    def step(self, P, q, A, l, u, x0, y0, a_changed: bool):
        """Solve one step's QP (float64 numpy); returns (x, y, ok, iterations, solve seconds)."""
        if self.solver is None or (a_changed and np.any((A != 0) & ~self.mask)):
            self._setup(P, q, A, l, u)
        elif a_changed:
            self.solver.update(q=q, l=l, u=u, Ax=A[self.rows, self.cols])
            self.a_updates += 1
        else:
            self.solver.update(q=q, l=l, u=u)
        self.solver.warm_start(x=x0, y=y0)
        start = common.now()
        res = self.solver.solve()
        seconds = common.now() - start
        x = np.nan_to_num(np.asarray(res.x, float)) if res.x is not None else np.zeros_like(q)
        y = np.nan_to_num(np.asarray(res.y, float)) if res.y is not None else np.zeros_like(l)
        return x, y, res.info.status_val == self.osqp.constant("OSQP_SOLVED"), int(res.info.iter), seconds


def osqp_walk(stepper: Stepper, cfg: config.Config, K: int, eps: float, max_iter: int) -> dict:
    """OSQP driving K MPC steps of ``cfg``; per-step times and the CoM trajectory (K, 2)."""
    cfg_j, model, state = stepper.start(cfg)
    C = cfg.mpc.control_samples
    dense_columns = slice(2 * C, stepper.n) if cfg.footstep_placement.automatic else None
    driver = OsqpDriver(eps, max_iter, dense_columns)
    build, per_step, solve, iters, ok_all, com = [], [], [], [], [], []
    A_prev = None
    for _ in range(K):
        t0 = common.now()
        P, q, A, l, u, x0, y0 = (np.asarray(v, float) for v in jax.device_get(stepper.problem(cfg_j, model, state)))
        a_changed = A_prev is None or not np.array_equal(A, A_prev)
        A_prev = A
        t1 = common.now()
        l, u = np.clip(l, -OSQP_INFINITY, OSQP_INFINITY), np.clip(u, -OSQP_INFINITY, OSQP_INFINITY)
        x, y, ok, it, s = driver.step(P, q, A, l, u, x0, y0, a_changed)
        t2 = common.now()
        state, c = stepper.advance(cfg_j, model, state, x.astype(stepper.dtype), y.astype(stepper.dtype), np.asarray(ok),
                                   state.rho)
        c = np.asarray(c)
        t3 = common.now()
        build.append((t1 - t0) + (t3 - t2))
        per_step.append(t2 - t1)
        solve.append(s)
        iters.append(it)
        ok_all.append(ok)
        com.append(c)
    return dict(build=np.array(build), per_step=np.array(per_step), solve=np.array(solve), iterations=np.array(iters),
                ok=np.array(ok_all), com=np.array(com), setups=driver.setups, a_updates=driver.a_updates,
                a_changes=driver.a_updates + driver.setups - 1, setup_seconds=driver.setup_seconds)


def replay_walk(stepper: Stepper, cfg: config.Config, K: int) -> np.ndarray:
    """Our solver in the same Python loop; returns the CoM trajectory (K, 2) (must equal ``simulate``'s)."""
    cfg_j, model, state = stepper.start(cfg)
    com = []
    for _ in range(K):
        x, y, ok, _, rho = stepper.solve(cfg_j, model, state)
        state, c = stepper.advance(cfg_j, model, state, x, y, ok, rho)
        com.append(np.asarray(c))
    return np.array(com)


def osqp_figures(walks: list[dict]) -> dict:
    """Per-step figures over walks, the first step (setup) of each left out: seconds per step (means)."""
    cat = lambda key: np.concatenate([w[key][1:] for w in walks])  # noqa: E731
    per_step, solve, build = cat("per_step"), cat("solve"), cat("build")
    iters = np.concatenate([w["iterations"] for w in walks])
    return dict(osqp_step=float(per_step.mean()), osqp_solve=float(solve.mean()), build=float(build.mean()),
                osqp_steps_per_s=1.0 / per_step.mean(), osqp_solve_steps_per_s=1.0 / solve.mean(),
                osqp_with_build_steps_per_s=1.0 / (per_step.mean() + build.mean()),
                osqp_iters_mean=float(iters.mean()), osqp_iters_max=int(iters.max()),
                osqp_solved=float(np.mean(np.concatenate([w["ok"] for w in walks]))),
                osqp_setups=int(sum(w["setups"] for w in walks)), osqp_a_changes=int(sum(w["a_changes"] for w in walks)),
                osqp_a_updates=int(sum(w["a_updates"] for w in walks)), osqp_setup_s=float(np.mean([w["setup_seconds"] for w in walks])),
                osqp_walks=len(walks), osqp_steps=int(sum(len(w["per_step"]) for w in walks)))


def osqp_available() -> bool:
    try:
        importlib.import_module("osqp")
        importlib.import_module("scipy.sparse")
        return True
    except ImportError:
        return False


# ----------------------------------------------------------------------------------------
# measurements
# ----------------------------------------------------------------------------------------
def measure_single(preset: str, scheme: str, args, cpu: jax.Device, notes: list[str]) -> dict:
    cfg = scheme_config(preset, scheme, args.duration[preset])
    K = ismpc.steps_in(cfg)
    n, m = ismpc.qp_size(cfg)
    print(f"single {preset} {scheme}: K = {K}, n = {n}, m = {m} …", flush=True)
    with jax.default_device(cpu):
        arg = jax.device_put(cfg, cpu)
        compiled, compile_s = common.compile_timed(summary, arg)
        seconds, samples, out = timed_calls(compiled, arg, args.repeats, args.budget)
    out = jax.device_get(out)
    row = dict(section="single", preset=preset, scheme=scheme, C=cfg.mpc.control_samples, n=n, m=m, K=K,
               duration=cfg.simulation.duration, compile=compile_s, seconds=seconds, samples=samples,
               steps_per_s=K / seconds, **iteration_stats(out["iterations"], out["status"], out["failed_step"]))
    if osqp_available():
        stepper = Stepper(cfg, cpu, replay=args.replay and preset in args.replay_presets)
        row["stepper_compile"] = stepper.compile_seconds
        walk = osqp_walk(stepper, cfg, K, args.eps, args.max_iter)
        row.update(osqp_figures([walk]))
        row["com_diff"] = float(np.max(np.abs(walk["com"] - out["com"])))
        row["speedup"] = row["steps_per_s"] / row["osqp_steps_per_s"]
        row["speedup_vs_solve"] = row["steps_per_s"] / row["osqp_solve_steps_per_s"]
        if stepper.solve is not None:
            row["replay_diff"] = float(np.max(np.abs(replay_walk(stepper, cfg, K) - out["com"])))
    return row


def measure_osqp_batch(cfg: config.Config, args, cpu: jax.Device) -> dict:
    """OSQP's sequential loop over the first instances of the batch (its throughput does not depend on B)."""
    count = args.osqp_instances
    stacked = batch_config(cfg, count, args.seed)
    stepper = Stepper(cfg, cpu, replay=False)
    K = ismpc.steps_in(cfg)
    walks = [osqp_walk(stepper, instance(stacked, i), K, args.eps, args.max_iter) for i in range(count)]
    return osqp_figures(walks)


def measure_batched(scheme: str, args, device: jax.Device, cpu: jax.Device, rows: list[dict], save) -> None:
    """Append one row per (precision, B) to ``rows``, calling ``save()`` after each (a capped run keeps its rows)."""
    preset = args.batch_preset
    cfg = scheme_config(preset, scheme, args.batch_duration)
    K = ismpc.steps_in(cfg)
    osqp = {}
    if osqp_available() and args.osqp_instances > 0:
        print(f"batched {preset} {scheme}: OSQP loop over {args.osqp_instances} instance(s) …", flush=True)
        osqp = measure_osqp_batch(cfg, args, cpu)
    reference = None
    if device.platform != "cpu":
        # instance 0 on the CPU: the accelerator's trajectory is compared with it
        with jax.default_device(cpu):
            arg = jax.device_put(cfg, cpu)
            reference = jax.device_get(jax.jit(summary).lower(arg).compile()(arg))["com"]
    for precision in args.matmul_precision:
        context = contextlib.nullcontext() if precision == "default" else jax.default_matmul_precision(precision)
        for B in args.batch_sizes:
            if scheme == "afp" and B > args.afp_batch_max:
                continue
            print(f"batched {preset} {scheme} B = {B} ({precision}) on {device} …", flush=True)
            arg = jax.device_put(batch_config(cfg, B, args.seed), device)
            with context:
                compiled, compile_s = common.compile_timed(batched_summary, arg)
            seconds, samples, out = timed_calls(compiled, arg, args.repeats, args.budget)
            out = jax.device_get(out)
            row = dict(section="batched", preset=preset, scheme=scheme, precision=precision, B=B, K=K,
                       duration=cfg.simulation.duration, compile=compile_s, seconds=seconds, samples=samples,
                       throughput=B * K / seconds, **iteration_stats(out["iterations"], out["status"], out["failed_step"]),
                       **osqp)
            if reference is None and B == 1:
                reference = out["com"]
            elif reference is not None:
                row["com_diff0"] = float(np.max(np.abs(out["com"] - reference)))
            if osqp:
                row["speedup"] = row["throughput"] / osqp["osqp_steps_per_s"]
            rows.append(row)
            save()
            del arg, out, compiled


# ----------------------------------------------------------------------------------------
# report
# ----------------------------------------------------------------------------------------
def _sci(v) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.1e}"


def _rate(v) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:,.0f}"


def _feasible(r: dict, prefix: str = "") -> str:
    if prefix:
        return "–" if f"{prefix}solved" not in r else f"{r[prefix + 'solved']:.1%}"
    inaccurate = f" ({r['inaccurate']:.1%} inaccurate)" if r.get("inaccurate") else ""
    return f"{r['solved']:.1%}{inaccurate}" + ("" if r["failed"] == 0 else f", {r['failed']} failed")


def single_table(rows: list[dict]) -> str:
    headers = ["preset", "scheme", "n / m", "K", "compile", "ours: time/step", "ours: steps/s", "ours: iters mean / max",
               "ours solved", "OSQP: per step (solve)", "OSQP steps/s (solve only; with JAX build)",
               "OSQP iters mean / max", "OSQP solved", "A changed (refactors; setups)", "JAX build/step",
               "speed-up vs OSQP", "max ‖ΔCoM‖ vs OSQP", "replay check"]
    body = []
    for r in rows:
        has = "osqp_step" in r
        body.append([
            r["preset"], r["scheme"], f"{r['n']} / {r['m']}", r["K"], common.format_time(r["compile"]),
            common.format_time(r["seconds"] / r["K"]), _rate(r["steps_per_s"]),
            f"{r['iters_mean']:.1f} / {r['iters_max']}", _feasible(r),
            f"{common.format_time(r['osqp_step'])} ({common.format_time(r['osqp_solve'])})" if has else "–",
            f"{_rate(r['osqp_steps_per_s'])} ({_rate(r['osqp_solve_steps_per_s'])}; "
            f"{_rate(r['osqp_with_build_steps_per_s'])})" if has else "–",
            f"{r['osqp_iters_mean']:.1f} / {r['osqp_iters_max']}" if has else "–", _feasible(r, "osqp_"),
            f"{r['osqp_a_changes']} of {r['K'] - 1} ({r['osqp_a_updates']}; {r['osqp_setups']})" if has else "–",
            common.format_time(r.get("build")), common.format_ratio(r.get("speedup")), _sci(r.get("com_diff")),
            _sci(r.get("replay_diff")),
        ])
    return common.markdown_table(headers, body)


def batched_table(rows: list[dict]) -> str:
    headers = ["scheme", "matmul precision", "B", "K", "compile", "time/call", "instance-steps/s",
               "iters mean / batch max per step / max", "solved", "OSQP loop inst-steps/s (solve only; with build)",
               "speed-up vs OSQP", "max ‖ΔCoM‖ of instance 0"]
    body = []
    for r in rows:
        has = "osqp_steps_per_s" in r
        body.append([
            r["scheme"], r["precision"], r["B"], r["K"], common.format_time(r["compile"]), common.format_time(r["seconds"]),
            _rate(r["throughput"]), f"{r['iters_mean']:.1f} / {r['iters_batch_max']:.1f} / {r['iters_max']}",
            _feasible(r),
            f"{_rate(r['osqp_steps_per_s'])} ({_rate(r['osqp_solve_steps_per_s'])}; "
            f"{_rate(r['osqp_with_build_steps_per_s'])})" if has else "–",
            common.format_ratio(r.get("speedup")), _sci(r.get("com_diff0")),
        ])
    return common.markdown_table(headers, body)


def overhead_table(rows: list[dict]) -> tuple[str, list[dict]]:
    """AFP / basic time ratios: per step for one instance, per instance-step for batches; OSQP's beside."""
    out, body = [], []
    single = {(r["preset"], r["scheme"]): r for r in rows if r["section"] == "single"}
    for preset in dict.fromkeys(p for p, _ in single):
        b, a = single.get((preset, "basic")), single.get((preset, "afp"))
        if b and a:
            ratio = b["steps_per_s"] / a["steps_per_s"]
            osqp = b["osqp_steps_per_s"] / a["osqp_steps_per_s"] if "osqp_steps_per_s" in a and "osqp_steps_per_s" in b else None
            iters = a["iters_mean"] / b["iters_mean"]
            out.append(dict(case=f"{preset}, one instance", ratio=ratio, osqp=osqp, iters=iters))
            body.append([f"{preset}, one instance", common.format_time(b["seconds"] / b["K"]),
                         common.format_time(a["seconds"] / a["K"]), common.format_ratio(ratio), common.format_ratio(iters),
                         common.format_ratio(osqp)])
    batched = {(r["precision"], r["B"], r["scheme"]): r for r in rows if r["section"] == "batched"}
    for (precision, B, scheme), a in batched.items():
        b = batched.get((precision, B, "basic"))
        if scheme != "afp" or b is None:
            continue
        ratio = b["throughput"] / a["throughput"]
        osqp = b["osqp_steps_per_s"] / a["osqp_steps_per_s"] if "osqp_steps_per_s" in a and "osqp_steps_per_s" in b else None
        iters = a["iters_batch_max"] / b["iters_batch_max"]
        case = f"{a['preset']}, B = {B}" + ("" if precision == "default" else f" ({precision})")
        out.append(dict(case=case, ratio=ratio, osqp=osqp, iters=iters, B=B))
        body.append([case, common.format_time(1 / b["throughput"]), common.format_time(1 / a["throughput"]),
                     common.format_ratio(ratio), common.format_ratio(iters), common.format_ratio(osqp)])
    headers = ["case", "basic: time per (instance-)step", "AFP", "AFP / basic", "iterations AFP / basic",
               "OSQP: AFP / basic"]
    return common.markdown_table(headers, body), out


def targets(rows: list[dict], overheads: list[dict], gpu: bool) -> list[str]:
    lines = []
    nao = [r for r in rows if r["section"] == "single" and r["preset"] == "nao" and r["scheme"] == "basic"]
    if nao:
        r = nao[0]
        verdict = "met" if r["steps_per_s"] >= 1000 else "missed"
        osqp = f"; OSQP {_rate(r['osqp_steps_per_s'])} steps/s" if "osqp_steps_per_s" in r else ""
        lines.append(f"- ≥ 1000 MPC steps/s for one nao instance on the CPU: **{verdict}**: {_rate(r['steps_per_s'])} "
                     f"steps/s{osqp}.")
    gpu_rows = [r for r in rows if r["section"] == "batched"]
    if gpu and gpu_rows:
        best = max(gpu_rows, key=lambda r: r["throughput"] * (r["solved"] >= 0.99))
        verdict = "met" if best["throughput"] >= 1e6 and best["solved"] >= 0.99 else "missed"
        lines.append(f"- ≥ 10⁶ instance-steps/s on one GPU: **{verdict}**: best {_rate(best['throughput'])} "
                     f"({best['scheme']}, {best['precision']} precision, B = {best['B']}, {best['solved']:.1%} solved).")
    elif not gpu:
        lines.append("- ≥ 10⁶ instance-steps/s on one H100: not measured by a CPU run (`--gpu`).")
    for o in overheads:
        verdict = "met" if o["ratio"] <= 1.5 else "missed"
        lines.append(f"- AFP overhead ≤ 1.5×, {o['case']}: **{verdict}**: {common.format_ratio(o['ratio'])} "
                     f"(iterations {common.format_ratio(o['iters'])}; OSQP {common.format_ratio(o['osqp'])}).")
    return lines


COM_TOLERANCE = {"osqp": 1e-3, "replay": 1e-4, "device": 1e-3}  # [m]: ours vs OSQP (eps 1e-4, float32 vs float64),
# the Python driver with our solver vs simulate (same solver, other compiled program), accelerator vs CPU (instance 0)


def checks(rows: list[dict]) -> list[tuple[str, bool]]:
    """(line, passed) per correctness check: every loop feasible, trajectories agree within ``COM_TOLERANCE``."""
    out = []
    for r in rows:
        case = (f"{r['preset']} {r['scheme']}, one instance" if r["section"] == "single"
                else f"{r['preset']} {r['scheme']}, B = {r['B']} ({r['precision']})")
        out.append((f"ours feasible, {case}: {_feasible(r)}", r["solved"] == 1.0 and r["failed"] == 0))
        if "osqp_solved" in r and r["section"] == "single":
            out.append((f"OSQP feasible, {case}: {r['osqp_solved']:.1%}", r["osqp_solved"] == 1.0))
        for key, name, tol in (("com_diff", "vs OSQP", COM_TOLERANCE["osqp"]),
                               ("replay_diff", "Python driver with our solver vs simulate", COM_TOLERANCE["replay"]),
                               ("com_diff0", "instance 0 of the batch vs one instance on the CPU", COM_TOLERANCE["device"])):
            if r.get(key) is not None:
                out.append((f"max ‖ΔCoM‖ {name}, {case}: {_sci(r[key])} m (≤ {tol:g})", r[key] <= tol))
    return out


def report(info: dict, settings: list[str], notes: list[str], rows: list[dict], gpu: bool) -> tuple[str, list[dict]]:
    parts = ["# IS-MPC closed loop: MPC steps per second", "", *common.header_lines(info), "", "## Settings", "",
             *settings, ""]
    single = [r for r in rows if r["section"] == "single"]
    if single:
        parts += ["## One instance (CPU)", "", single_table(single), ""]
    batched = [r for r in rows if r["section"] == "batched"]
    if batched:
        parts += [f"## Batches ({info['device']})", "", batched_table(batched), ""]
    table, overheads = overhead_table(rows)
    if overheads:
        parts += ["## AFP overhead (automatic footstep placement vs basic, same run)", "", table, ""]
    parts += ["## Targets", "", *targets(rows, overheads, gpu), ""]
    parts += ["## Checks", "", *[f"- {'pass' if ok else '**FAIL**'}: {line}" for line, ok in checks(rows)], ""]
    if notes:
        parts += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    return "\n".join(parts), overheads


def settings_lines(args) -> list[str]:
    s = config.preset("nao").solver
    walks = ", ".join(f"{p} {args.duration[p]:g} s" for p in args.presets)
    return [
        f"- Walks: the presets' first reference piece (straight, ω = 0), one instance: {walks}; batches: "
        f"{args.batch_preset}, {args.batch_duration:g} s (the initial double support included). K = MPC steps per walk.",
        f"- Ours: the presets' solver settings (eps_abs = eps_rel = {s.eps_abs:g}, ρ₀ = {s.rho:g} adaptive every "
        f"{s.adaptive_rho_interval} iterations, σ = {s.sigma:g}, α = {s.alpha:g}, termination every {s.check_every} "
        f"iterations, at most {s.max_iter}), warm-started from the shifted previous solution.",
        f"- OSQP {_osqp_version()}: eps_abs = eps_rel = {args.eps:g}, polishing off, its default adaptive ρ (ρ₀ = 0.1) "
        f"and termination interval, QDLDL, at most {args.max_iter} iterations, single-threaded, float64.",
        "- OSQP per step: Ax gather + update + warm_start + solve; solve only: `solve()`; JAX build: the step's QP "
        "in JAX (plan, timeline, QP, `op.dense()`, warm start) and the state update after the solve (first input, "
        "`lip.step`, gait, footsteps), shared by any driver. OSQP's first step (setup) is left out; its setup time is in the JSON.",
        f"- Timing: one warm-up call, then the median of up to {args.repeats} calls within {args.budget:g} s; compile "
        "(AOT lower + compile) apart. OSQP: means over all steps but the first. Clock: "
        + ("process CPU time (`time.process_time`), OSQP's too; XLA's threads as XLA_FLAGS above." if args.clock == "process"
           else "wall (`time.perf_counter`)."),
        f"- Batches: instance 0 the preset, others v_x × U(0.8, 1.2), CoM height × U(0.95, 1.05), initial CoM ± 2 mm; "
        f"AFP batches up to B = {args.afp_batch_max}. OSQP's loop over the first {args.osqp_instances} instance(s) at "
        "the batch walk (sequential: its rate does not depend on B). 'batch max per step': the mean over steps of the batch's largest iteration count, which a plain vmapped "
        "while-loop runs with the whole batch (with straggler compaction, the default, only a sub-batch of B/8 runs it).",
    ]


def _osqp_version() -> str:
    try:
        return importlib.metadata.version("osqp")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


# ----------------------------------------------------------------------------------------
# main
# ----------------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    add = p.add_argument
    add("--quick", action="store_true", help="smoke run: nao only, 1 s walks, B = 2, few repeats (~1 min)")
    add("--gpu", action="store_true", help="batches on the first CUDA device, B up to 16384")
    add("--sections", default=None, help="comma list of single,batched (default: both; with --gpu: batched)")
    add("--presets", nargs="+", default=None, help="single-instance presets (default nao hrp4; quick nao)")
    add("--schemes", nargs="+", default=list(SCHEMES), choices=SCHEMES, help="schemes (default basic afp)")
    add("--duration", type=float, default=None,
        help="single-instance walk [s] (default nao 5, hrp4 2.5 (C = 320 is slow here); quick 1)")
    add("--batch-preset", default="nao", help="preset of the batches (default nao)")
    add("--batch-duration", type=float, default=None, help="batch walk [s] (default CPU 1, GPU 5, quick 1)")
    add("--batch-sizes", type=int, nargs="+", default=None, help="B values (default CPU 1…1024, GPU 1…16384; quick 2)")
    add("--afp-batch-max", type=int, default=None,
        help="largest B of the AFP batches (default CPU 256: B = 1024 takes minutes here; GPU and quick: no cap)")
    add("--matmul-precision", default=None, help="comma list of default,high,highest (default: default; mpc_step itself runs at highest)")
    add("--osqp-instances", type=int, default=None, help="batch instances OSQP's loop drives (default 2; quick 1)")
    add("--eps", type=float, default=1e-4, help="OSQP eps_abs = eps_rel (default 1e-4, ours' default)")
    add("--max-iter", type=int, default=4000, help="OSQP iteration cap (default 4000, as ours)")
    add("--repeats", type=int, default=None, help="timed calls per point (default 5; quick 2)")
    add("--budget", type=float, default=None, help="seconds of timed calls per point (default 20; quick 5)")
    add("--no-replay", dest="replay", action="store_false",
        help="skip the check that the Python driver with our solver reproduces simulate (nao)")
    add("--x64", action="store_true", help="float64 (default float32)")
    add("--clock", choices=tuple(common.CLOCKS), default="wall",
        help="wall (default) or process: CPU time of this process (less noisy on a shared machine; with "
             "XLA_FLAGS='--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1' it is one thread's time)")
    add("--seed", type=int, default=0)
    add("--out", type=Path, default=Path("results/benchmarks/closed_loop.md"), help="Markdown report; .json beside it")
    args = p.parse_args(argv)
    q = args.quick
    args.sections = (args.sections or ("batched" if args.gpu else "single,batched")).split(",")
    bad = set(args.sections) - {"single", "batched"}
    if bad:
        p.error(f"--sections: unknown {sorted(bad)}; valid: single, batched")
    args.presets = args.presets or (["nao"] if q else ["nao", "hrp4"])
    default_duration = {"nao": 5.0, "hrp4": 2.5}
    args.duration = {name: (args.duration or (1.0 if q else default_duration.get(name, 5.0))) for name in args.presets}
    args.batch_duration = args.batch_duration or (1.0 if q or not args.gpu else 5.0)
    if args.batch_sizes is None:
        args.batch_sizes = [2] if q else ([1, 4, 16, 64, 256, 1024, 4096, 16384] if args.gpu else [1, 4, 16, 64, 256, 1024])
    args.matmul_precision = (args.matmul_precision or "default").split(",")
    args.osqp_instances = 1 if q and args.osqp_instances is None else (2 if args.osqp_instances is None else args.osqp_instances)
    if args.afp_batch_max is None:
        args.afp_batch_max = 256 if not (q or args.gpu) else max(args.batch_sizes)
    args.repeats = args.repeats or (2 if q else 5)
    args.budget = args.budget or (5.0 if q else 20.0)
    args.replay_presets = ("nao",)
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    common.use_clock(args.clock)
    if args.x64:
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float64 if args.x64 else jnp.float32
    cpu = jax.devices("cpu")[0]
    device = common.bench_device(args.gpu)
    notes: list[str] = []
    if not osqp_available():
        notes.append("OSQP (or SciPy) is not installed: the OSQP columns are '–'.")
    info = common.machine_info(device, dtype, {"OSQP": _osqp_version()})
    if args.gpu and "single" in args.sections:
        info["single-instance section on"] = f"cpu ({common.cpu_model()})"
    cores = info["cpu_cores"]
    rows: list[dict] = []
    load_start = os.getloadavg()
    started = time.perf_counter()

    def save():
        text, overheads = report(info, settings_lines(args), notes, rows, args.gpu)
        raw = {"info": info, "args": {k: str(v) for k, v in vars(args).items()}, "rows": rows, "overheads": overheads,
               "notes": notes}
        return (text, *common.write_report(args.out, text, raw))

    if "single" in args.sections:
        for preset in args.presets:
            for scheme in args.schemes:
                rows.append(measure_single(preset, scheme, args, cpu, notes))
                save()
    if "batched" in args.sections:
        for scheme in args.schemes:
            measure_batched(scheme, args, device, cpu, rows, save)
    info["wall time of the run"] = f"{time.perf_counter() - started:.0f} s"
    info["load average at end (1, 5, 15 min)"] = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    notes += common.contention_notes(load_start, os.getloadavg(), cores)
    text, md, js = save()
    print(text)
    print(f"\nwrote {md} and {js}")
    failed = [line for line, ok in checks(rows) if not ok]
    if failed:
        raise SystemExit("checks failed:\n  " + "\n  ".join(failed))


if __name__ == "__main__":
    main()

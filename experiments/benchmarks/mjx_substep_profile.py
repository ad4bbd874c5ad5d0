"""Cost of each part of the coupled loop's physics step (sim.rollout's substep), vmapped over B instances, one at a time.

The parts, as the rollout computes them once per physics step (configs/mjx_nao_walk.toml, feed-forward inner loop):
the controller references (twice: at t + mjx.reference_lead and at t), ``joint_targets`` (the warm-started whole-body
IK), the swing-sole correction (``blended_pelvis`` and ``swing_leg_correction``: one leg IK, and for comparison the
four-IK computation it replaced), ``commanded_motion`` (the IK differentiated twice), the feed-forward's inverse
dynamics (``feedforward.joint_torques``) and one ``mjx.step``; once per MPC period: the commanded motion and its
inverse dynamics of all the period's physics steps at once (vmapped over them, as the rollout does since
docs/mjx_models.md#period-commands) and one ``ismpc.mpc_step``. Each part is jitted and vmapped over B perturbed copies
of a mid-swing state, timed as the median of ``--repeats`` calls (wall and process CPU time); compile is excluded. The
parts do not add up to the coupled step exactly (XLA fuses across them in the rollout), but they say where its time
goes and which parts could move to the MPC step. The last column is the part's cost per physics step in units of
one ``mjx.step`` (a per-period part divided by the period's physics steps): wall time on a GPU, process CPU time on a
CPU.

    python experiments/benchmarks/mjx_substep_profile.py [--batch 64] [--repeats 20] [--out FILE.md]
    python experiments/benchmarks/mjx_substep_profile.py --gpu --batch 1024 4096 --out results/substep_gpu.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
CONFIG = ROOT / "configs" / "mjx_nao_walk.toml"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gpu", action="store_true", help="run on a CUDA GPU (JAX with CUDA); default CPU")
    p.add_argument("--batch", type=int, nargs="+", default=[64], help="batch sizes B (each profiled in turn)")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--skip-checks", action="store_true",
                   help="leave out the four-IK correction and the two equivalence checks (comparisons only: compile time)")
    p.add_argument("--out", type=Path, default=None, help="Markdown file (default: print only); rewritten after each B")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_platforms", "cuda" if args.gpu else "cpu")
    device = jax.devices()[0]
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx
    from mjx_coupled import machine

    from ismpc_jax import config, ismpc
    from ismpc_jax._pytree import replace
    from ismpc_jax.sim import controller, feedforward, ik, mjcf, options, rollout

    cfg, opts = options.load(CONFIG)
    rb = rollout.robot(cfg.robot.name)
    geometry, dtype = rb.geometry, rb.model.body_mass.dtype
    floor = controller.flat_floor(dtype)
    m = rollout.instance_model(rb, opts)
    kp, kv = m.actuator_gainprm[:, 0], -m.actuator_biasprm[:, 2]
    schedule = rollout.step_schedule(cfg, 3)
    t_mid = float(schedule["start"][2] + 0.5 * (schedule["ds_start"][2] - schedule["start"][2]))  # step 2's swing
    ccfg = config.cast(cfg)
    steps = int(round((t_mid - 0.004) / cfg.mpc.period))
    mpc_model = ismpc.prepare(ccfg)
    state = ismpc.simulate(ccfg, steps=steps).final
    _, out, plan, _ = ismpc.mpc_step(ccfg, mpc_model, state)
    tick = controller.tick(state, out, plan, mpc_model.eta, cfg.robot.com_height, cfg.gait.step_height)
    n_sub = options.substeps(cfg, opts)
    period_times = jnp.arange(n_sub).astype(dtype) * jnp.asarray(opts.timestep, dtype)
    ref_mid = controller.references(tick, jnp.asarray(t_mid, dtype), floor)
    posture_mid = controller.joint_targets(geometry, ref_mid, floor, None, 8)

    def refs(t):
        return controller.references(tick, t + opts.reference_lead, floor), controller.references(tick, t, floor)

    def targets(t, p):
        return controller.joint_targets(geometry, controller.references(tick, t, floor), floor, p, opts.ik_iterations)

    def placed_pelvis(t, p, q):
        """(references, posture, the swing correction's blended pelvis) at time t [s] from qpos q."""
        ref = controller.references(tick, t, floor)
        posture = controller.joint_targets(geometry, ref, floor, p, opts.ik_iterations)
        placed = controller.blended_pelvis(posture.pelvis_position, posture.pelvis_rotation, q[:3],
                                           ik.quaternion_to_rotation(q[3:7]), opts.swing_attitude_feedback,
                                           opts.swing_position_feedback)
        return ref, posture, placed

    def correction(t, p, q):
        ref, posture, placed = placed_pelvis(t, p, q)
        return controller.swing_leg_correction(geometry, ref, floor, posture.joints, *placed)

    def correction_four(t, p, q):
        ref, posture, placed = placed_pelvis(t, p, q)
        rot = jax.vmap(lambda yaw: floor.rotation @ ik.rotation_z(yaw))(ref.sole_yaws)
        legs = []
        for i, side in enumerate(mjcf.SIDES):
            commanded, _ = ik.leg_ik(geometry, side, posture.pelvis_position, posture.pelvis_rotation, ref.soles[i], rot[i])
            measured, _ = ik.leg_ik(geometry, side, *placed, ref.soles[i], rot[i])
            swinging = jnp.where(i == 0, ref.support_side < 0, ref.support_side > 0)
            legs.append(jnp.where(swinging, measured - commanded, 0.0))
        return jnp.concatenate(legs)

    def motion(t, p):
        return controller.commanded_motion(geometry, tick, t, floor, p, opts.ik_iterations)

    def torques(d, q, v, a, ref):
        tau, _ = feedforward.joint_torques(m, d, q, v, a, rb.ids.feet, rb.ids.soles, floor.rotation[:, 2],
                                           ref.support_side, ref.double_support, ref.transfer)
        return feedforward.servo_targets(q[7:], v[6:], tau, kp, kv)

    def command(d, t, p):
        """The feed-forward servo targets of one physics step: commanded_motion, its inverse dynamics, the servo offset."""
        ref = controller.references(tick, t, floor)
        return torques(d, *motion(t, p), ref)

    def period_commands(d, t0, p):
        """``command`` of all the period's physics steps at once (vmapped over them), as the rollout computes them."""
        return jax.vmap(lambda t: command(d, t, p))(t0 + period_times)

    def step(d):
        return mjx.step(m, d)

    def mpc(lip):
        return ismpc.mpc_step(ccfg, mpc_model, replace(state, lip=lip))[1].zmp_velocity

    sections = []
    for B in args.batch:
        rng = np.random.default_rng(B)
        times = jnp.asarray(t_mid + rng.uniform(-0.004, 0.004, B), dtype)
        pelvis = jnp.asarray(np.asarray(posture_mid.pelvis_position) + rng.uniform(-1e-3, 1e-3, (B, 3)), dtype)
        quat = np.tile(np.asarray(posture_mid.qpos[3:7]), (B, 1)) + rng.uniform(-3e-4, 3e-4, (B, 4))
        qpos = np.tile(np.asarray(posture_mid.qpos), (B, 1))
        qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        qpos = jnp.asarray(qpos, dtype)
        data = jax.vmap(lambda q: mjx.make_data(m).replace(qpos=q, ctrl=q[7:]))(qpos)
        lips = jnp.asarray(np.asarray(state.lip) + rng.uniform(-1e-3, 1e-3, (B,) + state.lip.shape), state.lip.dtype)
        motions = jax.jit(jax.vmap(motion))(times, pelvis)
        ref_b = jax.vmap(lambda t: controller.references(tick, t, floor))(times)
        # (name, function, arguments, physics steps it serves: 1 per physics step, n_sub per MPC period)
        parts = [
            ("references, twice (t + lead, t)", refs, (times,), 1),
            (f"joint_targets ({opts.ik_iterations} iterations, warm)", targets, (times, pelvis), 1),
            ("joint_targets + swing correction, one leg IK (this tree)", correction, (times, pelvis, qpos), 1),
            *([] if args.skip_checks else [
                ("joint_targets + swing correction, four leg IK (before)", correction_four, (times, pelvis, qpos), 1)]),
            ("commanded_motion (IK, 2nd-order forward AD)", motion, (times, pelvis), 1),
            ("feedforward.joint_torques + servo_targets", torques, (data, *motions, ref_b), 1),
            ("commanded_motion + joint_torques + servo_targets, one physics step", command, (data, times, pelvis), 1),
            (f"the same for the period's {n_sub} physics steps at once (vmapped over them)", period_commands,
             (data, times, pelvis), n_sub),
            ("mjx.step", step, (data,), 1),
            ("ismpc.mpc_step (once per MPC period)", mpc, (lips,), n_sub),
        ]
        rows = []
        for name, f, xs, serves in parts:
            fn = jax.jit(jax.vmap(f))
            c0 = time.perf_counter()
            jax.block_until_ready(fn(*xs))
            compile_s = time.perf_counter() - c0
            wall, cpu = [], []
            for _ in range(args.repeats):
                w0, p0 = time.perf_counter(), time.process_time()
                jax.block_until_ready(fn(*xs))
                wall.append(time.perf_counter() - w0)
                cpu.append(time.process_time() - p0)
            rows.append((name, statistics.median(wall) * 1e3, statistics.median(cpu) * 1e3, compile_s, serves))
            print(f"B={B} {name}: {rows[-1][1]:.3f} ms wall, {rows[-1][2]:.3f} ms CPU (compile {compile_s:.1f} s)",
                  flush=True)
        # the last column's clock: wall on a GPU (the host's CPU time says nothing there), process CPU time on a CPU
        # (a shared CPU's wall moves with its load)
        clock = 1 if args.gpu else 2
        unit = next(r[clock] for r in rows if r[0] == "mjx.step")
        checks = []
        if not args.skip_checks:
            diff = np.abs(np.asarray(jax.jit(jax.vmap(correction))(times, pelvis, qpos))
                          - np.asarray(jax.jit(jax.vmap(correction_four))(times, pelvis, qpos))).max()
            # the period's batched commands against one physics step's at a time (the same arithmetic; rounding only)
            batched = jax.jit(jax.vmap(period_commands))(data, times, pelvis)
            single = jax.jit(jax.vmap(lambda d, t, p: jax.lax.map(lambda s: command(d, s, p), t + period_times)))(
                data, times, pelvis)
            gap = float(np.abs(np.asarray(batched) - np.asarray(single)).max())
            checks = [f"Largest difference of the correction between the one-IK and the four-IK computation: "
                      f"{diff:.2e} rad; of the servo targets between the period's batched commands and one physics "
                      f"step's at a time (lax.map): {gap:.2e} rad.", ""]
        sections += [
            f"## B = {B}", "",
            f"| part | serves | wall [ms] | process CPU [ms] | compile [s] | {'wall' if args.gpu else 'CPU'} per "
            "physics step / mjx.step |",
            "|---|---:|---:|---:|---:|---:|",
            *(f"| {r[0]} | {'1 step' if r[4] == 1 else f'{r[4]} steps'} | {r[1]:.3f} | {r[2]:.3f} | {r[3]:.1f} | "
              f"{r[clock] / r[4] / unit:.2f} |" for r in rows), "", *checks,
        ]
        write(args, jax, device, jnp.dtype(dtype).name, n_sub, sections, machine)
    return 0


def write(args, jax, device, dtype, n_sub, sections, machine) -> None:
    """Print and (with --out) write the Markdown of the batch sizes profiled so far."""
    lines = [
        f"# Where the coupled loop's physics step goes ({'GPU' if args.gpu else 'CPU'})", "", machine(jax, device), "",
        f"configs/mjx_nao_walk.toml ({n_sub} physics steps per MPC period), B perturbed mid-swing states, dtype {dtype}, "
        f"median of {args.repeats} calls per part, jit(vmap) each part alone (compile excluded). "
        f"`python experiments/benchmarks/mjx_substep_profile.py{' --gpu' if args.gpu else ''} --batch "
        f"{' '.join(map(str, args.batch))} --repeats {args.repeats}{' --skip-checks' if args.skip_checks else ''}`.", "",
        *sections,
    ]
    text = "\n".join(lines)
    print(text, flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    sys.exit(main())

"""IS-MPC coupled to MuJoCo MJX: one humanoid rollout as a ``lax.scan`` over MPC periods (Fig. 5.1 closed on physics).

Per MPC period [t_k, t_k + period):

1. read the latest measurements (CoM, CoM velocity, CoP) and, with ``mjx.feedback``, blend them into
   the MPC's initial state (Sect. 5.5: "one may either use measured data or the current model
   prediction"); the robust scheme's observer (``robust.compensation = "observer"``, run inside
   ``ismpc.mpc_step``) corrects its estimate from the measured x_c and x_z whatever the feedback
   (Sect. 7.5: they are the measured quantities; with ``mjx.observer_zmp = "model_corrected"`` its x_z is the
   CoP less the commanded motion's own multibody ZMP excess over the MPC's ZMP);
2. one IS-MPC step (``ismpc.mpc_step``) at t_k; an instance that has fallen skips its QP. The MPC's
   own model state for the next period is its prediction (7.4) with the w it compensated (0, the known
   w, or the observer's ŵ). With ``footstep_placement.automatic`` the step's plan carries the footsteps
   the MPC chose, and the swing foot follows them (``controller.tick`` takes ``out.next_footstep``);
3. an inner ``lax.scan`` over the ``period / mjx.timestep`` physics steps: the controller's references
   at each step's time (plus ``mjx.reference_lead``), the whole-body IK, joint targets to the position
   servos, the disturbance force on the torso through ``xfrc_applied``, ``mjx.step``, and the
   measurements of that step: measured ZMP/CoP and CoM, the nominal ZMP, support-polygon membership,
   ZMP errors split by single/double support, the fall check.

One instance per call (``rollout``); ``jax.vmap`` over ``Mjx`` options (and, if wanted, over configs) at
the top: the model variations (mass, friction, gains, slope) are applied inside, per instance, so only
the varied model fields get a batch axis. Results carry flags, not exceptions: ``fallen`` with its
time, ``mpc_failed`` with its time; never NaN (a fallen instance's physics is frozen, its later
measurements are masked).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax import Array
from mujoco import mjx

from ismpc_jax import config, feasibility, footsteps, ismpc, lip
from ismpc_jax._pytree import pytree_dataclass, replace, static_field
from ismpc_jax.config import Config
from ismpc_jax.schemes import two_mass as two_mass_scheme
from ismpc_jax.sim import controller, dynamics, feedforward, ik, measure, mjcf, model, variations, zmp
from ismpc_jax.sim.model import LegGeometry, SensorLayout
from ismpc_jax.sim.options import Mjx, substeps, validate

__all__ = ["held_feedback", "FELL", "MPC_FAILED", "IK_UNREACHABLE", "TORQUE_SATURATED", "STATUS_BITS", "Robot", "robot", "scene_robot", "robot_for", "from_mj_model", "instance_model", "disturbance_force", "Stats", "Summary", "Record",
           "Rollout", "rollout", "simulate", "step_schedule", "push_time", "to_numpy", "terrain_reference"]


@dataclasses.dataclass(frozen=True)
class _Ids:
    pelvis: int  # body that carries the torso (pushes go there)
    soles: tuple[int, int]  # sole sites (left, right)
    feet: tuple[int, int]  # foot bodies (left, right)
    floor: int  # floor plane geom
    pendulum: int = -1  # body of a carried pendulum (-1: none): not the robot's, the measurements leave it out


@pytree_dataclass
class Robot:
    """A shipped biped ready for rollouts: its MJX model, IK geometry and the addresses the rollout reads."""

    model: mjx.Model
    geometry: LegGeometry
    layout: SensorLayout = static_field()
    ids: _Ids = static_field()
    name: str = static_field()
    # a carried pendulum (mjx.pendulum_mass > 0): its (mass [kg], length [m]), () without; ``bare`` is then the
    # same robot without it, the controller's model (feed-forward, ideal ZMP) and None without
    carried: tuple = static_field(())
    bare: mjx.Model | None = None


def from_mj_model(mj_model: mujoco.MjModel, name: str, bare: mujoco.MjModel | None = None,
                  carried: tuple[float, float] = ()) -> Robot:
    """A :class:`Robot` from a compiled biped of the shipped layout (e.g. a modified ``mjcf.mjcf`` text).

    A model that carries a pendulum (``mjcf.mjcf(..., carried=...)``) needs ``bare``, the same text without it, and
    ``carried``, the (mass, length) it was built with."""
    if model.carries_pendulum(mj_model) != (bare is not None) or (bare is not None) != bool(carried):
        raise ValueError("a model carrying a pendulum needs its bare model and its (mass, length), and only it does")
    mx = model.load_mjx_model(mj_model)
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    geometry = jax.tree.map(lambda a: jnp.asarray(a, dtype), model.leg_geometry(mj_model))
    obj = mujoco.mjtObj
    ids = _Ids(
        pelvis=mujoco.mj_name2id(mj_model, obj.mjOBJ_BODY, "pelvis"),
        soles=tuple(mujoco.mj_name2id(mj_model, obj.mjOBJ_SITE, f"{s}_sole") for s in ("left", "right")),
        feet=tuple(mujoco.mj_name2id(mj_model, obj.mjOBJ_BODY, f"{s}_foot") for s in ("left", "right")),
        floor=mujoco.mj_name2id(mj_model, obj.mjOBJ_GEOM, "floor"),
        pendulum=mujoco.mj_name2id(mj_model, obj.mjOBJ_BODY, mjcf.PENDULUM_BODY),
    )
    if bare is not None and (bare.nbody != mj_model.nbody - 1 or ids.pendulum != bare.nbody):
        raise ValueError("the bare model must be the carrying one without its pendulum (the last body)")
    return Robot(mx, geometry, model.sensor_layout(mj_model), ids, name, tuple(float(v) for v in carried),
                 None if bare is None else model.load_mjx_model(bare))


@functools.lru_cache(maxsize=None)
def _load(name: str, x64: bool) -> Robot:
    return from_mj_model(model.load_mj_model(name), name)


def robot(name: str) -> Robot:
    """The shipped robot ``name`` ("nao" or "hrp4"), in JAX's current default float dtype (cached)."""
    if name not in model.ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid: {', '.join(model.ROBOTS)}")
    return _load(name, bool(jax.config.jax_enable_x64))


@functools.lru_cache(maxsize=8)
def _load_scene(name: str, boxes: tuple, x64: bool, carried: tuple = ()) -> Robot:
    boxes = boxes or None
    if not carried:
        return from_mj_model(mujoco.MjModel.from_xml_string(mjcf.mjcf(name, boxes)), name)
    return from_mj_model(mujoco.MjModel.from_xml_string(mjcf.mjcf(name, boxes, carried)), name,
                         mujoco.MjModel.from_xml_string(mjcf.mjcf(name, boxes)), carried)


def scene_robot(name: str, boxes) -> Robot:
    """Robot ``name`` in a world of stairs: ``boxes`` (k, 5) rows [x_min, y_min, x_max, y_max, top] [m] (the
    ``[terrain]`` boxes, the planner's map) as box geoms on the floor (``mjcf.mjcf(name, boxes)``); cached."""
    if name not in model.ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid: {', '.join(model.ROBOTS)}")
    rows = tuple(tuple(float(v) for v in row) for row in np.asarray(boxes, float).reshape(-1, 5))
    return _load_scene(name, rows, bool(jax.config.jax_enable_x64))


def _carried(opts: Mjx) -> tuple:
    """(mass, length) of the pendulum ``opts`` asks for, () for none."""
    return (float(opts.pendulum_mass), float(opts.pendulum_length)) if float(opts.pendulum_mass) > 0 else ()


def _scene(cfg: Config, opts: Mjx) -> tuple[str, tuple, tuple]:
    """(robot name, the ``[terrain]`` boxes as rows (k, 5), the pendulum's (mass, length)) of (cfg, opts): the
    world an instance runs in; () where there are none."""
    name, carried = cfg.robot.name, _carried(opts)
    if name not in model.ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid: {', '.join(model.ROBOTS)}")
    rows = ()
    if cfg.terrain.enabled:
        from ismpc_jax.terrain_walk import world_from_config

        boxes = world_from_config(cfg).boxes
        rows = tuple(tuple(float(v) for v in row) for row in np.asarray(boxes, float).reshape(-1, 5))
    return name, rows, carried


def robot_for(cfg: Config, opts: Mjx) -> Robot:
    """The robot an instance of (cfg, opts) runs on (cached): the shipped one, on the ``[terrain]`` world of stairs
    when terrain.enabled, carrying the pendulum of ``mjx.pendulum_mass`` / ``pendulum_length`` when the mass is > 0."""
    name, rows, carried = _scene(cfg, opts)
    if not carried:
        return scene_robot(name, rows) if rows else robot(name)
    return _load_scene(name, rows, bool(jax.config.jax_enable_x64), carried)


def scene_mj_model(cfg: Config, opts: Mjx) -> mujoco.MjModel:
    """The MuJoCo model of :func:`robot_for`'s world (stairs and a carried pendulum included): what a render of
    the instance's recorded ``qpos`` (nq of this model) draws."""
    name, rows, carried = _scene(cfg, opts)
    return mujoco.MjModel.from_xml_string(mjcf.mjcf(name, rows or None, carried or None))


def instance_model(rb: Robot, opts: Mjx) -> mjx.Model:
    """The MJX model of one instance: timestep, mass, friction, servo gains, and the slope (gravity or floor)."""
    gravity = opts.slope_mode == "gravity"
    zero = jnp.zeros_like(jnp.asarray(opts.slope))
    v = variations.Variation(
        mass_scale=opts.mass_scale, friction_scale=opts.friction_scale, kp_scale=opts.kp_scale, kv_scale=opts.kv_scale,
        slope=opts.slope if gravity else zero, slope_direction=opts.slope_direction,
        floor_slope=zero if gravity else opts.slope,
    )
    m = variations.apply(rb.model, v, rb.ids.floor)
    m = m.tree_replace({"opt.timestep": jnp.asarray(opts.timestep, m.opt.timestep.dtype)})
    return m.replace(opt=m.opt.replace(integrator=INTEGRATORS[opts.integrator]))


def _floor(opts: Mjx, dtype) -> controller.Floor:
    if opts.slope_mode == "floor":
        return controller.tilted_floor(jnp.asarray(opts.slope, dtype), jnp.asarray(opts.slope_direction, dtype))
    return controller.flat_floor(dtype)


def disturbance_force(opts: Mjx, t: Array) -> Array:
    """World force (3,) [N] on the torso at time t: the push pulse, and the constant force and sinusoid (faded in)."""
    t = jnp.asarray(t)
    on = (t >= opts.push_start) & (t < opts.push_start + opts.push_duration)
    push = jnp.where(on, opts.push_force, 0.0) * jnp.stack([jnp.cos(opts.push_direction), jnp.sin(opts.push_direction)])
    # the persistent forces fade in over force_ramp from force_onset (as disturbances.from_config's onset and ramp)
    since = t - opts.force_onset
    fade = jnp.where(since < 0, 0.0, jnp.where(since >= opts.force_ramp, 1.0, since / jnp.maximum(opts.force_ramp, 1e-12)))
    persistent = jnp.asarray(opts.force_constant) + jnp.asarray(opts.force_amplitude) * jnp.sin(opts.force_frequency * t)
    xy = push + fade * persistent
    return jnp.concatenate([xy, jnp.zeros(1, xy.dtype)]).astype(t.dtype)


@pytree_dataclass
class Stats:
    """Accumulators over the physics steps before a fall (each count or sum is a float scalar)."""

    samples: Array  # measured steps
    inside: Array  # steps with the measured ZMP inside the support polygon
    ss: Array  # (4,) single support: count, Σ|e|, Σ|e|², max |e| of the ZMP error e [m]
    ds: Array  # (4,) double support: the same
    com_sq: Array  # Σ |CoM − p_c*|² over the xy plane [m²]
    unreachable: Array  # steps where a leg's IK target was out of reach (knee clipped)
    tracking: Array  # (2, 4) single / double support accumulators of |measured − ideal ZMP| [m]
    model_error: Array  # (2, 4) the same of |ideal − nominal ZMP| [m]
    torque_max: Array  # (nu,) max |actuator force| [N m]
    saturated: Array  # steps with an actuator at its force limit

    @staticmethod
    def zeros(dtype, nu: int) -> "Stats":
        z = jnp.zeros((), dtype)
        return Stats(z, z, jnp.zeros(4, dtype), jnp.zeros(4, dtype), z, z, jnp.zeros((2, 4), dtype),
                     jnp.zeros((2, 4), dtype), jnp.zeros(nu, dtype), z)


# bits of Summary.status: what an instance could not follow (0: it followed every command)
FELL, MPC_FAILED, IK_UNREACHABLE, TORQUE_SATURATED = 1, 2, 4, 8
STATUS_BITS = {"fell": FELL, "mpc_failed": MPC_FAILED, "ik_unreachable": IK_UNREACHABLE, "torque_saturated": TORQUE_SATURATED}


@pytree_dataclass
class Summary:
    """Per-instance outcome of a rollout."""

    status: Array  # int32 bit set of STATUS_BITS: fell, MPC failed, an IK target out of reach, an actuator saturated
    fallen: Array  # bool
    fall_time: Array  # [s], −1 when it did not fall
    mpc_failed: Array  # bool: a QP failed (the MPC's references froze there)
    mpc_failed_time: Array  # [s], −1 when none failed
    survived: Array  # bool: neither fell nor lost the MPC
    duration: Array  # simulated time [s]
    zmp_inside_fraction: Array  # measured ZMP inside the support polygon, fraction of measured steps
    zmp_error_ss_mean: Array  # |measured − nominal ZMP| in single support [m]
    zmp_error_ss_rms: Array
    zmp_error_ss_max: Array
    zmp_error_ds_mean: Array  # the same in double support
    zmp_error_ds_rms: Array
    zmp_error_ds_max: Array
    com_error_rms: Array  # |measured CoM − p_c*| over xy [m]
    # the ZMP error split (mjx.ideal_zmp; −1 when off): tracking = measured CoP − ideal multibody ZMP of the
    # commanded motion (the inner loop's error), model = that ideal ZMP − the nominal ZMP (what the LIP neglects)
    tracking_error_ss_rms: Array
    tracking_error_ss_max: Array
    tracking_error_ds_rms: Array
    tracking_error_ds_max: Array
    model_error_ss_rms: Array
    model_error_ss_max: Array
    model_error_ds_rms: Array
    model_error_ds_max: Array
    torque_max: Array  # (nu,) max |actuator force| per actuator [N m], before any fall
    torque_saturated_fraction: Array  # measured steps with some actuator at its force limit
    measured_fraction: Array  # measured steps / all steps (1 unless it fell)
    ik_unreachable_fraction: Array
    final_com: Array  # (3,) last measured CoM [m]


@pytree_dataclass
class Record:
    """Per-MPC-step samples (leading axis K), taken at t_k (the first physics step of each period)."""

    time: Array
    com_reference: Array  # (3,) p_c*(t_k)
    com: Array  # (3,) measured CoM
    com_velocity: Array  # (3,) measured
    zmp_reference: Array  # (2,) nominal ZMP
    zmp: Array  # (3,) measured ZMP (CoP of the sole contact forces)
    ideal_zmp: Array  # (3,) ideal multibody ZMP of the commanded motion (zeros when mjx.ideal_zmp is off)
    zmp_margin: Array  # > 0: outside the support polygon [m]
    zmp_inside: Array  # bool
    double_support: Array  # bool (planned phase)
    support: Array  # (3,) the support footstep (x, y, θ) of the plan
    support_side: Array  # +1 left, −1 right, 0 initial double support
    next_footstep: Array  # (3,)
    box_center: Array  # (2,) the MPC's ZMP box at t_k
    box_angle: Array
    box_half: Array  # (2,)
    foot_force: Array  # (2,) normal force on each sole [N]
    soles: Array  # (2, 3) measured sole positions (left, right) [m]
    pelvis_height: Array  # above the floor [m]
    tilt: Array  # pelvis tilt [rad]
    force: Array  # (3,) disturbance force on the torso [N]
    compensation: Array  # (2,) w the MPC compensated in (7.3)/(7.4): 0, the known w, or the observer's ŵ [m/s²]
    mpc_state: Array  # (2, 3) (x_c, ẋ_c, x_z) per axis the MPC solved from at t_k (after ``mjx.feedback``)
    measured_state: Array  # (2, 3) the measured (x_c, ẋ_c, x_z) at t_k (the MPC's own state at t_0)
    qpos: Array  # (nq,)
    valid: Array  # bool: measured before any fall
    mpc_status: Array  # int32 qp.Status
    mpc_failed: Array  # bool


@pytree_dataclass
class Rollout:
    summary: Summary
    record: Record | None  # None when ``mjx.record = false``
    # with a CoM velocity kick (``rollout(..., kick=...)``): (2, 5) per axis (x, y) the MPC's (x_c, ẋ_c, x_z) it
    # solved from at the kick's period (the kick included) and Prop. 4's region [x_u^m, x_u^M] there; else None
    kick: Array | None = None


@pytree_dataclass
class _Carry:
    mpc: ismpc.MpcState
    data: mjx.Data
    pelvis: Array  # (3,) IK warm start
    fallen: Array
    fall_time: Array
    stats: Stats
    kick: Array | None = None  # (2, 5) see Rollout.kick
    touchdown: Array | None = None  # () the last MPC step's planned touchdown (its ds_start) [s]; +inf before the first swing
    # (2,) at the last physics step: the commanded motion's ideal ZMP − the MPC's ZMP [m] (mjx.observer_zmp)
    zmp_excess: Array | None = None


def _measured_lip(rb: Robot, m: mjx.Model, data: mjx.Data, fallback: Array, own: Array | None = None) -> Array:
    """(2, 3) (x_c, ẋ_c, x_z) per axis at the state ``data`` holds now (after the last physics step).

    MuJoCo's sensors and ``cvel`` in ``data`` are those of the last step's *start*, one timestep old: the CoM
    and its velocity are recomputed at the current qpos, qvel (kinematics, CoM, CoM velocities). A velocity one
    timestep old lacks ẍ_c dt every MPC period, which the MPC started from it would see as a steady drift of
    x_u. The ZMP is the last step's CoP (it depends on the contact forces); with no sole loaded it keeps
    ``fallback``'s. ``own``: the bodies' masses with a carried pendulum's 0 (the robot's own CoM), None: all.
    """
    now = mjx.com_vel(m, mjx.com_pos(m, mjx.kinematics(m, data)))
    com = now.subtree_com[1] if own is None else measure.com_position(now, own)  # the root's subtree: the whole robot
    vel = measure.com_velocity(m, now, own)
    readout = zmp.measured_zmp(data.sensordata, rb.layout)
    touching = readout.foot_force.sum() > 0
    z = jnp.where(touching, readout.zmp[:2], fallback[:, 2])
    return jnp.stack([com[:2], vel[:2], z], axis=-1)


INTEGRATORS = {"euler": mjx.IntegratorType.EULER, "implicitfast": mjx.IntegratorType.IMPLICITFAST}
INITIAL_DEPTH = 1e-4  # [m], below the static contact penetration of both robots (about 0.2 mm)

_FEEDBACK_COLUMNS = {"none": (0.0, 0.0, 0.0), "com": (1.0, 1.0, 0.0), "com_zmp": (1.0, 1.0, 1.0)}


def held_feedback(columns: Array, t: Array, touchdown: Array, hold: Array) -> Array:
    """The feedback blend gains (3,) at the MPC step t [s]: ``columns``, or 0 within ``hold`` [s] of the planned
    ``touchdown`` [s] (``mjx.feedback_hold``; +inf: no touchdown planned yet)."""
    return jnp.where(jnp.abs(t - touchdown) < hold, jnp.zeros_like(columns), columns)


def terrain_reference(cfg: Config, gait: footsteps.GaitState, com_offset) -> controller.TerrainTick:
    """The controller's heights on a world of stairs at a gait state: the given footsteps' z_f and apexes (Ch. 8)."""
    from ismpc_jax.schemes import vertical

    z_origin, z_target, apex, moving = vertical.swing_ends(cfg, gait)
    dtype = z_origin.dtype
    z_support = vertical.support_heights(cfg, gait, 2)
    # while p_0 is the initial midpoint, the first support foot (p_1) is the sole that supports
    support = jnp.where(gait.support_side == 0, z_support[1], z_support[0])
    # the final stance: the last two given footsteps (entry j is the first support foot's side for odd j)
    seq = footsteps.given_sequence(cfg).astype(dtype)  # (N, 3) x, y, θ
    heights = vertical.footstep_heights(cfg)
    n = seq.shape[0]
    z = jnp.zeros(n, dtype) if heights is None else heights.astype(dtype)
    last = jnp.concatenate([seq[n - 1, :2], z[n - 1:n], seq[n - 1, 2:]])
    before = jnp.concatenate([seq[n - 2, :2], z[n - 2:n - 1], seq[n - 2, 2:]])
    last_side = gait.first_side * (1.0 if (n - 1) % 2 == 1 else -1.0)
    stance = jnp.where(last_side > 0, jnp.stack([last, before]), jnp.stack([before, last]))
    standing = (gait.support_side != 0) & (gait.step_count >= n - 1)
    return controller.TerrainTick(jnp.asarray(cfg.robot.gravity, dtype), jnp.asarray(com_offset, dtype), support,
                                  z_origin, z_target, apex, moving, standing, stance, last_side.astype(dtype))


def rollout(rb: Robot, cfg: Config, opts: Mjx, steps: int | None = None, kick: tuple[Array, Array] | None = None,
            kick_known: bool = True) -> Rollout:
    """One coupled IS-MPC + IK + MJX rollout (traceable: jit it, vmap it over ``opts`` and/or ``cfg``).

    Args:
        rb: the robot (``robot(cfg.robot.name)``).
        cfg: the IS-MPC configuration (validated; its traced leaves may be tracers).
        opts: the MJX options (one instance: scalar traced fields).
        steps: number of MPC periods; default ``simulation.duration / period``.
        kick: (time [s], Δv (2,) [m/s]): at the start of the MPC period nearest ``time`` every body's horizontal
            velocity (so the CoM's) jumps by Δv, and so does the MPC's model ẋ_c (it is told of the kick,
            as a perfect measurement would; with ``mjx.feedback`` it measures it anyway); ``Rollout.kick``
            holds the MPC's state and Prop. 4's region there (docs/deviations.md#mjx-kick).
        kick_known: false: the kick is a push the MPC is not told of (its model ẋ_c keeps going; it learns of the
            jump through ``mjx.feedback`` alone); ``Rollout.kick`` then holds the state the told MPC would have
            solved from, so that Prop. 4's prediction is the same as for a known kick (docs/deviations.md#mjx-push).
    """
    if len(rb.carried) != len(_carried(opts)) or not np.allclose(rb.carried, _carried(opts), rtol=1e-9, atol=0):
        # a static mismatch: the options' pendulum is the model's structure, which ``rb`` fixes
        raise ValueError(f"mjx.pendulum_mass = {opts.pendulum_mass!r}, pendulum_length = {opts.pendulum_length!r}: the "
                         f"robot carries {rb.carried or 'no pendulum'}; build it with rollout.robot_for(cfg, opts)")
    shapes = {jnp.shape(leaf) for leaf in jax.tree.leaves(opts)} - {()}
    if shapes - {(2,)} or any(jnp.ndim(x) != 1 for x in (opts.force_constant, opts.force_amplitude)):
        raise ValueError(f"rollout is one instance: the Mjx fields must be scalars (force vectors (2,)); vmap for "
                         f"batches. Got shapes {sorted(shapes)}")
    dtype = rb.model.body_mass.dtype
    cfg = config.cast(cfg, dtype)
    opts = jax.tree.map(lambda v: jnp.asarray(v, dtype), opts)
    compensation = cfg.robust.compensation
    period, dt = cfg.mpc.period, opts.timestep
    n_sub = substeps(cfg, opts)
    K = ismpc.steps_in(cfg) if steps is None else steps
    geometry, layout, ids = rb.geometry, rb.layout, rb.ids
    m = instance_model(rb, opts)
    floor = _floor(opts, dtype)
    mpc_model = ismpc.prepare(cfg)
    eta = mpc_model.eta
    height = cfg.robot.com_height + opts.com_height_error
    # the robot's own bodies (a carried pendulum's mass 0): what its CoM, CoM velocity and mass are measured of
    own = None if ids.pendulum < 0 else m.body_mass.at[ids.pendulum].set(0.0)
    mass = jnp.sum(m.body_mass if own is None else own)
    columns = jnp.asarray(_FEEDBACK_COLUMNS[opts.feedback], dtype) * opts.feedback_gain
    force_limit = jnp.where(m.actuator_forcelimited, jnp.abs(m.actuator_forcerange[:, 1]), jnp.inf)
    # the servo gains the controller sets (mjx.kp_scale / kv_scale included): the feed-forward goes through them
    kp, kv = m.actuator_gainprm[:, 0], -m.actuator_biasprm[:, 2]
    # the controller's models: the robot without a carried pendulum (it does not know of it), with ``buffers`` of
    # their shapes for the inverse dynamics (which only use a Data's buffers)
    bare = rb if rb.bare is None else replace(rb, model=rb.bare, ids=dataclasses.replace(ids, pendulum=-1))
    nominal = instance_model(bare, Mjx(timestep=opts.timestep, integrator=opts.integrator))
    m_bare = m if rb.bare is None else instance_model(bare, opts)
    buffers = None if rb.bare is None else mjx.make_data(m_bare)
    feedforward_on = opts.inner_loop == "feedforward"

    # standing on both initial feet, CoM at its initial position: the IK's cold start
    state0 = ismpc.initial_state(cfg)
    gait0 = state0.gait
    terrain_on = cfg.terrain.enabled  # the 3-D IS-MPC on a world of stairs: heights from the given footsteps

    def terrain_tick(gait):
        return terrain_reference(cfg, gait, opts.com_height_error) if terrain_on else None

    tick0 = controller.Tick(jnp.zeros((), dtype), state0.lip, jnp.zeros(state0.lip.shape[0], dtype), jnp.asarray(False), gait0,
                            gait0.first_foot, jnp.asarray(jnp.inf, dtype), jnp.asarray(jnp.inf, dtype), eta, height,
                            cfg.gait.step_height, terrain_tick(gait0), landing_delay=opts.swing_landing_delay)
    if cfg.two_mass.enabled:  # the whole-body CoM (3.28) from the start (docs/mjx_models.md#two-mass)
        inf = jnp.asarray(jnp.inf, dtype)
        tick0 = replace(tick0, body=two_mass_scheme.body_tick(cfg, gait0, gait0.first_foot, inf, inf))
    ref0 = controller.references(tick0, jnp.zeros((), dtype), floor)
    # soles a little into the floor, so that every corner contact is active from the first step; at exactly
    # zero depth the contact's activation is decided by rounding, and batched and single runs part ways
    ref0 = replace(ref0, soles=ref0.soles - INITIAL_DEPTH * floor.rotation[:, 2])
    posture0 = controller.joint_targets(geometry, ref0, floor, None, 8)
    # a carried pendulum's hinges (the last qpos) at 0: hanging straight down from the held arm (mjcf._pendulum)
    qpos0 = jnp.concatenate([posture0.qpos, jnp.zeros(m.nq - posture0.qpos.shape[0], posture0.qpos.dtype)])
    data0 = mjx.make_data(m).replace(qpos=qpos0.astype(dtype), ctrl=posture0.qpos[7:].astype(dtype))
    height0 = posture0.qpos[2] - floor.height(posture0.qpos[:2])

    def known_disturbance(t: Array) -> Array:
        """w (2,) [m/s²] the MPC is told (compensation = 'known'): of the true force and gravity slope, as disturbance.seen says."""
        w = disturbance_force(opts, t)[:2] / mass
        if opts.slope_mode == "gravity":
            g = jnp.linalg.norm(m.opt.gravity)
            w = w + g * jnp.sin(opts.slope) * jnp.stack([jnp.cos(opts.slope_direction), jnp.sin(opts.slope_direction)])
        seen = cfg.disturbance.seen  # as disturbances.Scenario.known ('midrange' is refused by options.validate)
        if seen == "affine":
            w = cfg.disturbance.seen_gain * w + cfg.disturbance.seen_bias
        elif seen == "none":
            w = jnp.zeros_like(w)
        return w

    def period_step(c: _Carry, k: Array):
        t_k = k.astype(dtype) * period
        if kick is not None:
            hit = jnp.abs(t_k - kick[0]) < period / 2
            dv = jnp.where(hit, jnp.asarray(kick[1], dtype), 0.0)
            # the free joint's linear velocity is in the world frame: every body moves by Δv more
            c = replace(c, data=c.data.replace(qvel=c.data.qvel.at[:2].add(dv)))
            if kick_known:
                c = replace(c, mpc=replace(c.mpc, lip=c.mpc.lip.at[:, 1].add(dv)))
        # at t_0 nothing has been measured yet (the robot stands at the MPC's initial state)
        planar = c.mpc.lip[:2]  # x, y: what is measured (a 3-D LIP's z row is not)
        measured = jnp.where(k == 0, planar, _measured_lip(rb, m, c.data, planar, own))
        # mjx.feedback_hold: no correction near a planned touchdown (the last step's plan's; the same support's, since
        # every single support outlasts the hold), where a correction's transient reaches the landing sole
        # (docs/mjx_models.md#swing-landing)
        gain = held_feedback(columns, t_k, c.touchdown, opts.feedback_hold)
        # x and y rows (a 3-D LIP's z row has no measurement: it runs on its own model)
        state = replace(c.mpc, lip=c.mpc.lip.at[:2].add(gain * (measured - c.mpc.lip[:2])))
        # mjx.observer_zmp = "model_corrected": the observer's x_z leaves out what the commanded motion's own multibody
        # ZMP adds to the MPC's (at the physics step the CoP is of), a part of the CoP the LIP lacks but the controller
        # knows; the feedback above keeps the measured CoP (docs/mjx_models.md#observer-issue-12)
        seen = measured if c.zmp_excess is None else measured.at[:, 2].add(-c.zmp_excess)
        # "known": the true w of the force and the gravity slope; "observer": mpc_step's observer supplies ŵ
        w_known = known_disturbance(t_k) if compensation == "known" else None
        # a fallen instance skips its QP (the batch does not wait on it) and keeps its MPC state
        nxt, out, plan, _ = ismpc.mpc_step(cfg, mpc_model, replace(state, failed=state.failed | c.fallen), None, w_known,
                                           measured=seen)
        # the plant is MJX: the MPC's model state moves on by its prediction (7.4) with the w it compensated
        nxt = replace(nxt, lip=jnp.where(nxt.failed, nxt.lip, out.prediction),
                      failed=jnp.where(c.fallen, state.failed, nxt.failed),
                      failed_step=jnp.where(c.fallen, state.failed_step, nxt.failed_step))
        tk = controller.tick(state, out, plan, eta, height, cfg.gait.step_height, terrain_tick(state.gait),
                             landing_delay=opts.swing_landing_delay)
        kicked = c.kick
        if kick is not None:
            # (7.9): the region moves with the w the MPC compensates (as the sweep's closed_loop task draws it)
            w_comp = out.compensation if compensation != "none" else None
            lo, hi, _ = feasibility.region_at(cfg, eta, state.time, state.lip[:, 2], plan, w_comp)
            # not told: the told MPC's state is model + Δv + g (measured − model − Δv) = this state + (1 − g) Δv
            told = state.lip if kick_known else state.lip.at[:2, 1].add((1 - gain[1]) * dv)
            kicked = jnp.where(hit, jnp.concatenate([told, lo[:, None], hi[:, None]], axis=1), c.kick)
        if cfg.two_mass.enabled:
            tk = replace(tk, body=two_mass_scheme.body_tick(cfg, state.gait, out.next_footstep, plan.ds_start[0],
                                                            plan.ds_end[0]))

        # The joint targets of the period's physics steps depend on the MPC's output (tk) and the IK's warm start
        # only, never on the physics: the warm-started IK chain runs first (a short scan: each step starts from the
        # last one's pelvis), then the commanded motion, its inverse dynamics and the ideal ZMP of all the period's
        # steps at once (vmapped over them: one wide computation instead of n_sub narrow ones inside the physics
        # loop, the same arithmetic; docs/mjx_models.md#period-commands). Their inverse dynamics take ``c.data`` as
        # buffers only (the motion's qpos, qvel, qacc replace the state).
        times = t_k + jnp.arange(n_sub).astype(dtype) * dt

        def warm_ik(pelvis, t):
            lead = controller.references(tk, t + opts.reference_lead, floor)
            posture = controller.joint_targets(geometry, lead, floor, pelvis, opts.ik_iterations)
            return posture.pelvis_position, (lead, posture)

        # unrolled: n_sub small IK solves, where a loop's every iteration is a launch and a predicate check on a GPU
        last_pelvis, (leads, postures) = jax.lax.scan(warm_ik, c.pelvis, times, unroll=True)

        scratch = c.data if buffers is None else buffers  # the inverse dynamics' work buffers (its outputs are not state)

        def command(t, posture):
            ref = controller.references(tk, t, floor)
            ctrl = posture.qpos[7:]  # the legs' IK and the held arms
            ideal = jnp.zeros(3, dtype)
            if opts.ideal_zmp or feedforward_on:
                motion = controller.commanded_motion(geometry, tk, t, floor, posture.pelvis_position, opts.ik_iterations)
            if feedforward_on:
                # the controller's model is the nominal robot (mass and friction variations are errors it does not know)
                tau, _ = feedforward.joint_torques(nominal, scratch, *motion, ids.feet,
                                                   ids.soles, floor.rotation[:, 2], ref.support_side,
                                                   ref.double_support, ref.transfer)
                ctrl = feedforward.servo_targets(motion[0][7:], motion[1][6:], tau, kp, kv)
            if opts.ideal_zmp:
                ideal = dynamics.ideal_zmp(m_bare, scratch, *motion,
                                           floor.rotation[:, 2], ref.plane)
            return ref, ctrl, ideal, controller.swing_weight(tk, t, ref)

        refs, ctrls, ideals, weights = jax.vmap(command)(times, postures)

        def substep(s, x):
            data, fallen, fall_time, stats = s
            t, lead, posture, ref, ctrl, ideal, weight = x
            # mjx.swing_attitude_feedback, swing_position_feedback: the swing leg's targets from the measured pelvis
            # rotation and position (the state at the step's start), faded in after lift-off and out over the double
            # support (docs/mjx_models.md#swing-landing). At both gains 0 the correction is exactly 0, so an instance
            # that does not use it skips the swing leg's IK from the measured pelvis (a cond; under vmap both branches
            # run); the IK from the commanded pelvis is joint_targets' own (posture.joints), not solved again
            def swing_correction(_):
                placed = controller.blended_pelvis(posture.pelvis_position, posture.pelvis_rotation, data.qpos[:3],
                                                   ik.quaternion_to_rotation(data.qpos[3:7]),
                                                   opts.swing_attitude_feedback, opts.swing_position_feedback)
                return (weight * controller.swing_leg_correction(geometry, lead, floor, posture.joints,
                                                                 *placed)).astype(dtype)

            used = (opts.swing_attitude_feedback != 0) | (opts.swing_position_feedback != 0)
            base = jax.lax.cond(used, swing_correction, lambda _: jnp.zeros(12, dtype), None)
            ctrl = ctrl.at[:12].add(base.astype(ctrl.dtype))
            force = disturbance_force(opts, t)
            xfrc = jnp.zeros_like(data.xfrc_applied).at[ids.pelvis, :3].set(force)
            if opts.force_point == "com":
                # xfrc_applied acts at the torso's centre of mass; the torque of the arm to the whole-body CoM makes
                # it the same force through the CoM (kinematics of the state at the step's start)
                centre = data.subtree_com[1] if own is None else measure.com_position(data, own)  # the whole robot
                arm = centre - data.xipos[ids.pelvis]
                xfrc = xfrc.at[ids.pelvis, 3:].set(jnp.cross(arm, force))
            data = mjx.step(m, data.replace(ctrl=ctrl.astype(dtype), xfrc_applied=xfrc))
            # measurements at t (MuJoCo's sensors and kinematics of this step are those at its start)
            readout = zmp.measured_zmp(data.sensordata, layout, opts.min_foot_force)
            com = zmp.measured_com(data.sensordata, layout) if own is None else measure.com_position(data, own)
            corners = jax.vmap(lambda p, r: measure.sole_corners(p, r, geometry.foot_length, geometry.foot_width))(
                data.site_xpos[jnp.asarray(ids.soles)], data.site_xmat[jnp.asarray(ids.soles)].reshape(2, 3, 3))
            polygon = measure.support_corners(corners, ref.support_side, ref.double_support)
            margin = measure.polygon_margin(readout.zmp[:2], polygon)
            touching = readout.foot_force.sum() > opts.min_foot_force
            inside = touching & (margin <= opts.polygon_tolerance)
            err = jnp.linalg.norm(readout.zmp[:2] - ref.zmp)
            tracking = jnp.linalg.norm(readout.zmp[:2] - ideal[:2])
            model_err = jnp.linalg.norm(ideal[:2] - ref.zmp)
            torque = jnp.abs(data.actuator_force)
            # the fall check on the new state (t + dt)
            qpos = data.qpos
            pelvis_height = qpos[2] - floor.height(qpos[:2])
            tilt = measure.tilt(qpos[3:7])
            broken = ~jnp.all(jnp.isfinite(qpos)) | ~jnp.all(jnp.isfinite(data.qvel))
            down = broken | (pelvis_height < opts.fall_height * height0) | (tilt > opts.fall_tilt)
            fall_time = jnp.where(down & ~fallen, t + dt, fall_time)
            fallen = fallen | down
            use = ~fallen
            f = lambda x: jnp.where(use, x, 0.0).astype(dtype)  # noqa: E731
            com_err = jnp.sum((com[:2] - ref.com[:2]) ** 2)
            stats = Stats(
                stats.samples + f(1.0), stats.inside + f(inside.astype(dtype)),
                _phase(stats.ss, err, use & ~ref.double_support), _phase(stats.ds, err, use & ref.double_support),
                stats.com_sq + f(com_err), stats.unreachable + f((~jnp.all(posture.reachable)).astype(dtype)),
                jnp.stack([_phase(stats.tracking[0], tracking, use & ~ref.double_support),
                           _phase(stats.tracking[1], tracking, use & ref.double_support)]),
                jnp.stack([_phase(stats.model_error[0], model_err, use & ~ref.double_support),
                           _phase(stats.model_error[1], model_err, use & ref.double_support)]),
                jnp.maximum(stats.torque_max, jnp.where(use, torque, 0.0).astype(dtype)),
                stats.saturated + f(jnp.any(torque >= force_limit * (1 - 1e-6)).astype(dtype)),
            )
            sample = None
            if opts.record:
                vel = measure.com_velocity(m, data, own)
                sample = dict(com_reference=ref.com, com=com, com_velocity=vel, zmp_reference=ref.zmp, zmp=readout.zmp,
                              ideal_zmp=ideal,
                              zmp_margin=margin, zmp_inside=inside, double_support=ref.double_support,
                              foot_force=readout.foot_force, soles=data.site_xpos[jnp.asarray(ids.soles)],
                              pelvis_height=pelvis_height, tilt=tilt, force=force,
                              valid=use)
            return (data, fallen, fall_time, stats), sample

        start = (c.data, c.fallen, c.fall_time, c.stats)
        (data, fallen, fall_time, stats), samples = jax.lax.scan(
            substep, start, (times, leads, postures, refs, ctrls, ideals, weights))
        # frozen after a fall (or at once if the physics broke): the state stays finite
        freeze = ~jnp.all(jnp.isfinite(data.qpos)) | ~jnp.all(jnp.isfinite(data.qvel))
        if opts.freeze_on_fall:
            freeze = freeze | c.fallen
        data = jax.tree.map(lambda new, old: jnp.where(freeze, old, new), data, c.data)
        pelvis = jnp.where(freeze, c.pelvis, last_pelvis)
        record = None
        if opts.record:
            first = jax.tree.map(lambda x: x[0], samples)
            record = Record(
                time=t_k, support=out.support, support_side=out.support_side, next_footstep=out.next_footstep,
                box_center=out.box_center, box_angle=out.box_angle, box_half=out.box_half, qpos=data.qpos,
                mpc_status=out.status, mpc_failed=nxt.failed, compensation=out.compensation, mpc_state=state.lip,
                measured_state=measured, **first,
            )
        touchdown = jnp.where(state.gait.support_side == 0, jnp.inf, plan.ds_start[0]).astype(dtype)
        excess = None
        if c.zmp_excess is not None:
            excess = jnp.where(freeze, c.zmp_excess, ideals[-1, :2] - refs.zmp[-1]).astype(dtype)
        nc = _Carry(nxt, data, pelvis, fallen, fall_time, stats, kicked, touchdown, excess)
        return nc, record

    carry0 = _Carry(state0, data0, posture0.pelvis_position, jnp.asarray(False), jnp.asarray(-1.0, dtype),
                    Stats.zeros(dtype, m.nu), None if kick is None else jnp.zeros((2, 5), dtype),
                    jnp.asarray(jnp.inf, dtype),
                    jnp.zeros(2, dtype) if opts.observer_zmp == "model_corrected" else None)
    final, record = jax.lax.scan(period_step, carry0, jnp.arange(K))
    s = final.stats
    ss_n, ds_n = jnp.maximum(s.ss[0], 1.0), jnp.maximum(s.ds[0], 1.0)
    failed_t = jnp.where(final.mpc.failed, final.mpc.failed_step.astype(dtype) * period, -1.0)
    status = (jnp.where(final.fallen, FELL, 0) | jnp.where(final.mpc.failed, MPC_FAILED, 0)
              | jnp.where(s.unreachable > 0, IK_UNREACHABLE, 0) | jnp.where(s.saturated > 0, TORQUE_SATURATED, 0))
    summary = Summary(
        status=status.astype(jnp.int32), fallen=final.fallen, fall_time=final.fall_time, mpc_failed=final.mpc.failed, mpc_failed_time=failed_t,
        survived=~final.fallen & ~final.mpc.failed, duration=jnp.asarray(K * period, dtype),
        zmp_inside_fraction=s.inside / jnp.maximum(s.samples, 1.0),
        zmp_error_ss_mean=s.ss[1] / ss_n, zmp_error_ss_rms=jnp.sqrt(s.ss[2] / ss_n), zmp_error_ss_max=s.ss[3],
        zmp_error_ds_mean=s.ds[1] / ds_n, zmp_error_ds_rms=jnp.sqrt(s.ds[2] / ds_n), zmp_error_ds_max=s.ds[3],
        com_error_rms=jnp.sqrt(s.com_sq / jnp.maximum(s.samples, 1.0)),
        **_split("tracking_error", s.tracking, opts.ideal_zmp), **_split("model_error", s.model_error, opts.ideal_zmp),
        torque_max=s.torque_max, torque_saturated_fraction=s.saturated / jnp.maximum(s.samples, 1.0),
        measured_fraction=s.samples / (K * n_sub), ik_unreachable_fraction=s.unreachable / jnp.maximum(s.samples, 1.0),
        final_com=(zmp.measured_com(final.data.sensordata, layout) if own is None
                   else measure.com_position(final.data, own)),
    )
    return Rollout(summary, record, final.kick)


def _split(name: str, acc: Array, on: bool) -> dict[str, Array]:
    """``<name>_{ss,ds}_{rms,max}`` from (2, 4) single / double support accumulators; −1 when not computed."""
    out = {}
    for i, phase in enumerate(("ss", "ds")):
        n = jnp.maximum(acc[i, 0], 1.0)
        rms, top = jnp.sqrt(acc[i, 2] / n), acc[i, 3]
        out[f"{name}_{phase}_rms"] = rms if on else -jnp.ones_like(rms)
        out[f"{name}_{phase}_max"] = top if on else -jnp.ones_like(top)
    return out


def _phase(acc: Array, err: Array, use: Array) -> Array:
    """Update (count, Σe, Σe², max e) with e where ``use``."""
    e = jnp.where(use, err, 0.0).astype(acc.dtype)
    return jnp.stack([acc[0] + use.astype(acc.dtype), acc[1] + e, acc[2] + e * e, jnp.maximum(acc[3], e)])


def simulate(cfg: Config, opts: Mjx, steps: int | None = None) -> Rollout:
    """Validate, compile and run one instance (eager entry point)."""
    ismpc.validate(cfg)
    validate(cfg, opts)
    # on a world of stairs (terrain.enabled) the [terrain] boxes are in the scene; a carried pendulum in the model
    return _jitted(steps)(robot_for(cfg, opts), cfg, opts)


@functools.lru_cache(maxsize=None)
def _jitted(steps):
    return jax.jit(lambda rb, cfg, opts: rollout(rb, cfg, opts, steps))


def step_schedule(cfg: Config, count: int) -> dict[str, np.ndarray]:
    """Nominal timing of the first ``count`` support phases (step 0: the initial double support).

    The timing rule (5.1) depends only on the reference velocities, so these are the times of any run of
    ``cfg`` (also with feedback). Returns ``start``, ``ds_start``, ``ds_end`` [s] and ``side`` (count,).
    """
    cfg = config.cast(cfg)

    @jax.jit
    def run(cfg):
        def body(gait, _):
            plan = footsteps.plan(cfg, gait, gait.step_start)
            row = (gait.step_start, plan.ds_start[0], plan.ds_end[0], gait.support_side)
            return footsteps.advance(gait, plan, plan.ds_end[0]), row

        return jax.lax.scan(body, footsteps.initial_gait_state(cfg), None, length=count)[1]

    start, ds_start, ds_end, side = (np.asarray(a) for a in run(cfg))
    return dict(start=start, ds_start=ds_start, ds_end=ds_end, side=side)


def push_time(cfg: Config, step: int, phase: float) -> float:
    """Start time [s] of a push at ``phase`` ∈ [0, 1) of support phase ``step`` (from its start to its double support's end)."""
    if not 0 <= phase < 1:
        raise ValueError(f"phase = {phase!r}: must be in [0, 1)")
    s = step_schedule(cfg, step + 1)
    return float(s["start"][step] + phase * (s["ds_end"][step] - s["start"][step]))


def to_numpy(result: Rollout, prefix: str = "") -> dict[str, np.ndarray]:
    """Flat dict of NumPy arrays (summary fields, and record fields as ``record_<name>``) for ``.npz`` files."""
    out = {f"{prefix}{k}": np.asarray(getattr(result.summary, k)) for k in result.summary.__dataclass_fields__}
    if result.record is not None:
        out.update({f"{prefix}record_{k}": np.asarray(getattr(result.record, k)) for k in result.record.__dataclass_fields__})
    return out


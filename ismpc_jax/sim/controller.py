"""Kinematic controller: the "stack of tasks" of Sect. 5.1 / Fig. 5.1 as closed-form IK, all in JAX.

Between two MPC samples t_k and t_k + period the references are evaluated at any time t:

- the CoM p_c*(t) = (x_c(t), y_c(t), z̄_c) is the LIP (5.7) integrated exactly from the MPC's state at
  t_k with the applied ZMP velocity ẋ_z^k (step 3 of the algorithm in Sect. 5.5);
- the swing foot follows ``swing.swing_pose`` from its origin to the next footstep (``out.next_footstep``,
  so that automatic footstep placement moves it), landing ``Tick.landing_delay`` after the planned
  touchdown (``mjx.swing_landing_delay``, docs/mjx_models.md#swing-landing); the support foot stays;
- the torso is upright, with the mean yaw of the two feet.

:func:`joint_targets` turns them into joint targets with the whole-body IK (closed-form legs plus a few
warm-started fixed-point iterations on the pelvis, so that the true CoM, not the pelvis, follows p_c*).
On a tilted floor (``mjx.slope_mode = "floor"``) footsteps are projected onto the plane and the soles
are rotated to it. On a world of stairs (the 3-D IS-MPC, Ch. 8; ``Tick.terrain`` set) the CoM height is the
3-D LIP's z_c (3.21) integrated like x and y, the soles stand at their footsteps' heights z_f and the swing
foot follows the planner's polynomial between them with its apex (``swing.terrain_swing_pose``, the path R3
checked). One instance per call; vmap at the top.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax import lip
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.footsteps import GaitState, Plan
from ismpc_jax.ismpc import MpcState, StepOutput
from ismpc_jax.schemes import two_mass as two_mass_scheme
from ismpc_jax.sim import ik
from ismpc_jax.sim.mjcf import SIDES
from ismpc_jax.sim.model import LegGeometry
from ismpc_jax.swing import quintic, swing_pose, terrain_swing_pose
from ismpc_jax.timeline import wrap_angle

__all__ = ["Floor", "flat_floor", "tilted_floor", "TerrainTick", "Tick", "References", "tick", "references", "joint_targets",
           "commanded_motion", "inverse3", "swing_weight", "blended_pelvis", "swing_leg_correction"]


@pytree_dataclass
class Floor:
    """A plane through the origin: z = −(n_x x + n_y y) / n_z, with ``rotation`` taking world z to its normal n."""

    rotation: Array  # (3, 3)

    def height(self, xy: Array) -> Array:
        """Floor height [m] under the point(s) xy (..., 2)."""
        n = self.rotation[:, 2]
        return -(xy[..., 0] * n[0] + xy[..., 1] * n[1]) / n[2]


def flat_floor(dtype=None) -> Floor:
    return Floor(jnp.eye(3, dtype=dtype))


def tilted_floor(slope: Array, direction: Array) -> Floor:
    """The floor sloping down by ``slope`` [rad] towards azimuth ``direction`` (``variations.floor_rotation``)."""
    from ismpc_jax.sim.variations import floor_rotation

    return Floor(floor_rotation(slope, direction))


@pytree_dataclass
class TerrainTick:
    """What the controller needs on a world of stairs (Ch. 8) for one MPC step: heights [m] of the soles and the swing."""

    gravity: Array  # () g [m/s²] of the 3-D LIP's z row (3.21)
    com_offset: Array  # () CoM-height error the IK tracks on top of z_c [m] (mjx.com_height_error)
    support: Array  # () z_f of the support sole (while p_0 is the initial midpoint: the first support foot's)
    origin: Array  # () z_f where the swing foot stands now
    target: Array  # () z_f of p_1, where it lands
    apex: Array  # () the swing's apex h above the higher end [m]
    moving: Array  # () bool: there is a footstep to swing to (beyond the last one the robot stands)
    standing: Array  # () bool: the last footstep has landed and supports; the feet stay at ``stance``
    stance: Array  # (2, 4) the final left and right soles (x, y, z, θ): the last two footsteps
    stance_side: Array  # () +1 when the last footstep is the left foot's, −1 the right's


@pytree_dataclass
class Tick:
    """What the controller keeps from one MPC step at t_k to interpolate the references until t_k + period."""

    time: Array  # () t_k [s]
    lip: Array  # (axes, 3) the MPC's initial state (x_c, ẋ_c, x_z) per axis, as it solved from it (axes 3: z too)
    zmp_velocity: Array  # (axes,) the applied input ẋ_z^k (0 after a failure)
    failed: Array  # () bool: the MPC has failed; the CoM reference holds still
    gait: GaitState  # gait state at t_k
    next_footstep: Array  # (3,) p_1, the swing foot's target
    ds_start: Array  # () start of the current double support [s]
    ds_end: Array  # () its end [s]
    eta: Array  # () η [1/s]
    com_height: Array  # () the height the IK tracks [m] (z̄_c plus any CoM-height model error)
    step_height: Array  # () swing apex [m]
    terrain: TerrainTick | None = None  # on a world of stairs (the 3-D IS-MPC); None: the floor
    # the two-mass scheme's secondary mass (schemes.two_mass.BodyTick): the CoM reference is then the whole-body
    # CoM (3.28) and the nominal ZMP the total ZMP (3.32); None: the LIP's
    body: object = None
    landing_delay: Array = 0.0  # () the swing sole lands this long after ds_start [s] (swing.swing_height; mjx.swing_landing_delay)


def tick(state: MpcState, out: StepOutput, plan: Plan, eta: Array, com_height: Array, step_height: Array,
         terrain: TerrainTick | None = None, landing_delay: Array = 0.0) -> Tick:
    """The :class:`Tick` of an MPC step from its input ``state`` and its outputs ``out``, ``plan``."""
    return Tick(out.time, state.lip, out.zmp_velocity, out.failed, state.gait, out.next_footstep, plan.ds_start[0], plan.ds_end[0],
                eta, com_height, step_height, terrain, landing_delay=landing_delay)


@pytree_dataclass
class References:
    """References of the kinematic controller at one time t."""

    com: Array  # (3,) p_c*(t) [m]
    zmp: Array  # (2,) nominal ZMP x_z(t) [m]
    soles: Array  # (2, 3) sole positions (left, right) [m]
    sole_yaws: Array  # (2,) sole yaws about the floor normal [rad]
    torso_yaw: Array  # () [rad]
    support_side: Array  # () +1 left, −1 right in single support; 0 during the initial double support
    double_support: Array  # () bool
    transfer: Array  # () fraction [0, 1] of the current double support elapsed (0 in single support)
    plane: Array = 0.0  # () height [m] of the plane the ZMP is taken on: the stance sole's (sliding in double support)


def _feet(gait: GaitState, target: Array, ds_start: Array, t: Array, height: Array,
          landing_delay: Array) -> tuple[Array, Array, Array]:
    """(xy θ) of the left and right soles (2, 3), and the swing height above the floor, at t."""
    swing, _ = swing_pose(gait.swing_origin, target, gait.step_start, ds_start, t, height, landing_delay)
    resting = gait.support_side == 0
    left_first = gait.first_side > 0
    # initial double support: the first support foot and the other initial foot, both resting
    init_left = jnp.where(left_first, gait.first_foot, gait.swing_origin)
    init_right = jnp.where(left_first, gait.swing_origin, gait.first_foot)
    swing_xyt = jnp.concatenate([swing[:2], swing[3:]])
    walk_left = jnp.where(gait.support_side > 0, gait.support, swing_xyt)
    walk_right = jnp.where(gait.support_side > 0, swing_xyt, gait.support)
    left = jnp.where(resting, init_left, walk_left)
    right = jnp.where(resting, init_right, walk_right)
    lift = jnp.where(resting, 0.0, swing[2])
    lifts = jnp.where(gait.support_side > 0, jnp.stack([0.0 * lift, lift]), jnp.stack([lift, 0.0 * lift]))
    return jnp.stack([left, right]), lifts, resting


def _terrain_feet(gait: GaitState, target: Array, ds_start: Array, t: Array, th: TerrainTick) -> tuple[Array, Array, Array]:
    """Sole positions (2, 3) (left, right) at their footsteps' heights, sole yaws (2,), and whether both rest, at t."""
    dtype = gait.swing_origin.dtype
    lift = lambda pose, z: jnp.concatenate([pose[:2], jnp.asarray(z, dtype)[None], pose[2:]])  # noqa: E731  (x, y, z, θ)
    origin, landing = lift(gait.swing_origin, th.origin), lift(target, th.target)
    swing, _ = terrain_swing_pose(origin, landing, th.apex, gait.step_start, ds_start, t)
    resting = gait.support_side == 0
    swing = jnp.where(resting | ~th.moving, origin, swing)
    support = lift(gait.support, th.support)
    first = lift(gait.first_foot, th.support)  # while p_0 is the initial midpoint, th.support is the first foot's
    left_first = gait.first_side > 0
    init_left = jnp.where(left_first, first, origin)
    init_right = jnp.where(left_first, origin, first)
    walk_left = jnp.where(gait.support_side > 0, support, swing)
    walk_right = jnp.where(gait.support_side > 0, swing, support)
    feet = jnp.stack([jnp.where(resting, init_left, walk_left), jnp.where(resting, init_right, walk_right)])
    return feet[:, :3], feet[:, 3], resting


def references(k: Tick, t: Array, floor: Floor) -> References:
    """Controller references at time t ∈ [t_k, t_k + period] (extrapolated a little beyond for a lead)."""
    tau = t - k.time
    planar = k.lip[:2]  # (2, 3); a 3-D LIP's z row is integrated below by (3.21)
    state = jax.vmap(lambda s, u: lip.step(s, u, k.eta, tau))(planar, k.zmp_velocity[:2])
    state = jnp.where(k.failed, planar, state)
    double_after = t >= k.ds_start
    transfer = jnp.clip((t - k.ds_start) / jnp.maximum(k.ds_end - k.ds_start, 1e-9), 0.0, 1.0)
    if k.terrain is None:
        feet, lifts, resting = _feet(k.gait, k.next_footstep, k.ds_start, t, k.step_height, k.landing_delay)
        soles = jnp.concatenate([feet[:, :2], (floor.height(feet[:, :2]) + lifts)[:, None]], axis=1)
        com = jnp.concatenate([state[:, 0], (k.com_height + floor.height(state[:, 0]))[None]])
        yaws = feet[:, 2]
        plane = jnp.zeros_like(tau)
    else:
        th = k.terrain
        soles, yaws, resting = _terrain_feet(k.gait, k.next_footstep, k.ds_start, t, th)
        # once the last footstep supports, the plan repeats it with alternating sides (footsteps.plan): the feet
        # stay on the last two footsteps, the last one supporting (the MPC's ZMP box stays on it)
        soles = jnp.where(th.standing, th.stance[:, :3], soles)
        yaws = jnp.where(th.standing, th.stance[:, 3], yaws)
        vertical = lip.vertical_step(k.lip[2], k.zmp_velocity[2], k.eta, tau, th.gravity)  # (3.21)
        z_c = jnp.where(k.failed, k.lip[2, 0], vertical[0])
        com = jnp.concatenate([state[:, 0], (z_c + th.com_offset)[None]])
        # the ZMP's plane: the stance sole's, sliding to the landing sole's over the double support like (8.1)'s
        # centre (from the two initial feet's mean to the first support foot's in the initial double support)
        start = jnp.where(resting, (th.origin + th.support) / 2, th.support)
        end = jnp.where(resting | ~th.moving, th.support, th.target)
        plane = start + (end - start) * jnp.where(double_after, transfer, 0.0)
    zmp = state[:, 2]
    if k.body is not None:  # the two-mass scheme: whole-body CoM (3.28), total ZMP (3.32)
        com, zmp = two_mass_scheme.body_references(k.body, com, zmp, t)
    torso = yaws[0] + 0.5 * wrap_angle(yaws[1] - yaws[0])
    double = resting | double_after
    side = jnp.where(resting, 0.0, k.gait.support_side)
    if k.terrain is not None:  # standing on the last footstep: its single support, on its plane
        th = k.terrain
        double = double & ~th.standing
        side = jnp.where(th.standing, th.stance_side, side)
        transfer = jnp.where(th.standing, 0.0, transfer)
        plane = jnp.where(th.standing, jnp.where(th.stance_side > 0, th.stance[0, 2], th.stance[1, 2]), plane)
    return References(com, zmp, soles, yaws, torso, side, double, transfer, plane)


def joint_targets(geometry: LegGeometry, ref: References, floor: Floor, pelvis: Array | None, iterations: int) -> ik.Posture:
    """Whole-body IK of the references; ``pelvis`` (3,) warm-starts the CoM fixed point (``iterations`` steps), None: cold.
    ``qpos[7:]`` of the result are the targets of every actuator (legs, then the held arms).
    """
    rot = jax.vmap(lambda yaw: floor.rotation @ ik.rotation_z(yaw))(ref.sole_yaws)
    return ik.whole_body_ik_frames(geometry, ref.com, ref.soles[0], rot[0], ref.soles[1], rot[1],
                                   ik.rotation_z(ref.torso_yaw), iterations, initial_pelvis=pelvis)


def commanded_motion(geometry: LegGeometry, k: Tick, t: Array, floor: Floor, pelvis: Array,
                     iterations: int) -> tuple[Array, Array, Array]:
    """(qpos (25,), qvel (24,), qacc (24,)) of the commanded whole-body motion at t, MuJoCo's coordinates.

    The IK of :func:`references` as a function of time, differentiated twice by forward-mode AD. ``pelvis``
    (3,) is the IK's pelvis at t (the controller's posture there); ``iterations`` chord-Newton steps on the CoM
    start from it, so that the tangents (the commanded velocity and acceleration) are those of the converged
    IK. The pelvis is upright with the torso yaw ψ: its angular velocity and acceleration are (0, 0, ψ̇) and
    (0, 0, ψ̈), in the world and in its own frame alike. The arms are held still at ``geometry.arm_posture``.
    """
    def com_of(p, ref):
        """CoM (3,) of the IK posture with the pelvis at p (3,) for the references ``ref``."""
        return joint_targets(geometry, ref, floor, p, 0).com

    # The IK's CoM fixed point p <- p + (c* - CoM(p)) converges 3.5-5x per iteration, and so do its tangents:
    # started from the pelvis moved with the CoM, two iterations left the commanded CoM velocity 1.3 % short of
    # p_c*'s, a drag that the servos' kv (q̇* - q̇) term applied every period (docs/mjx_models.md#commanded-motion).
    # Chord-Newton steps p <- p + J⁻¹ (c* - CoM(p)), J = ∂CoM/∂p at t, converge to the same point with their
    # tangents exact to first order after one step and to second order after two.
    inverse = inverse3(jax.jacfwd(lambda p: com_of(p, references(k, t, floor)))(pelvis))

    def coordinates(s):
        ref = references(k, t + s, floor)
        p = pelvis
        for _ in range(iterations):
            p = p + inverse @ (ref.com - com_of(p, ref))
        posture = joint_targets(geometry, ref, floor, p, 0)
        return jnp.concatenate([posture.pelvis_position, ref.torso_yaw[None], posture.joints])

    zero, one = jnp.zeros_like(t), jnp.ones_like(t)
    velocity = lambda s: jax.jvp(coordinates, (s,), (one,))  # noqa: E731
    (x, v), (_, a) = jax.jvp(velocity, (zero,), (one,))
    quaternion = ik.rotation_to_quaternion(ik.rotation_z(x[3])).astype(x.dtype)
    arms = jnp.asarray(geometry.arm_posture, x.dtype)
    spin = lambda y: jnp.concatenate([y[:3], jnp.zeros(2, y.dtype), y[3:], jnp.zeros_like(arms)])  # noqa: E731
    return jnp.concatenate([x[:3], quaternion, x[4:], arms]), spin(v), spin(a)


def inverse3(a: Array) -> Array:
    """Inverse (3, 3) of a (3, 3) by its adjugate: rows (a₁ × a₂, a₂ × a₀, a₀ × a₁) / det over the columns a_i.

    Elementwise, so that XLA fuses it with the Jacobian (an LU factorization is a separate library call per batch on
    the GPU); ∂CoM/∂p is near the identity (the legs move the CoM less than the pelvis), far from singular."""
    c0, c1, c2 = a[:, 0], a[:, 1], a[:, 2]
    rows = jnp.stack([jnp.cross(c1, c2), jnp.cross(c2, c0), jnp.cross(c0, c1)])
    return rows / (c0 @ rows[0])


LIFT_OFF_FADE = 0.2  # fraction of the single support over which swing_weight fades in from lift-off


def swing_weight(k: Tick, t: Array, ref: References) -> Array:
    """Weight in [0, 1] of the swing leg's base correction at t: the quintic from 0 at lift-off to 1 after
    ``LIFT_OFF_FADE`` of the single support (the sole leaves the floor without a step in its targets), 1 − the
    double support's transfer once it has landed (it fades out as the sole takes the load), 0 while both feet rest."""
    phase = (t - k.gait.step_start) / jnp.maximum(k.ds_start - k.gait.step_start, 1e-9)
    lift, _ = quintic(phase / LIFT_OFF_FADE)
    weight = jnp.where(ref.double_support, 1.0 - ref.transfer, lift)
    return jnp.where(ref.support_side == 0, 0.0, weight)


def blended_pelvis(pelvis_position: Array, pelvis_rotation: Array, measured_position: Array, measured_rotation: Array,
                   attitude_gain: Array, position_gain: Array) -> tuple[Array, Array]:
    """The pelvis pose (position (3,), rotation (3, 3)) moved from the commanded one by ``position_gain`` of the
    measured position's error and ``attitude_gain`` of the measured rotation's (a normalized quaternion blend: exact at
    gains 0 and 1, the small angles between them)."""
    error = ik.rotation_to_quaternion(pelvis_rotation.T @ measured_rotation)
    error = jnp.where(error[0] < 0, -error, error)
    identity = jnp.zeros_like(error).at[0].set(1.0)
    blend = identity + attitude_gain * (error - identity)
    rotation = pelvis_rotation @ ik.quaternion_to_rotation(blend / jnp.linalg.norm(blend))
    return pelvis_position + position_gain * (measured_position - pelvis_position), rotation


def swing_leg_correction(geometry: LegGeometry, ref: References, floor: Floor, commanded_joints: Array,
                         measured_position: Array, measured_rotation: Array) -> Array:
    """Joint target corrections (12,) (left leg, then right leg): the swing leg's IK of its sole target from the
    measured pelvis pose minus ``commanded_joints`` (12,), that leg's IK from the commanded one (:func:`joint_targets`
    of the same references, ``Posture.joints``), the support leg's zero (docs/mjx_models.md#swing-landing).

    The position servos track the swing leg's joints relative to the pelvis, so a tilt of the free-floating pelvis
    that the stance leg's servos leave (a few tenths of a milliradian) tilts the swing sole by as much; placed from
    the measured pelvis, the swing sole is where the references put it in the world. One leg IK: the swing side's
    (selected by the traced support side; while both feet rest, both corrections are 0).
    """
    left_swings = ref.support_side < 0  # +1: the left supports, the right swings
    pick = lambda left, right: jnp.where(left_swings, left, right)  # noqa: E731
    hip_offset = jnp.asarray(geometry.hip_offset)  # as leg_ik's (the same arithmetic)
    sole_rotation = floor.rotation @ ik.rotation_z(pick(ref.sole_yaws[0], ref.sole_yaws[1]))
    measured, _ = ik.leg_ik_at_hip(geometry, pick(hip_offset[0], hip_offset[1]), measured_position, measured_rotation,
                                   pick(ref.soles[0], ref.soles[1]), sole_rotation)
    delta = measured - pick(commanded_joints[:6], commanded_joints[6:])
    return jnp.concatenate([jnp.where(left_swings, delta, 0.0), jnp.where(ref.support_side > 0, delta, 0.0)])

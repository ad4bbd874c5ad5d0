"""Shipped bipeds as ``mujoco.MjModel`` and MJX models, and the geometry the leg IK reads from them.

Everything the IK and the ZMP readout need (leg lengths, hip offsets, link masses, sensor addresses)
is read from the compiled MjModel, and the layout the closed-form IK assumes (intersecting hip and
ankle axes, straight zero posture) is checked there, so the IK cannot drift from the XML.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np
from jax import Array
from mujoco import mjx

from ismpc_jax._pytree import field, pytree_dataclass
from ismpc_jax.sim import mjcf
from ismpc_jax.sim.mjcf import ARM_JOINTS, ARM_LINKS, JOINT_AXES, LEG_JOINTS, LEG_LINKS, SIDES

__all__ = [
    "ROBOTS",
    "JOINT_NAMES",
    "LEG_JOINT_NAMES",
    "ARM_JOINT_NAMES",
    "load_mj_model",
    "carries_pendulum",
    "load_mjx_model",
    "load",
    "LegGeometry",
    "leg_geometry",
    "SensorLayout",
    "sensor_layout",
]

ROBOTS = tuple(mjcf.SPECS)
# actuator, joint and qpos order after the 7 free-joint coordinates: left leg, right leg, left arm, right arm
LEG_JOINT_NAMES = tuple(f"{side}_{joint}" for side in SIDES for joint in LEG_JOINTS)
ARM_JOINT_NAMES = tuple(f"{side}_{joint}" for side in SIDES for joint in ARM_JOINTS)
JOINT_NAMES = LEG_JOINT_NAMES + ARM_JOINT_NAMES


def load_mj_model(name: str) -> mujoco.MjModel:
    """Compile the shipped MJCF of robot ``name`` ("nao" or "hrp4")."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid: {', '.join(ROBOTS)}")
    return mujoco.MjModel.from_xml_path(str(mjcf.asset_path(name)))


def load_mjx_model(mj_model: mujoco.MjModel) -> mjx.Model:
    """The MJX model (JAX implementation) of a compiled MjModel."""
    return mjx.put_model(mj_model, impl="jax")


def load(name: str) -> tuple[mujoco.MjModel, mjx.Model]:
    """(MjModel, MJX model) of robot ``name``."""
    mj_model = load_mj_model(name)
    return mj_model, load_mjx_model(mj_model)


@pytree_dataclass
class LegGeometry:
    """Leg geometry and mass distribution for closed-form IK and the CoM; lengths [m], masses [kg].

    Leg arrays are indexed (side, ...) with side 0 = left, 1 = right; link order is ``LEG_LINKS``
    (hip yaw link, hip roll link, thigh, shank, ankle link, foot). Positions are in the parent
    pelvis frame (``hip_offset``) or in each link's own frame (``link_com``).
    """

    hip_offset: Array = field()  # (2, 3) hip point (yaw-roll-pitch axes intersection) in the pelvis frame
    thigh_length: Array = field()  # () hip point to knee axis
    shank_length: Array = field()  # () knee axis to ankle point (pitch-roll axes intersection)
    ankle_height: Array = field()  # () ankle point above the sole, along the foot's z axis
    foot_length: Array = field()  # () sole size along the foot's x axis
    foot_width: Array = field()  # () sole size along the foot's y axis
    knee_range: Array = field()  # (2,) [min, max] knee angle the IK may return [rad], the servo ctrlrange
    pelvis_mass: Array = field()  # () the upper body: pelvis, trunk and the arms held at ``arm_posture``
    pelvis_com: Array = field()  # (3,) its CoM in the pelvis frame
    link_mass: Array = field()  # (2, 6)
    link_com: Array = field()  # (2, 6, 3) each in its own body frame
    arm_posture: Array = field()  # (6,) the held arm joint angles [rad], ARM_JOINT_NAMES order

    @property
    def mass(self) -> Array:
        """Total mass [kg]."""
        return self.pelvis_mass + jnp.sum(self.link_mass)


def _name2id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise ValueError(f"model has no {kind.name[6:].lower()} named {name!r}")
    return i


def _check_layout(m: mujoco.MjModel) -> None:
    """Raise unless ``m`` has the kinematic layout the closed-form IK assumes."""
    n = len(JOINT_NAMES)
    extra = len(mjcf.PENDULUM_JOINTS) if carries_pendulum(m) else 0
    if m.nq != 7 + n + extra or m.nu != n or m.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError(f"expected a free joint and {n} hinges with {n} actuators (and {len(mjcf.PENDULUM_JOINTS)} "
                         f"passive pendulum hinges after them, if carried), got nq={m.nq}, nu={m.nu}")
    for k, name in enumerate(mjcf.PENDULUM_JOINTS if extra else ()):
        # after every robot joint: qpos[:7 + n] and qvel[:6 + n] stay the robot's
        j = _name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if m.jnt_qposadr[j] != 7 + n + k or m.jnt_dofadr[j] != 6 + n + k:
            raise ValueError(f"pendulum joint {name!r} must be qpos {7 + n + k}, dof {6 + n + k}")
    pelvis = _name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    for k, name in enumerate(JOINT_NAMES):
        j = _name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if m.jnt_qposadr[j] != 7 + k or m.actuator_trnid[k, 0] != j:
            raise ValueError(f"joint {name!r} must be qpos {7 + k} and actuator {k}")
        if not np.allclose(m.jnt_axis[j], JOINT_AXES[name.split("_", 1)[1]]) or np.any(m.jnt_pos[j]):
            raise ValueError(f"joint {name!r}: axis {m.jnt_axis[j]} / pos {m.jnt_pos[j]} break the IK's layout")
    for side in SIDES:
        parent = pelvis
        for link in LEG_LINKS:
            b = _name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")
            if m.body_parentid[b] != parent or not np.allclose(m.body_quat[b], (1, 0, 0, 0)):
                raise ValueError(f"body {side}_{link}: wrong parent or rotated frame")
            pos = m.body_pos[b]
            lateral_ok = link == "hip_yaw_link" or np.allclose(pos[:2], 0)
            vertical_ok = link in ("hip_yaw_link", "shank", "ankle_link") or pos[2] == 0
            if not (lateral_ok and vertical_ok):
                raise ValueError(f"body {side}_{link} at {pos}: hip and ankle axes would not intersect")
            parent = b
        parent = pelvis
        for link in ARM_LINKS:
            b = _name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")
            if m.body_parentid[b] != parent:
                raise ValueError(f"body {side}_{link}: wrong parent")
            parent = b
    posture = _name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "arm_posture")
    if m.numeric_size[posture] != len(ARM_JOINT_NAMES):
        raise ValueError(f"numeric 'arm_posture' must hold {len(ARM_JOINT_NAMES)} angles")


def carries_pendulum(m: mujoco.MjModel) -> bool:
    """Whether ``m`` has the carried pendulum of ``mjcf.mjcf(..., carried=...)`` (a body named ``pendulum``)."""
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.PENDULUM_BODY) >= 0


def _upper_body(m: mujoco.MjModel, arms: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass [kg] and CoM (3,) in the pelvis frame of the pelvis and the arms at the joint angles ``arms`` (6,).

    A carried pendulum is not part of it: the IK's model is the robot's own (the pendulum is the disturbance)."""
    data = mujoco.MjData(m)
    data.qpos[3] = 1.0
    data.qpos[7 + len(LEG_JOINT_NAMES):7 + len(JOINT_NAMES)] = arms
    mujoco.mj_kinematics(m, data)
    pelvis = _name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    bodies = [pelvis] + [_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}") for side in SIDES for link in ARM_LINKS]
    mass = m.body_mass[bodies]
    com = mass @ data.xipos[bodies] / mass.sum()
    return float(mass.sum()), com - data.xpos[pelvis]


def leg_geometry(m: mujoco.MjModel) -> LegGeometry:
    """Read the IK's :class:`LegGeometry` from a compiled biped (layout checked, float64 numpy)."""
    _check_layout(m)
    body = lambda side, link: _name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}")  # noqa: E731
    left = {link: body("left", link) for link in LEG_LINKS}
    thigh = -m.body_pos[left["shank"], 2]
    shank = -m.body_pos[left["ankle_link"], 2]
    sole = _name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_sole")
    foot_geom = _name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_foot")
    for side in SIDES:
        # the IK uses one set of lengths for both legs
        same = (-m.body_pos[body(side, "shank"), 2], -m.body_pos[body(side, "ankle_link"), 2])
        site = _name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}_sole")
        if not np.allclose(same, (thigh, shank)) or not np.allclose(m.site_pos[site], m.site_pos[sole]):
            raise ValueError("left and right legs differ; the IK assumes mirrored legs")
    if np.any(m.site_pos[sole, :2]) or m.geom_type[foot_geom] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ValueError("the sole site must lie under the ankle point of a box foot")
    knee = _name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_knee")
    ids = np.array([[body(side, link) for link in LEG_LINKS] for side in SIDES])
    numeric = _name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "arm_posture")
    adr = m.numeric_adr[numeric]
    arms = np.array(m.numeric_data[adr : adr + len(ARM_JOINT_NAMES)], dtype=np.float64)
    upper_mass, upper_com = _upper_body(m, arms)
    return LegGeometry(
        hip_offset=np.array([m.body_pos[body(side, "hip_yaw_link")] for side in SIDES]),
        thigh_length=np.float64(thigh),
        shank_length=np.float64(shank),
        ankle_height=np.float64(-m.site_pos[sole, 2]),
        foot_length=np.float64(2 * m.geom_size[foot_geom, 0]),
        foot_width=np.float64(2 * m.geom_size[foot_geom, 1]),
        knee_range=np.array(m.actuator_ctrlrange[knee], dtype=np.float64),
        pelvis_mass=np.float64(upper_mass),
        pelvis_com=np.array(upper_com),
        link_mass=np.array(m.body_mass[ids]),
        link_com=np.array(m.body_ipos[ids]),
        arm_posture=arms,
    )


@dataclasses.dataclass(frozen=True)
class SensorLayout:
    """Addresses in ``sensordata`` of the CoM and of each sole's contact sensor (static, hashable).

    Each contact sensor holds ``contact_slots`` slots of (found, force (3,) in the contact frame with
    the normal force first, position (3,) in the world frame).
    """

    com: int
    contact: tuple[int, int]  # (left, right)
    contact_slots: int

    SLOT_SIZE = 7


def sensor_layout(m: mujoco.MjModel) -> SensorLayout:
    """Read the :class:`SensorLayout` of a compiled biped; raises if a sensor is missing or differs."""
    com = _name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "com")
    if m.sensor_type[com] != mujoco.mjtSensor.mjSENS_SUBTREECOM:
        raise ValueError("sensor 'com' must be a subtreecom")
    found_force_pos = (1 << 0) | (1 << 1) | (1 << 4)  # mjtConData bits
    adrs, slots = [], set()
    for side in SIDES:
        s = _name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{side}_sole_contact")
        if m.sensor_type[s] != mujoco.mjtSensor.mjSENS_CONTACT or m.sensor_intprm[s, 0] != found_force_pos:
            raise ValueError(f"sensor {side}_sole_contact must be a contact sensor with data='found force pos'")
        adrs.append(int(m.sensor_adr[s]))
        slots.add(int(m.sensor_dim[s]) // SensorLayout.SLOT_SIZE)
    if len(slots) != 1:
        raise ValueError("both sole contact sensors must have the same num")
    return SensorLayout(com=int(m.sensor_adr[com]), contact=(adrs[0], adrs[1]), contact_slots=slots.pop())

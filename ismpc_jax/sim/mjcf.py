"""MJCF generator for the flat-footed bipeds shipped in ``sim/assets`` (the only source of those files).

Both robots share one kinematic layout, chosen so that closed-form leg IK is exact:

    pelvis (freejoint) ── per leg: hip yaw (z) → hip roll (x) → hip pitch (y)   [axes meet at the hip point]
                                   → knee pitch (y), a thigh length below
                                   → ankle pitch (y) → ankle roll (x)        [axes meet at the ankle point]
                                   → box foot, sole an ankle height below the ankle
                       └─ per arm: shoulder pitch (y) → shoulder roll (x)    [at the shoulder point]
                                   → upper arm → elbow pitch (y) → forearm (with the hand)

The arms are held by their servos at ``arm_posture`` (the controller never moves them), so for the IK the
upper body (trunk and arms) is one rigid body carried by the pelvis (``model.leg_geometry`` lumps it).

In the zero posture the legs hang straight down, x points forward, y to the left, z up. Sizes taken
from the presets (``ismpc_jax.config.preset``): sole length × width, hip spacing = coronal distance ℓ,
total mass. Leg lengths, link masses and servo gains are per-robot choices, set in :data:`SPECS`.

Regenerate the shipped files with ``python -c "from ismpc_jax.sim import mjcf; mjcf.write_assets()"``;
a test checks they are current. Nothing is written at import.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from ismpc_jax.config import preset

__all__ = ["LEG_LINKS", "LEG_JOINTS", "ARM_LINKS", "ARM_JOINTS", "JOINT_AXES", "SIDES", "BipedSpec", "SPECS", "spec", "mjcf", "terrain_boxes",
           "PENDULUM_BODY", "PENDULUM_JOINTS", "PENDULUM_SIDE", "PENDULUM_DAMPING_RATIO", "pendulum", "asset_path", "write_assets"]

SIDES = ("left", "right")
# bodies of one leg, root to tip, and the joint that moves each (same order: joint i moves link i)
LEG_LINKS = ("hip_yaw_link", "hip_roll_link", "thigh", "shank", "ankle_link", "foot")
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
ARM_LINKS = ("shoulder_link", "upper_arm", "forearm")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "elbow")
JOINT_AXES = {"hip_yaw": (0, 0, 1), "hip_roll": (1, 0, 0), "hip_pitch": (0, 1, 0), "knee": (0, 1, 0), "ankle_pitch": (0, 1, 0),
              "ankle_roll": (1, 0, 0), "shoulder_pitch": (0, 1, 0), "shoulder_roll": (1, 0, 0), "elbow": (0, 1, 0)}

ASSETS = Path(__file__).parent / "assets"
# a carried pendulum (Sect. 7.6, Fig. 7.8: "a 0.2 kg pendulum is attached to the humanoid arm"): a point mass on a
# massless rod from the right hand by a passive universal joint (x then y hinge). The right arm is the last chain of
# the tree, so its two hinges are the last qpos / qvel entries and every robot address stays as without it
PENDULUM_BODY = "pendulum"
PENDULUM_JOINTS = ("pendulum_x", "pendulum_y")
PENDULUM_SIDE = "right"
PENDULUM_DAMPING_RATIO = 0.05  # of each hinge's small-swing mode sqrt(g / length): a little damping, not a brake


@dataclasses.dataclass(frozen=True)
class BipedSpec:
    """Everything the generator needs for one robot; lengths [m], masses [kg], gains SI."""

    name: str
    thigh_length: float
    shank_length: float
    ankle_height: float  # ankle point above the sole
    foot_thickness: float
    # masses of hip_yaw_link, hip_roll_link, thigh, shank, ankle_link, foot; the torso gets the rest
    link_masses: tuple[float, float, float, float, float, float]
    com_above_hip: float  # whole-body CoM above the hip axis with straight legs; sets the torso CoM
    torso_size: tuple[float, float, float]  # box of the lumped trunk, arms and head (inertia and visual)
    link_radius: float  # thigh/shank capsules (inertia and visual)
    kp: float  # position servo stiffness [N m/rad]
    kv: float  # position servo damping [N m s/rad]
    # reflected rotor inertia [kg m²]. With eulerdamp disabled the servo is explicit: stable while
    # kv dt / armature < 2 and kp dt² / armature ≪ 1; both robots use kv dt / armature = 0.8.
    armature: float
    max_torque: float  # actuator force limit [N m]
    knee_range: tuple[float, float]  # servo target range of the knee [rad]; the IK clips to it
    # arms: shoulder point above the hip axis and its lateral offset [m], upper arm and forearm (+ hand) lengths,
    # masses of shoulder_link, upper_arm, forearm [kg], the held posture (shoulder pitch, roll, elbow) of the left
    # arm [rad] (the right arm mirrors the roll), and the arm servos
    shoulder_height: float = 0.0
    shoulder_offset: float = 0.0
    upper_arm_length: float = 0.0
    forearm_length: float = 0.0
    arm_masses: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_posture: tuple[float, float, float] = (0.0, 0.15, -0.3)
    arm_kp: float = 0.0
    arm_kv: float = 0.0
    arm_max_torque: float = 0.0
    friction: float = 1.0  # sliding friction of the sole–floor pairs
    # time constant [s] of the sole–floor contact (MuJoCo's solref, critically damped). MuJoCo's default 0.02 s
    # makes the CoP a 20 ms low-pass of the one the motion asks for: the CoP moves only as fast as the sole sinks
    # in at toe or heel (measured: a 7 mm rms tracking error on the NAO-like walk). 0.005 s is 2 timesteps of the
    # HRP-4-like model, the least MuJoCo allows (it clamps solref to 2 timesteps)
    contact_timeconst: float = 0.005
    floor_grid: float = 0.1  # side [m] of one floor checker square (rendering only: no physics)


SPECS: dict[str, BipedSpec] = {
    # NAO-like: legs a little longer than NAO's 0.10/0.10, so that the CoM can go from 0.33 m
    # (knees at 0.6 rad) down to 0.23 m (knees at 2.1 rad, a deep crouch); link masses close to NAO's.
    "nao": BipedSpec(
        name="nao",
        thigh_length=0.14,
        shank_length=0.14,
        ankle_height=0.04,
        foot_thickness=0.015,
        link_masses=(0.07, 0.14, 0.39, 0.29, 0.13, 0.17),
        com_above_hip=0.02,
        torso_size=(0.10, 0.16, 0.30),
        link_radius=0.025,
        kp=300.0,
        kv=4.0,
        armature=0.01,
        max_torque=20.0,
        knee_range=(0.0, 2.5),
        # NAO H25: shoulder 0.185 m above the hip axis (0.085 + 0.100), 0.098 m off the mid-plane, upper arm
        # 0.105 m, forearm with hand 0.114 m; link masses 0.07 (shoulder), 0.16 (biceps), 0.33 (elbow, forearm, hand)
        shoulder_height=0.185,
        shoulder_offset=0.098,
        upper_arm_length=0.105,
        forearm_length=0.114,
        arm_masses=(0.07, 0.16, 0.33),
        arm_kp=30.0,
        arm_kv=0.4,
        arm_max_torque=5.0,
    ),
    # HRP-4-like: 0.30/0.30 legs, CoM 0.78 m with the knees at 0.73 rad (HRP-4 walks with bent
    # knees); 0.70 m at 1.37 rad, 0.813 m with straight legs.
    "hrp4": BipedSpec(
        name="hrp4",
        thigh_length=0.30,
        shank_length=0.30,
        ankle_height=0.093,
        foot_thickness=0.025,
        link_masses=(0.4, 0.8, 2.4, 1.6, 0.4, 0.9),
        com_above_hip=0.12,
        torso_size=(0.20, 0.30, 0.60),
        link_radius=0.05,
        kp=5000.0,
        kv=200.0,
        armature=0.5,
        max_torque=200.0,
        knee_range=(0.0, 2.3),
        # HRP-4-like: shoulders 0.45 m above the hip axis, 0.18 m off the mid-plane, 0.22 m upper arm, 0.24 m forearm
        # with the hand (HRP-4 publishes no per-link masses: slim arms, 2.5 kg each)
        shoulder_height=0.45,
        shoulder_offset=0.18,
        upper_arm_length=0.22,
        forearm_length=0.24,
        arm_masses=(0.4, 1.0, 1.1),
        arm_kp=800.0,
        arm_kv=40.0,
        arm_max_torque=60.0,
        floor_grid=0.25,
    ),
}


def spec(name: str) -> BipedSpec:
    """The spec of a shipped robot by name; the error lists the valid names."""
    if name not in SPECS:
        raise ValueError(f"unknown robot {name!r}; valid: {', '.join(SPECS)}")
    return SPECS[name]


def _box_inertia(mass: float, size: tuple[float, float, float]) -> str:
    """Diagonal inertia [kg m²] of a solid box of full size (a, b, c) [m], as an MJCF string."""
    a, b, c = size
    return _vec((mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c), mass / 12 * (a * a + b * b)))


def _vec(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _inertial(mass: float, pos: tuple[float, float, float], size: tuple[float, float, float]) -> str:
    return f'<inertial pos="{_vec(pos)}" mass="{mass:.6g}" diaginertia="{_box_inertia(mass, size)}"/>'


def _link_depths(s: BipedSpec) -> tuple[float, ...]:
    """Depth [m] of each leg link's CoM below the hip point with straight legs (order of LEG_LINKS)."""
    a, b, h = s.thigh_length, s.shank_length, s.ankle_height
    return (0.0, 0.0, a / 2, a + b / 2, a + b, a + b + h - s.foot_thickness)


def _arm_depths(s: BipedSpec) -> tuple[tuple[float, float, float], ...]:
    """(x, z) [m] of each arm link's CoM relative to the hip axis, left arm at the held posture (order of ARM_LINKS).

    The y offsets are ± the shoulder offset plus the roll's sway; returned as (x, y, z) of the left arm.
    """
    import math

    pitch, roll, elbow = s.arm_posture
    def rot(v, angle, axis):
        c, n = math.cos(angle), math.sin(angle)
        x, y, z = v
        return (c * x + n * z, y, -n * x + c * z) if axis == "y" else (x, c * y - n * z, n * y + c * z)
    def upper(v):  # R_y(pitch) R_x(roll) v
        return rot(rot(v, roll, "x"), pitch, "y")
    shoulder = (0.0, s.shoulder_offset, s.shoulder_height)
    half_upper = upper((0.0, 0.0, -s.upper_arm_length / 2))
    elbow_point = upper((0.0, 0.0, -s.upper_arm_length))
    half_fore = upper(rot((0.0, 0.0, -s.forearm_length / 2), elbow, "y"))
    add = lambda *vs: tuple(sum(c) for c in zip(*vs))  # noqa: E731
    return (shoulder, add(shoulder, half_upper), add(shoulder, elbow_point, half_fore))


def pendulum(mass: float, length: float) -> tuple[float, float]:
    """(mass [kg], length [m]) of a carried pendulum, checked: mass > 0 and length > 0, both finite."""
    mass, length = float(mass), float(length)
    if not (math.isfinite(mass) and mass > 0):
        raise ValueError(f"pendulum mass = {mass!r} kg: must be finite and > 0 (0 in the options: no pendulum)")
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"pendulum length = {length!r} m: must be finite and > 0")
    return mass, length


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _axis_quat(axis: str, angle: float):
    c, n = math.cos(angle / 2), math.sin(angle / 2)
    return (c, n, 0.0, 0.0) if axis == "x" else (c, 0.0, n, 0.0)


def _pendulum(s: BipedSpec, sign: float, mass: float, length: float, r: float) -> list[str]:
    """The pendulum's body lines, a child of the forearm at the hand (its tip): a point mass ``length`` below.

    Its frame undoes the held arm's rotation (shoulder pitch, roll, elbow), so that with the pelvis upright and the
    arm at ``arm_posture`` the hinges at 0 hang the mass straight down. No armature (the default hinge's rotor
    inertia would outweigh a 0.2 kg bob), damping ``PENDULUM_DAMPING_RATIO`` of critical: 2 ζ sqrt(g / L) m L².
    """
    pitch, roll, elbow = s.arm_posture
    held = _quat_mul(_quat_mul(_axis_quat("y", pitch), _axis_quat("x", sign * roll)), _axis_quat("y", elbow))
    undo = (held[0], -held[1], -held[2], -held[3])
    omega = math.sqrt(9.81 / length)
    damping = 2 * PENDULUM_DAMPING_RATIO * omega * mass * length * length
    bob = 0.01 if s.name == "nao" else 0.03  # radius [m] of the drawn bob and of its (solid sphere) inertia
    inertia = 0.4 * mass * bob * bob
    return [
        f'<body name="{PENDULUM_BODY}" pos="0 0 {-s.forearm_length:.6g}" quat="{_vec(undo)}">',
        *(f'  <joint name="{j}" axis="{_vec(a)}" armature="0" damping="{damping:.6g}"/>'
          for j, a in zip(PENDULUM_JOINTS, ((1, 0, 0), (0, 1, 0)))),
        f'  <inertial pos="0 0 {-length:.6g}" mass="{mass:.6g}" diaginertia="{_vec((inertia,) * 3)}"/>',
        f'  <geom type="capsule" fromto="0 0 0 0 0 {-length:.6g}" size="{0.2 * r:.6g}" rgba="0.4 0.3 0.2 1"/>',
        f'  <geom type="sphere" pos="0 0 {-length:.6g}" size="{bob:.6g}" rgba="0.85 0.55 0.15 1"/>',
        "</body>",
    ]


def _arm(s: BipedSpec, side: str, sign: float, carried: tuple[float, float] | None = None) -> list[str]:
    """One arm's chain; ``carried`` (mass, length): a pendulum hanging from its hand."""
    r = s.link_radius * 0.8
    m = dict(zip(ARM_LINKS, s.arm_masses))
    u, f = s.upper_arm_length, s.forearm_length
    body = {
        "shoulder_link": (f'pos="0 {sign * s.shoulder_offset:.6g} {s.shoulder_height:.6g}"',
                          _inertial(m["shoulder_link"], (0, 0, 0), (2 * r, 2 * r, 2 * r)), []),
        "upper_arm": ('pos="0 0 0"', _inertial(m["upper_arm"], (0, 0, -u / 2), (2 * r, 2 * r, u)),
                      [f'<geom type="capsule" fromto="0 0 0 0 0 {-u:.6g}" size="{r:.6g}"/>']),
        "forearm": (f'pos="0 0 {-u:.6g}"', _inertial(m["forearm"], (0, 0, -f / 2), (2 * r, 2 * r, f)),
                    [f'<geom type="capsule" fromto="0 0 0 0 0 {-f:.6g}" size="{0.8 * r:.6g}"/>']
                    + ([] if carried is None else _pendulum(s, sign, *carried, r))),
    }
    return _chain(side, ARM_LINKS, ARM_JOINTS, body)


def arm_posture(name: str) -> tuple[float, ...]:
    """Held arm joint angles (6,) [rad], left arm then right arm, in ARM_JOINTS order (the right roll mirrored)."""
    pitch, roll, elbow = spec(name).arm_posture
    return (pitch, roll, elbow, pitch, -roll, elbow)


def _looks(s: BipedSpec) -> list[str]:
    """The rendering-only parts: an offscreen buffer for large frames, a sky, and the floor's checker grid.

    A checker tile is 2 × 2 squares of ``floor_grid``; ``texuniform`` repeats it per metre of floor.
    """
    repeat = 1.0 / (2 * s.floor_grid)
    return [
        "  <visual>",
        '    <global offwidth="1280" offheight="960"/>',
        '    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>',
        '    <quality shadowsize="4096"/>',
        "  </visual>",
        "  <asset>",
        '    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.98 0.98 1" width="256" height="256"/>',
        '    <texture name="grid" type="2d" builtin="checker" rgb1="0.86 0.87 0.89" rgb2="0.74 0.76 0.80" mark="edge" '
        'markrgb="0.55 0.57 0.62" width="256" height="256"/>',
        f'    <material name="grid" texture="grid" texrepeat="{repeat:.6g} {repeat:.6g}" texuniform="true" reflectance="0.05"/>',
        "  </asset>",
    ]


def _leg(s: BipedSpec, side: str, hip_y: float, foot_length: float, foot_width: float) -> list[str]:
    a, b, h, t, r = s.thigh_length, s.shank_length, s.ankle_height, s.foot_thickness, s.link_radius
    m = dict(zip(LEG_LINKS, s.link_masses))
    small = (2 * r, 2 * r, 2 * r)  # hip and ankle links: compact motor blocks at the joint
    body = {
        "hip_yaw_link": (f'pos="0 {hip_y:.6g} 0"', _inertial(m["hip_yaw_link"], (0, 0, 0), small), []),
        "hip_roll_link": ('pos="0 0 0"', _inertial(m["hip_roll_link"], (0, 0, 0), small), []),
        "thigh": (
            'pos="0 0 0"',
            _inertial(m["thigh"], (0, 0, -a / 2), (2 * r, 2 * r, a)),
            [f'<geom type="capsule" fromto="0 0 0 0 0 {-a:.6g}" size="{r:.6g}"/>'],
        ),
        "shank": (
            f'pos="0 0 {-a:.6g}"',
            _inertial(m["shank"], (0, 0, -b / 2), (2 * r, 2 * r, b)),
            [f'<geom type="capsule" fromto="0 0 0 0 0 {-b:.6g}" size="{0.8 * r:.6g}"/>'],
        ),
        "ankle_link": (f'pos="0 0 {-b:.6g}"', _inertial(m["ankle_link"], (0, 0, 0), small), []),
        "foot": (
            'pos="0 0 0"',
            _inertial(m["foot"], (0, 0, -h + t), (foot_length, foot_width, 2 * t)),
            [
                # the only colliding geoms of the robot, through the explicit <pair>s below
                f'<geom name="{side}_foot" type="box" pos="0 0 {-h + t / 2:.6g}" size="{_vec((foot_length / 2, foot_width / 2, t / 2))}" '
                'rgba="0.3 0.3 0.35 1"/>',
                f'<site name="{side}_sole" pos="0 0 {-h:.6g}"/>',
            ],
        ),
    }
    return _chain(side, LEG_LINKS, LEG_JOINTS, body)


def _chain(side: str, links, joints, body: dict) -> list[str]:
    """Nested MJCF bodies of a serial chain, joint i moving link i; ``body[link]`` = (pos, inertial, geoms)."""
    lines, depth = [], 3
    for link, joint in zip(links, joints):
        pos, inertial, extra = body[link]
        pad = "  " * depth
        lines.append(f'{pad}<body name="{side}_{link}" {pos}>')
        lines.append(f'{pad}  <joint name="{side}_{joint}" axis="{_vec(JOINT_AXES[joint])}"/>')
        lines.append(f"{pad}  {inertial}")
        lines += [f"{pad}  {e}" for e in extra]
        depth += 1
    for d in range(depth - 1, 2, -1):
        lines.append("  " * d + "</body>")
    return lines


def terrain_boxes(boxes) -> list[tuple[float, float, float, float, float]]:
    """Rows [x_min, y_min, x_max, y_max, top] [m] of a ``[terrain]`` box list, checked for the MJX scene: finite,
    of positive size and with top > 0 (each box stands on the floor plane z = 0; a ditch cannot be built on it)."""
    rows = []
    for i, row in enumerate(boxes):
        row = tuple(float(v) for v in row)
        if len(row) != 5 or not all(math.isfinite(v) for v in row):
            raise ValueError(f"terrain.boxes[{i}] = {list(row)}: must be 5 finite numbers [x_min, y_min, x_max, y_max, top]")
        if row[2] <= row[0] or row[3] <= row[1]:
            raise ValueError(f"terrain.boxes[{i}] = {list(row)}: must have x_max > x_min and y_max > y_min")
        if row[4] <= 0:
            raise ValueError(f"terrain.boxes[{i}] = {list(row)}: top = {row[4]:g} must be > 0 in the MJX scene "
                             "(its boxes stand on the floor plane z = 0)")
        rows.append(row)
    return rows


def _box_geoms(boxes) -> list[str]:
    """Static box geoms terrain_<i>, from the floor plane z = 0 up to each row's top."""
    out = []
    for i, (x0, y0, x1, y1, top) in enumerate(boxes):
        centre, half = ((x0 + x1) / 2, (y0 + y1) / 2, top / 2), ((x1 - x0) / 2, (y1 - y0) / 2, top / 2)
        out.append(f'    <geom name="terrain_{i}" type="box" pos="{_vec(centre)}" size="{_vec(half)}" rgba="0.6 0.6 0.65 1"/>')
    return out


def mjcf(name: str, boxes=None, carried: tuple[float, float] | None = None) -> str:
    """MJCF text of the robot ``name`` ("nao" or "hrp4"); sizes from the preset of the same name.

    ``boxes``: rows [x_min, y_min, x_max, y_max, top] [m] of a world of stairs (``[terrain] boxes``, the planner's
    map, Sect. 8.1) built as static box geoms on the floor, each sole colliding with them as with the floor, and
    the sole contact sensors matching any geom the sole touches. None (default): the flat floor of the shipped files.
    ``carried``: (mass [kg], length [m]) of a pendulum hanging from the right hand (Fig. 7.8; ``pendulum``'s checks);
    its mass is not in the preset's (the robot's links keep theirs) and the sensors' CoM includes it
    (docs/mjx_models.md#pendulum). None (default): no pendulum.
    """
    s = spec(name)
    boxes = None if boxes is None else terrain_boxes(boxes)
    carried = None if carried is None else pendulum(*carried)
    robot, gait = preset(name).robot, preset(name).gait
    mass, foot_length, foot_width = float(robot.mass), float(robot.foot_length), float(robot.foot_width)
    hip_y = float(gait.coronal_distance) / 2
    limbs_mass = 2 * sum(s.link_masses) + 2 * sum(s.arm_masses)
    torso_mass = mass - limbs_mass
    if torso_mass <= 0:
        raise ValueError(f"{name}: leg and arm masses {limbs_mass} kg exceed the preset mass {mass} kg")
    # torso CoM that puts the whole-body CoM com_above_hip over the hip axis (straight legs, arms held): the
    # legs hang below the hip axis, the arms' CoMs sit above it and (elbows bent) forward of it
    leg_moment = 2 * sum(mi * di for mi, di in zip(s.link_masses, _link_depths(s)))
    arm_points = _arm_depths(s)
    arm_z = 2 * sum(mi * p[2] for mi, p in zip(s.arm_masses, arm_points))
    arm_x = 2 * sum(mi * p[0] for mi, p in zip(s.arm_masses, arm_points))
    torso_com = (s.com_above_hip * mass + leg_moment - arm_z) / torso_mass
    torso_x = -arm_x / torso_mass
    standing = s.thigh_length + s.shank_length + s.ankle_height
    lo, hi = s.knee_range
    # servo target ranges [rad]; wide on the crouching side (negative hip and ankle pitch): NAO at
    # z̄_c = 0.23 needs ankle pitch −1.42 to reach a step of 2 L̄_s
    joint_range = {"hip_yaw": (-1.0, 1.0), "hip_roll": (-0.8, 0.8), "hip_pitch": (-2.0, 1.0),
                   "knee": (lo, hi), "ankle_pitch": (-1.7, 1.0), "ankle_roll": (-0.8, 0.8)}
    out = [
        f'<mujoco model="{name}">',
        "  <!-- generated by ismpc_jax/sim/mjcf.py; do not edit by hand -->",
        '  <compiler angle="radian" autolimits="true"/>',
        # MJX guidance for legged robots: Newton with few iterations, explicit Euler without implicit damping
        '  <option timestep="0.002" integrator="Euler" solver="Newton" iterations="3" ls_iterations="5">',
        '    <flag eulerdamp="disable"/>',
        "  </option>",
        "  <default>",
        # nothing collides unless listed in <contact>: only the sole-floor pairs reach the solver
        '    <geom contype="0" conaffinity="0" rgba="0.55 0.56 0.6 1"/>',
        # no joint limits (they would add constraint rows); the servo ctrlrange bounds the targets
        f'    <joint type="hinge" armature="{s.armature:.6g}" damping="0"/>',
        f'    <position kp="{s.kp:.6g}" kv="{s.kv:.6g}" forcerange="{-s.max_torque:.6g} {s.max_torque:.6g}"/>',
        "  </default>",
        *_looks(s),
        "  <worldbody>",
        # the material only colours the plane: its contact parameters are the <pair>s' below
        '    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>',
        *(_box_geoms(boxes) if boxes else []),
        '    <light pos="0 0 3" dir="0 0 -1" directional="true"/>',
        # a second light from the front left, so that the sides of the robot are not dark (rendering only)
        '    <light pos="2 2 3" dir="-0.5 -0.5 -0.7" directional="true" diffuse="0.35 0.35 0.35" castshadow="false"/>',
        f'    <body name="pelvis" pos="0 0 {standing:.6g}">',
        '      <freejoint name="root"/>',
        f"      {_inertial(torso_mass, (torso_x, 0, torso_com), s.torso_size)}",
        f'      <geom type="box" pos="{torso_x:.6g} 0 {torso_com:.6g}" size="{_vec(x / 2 for x in s.torso_size)}" rgba="0.35 0.45 0.62 1"/>',
        f'      <geom type="box" size="{_vec((s.link_radius, hip_y + s.link_radius, s.link_radius))}"/>',
    ]
    for side, sign in zip(SIDES, (1.0, -1.0)):
        out += _leg(s, side, sign * hip_y, foot_length, foot_width)
    for side, sign in zip(SIDES, (1.0, -1.0)):
        out += _arm(s, side, sign, carried if side == PENDULUM_SIDE else None)
    out += ["    </body>", "  </worldbody>", "  <contact>"]
    grounds = ["floor"] + [f"terrain_{i}" for i in range(len(boxes or []))]
    for side in SIDES:
        for ground in grounds:
            out.append(f'    <pair geom1="{side}_foot" geom2="{ground}" condim="3" friction="{s.friction:.6g} {s.friction:.6g} 0.005 0.0001 0.0001" '
                       f'solref="{s.contact_timeconst:.6g} 1"/>')
    out += ["  </contact>", "  <actuator>"]
    for side in SIDES:
        for joint in LEG_JOINTS:
            jlo, jhi = joint_range[joint]
            out.append(f'    <position name="{side}_{joint}" joint="{side}_{joint}" ctrlrange="{jlo:.6g} {jhi:.6g}"/>')
    for side in SIDES:
        for joint in ARM_JOINTS:
            out.append(f'    <position name="{side}_{joint}" joint="{side}_{joint}" kp="{s.arm_kp:.6g}" kv="{s.arm_kv:.6g}" '
                       f'ctrlrange="-3 3" forcerange="{-s.arm_max_torque:.6g} {s.arm_max_torque:.6g}"/>')
    out += ["  </actuator>", "  <sensor>", '    <subtreecom name="com" body="pelvis"/>']
    for side in SIDES:
        # up to 4 sole corners; "found" masks empty slots, force[0] is the normal force, pos is world
        # on stairs: any geom the sole touches (the floor or a box), so the CoP is measured on every patch
        other = "" if boxes else ' geom2="floor"'
        out.append(f'    <contact name="{side}_sole_contact" geom1="{side}_foot"{other} data="found force pos" reduce="mindist" num="4"/>')
    out += ["  </sensor>", "  <custom>", f'    <numeric name="arm_posture" data="{_vec(arm_posture(name))}"/>', "  </custom>",
            "</mujoco>", ""]
    return "\n".join(out)


def asset_path(name: str) -> Path:
    """Path of the shipped MJCF file of robot ``name``."""
    spec(name)
    return ASSETS / f"{name}.xml"


def write_assets() -> list[Path]:
    """(Re)write every shipped MJCF file from :func:`mjcf`; returns the paths."""
    ASSETS.mkdir(exist_ok=True)
    paths = []
    for name in SPECS:
        path = asset_path(name)
        path.write_text(mjcf(name))
        paths.append(path)
    return paths

"""Offscreen rendering of a rollout with ``mujoco.Renderer``: a camera that follows the CoM, the planned
footsteps, the nominal and measured ZMP, the CoM and the push drawn into the scene; then a GIF (Pillow),
an MP4 (imageio) or a PNG frame strip.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, so set it before
that (the ``ismpc render`` command sets ``MUJOCO_GL=egl`` unless it is already set). Without a working
backend :func:`frames` raises :class:`RenderError` saying which one to install.

What is drawn is decided by pure functions of the recorded trajectory (:func:`camera_pose`,
:func:`follow`, :func:`footstep_plan`, :func:`markers`), which need no GL and are tested alone. The colour
key (:data:`COLOURS`) is in ``docs/mjx_models.md#render-colour-key``.

Timing: ``Record`` samples (``record_time`` t_k, the CoM, the ZMPs, the force) are taken at t_k, while
``record_qpos`` is the posture at the end of period k, t_k + period; a frame of posture k therefore shows
the markers of sample k + 1 (:func:`frame_samples`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

__all__ = ["RenderError", "VIEWS", "COLOURS", "MARKER_FIELDS", "Marker", "CameraPose", "camera_pose", "follow", "footstep_plan",
           "frame_samples", "markers", "robot_height", "frames", "write", "write_strip", "render_rollout"]

_HELP = (
    "no OpenGL backend for offscreen rendering (MUJOCO_GL={gl!r}: {err}). Install one and select it before "
    "mujoco is imported: EGL (GPU or Mesa; Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) with "
    "MUJOCO_GL=egl, or OSMesa (software; apt-get install libosmesa6) with MUJOCO_GL=osmesa"
)

# (azimuth, elevation) [deg] of MuJoCo's free camera; it looks along (cos el cos az, cos el sin az, sin el), so
# 90 stands on the robot's right (−y) with +x, the walking direction, to the right of the image
VIEWS = {"side": (90.0, -12.0), "front": (180.0, -12.0), "iso": (135.0, -22.0), "rear": (0.0, -12.0)}

# RGBA of each marker (the colour key, docs/mjx_models.md#render-colour-key)
COLOURS = {
    "footstep_left": (0.15, 0.40, 0.95, 0.9),
    "footstep_right": (0.95, 0.50, 0.10, 0.9),
    "footstep_initial": (0.55, 0.55, 0.60, 0.9),
    "zmp_box": (0.10, 0.75, 0.25, 0.25),
    "zmp_nominal": (0.10, 0.70, 0.20, 1.0),
    "zmp_measured": (0.90, 0.10, 0.10, 1.0),
    "com": (1.00, 0.80, 0.00, 1.0),
    "force": (0.85, 0.10, 0.85, 1.0),
}
FUTURE_ALPHA = 0.3  # footsteps not yet reached are drawn fainter
TRAIL = 1.0  # [s] of CoM and measured-ZMP history drawn as dots
FORCE_SCALE = 0.04  # [m/N] length of the force arrow

# mjtGeom values (stable across MuJoCo versions), so that the marker list needs no mujoco import
GEOM_SPHERE, GEOM_CYLINDER, GEOM_BOX, GEOM_ARROW = 2, 5, 6, 100
# the record arrays the markers need (``rollout.to_numpy`` names); the ZMP box and the force are drawn when present
MARKER_FIELDS = ("record_time", "record_support", "record_support_side", "record_next_footstep", "record_com",
                 "record_zmp", "record_zmp_reference")


class RenderError(RuntimeError):
    """Rendering is impossible here; the message names the backend to install."""


@dataclasses.dataclass(frozen=True)
class Marker:
    """One decor geom of ``mjv_initGeom``: type (mjtGeom), size (3,) [m], position (3,) [m], rotation (9,), RGBA."""

    type: int
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    mat: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    label: str


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """MuJoCo free-camera pose: look-at point (3,) [m], distance [m], azimuth and elevation [deg]."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


def camera_pose(center: np.ndarray, height: float, view: str = "iso", fovy: float = 45.0, fill: float = 0.75) -> CameraPose:
    """Camera looking at the robot's middle above ``center`` (2,) or (3,) [m], far enough that a robot of
    ``height`` [m] spans ``fill`` of the image height (vertical field of view ``fovy`` [deg])."""
    if view not in VIEWS:
        raise ValueError(f"view = {view!r}: valid views are {', '.join(VIEWS)}")
    if not height > 0:
        raise ValueError(f"height = {height!r}: must be > 0 m")
    if not 0 < fill <= 1:
        raise ValueError(f"fill = {fill!r}: must be in (0, 1]")
    azimuth, elevation = VIEWS[view]
    distance = height / fill / (2 * math.tan(math.radians(fovy) / 2))
    c = np.asarray(center, dtype=float)
    return CameraPose((float(c[0]), float(c[1]), 0.55 * height), float(distance), azimuth, elevation)


def follow(time: np.ndarray, path: np.ndarray, time_constant: float = 0.4) -> np.ndarray:
    """The path (T, n) low-passed (first order, ``time_constant`` [s]) so that the camera does not sway with each step."""
    time, path = np.asarray(time, dtype=float), np.asarray(path, dtype=float)
    if time.shape[0] != path.shape[0]:
        raise ValueError(f"time {time.shape} and path {path.shape} must have one row per sample")
    out = np.empty_like(path)
    if len(path) == 0:
        return out
    out[0] = path[0]
    for i in range(1, len(path)):
        a = 1.0 - math.exp(-max(time[i] - time[i - 1], 0.0) / time_constant) if time_constant > 0 else 1.0
        out[i] = out[i - 1] + a * (path[i] - out[i - 1])
    return out


def footstep_plan(record: Mapping[str, np.ndarray], tolerance: float = 5e-3) -> list[tuple[np.ndarray, int, float]]:
    """The footsteps (x, y, θ) the MPC used, with their side (+1 left, −1 right) and the first time [s] each was
    known (as support or as next footstep), in order of appearance: the initial feet (the measured soles at
    the first sample, θ = 0), then each support and each next footstep; poses within ``tolerance`` [m, rad] of
    one already listed are that one."""
    time = np.asarray(record["record_time"], dtype=float)
    support = np.asarray(record["record_support"], dtype=float)
    side = np.asarray(record["record_support_side"]).astype(int)
    nxt = np.asarray(record["record_next_footstep"], dtype=float)
    steps: list[tuple[np.ndarray, int, float]] = []

    def add(pose, s, t):
        if not any(np.all(np.abs(p - pose) <= tolerance) for p, _, _ in steps):
            steps.append((np.asarray(pose, dtype=float), s, float(t)))

    if "record_soles" in record and len(time):
        soles = np.asarray(record["record_soles"], dtype=float)[0]
        for i, s in enumerate((1, -1)):
            add(np.array([soles[i, 0], soles[i, 1], 0.0]), s, time[0])
    for k in range(len(time)):
        if side[k] == 0:
            continue  # the initial double support: its "support" is the feet's midpoint, not a footstep
        add(support[k], int(side[k]), time[k])
        add(nxt[k], -int(side[k]), time[k])  # the swing foot lands on the other side
    return steps


def frame_samples(time: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For frame times ``times`` [s]: the posture index (``record_qpos`` k holds t_k + period) and the index of
    the sample taken at that posture's time (k + 1, the last sample at the end)."""
    time = np.asarray(time, dtype=float)
    period = float(time[1] - time[0]) if len(time) > 1 else 0.0
    posture_time = time + period
    pose = np.clip(np.searchsorted(posture_time, np.asarray(times) - 1e-9), 0, len(time) - 1)
    return pose, np.minimum(pose + 1, len(time) - 1)


def _rotation_z(angle: float) -> tuple[float, ...]:
    c, s = math.cos(angle), math.sin(angle)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _rotation_to(direction: np.ndarray) -> tuple[float, ...]:
    """Rotation whose z axis is ``direction`` (3,) (MuJoCo arrows point along their z)."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return tuple(float(v) for v in np.stack([x, y, z], axis=1).reshape(-1))


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _outline(pose: np.ndarray, length: float, width: float, z: float, line: float, rgba, label: str) -> list[Marker]:
    """A footprint (x, y, θ) as four thin boxes along its edges, with a faint fill."""
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)
    rot = _rotation_z(theta)
    out = [Marker(GEOM_BOX, (length / 2, width / 2, z / 2), (x, y, z / 2), rot, rgba[:3] + (0.25 * rgba[3],), label)]
    for (dx, dy), half in (((length / 2, 0.0), (line / 2, width / 2)), ((-length / 2, 0.0), (line / 2, width / 2)),
                           ((0.0, width / 2), (length / 2, line / 2)), ((0.0, -width / 2), (length / 2, line / 2))):
        out.append(Marker(GEOM_BOX, (half[0], half[1], z), (x + c * dx - s * dy, y + s * dx + c * dy, z), rot, rgba, label))
    return out


def markers(record: Mapping[str, np.ndarray], sample: int, *, foot_length: float, foot_width: float, com: np.ndarray | None = None,
            steps: list | None = None) -> list[Marker]:
    """Decor geoms for the frame that shows sample ``sample`` of ``record`` (the ``record_*`` arrays of
    ``rollout.to_numpy``), sized by the foot: the footsteps (:func:`footstep_plan`; not yet known ones faint),
    the MPC's ZMP box, the nominal ZMP, the measured ZMP (CoP) and the CoM (``com`` (3,) if given, e.g. of the
    rendered posture; else the recorded one), their trails over the last :data:`TRAIL` s, and the disturbance
    force as an arrow into the CoM. The ZMPs are drawn on pins (half a foot width high), so that a foot over
    them does not hide them; the CoM has a plumb line to the floor."""
    time = np.asarray(record["record_time"], dtype=float)
    if not 0 <= sample < len(time):
        raise ValueError(f"sample = {sample}: the record has {len(time)} samples")
    t = time[sample]
    scale = foot_width
    lift = 0.015 * scale  # above the floor, so that the floor does not hide the flat markers
    pin = 0.5 * scale  # height of the ZMP markers and trails
    dot = 0.16 * scale
    out: list[Marker] = []
    for pose, side, known in (footstep_plan(record) if steps is None else steps):
        name = {1: "footstep_left", -1: "footstep_right"}.get(side, "footstep_initial")
        rgba = COLOURS[name] if known <= t else COLOURS[name][:3] + (FUTURE_ALPHA,)
        out += _outline(pose, foot_length, foot_width, lift, 0.06 * scale, rgba, name)
    if "record_box_center" in record:
        c, half = np.asarray(record["record_box_center"])[sample], np.asarray(record["record_box_half"])[sample]
        out.append(Marker(GEOM_BOX, (float(half[0]), float(half[1]), lift), (float(c[0]), float(c[1]), 2 * lift),
                          _rotation_z(float(np.asarray(record["record_box_angle"])[sample])), COLOURS["zmp_box"], "zmp_box"))
    valid = np.asarray(record["record_valid"], bool) if "record_valid" in record else np.ones(len(time), bool)
    recent = np.flatnonzero((time <= t) & (time > t - TRAIL) & valid)[::3]
    com_path = np.asarray(record["record_com"], dtype=float)
    zmp_path = np.asarray(record["record_zmp"], dtype=float)
    for k in recent:
        out.append(Marker(GEOM_SPHERE, (0.3 * dot,) * 3, (float(com_path[k, 0]), float(com_path[k, 1]), pin), _IDENTITY,
                          COLOURS["com"][:3] + (0.6,), "com_trail"))
        out.append(Marker(GEOM_SPHERE, (0.3 * dot,) * 3, (float(zmp_path[k, 0]), float(zmp_path[k, 1]), pin), _IDENTITY,
                          COLOURS["zmp_measured"][:3] + (0.6,), "zmp_trail"))

    def on_pin(xy, rgba, label, radius):
        x, y = float(xy[0]), float(xy[1])
        return [Marker(GEOM_CYLINDER, (0.1 * dot, pin / 2, 0.0), (x, y, pin / 2), _IDENTITY, rgba, label + "_pin"),
                Marker(GEOM_SPHERE, (radius,) * 3, (x, y, pin), _IDENTITY, rgba, label)]

    out += on_pin(np.asarray(record["record_zmp_reference"], dtype=float)[sample], COLOURS["zmp_nominal"], "zmp_nominal", dot)
    if valid[sample]:
        out += on_pin(zmp_path[sample], COLOURS["zmp_measured"], "zmp_measured", 0.8 * dot)
    c = np.asarray(com if com is not None else com_path[sample], dtype=float)
    out.append(Marker(GEOM_SPHERE, (dot,) * 3, tuple(float(v) for v in c), _IDENTITY, COLOURS["com"], "com"))
    out.append(Marker(GEOM_CYLINDER, (0.1 * dot, float(c[2]) / 2, 0.0), (float(c[0]), float(c[1]), float(c[2]) / 2), _IDENTITY,
                      COLOURS["com"], "com_plumb"))
    out.append(Marker(GEOM_CYLINDER, (dot, lift, 0.0), (float(c[0]), float(c[1]), 3 * lift), _IDENTITY, COLOURS["com"], "com_ground"))
    if "record_force" in record:
        f = np.asarray(record["record_force"], dtype=float)[sample]
        magnitude = float(np.linalg.norm(f))
        if magnitude > 1e-6:
            length = FORCE_SCALE * magnitude * scale / 0.088  # [m], FORCE_SCALE per N at the NAO's foot width
            tip = c - scale * f / magnitude  # outside the trunk (about its half width), pointing at the CoM
            start = tip - length * f / magnitude
            out.append(Marker(GEOM_ARROW, (0.6 * dot, 0.6 * dot, length), tuple(float(v) for v in start), _rotation_to(f),
                              COLOURS["force"], "force"))
    return out


def _mujoco():
    """``import mujoco``; with MUJOCO_GL naming a backend whose libraries are missing, the import itself fails."""
    try:
        import mujoco
    except (ImportError, OSError, AttributeError) as exc:
        raise RenderError(_HELP.format(gl=os.environ.get("MUJOCO_GL", ""), err=f"{type(exc).__name__}: {exc}")) from exc
    return mujoco


def _renderer(mj_model, height: int, width: int):
    mujoco = _mujoco()

    try:
        return mujoco.Renderer(mj_model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - any backend failure gets the same advice
        raise RenderError(_HELP.format(gl=os.environ.get("MUJOCO_GL", ""), err=f"{type(exc).__name__}: {exc}")) from exc


def robot_height(mj_model, data) -> float:
    """Height [m] of the robot's highest point above the floor in the posture of ``data`` (after mj_forward)."""
    robot = np.asarray(mj_model.geom_bodyid) > 0  # the world's geoms (the floor) excluded
    aabb = np.asarray(mj_model.geom_aabb)[robot]  # (n, 6): centre and half sizes in the geom frame
    rows = np.asarray(data.geom_xmat).reshape(-1, 3, 3)[robot, 2, :]  # world z row of each geom's rotation
    top = np.asarray(data.geom_xpos)[robot, 2] + np.einsum("ij,ij->i", rows, aabb[:, :3]) + np.einsum(
        "ij,ij->i", np.abs(rows), aabb[:, 3:])
    return float(np.max(top))


def _add(mujoco, scene, marker: Marker) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], marker.type, np.asarray(marker.size, float), np.asarray(marker.pos, float),
                        np.asarray(marker.mat, float), np.asarray(marker.rgba, np.float32))
    scene.ngeom += 1


def frames(mj_model, qpos: np.ndarray, *, height: int = 360, width: int = 480, view: str = "iso",
           record: Mapping[str, np.ndarray] | None = None, samples: np.ndarray | None = None,
           foot_size: tuple[float, float] | None = None, fill: float = 0.75) -> Iterable[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the postures ``qpos`` (T, nq), the camera following the CoM.

    With ``record`` (the ``record_*`` arrays) and ``samples`` (T,) (the record index each frame shows), the
    markers of :func:`markers` are drawn; ``foot_size`` (length, width) [m] sizes the footsteps.
    """
    mujoco = _mujoco()

    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != mj_model.nq:
        raise ValueError(f"qpos must have shape (T, {mj_model.nq}), got {qpos.shape}")
    if record is not None and (samples is None or len(samples) != len(qpos)):
        raise ValueError("markers need samples: one record index per frame")
    data = mujoco.MjData(mj_model)
    coms = []
    for q in qpos:  # the CoM of every posture first: the camera path is low-passed over all of them
        data.qpos[:] = q
        mujoco.mj_forward(mj_model, data)
        coms.append(data.subtree_com[1].copy())
    size = robot_height(mj_model, data)
    steps_of = None
    if record is not None:
        steps_of = footstep_plan(record)
        t = np.asarray(record["record_time"], dtype=float)[np.asarray(samples)]
    else:
        t = np.arange(len(qpos), dtype=float)
    centers = follow(t, np.asarray(coms)[:, :2])
    if foot_size is None:
        foot_size = (0.16, 0.08)
    renderer = _renderer(mj_model, height, width)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    fovy = float(mj_model.vis.global_.fovy)
    try:
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(mj_model, data)
            pose = camera_pose(centers[i], size, view, fovy, fill)
            camera.lookat[:] = pose.lookat
            camera.distance, camera.azimuth, camera.elevation = pose.distance, pose.azimuth, pose.elevation
            renderer.update_scene(data, camera=camera)
            if record is not None:
                for m in markers(record, int(samples[i]), foot_length=foot_size[0], foot_width=foot_size[1], com=coms[i],
                                 steps=steps_of):
                    _add(mujoco, renderer.scene, m)
            yield renderer.render().copy()
    finally:
        renderer.close()


def write(path: str | Path, images: Iterable[np.ndarray], fps: float) -> Path:
    """Write frames to ``path``: ``.gif`` with Pillow, ``.mp4`` with imageio (``pip install imageio[ffmpeg]``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    images = list(images)
    if not images:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        pictures = [Image.fromarray(im) for im in images]
        pictures[0].save(path, save_all=True, append_images=pictures[1:], duration=int(round(1000 / fps)), loop=0,
                         optimize=True)
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as exc:
            raise RenderError("writing .mp4 needs imageio with ffmpeg (pip install 'imageio[ffmpeg]'); "
                              "or write a .gif") from exc
        imageio.mimwrite(path, images, fps=fps)
    else:
        raise ValueError(f"unknown video format {suffix!r}; use .gif or .mp4")
    return path


def write_strip(path: str | Path, images: Iterable[np.ndarray], labels: Iterable[str] = (), columns: int | None = None) -> Path:
    """Frames side by side (``columns`` per row, default all in one row) as one PNG, each optionally captioned."""
    from PIL import Image, ImageDraw

    images, labels = list(images), list(labels)
    if not images:
        raise ValueError("no frames to write")
    h, w = images[0].shape[:2]
    columns = columns or len(images)
    rows = math.ceil(len(images) / columns)
    sheet = Image.new("RGB", (columns * w, rows * h), "white")
    draw = ImageDraw.Draw(sheet)
    for i, im in enumerate(images):
        x, y = (i % columns) * w, (i // columns) * h
        sheet.paste(Image.fromarray(im), (x, y))
        if i < len(labels):
            draw.text((x + 6, y + 4), labels[i], fill=(0, 0, 0))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path, optimize=True)
    return path


def render_rollout(name: str, time: np.ndarray, qpos: np.ndarray, path: str | Path, *, fps: float = 30.0,
                   height: int = 360, width: int = 480, view: str = "iso", record: Mapping[str, np.ndarray] | None = None,
                   strip: int = 0, start: float | None = None, end: float | None = None, mj_model=None) -> Path:
    """Render robot ``name``'s recorded postures (``record.time`` (K,), ``record.qpos`` (K, nq)) at ``fps``.

    With ``record`` (the ``record_*`` arrays of ``rollout.to_numpy``, or a loaded ``trajectory.npz``) the
    markers are drawn. ``strip`` > 0 writes a PNG of that many frames evenly spaced in time instead of a video.
    ``start`` and ``end`` [s] limit the frames to that window (the markers still use the whole record).
    ``mj_model``: the world the postures were recorded in (``rollout.scene_mj_model``: stairs, a carried pendulum);
    None: the shipped robot ``name`` on the flat floor.
    """
    _mujoco()
    from ismpc_jax.config import preset
    from ismpc_jax.sim import model

    time, qpos = np.asarray(time), np.asarray(qpos)
    if time.shape[0] != qpos.shape[0] or time.shape[0] == 0:
        raise ValueError(f"time {time.shape} and qpos {qpos.shape} must have one row per sample")
    if view not in VIEWS:
        raise ValueError(f"view = {view!r}: valid views are {', '.join(VIEWS)}")
    period = float(time[1] - time[0]) if len(time) > 1 else 0.0
    first = time[0] + period if start is None else max(float(start), time[0] + period)
    last = time[-1] + period if end is None else min(float(end), time[-1] + period)
    if last < first:
        raise ValueError(f"start = {start!r}, end = {end!r}: no frame in the recorded {time[0] + period:.3g} … {time[-1] + period:.3g} s")
    times = np.linspace(first, last, strip) if strip > 0 else np.arange(first, last + 1e-9, 1.0 / fps)
    picks, samples = frame_samples(time, times)
    if record is not None and not all(k in record for k in MARKER_FIELDS):
        missing = [k for k in MARKER_FIELDS if k not in record]
        raise ValueError(f"the trajectory lacks {', '.join(missing)} (written by an older `ismpc simulate`?)")
    robot = preset(name).robot
    if mj_model is None:
        mj_model = model.load_mj_model(name)
    images = frames(mj_model, qpos[picks], height=height, width=width, view=view, record=record,
                    samples=samples if record is not None else None,
                    foot_size=(float(robot.foot_length), float(robot.foot_width)))
    if strip > 0:
        labels = [f"t = {time[s]:.2f} s" for s in samples]
        return write_strip(path, images, labels, columns=min(strip, 3) if strip > 3 else strip)
    return write(path, images, fps)

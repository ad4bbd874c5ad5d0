"""Offscreen rendering of a rollout with ``mujoco.Renderer``: frames, then a GIF (Pillow) or an MP4 (imageio).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, so set it before
that (the ``ismpc render`` command sets ``MUJOCO_GL=egl`` unless it is already set). Without a working
backend :func:`frames` raises :class:`RenderError` saying which one to install.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

import numpy as np

__all__ = ["RenderError", "frames", "write", "render_rollout"]

_HELP = (
    "no OpenGL backend for offscreen rendering (MUJOCO_GL={gl!r}: {err}). Install one and select it before "
    "mujoco is imported: EGL (GPU or Mesa; Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) with "
    "MUJOCO_GL=egl, or OSMesa (software; apt-get install libosmesa6) with MUJOCO_GL=osmesa"
)


class RenderError(RuntimeError):
    """Rendering is impossible here; the message names the backend to install."""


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


def frames(mj_model, qpos: np.ndarray, *, height: int = 360, width: int = 480, distance: float | None = None,
           azimuth: float = 150.0, elevation: float = -15.0) -> Iterable[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the postures ``qpos`` (T, nq), a camera tracking the pelvis."""
    mujoco = _mujoco()

    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != mj_model.nq:
        raise ValueError(f"qpos must have shape (T, {mj_model.nq}), got {qpos.shape}")
    renderer = _renderer(mj_model, height, width)
    data = mujoco.MjData(mj_model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    camera.distance = distance if distance is not None else 4.0 * float(mj_model.stat.extent)
    camera.azimuth, camera.elevation = azimuth, elevation
    try:
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(mj_model, data)
            renderer.update_scene(data, camera=camera)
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
        pictures[0].save(path, save_all=True, append_images=pictures[1:], duration=int(round(1000 / fps)), loop=0)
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


def render_rollout(name: str, time: np.ndarray, qpos: np.ndarray, path: str | Path, *, fps: float = 30.0,
                   height: int = 360, width: int = 480) -> Path:
    """Render robot ``name``'s recorded postures (``record.time`` (K,), ``record.qpos`` (K, nq)) at ``fps``."""
    _mujoco()
    from ismpc_jax.sim import model

    time, qpos = np.asarray(time), np.asarray(qpos)
    if time.shape[0] != qpos.shape[0] or time.shape[0] == 0:
        raise ValueError(f"time {time.shape} and qpos {qpos.shape} must have one row per sample")
    picks = np.searchsorted(time, np.arange(time[0], time[-1] + 1e-9, 1.0 / fps))
    picks = np.clip(picks, 0, time.shape[0] - 1)
    mj_model = model.load_mj_model(name)
    return write(path, frames(mj_model, qpos[picks], height=height, width=width), fps)

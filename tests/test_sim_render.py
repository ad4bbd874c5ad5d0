"""`ismpc render` (run as a subprocess, so that MUJOCO_GL is read by a fresh mujoco import), the CLI's parsing,
and what a render draws (camera, footsteps, markers: pure functions, no GL), and the floor's looks."""

import argparse
import math
import os
import re
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from sim_helpers import standing_posture

from ismpc_jax.sim import cli, mjcf, model, render


def _record(k: int = 6) -> dict:
    """A synthetic ``record_*`` dict of k samples every 0.1 s: the initial double support (side 0), then a
    right support with the left foot's next footstep ahead; a 3 N push along +y from sample 3."""
    t = 0.1 * np.arange(k)
    side = np.where(np.arange(k) < 2, 0, -1)
    support = np.where(side[:, None] == 0, [0.0, 0.0, 0.0], [0.0, -0.05, 0.0])
    nxt = np.where(side[:, None] == 0, [0.0, -0.05, 0.0], [0.05, 0.05, 0.0])
    force = np.where(np.arange(k)[:, None] >= 3, [0.0, 3.0, 0.0], 0.0)
    return dict(record_time=t, record_support=support, record_support_side=side, record_next_footstep=nxt,
                record_soles=np.tile([[0.0, 0.05, 0.0], [0.0, -0.05, 0.0]], (k, 1, 1)),
                record_com=np.tile([0.0, 0.01, 0.26], (k, 1)), record_zmp=np.tile([0.0, -0.04, 0.0], (k, 1)),
                record_zmp_reference=np.tile([0.0, -0.05], (k, 1)), record_box_center=np.tile([0.0, -0.05], (k, 1)),
                record_box_half=np.tile([0.015, 0.015], (k, 1)), record_box_angle=np.zeros(k),
                record_force=force, record_valid=np.arange(k) < k - 1)


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    """A 3-sample standing 'trajectory' of NAO, as `ismpc simulate` writes it."""
    geometry = model.leg_geometry(model.load_mj_model("nao"))
    qpos = np.asarray(standing_posture(geometry, "nao", com_height=0.26).qpos)
    path = tmp_path_factory.mktemp("render") / "trajectory.npz"
    frames = np.stack([qpos] * 3)
    frames[:, 7] += [0.0, 0.3, 0.6]  # the left hip yaws: three different pictures
    np.savez(path, record_time=np.array([0.0, 0.05, 0.1]), record_qpos=frames)
    marked = path.with_name("marked.npz")  # the same postures with what the markers need
    np.savez(marked, record_qpos=frames, **{k: v[:3] for k, v in _record(3).items()})
    return path


def _render(trajectory, out, gl, *extra, size=("64", "48")):
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    if gl is not None:
        env["MUJOCO_GL"] = gl
    code = "import sys; from ismpc_jax import cli; sys.exit(cli.main(sys.argv[1:]))"  # the main `ismpc` CLI
    return subprocess.run([sys.executable, "-c", code, "render", "--trajectory", str(trajectory), "--robot", "nao",
                           "--out", str(out), "--fps", "20", "--width", size[0], "--height", size[1], *extra],
                          env=env, capture_output=True, text=True, timeout=180)


def _egl_works() -> bool:
    probe = "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); mujoco.Renderer(m, 8, 8)"
    return subprocess.run([sys.executable, "-c", probe], env={**os.environ, "MUJOCO_GL": "egl"},
                          capture_output=True, timeout=60).returncode == 0


def test_render_writes_a_gif(trajectory, tmp_path):
    if not _egl_works():
        pytest.skip("no EGL here")
    result = _render(trajectory, tmp_path / "walk.gif", "egl")
    assert result.returncode == 0, result.stderr
    from PIL import Image

    with Image.open(tmp_path / "walk.gif") as gif:
        assert gif.size == (64, 48) and gif.n_frames == 3
    assert "no markers drawn" in result.stderr  # the bare posture file has no footsteps or ZMPs


def test_render_strip_draws_the_markers(trajectory, tmp_path):
    # a frame strip with the markers: the CoM's yellow (nothing else in the scene is yellow) shows up
    if not _egl_works():
        pytest.skip("no EGL here")
    result = _render(trajectory.with_name("marked.npz"), tmp_path / "strip.png", "egl", "--strip", "2", "--view", "front",
                     size=("160", "120"))
    assert result.returncode == 0, result.stderr
    from PIL import Image

    with Image.open(tmp_path / "strip.png") as png:
        assert png.size == (320, 120)
        rgb = np.asarray(png.convert("RGB")).astype(int)
    yellow = (rgb[..., 0] > 200) & (rgb[..., 1] > 150) & (rgb[..., 2] < 90)
    assert yellow.sum() > 5  # the CoM sphere at the pelvis, seen from the front (none without markers)


def test_render_without_a_gl_backend_says_what_to_install(trajectory, tmp_path):
    # "osmesa" without libOSMesa (as here), or a broken backend: one clear line, exit status 6 (ExitCode.ENVIRONMENT)
    try:
        import ctypes.util

        if ctypes.util.find_library("OSMesa"):
            pytest.skip("OSMesa is installed here")
    except Exception:  # noqa: BLE001
        pass
    result = _render(trajectory, tmp_path / "walk.gif", "osmesa")
    assert result.returncode == 6, result.stderr
    assert "EGL" in result.stderr and "OSMesa" in result.stderr and "MUJOCO_GL" in result.stderr
    assert not (tmp_path / "walk.gif").exists()


def test_cli_parsers_and_overrides():
    parser = argparse.ArgumentParser()
    cli.add_parsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["simulate", "--config", "c.toml", "--out", "o", "--set", "mjx.push_force=30",
                              "--set", 'mjx.feedback="com"', "--set", "mjx.force_constant=[1.0, 2.0]"])
    assert args.func is cli.simulate
    assert cli.parse_changes(args.set) == {"mjx.push_force": 30, "mjx.feedback": "com", "mjx.force_constant": [1.0, 2.0]}
    assert cli.parse_changes(["mjx.slope_mode=floor"]) == {"mjx.slope_mode": "floor"}
    with pytest.raises(ValueError, match="section.key=value"):
        cli.parse_changes(["push_force=3"])
    args = parser.parse_args(["render", "--out", "x.gif", "--trajectory", "t.npz"])
    assert args.func is cli.render and args.fps == 30.0 and args.view == "iso" and args.strip == 0 and not args.no_markers
    args = parser.parse_args(["render", "--out", "x.gif", "--trajectory", "t.npz", "--strip", "6"])
    with pytest.raises(cli.UsageError, match="--strip 6.*png"):
        cli.render(args)
    args = parser.parse_args(["render", "--out", "x.png", "--trajectory", "t.npz", "--fps", "0"])
    with pytest.raises(cli.UsageError, match="--out x.png"):
        cli.render(args)
    args = parser.parse_args(["render", "--out", "x.gif", "--trajectory", "t.npz", "--fps", "0"])
    with pytest.raises(cli.UsageError, match="--fps 0"):
        cli.render(args)


# --------------------------------------------------------------------------------------
# what is drawn, without GL
# --------------------------------------------------------------------------------------
def test_camera_pose_frames_the_robot():
    for view, (azimuth, elevation) in render.VIEWS.items():
        pose = render.camera_pose(np.array([1.0, 2.0]), 0.6, view, fovy=45.0, fill=0.75)
        # the robot's height spans `fill` of the vertical field of view at the look-at distance
        assert 0.6 / (2 * pose.distance * math.tan(math.radians(22.5))) == pytest.approx(0.75)
        assert pose.lookat[:2] == (1.0, 2.0) and 0 < pose.lookat[2] < 0.6
        assert (pose.azimuth, pose.elevation) == (azimuth, elevation) and elevation < 0  # from above
    # MuJoCo's free camera sits at lookat - distance (cos el cos az, cos el sin az, sin el)
    def position(view):
        p = render.camera_pose(np.zeros(2), 0.6, view)
        a, e = math.radians(p.azimuth), math.radians(p.elevation)
        return np.asarray(p.lookat) - p.distance * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    assert position("side")[1] < -0.5 and abs(position("side")[0]) < 1e-9  # on the robot's right
    assert position("front")[0] > 0.5 and position("rear")[0] < -0.5
    assert position("iso")[0] > 0.3 and position("iso")[1] < -0.3 and position("iso")[2] > 0.3
    with pytest.raises(ValueError, match="view = 'top'.*iso"):
        render.camera_pose(np.zeros(2), 0.6, "top")
    with pytest.raises(ValueError, match="height"):
        render.camera_pose(np.zeros(2), 0.0)


def test_follow_low_passes_the_path():
    t = np.linspace(0.0, 2.0, 201)
    path = np.where(t[:, None] >= 0.5, [1.0, -2.0], 0.0)  # a step at 0.5 s
    out = render.follow(t, path, time_constant=0.4)
    assert np.all(out[t < 0.5] == 0.0)
    i = np.searchsorted(t, 0.9)  # one time constant after the step: 1 − 1/e of the way
    assert out[i] == pytest.approx((1 - math.exp(-1)) * np.array([1.0, -2.0]), rel=2e-2)
    assert np.allclose(render.follow(t, path, 0.0), path)


def test_footstep_plan_and_frame_samples():
    steps = render.footstep_plan(_record())
    poses = [tuple(np.round(p, 6)) for p, _, _ in steps]
    # the initial feet (measured soles), then the right support and the left next footstep; the initial
    # double support's midpoint is no footstep, and the right foot listed twice is one footstep
    assert poses == [(0.0, 0.05, 0.0), (0.0, -0.05, 0.0), (0.05, 0.05, 0.0)]
    assert [s for _, s, _ in steps] == [1, -1, 1] and [t for _, _, t in steps] == pytest.approx([0.0, 0.0, 0.2])
    # posture k is at t_k + period and shows sample k + 1
    pose, sample = render.frame_samples(np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.1, 0.2, 0.25, 0.4]))
    assert pose.tolist() == [0, 1, 2, 3] and sample.tolist() == [1, 2, 3, 3]


def test_markers_follow_the_record():
    rec = _record()
    geometry = dict(foot_length=0.16, foot_width=0.088)
    early = render.markers(rec, 1, **geometry)
    late = render.markers(rec, 4, **geometry)
    labels = {m.label for m in late}
    assert {"footstep_left", "footstep_right", "zmp_box", "zmp_nominal", "zmp_measured", "com", "com_ground",
            "force"} <= labels
    assert "force" not in {m.label for m in early}  # the push starts at sample 3
    # the left next footstep is known from t = 0.2 s: faint before, full colour after
    def faint(ms):  # the edges of footsteps not yet known (four per footstep)
        return [m for m in ms if m.label.startswith("footstep") and m.rgba[3] == render.FUTURE_ALPHA]
    assert len(faint(early)) == 4 and {m.label for m in faint(early)} == {"footstep_left"}
    assert np.mean([m.pos[0] for m in faint(early)]) == pytest.approx(0.05) and not faint(late)
    zmp = next(m for m in late if m.label == "zmp_measured")
    assert zmp.pos[:2] == pytest.approx((0.0, -0.04)) and zmp.rgba == render.COLOURS["zmp_measured"]
    com = next(m for m in render.markers(rec, 4, com=np.array([0.1, 0.2, 0.3]), **geometry) if m.label == "com")
    assert com.pos == pytest.approx((0.1, 0.2, 0.3))  # the rendered posture's CoM when given
    arrow = next(m for m in late if m.label == "force")
    assert np.asarray(arrow.mat).reshape(3, 3)[:, 2] == pytest.approx([0.0, 1.0, 0.0])  # along the force, +y
    # after a fall (valid false) no measured ZMP is drawn; the nominal one is
    last = {m.label for m in render.markers(rec, 5, **geometry)}
    assert "zmp_measured" not in last and "zmp_nominal" in last
    with pytest.raises(ValueError, match="sample = 6"):
        render.markers(rec, 6, **geometry)


@pytest.mark.parametrize("name", ["nao", "hrp4"])
def test_floor_grid_changes_no_physics(name):
    text = mjcf.mjcf(name)
    looks = mujoco.MjModel.from_xml_string(text)
    floor = mujoco.mj_name2id(looks, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    material = looks.geom_matid[floor]
    assert material >= 0 and looks.mat_texid[material].max() >= 0  # the checker texture
    assert looks.mat_texrepeat[material] == pytest.approx(1 / (2 * mjcf.spec(name).floor_grid))
    # the same model without the rendering-only parts: every physics field is equal
    bare = re.sub(r"<visual>.*?</visual>|<asset>.*?</asset>", "", text, flags=re.S)
    bare = re.sub(r' material="grid"| rgba="[^"]*"', "", bare)
    bare = re.sub(r"<light [^>]*castshadow[^>]*/>", "", bare)
    plain = mujoco.MjModel.from_xml_string(bare)
    fields = ["body_mass", "body_inertia", "body_ipos", "geom_size", "geom_pos", "geom_friction", "geom_solref",
              "geom_solimp", "geom_contype", "geom_conaffinity", "geom_condim", "geom_margin", "pair_solref",
              "pair_solimp", "pair_friction", "pair_margin", "actuator_gainprm", "actuator_biasprm",
              "actuator_forcerange", "dof_armature", "dof_damping", "jnt_axis", "qpos0"]
    for f in fields:
        assert np.array_equal(getattr(looks, f), getattr(plain, f)), f
    assert looks.opt.timestep == plain.opt.timestep and looks.nv == plain.nv


def test_ismpc_simulate_writes_trajectories_and_plots(tmp_path, capsys):
    # through the main `ismpc` CLI, in process (float64 from conftest): the 3 s NAO walk of tests/mjx_walks.py with
    # its static options set here, the same program as its SINGLE's, so that on the worker of its group (conftest
    # SHARED_GROUPS) the executable comes from the session's compilation cache instead of a second MJX compile
    from ismpc_jax import cli as main_cli

    out = tmp_path / "run"
    assert main_cli.main(["simulate", "--config", "configs/mjx_nao_walk.toml", "--out", str(out), "--set",
                          'mjx.feedback="com"', "--set", "mjx.feedback_gain=0.0", "--dtype", "float64"]) == 0
    for name in ("config.toml", "trajectory.npz", "summary.json", "top_view.png", "time_series.png"):
        assert (out / name).stat().st_size > 0, name
    data = np.load(out / "trajectory.npz")
    assert data["record_qpos"].shape == (300, 25) and not bool(data["fallen"])
    assert "zmp_inside_fraction" in capsys.readouterr().out
    # a bad override is one line and exit status 2
    assert main_cli.main(["simulate", "--config", "configs/mjx_nao_walk.toml", "--out", str(out), "--set",
                          "mjx.timestep=0.003"]) == 2
    assert "mjx.timestep" in capsys.readouterr().err

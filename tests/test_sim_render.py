"""`ismpc render` (run as a subprocess, so that MUJOCO_GL is read by a fresh mujoco import) and the CLI's parsing."""

import argparse
import os
import subprocess
import sys

import numpy as np
import pytest
from sim_helpers import standing_posture

from ismpc_jax.sim import cli, model


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    """A 3-sample standing 'trajectory' of NAO, as `ismpc simulate` writes it."""
    geometry = model.leg_geometry(model.load_mj_model("nao"))
    qpos = np.asarray(standing_posture(geometry, "nao", com_height=0.26).qpos)
    path = tmp_path_factory.mktemp("render") / "trajectory.npz"
    frames = np.stack([qpos] * 3)
    frames[:, 7] += [0.0, 0.3, 0.6]  # the left hip yaws: three different pictures
    np.savez(path, record_time=np.array([0.0, 0.05, 0.1]), record_qpos=frames)
    return path


def _render(trajectory, out, gl):
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    if gl is not None:
        env["MUJOCO_GL"] = gl
    code = "import sys; from ismpc_jax import cli; sys.exit(cli.main(sys.argv[1:]))"  # the main `ismpc` CLI
    return subprocess.run([sys.executable, "-c", code, "render", "--trajectory", str(trajectory), "--robot", "nao",
                           "--out", str(out), "--fps", "20", "--width", "64", "--height", "48"],
                          env=env, capture_output=True, text=True, timeout=120)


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
    assert args.func is cli.render and args.fps == 30.0


def test_ismpc_simulate_writes_trajectories_and_plots(tmp_path, capsys):
    # through the main `ismpc` CLI: 0.1 s of the NAO walk, in process (float64 from conftest)
    from ismpc_jax import cli as main_cli

    out = tmp_path / "run"
    assert main_cli.main(["simulate", "--config", "configs/mjx_nao_walk.toml", "--out", str(out), "--duration", "0.1",
                          "--dtype", "float64"]) == 0
    for name in ("config.toml", "trajectory.npz", "summary.json", "top_view.png", "time_series.png"):
        assert (out / name).stat().st_size > 0, name
    data = np.load(out / "trajectory.npz")
    assert data["record_qpos"].shape == (10, 25) and not bool(data["fallen"])
    assert "zmp_inside_fraction" in capsys.readouterr().out
    # a bad override is one line and exit status 2
    assert main_cli.main(["simulate", "--config", "configs/mjx_nao_walk.toml", "--out", str(out), "--set",
                          "mjx.timestep=0.003"]) == 2
    assert "mjx.timestep" in capsys.readouterr().err

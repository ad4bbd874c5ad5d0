"""`ismpc render` draws the world a rollout ran in: a carried pendulum (Fig. 7.8) and stairs (Ch. 8) are in the
MuJoCo model it renders (rollout.scene_mj_model), found from the config.toml beside a trajectory. No GL needed:
the renderer itself is replaced, or the check fails before it is made."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from ismpc_jax.sim import cli, mjcf, model, options, render, rollout
from ismpc_jax.terrain_walk import world_from_config

WALK = "configs/mjx_nao_walk.toml"


def _pendulum_walk():
    cfg, opts = options.load(WALK)
    return options.override(cfg, opts, {"mjx.pendulum_mass": 0.2, "mjx.pendulum_length": 0.12})


def test_the_scene_model_carries_the_pendulum_and_the_stairs():
    shipped = model.load_mj_model("nao")
    cfg, opts = _pendulum_walk()
    carrying = rollout.scene_mj_model(cfg, opts)
    assert carrying.nq == shipped.nq + len(mjcf.PENDULUM_JOINTS) and model.carries_pendulum(carrying)
    plain = rollout.scene_mj_model(*options.load(WALK))
    assert plain.nq == shipped.nq and plain.ngeom == shipped.ngeom and not model.carries_pendulum(plain)
    stairs_cfg, stairs_opts = options.load("configs/mjx_hrp4_stairs.toml")
    stairs = rollout.scene_mj_model(stairs_cfg, stairs_opts)
    boxes = np.asarray(world_from_config(stairs_cfg).boxes)
    assert stairs.ngeom == model.load_mj_model("hrp4").ngeom + len(boxes.reshape(-1, 5))


def test_a_carrying_runs_postures_are_refused_by_the_shipped_model():
    cfg, opts = _pendulum_walk()
    carrying = rollout.scene_mj_model(cfg, opts)
    qpos = np.tile(carrying.qpos0, (2, 1))
    with pytest.raises(ValueError, match=f"qpos must have shape \\(T, {model.load_mj_model('nao').nq}\\)"):
        list(render.frames(model.load_mj_model("nao"), qpos))


def test_render_of_a_saved_trajectory_uses_the_world_of_its_config(tmp_path, monkeypatch):
    cfg, opts = _pendulum_walk()
    (tmp_path / "config.toml").write_text(options.to_toml(cfg, opts))
    carrying = rollout.scene_mj_model(cfg, opts)
    np.savez(tmp_path / "trajectory.npz", record_time=np.array([0.0, 0.01]), record_qpos=np.tile(carrying.qpos0, (2, 1)))
    seen = {}

    def fake(name, t, qpos, out, **kw):
        seen.update(name=name, nq=qpos.shape[1], model_nq=kw["mj_model"].nq, pendulum=model.carries_pendulum(kw["mj_model"]))
        return out

    monkeypatch.setattr(render, "render_rollout", fake)
    args = argparse.Namespace(out=str(tmp_path / "walk.gif"), strip=0, fps=30.0, width=64, height=48, view="iso",
                              no_markers=True, trajectory=str(tmp_path / "trajectory.npz"), robot=None, config=None)
    assert cli.render(args) == 0
    assert seen == dict(name="nao", nq=carrying.nq, model_nq=carrying.nq, pendulum=True)

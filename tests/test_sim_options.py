"""The [mjx] table: loading beside a core config, validation messages, round trips, overrides, stacking."""

from pathlib import Path

import numpy as np
import pytest

from ismpc_jax import config
from ismpc_jax.config import ConfigError
from ismpc_jax.sim import options

CONFIGS = sorted(Path("configs").glob("mjx_*.toml"))


def test_there_are_shipped_mjx_configs():
    assert {p.name for p in CONFIGS} >= {"mjx_hrp4_walk.toml", "mjx_nao_walk.toml"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_shipped_mjx_config_loads_and_validates(path):
    cfg, opts = options.load(path)
    assert isinstance(cfg, config.Config) and isinstance(opts, options.Mjx)
    assert options.substeps(cfg, opts) * opts.timestep == pytest.approx(cfg.mpc.period)
    # and the resolved text rebuilds both
    again_cfg, again_opts = options.loads(options.to_toml(cfg, opts))
    assert config.to_dict(again_cfg) == config.to_dict(cfg)
    assert options.to_dict(again_opts) == options.to_dict(opts)


def test_default_walk_uses_the_simulation_values():
    cfg, opts = options.load("configs/mjx_hrp4_walk.toml")
    assert cfg.robot.name == "hrp4" and float(cfg.robot.zmp_box_x) == 0.04 and float(cfg.robot.zmp_box_y) == 0.04
    np.testing.assert_allclose(cfg.reference.vx, [0.2])
    assert cfg.simulation.duration == 10.0
    cfg, _ = options.load("configs/mjx_nao_walk.toml")
    assert float(cfg.robot.com_height) == 0.26


def test_the_mjx_table_is_parsed_here_and_the_rest_by_config(tmp_path):
    text = 'extends = "nao"\n[robot]\ncom_height = 0.26\n[mjx]\npush_force = 12.5\nfeedback = "com"\nforce_constant = [1.0, 2.0]\n'
    cfg, opts = options.loads(text)
    assert float(cfg.robot.com_height) == 0.26 and opts.push_force == 12.5 and opts.feedback == "com"
    np.testing.assert_array_equal(opts.force_constant, [1.0, 2.0])
    # a child file extends a parent that has its own [mjx]; the child's keys win
    (tmp_path / "parent.toml").write_text(text)
    (tmp_path / "child.toml").write_text('extends = "parent.toml"\n[mjx]\npush_force = 3.0\n[gait]\nstep_height = 0.03\n')
    cfg, opts = options.load(tmp_path / "child.toml")
    assert opts.push_force == 3.0 and opts.feedback == "com" and float(cfg.gait.step_height) == 0.03
    assert float(cfg.robot.com_height) == 0.26


@pytest.mark.parametrize("table, match", [
    ("pushforce = 1.0", "did you mean 'push_force'"),
    ('feedback = "zmp"', "must be one of 'none', 'com', 'com_zmp'"),
    ("timestep = 0.0015", "must divide the MPC period 0.01"),
    ("timestep = 0.005", "must be <= 0.0025"),
    ("fall_height = 1.5", r"mjx.fall_height = 1.5: must be in \(0, 1\)"),
    ("slope = 1.0", "mjx.slope"),
    ("feedback_gain = 2.0", r"must be in \[0, 1\]"),
    ("ik_iterations = 0", "must be an integer >= 1"),
    ("force_constant = [1.0]", "exactly 2 entries"),
    ("swing_landing_delay = 0.08", r"mjx.swing_landing_delay = 0.08: must be in \[0, 0.05\] s"),
    ("feedback_hold = -0.01", r"mjx.feedback_hold = -0.01: must be in \[0, 0.2\] s"),
    ("swing_attitude_feedback = 1.5", r"mjx.swing_attitude_feedback = 1.5: must be in \[0, 1\]"),
])
def test_bad_mjx_values_name_the_field_and_the_rule(table, match):
    with pytest.raises(ConfigError, match=match):
        options.loads(f'extends = "nao"\n[mjx]\n{table}\n')


def test_unknown_core_sections_are_still_rejected():
    with pytest.raises(ConfigError, match="unknown section 'mjxx'"):
        options.loads('extends = "nao"\n[mjxx]\npush_force = 1.0\n')


def test_hrp4_needs_a_timestep_that_divides_its_5_ms_period():
    with pytest.raises(ConfigError, match="0.0025"):
        options.loads('extends = "hrp4"\n[mjx]\ntimestep = 0.002\n')
    cfg, opts = options.loads('extends = "hrp4"\n[mjx]\ntimestep = 0.0025\n')
    assert options.substeps(cfg, opts) == 2


def test_override_reaches_both_parts_and_stack_batches_traced_fields():
    cfg, opts = options.loads('extends = "nao"\n')
    cfg, opts = options.override(cfg, opts, {"mjx.push_force": 7.0, "simulation.duration": 2.0})
    assert opts.push_force == 7.0 and cfg.simulation.duration == 2.0
    with pytest.raises(ConfigError, match="mjx.timestep"):
        options.override(cfg, opts, {"mjx.timestep": 0.003})
    batch = options.stack([opts, options.from_dict({"push_force": 9.0}, base=opts)])
    np.testing.assert_array_equal(batch.push_force, [7.0, 9.0])
    assert batch.feedback == opts.feedback
    with pytest.raises(ConfigError, match="static field"):
        options.stack([opts, options.from_dict({"feedback": "com"}, base=opts)])


def test_the_swing_landing_options_are_refused_on_a_world_of_stairs():
    cfg, opts = options.load(Path("configs") / "mjx_hrp4_stairs.toml")
    with pytest.raises(ConfigError, match="mjx.swing_landing_delay = 0.01: with terrain.enabled"):
        options.override(cfg, opts, {"mjx.swing_landing_delay": 0.01})
    for name in ("swing_attitude_feedback", "swing_position_feedback"):
        with pytest.raises(ConfigError, match=f"mjx.{name} = 1.0: with terrain.enabled"):
            options.override(cfg, opts, {f"mjx.{name}": 1.0})


def test_the_feedback_hold_zeroes_the_blend_near_a_planned_touchdown_only():
    import jax
    import jax.numpy as jnp

    from ismpc_jax.sim import rollout

    columns = jnp.array([0.1, 0.1, 0.0])
    times = jnp.array([1.10, 1.16, 1.2, 1.24, 1.30])
    gains = jax.jit(jax.vmap(lambda t: rollout.held_feedback(columns, t, 1.2, 0.05)))(times)
    np.testing.assert_array_equal(gains[:, 0], [0.1, 0.0, 0.0, 0.0, 0.1])
    np.testing.assert_array_equal(rollout.held_feedback(columns, 1.2, 1.2, 0.0), columns)  # 0: never held
    np.testing.assert_array_equal(rollout.held_feedback(columns, 1.2, jnp.inf, 0.2), columns)  # no touchdown yet


def test_the_model_corrected_observer_zmp_needs_the_ideal_zmp():
    cfg, opts = options.load(Path("configs") / "mjx_nao_robust.toml")
    assert opts.observer_zmp == "measured"  # the default: the CoP, as Sect. 7.5
    observer = {"robust.compensation": "observer", "mjx.observer_zmp": "model_corrected"}
    options.override(cfg, opts, observer)  # ideal_zmp is on by default
    with pytest.raises(ConfigError, match="mjx.observer_zmp = 'model_corrected' with mjx.ideal_zmp = false"):
        options.override(cfg, opts, {**observer, "mjx.ideal_zmp": False})
    # without the observer the correction would change nothing: an error, not a silent no-op
    with pytest.raises(ConfigError, match="mjx.observer_zmp = 'model_corrected' with robust.compensation = 'none'"):
        options.override(cfg, opts, {"mjx.observer_zmp": "model_corrected"})
    with pytest.raises(ConfigError, match="observer_zmp"):
        options.override(cfg, opts, {"mjx.observer_zmp": "filtered"})

"""Configuration: every validation rule, presets, TOML round trips, pytree static/traced split."""

import dataclasses
import math
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config
from ismpc_jax.config import ConfigError

SECTIONS = [config.Robot, config.Gait, config.Mpc, config.Solver, config.Reference, config.Footsteps,
            config.Simulation, config.FootstepPlacement, config.Robust, config.Terrain, config.TwoMass]


def _field_rules():
    for cls in SECTIONS:
        for f in dataclasses.fields(cls):
            rule = f.metadata.get("rule")
            if rule is not None:
                yield pytest.param(cls, f.name, rule, id=f"{cls.section}.{f.name}")


@pytest.mark.parametrize("cls,name,rule", list(_field_rules()))
def test_every_field_rule_rejects_its_violation(cls, name, rule):
    bad = rule.violation
    with pytest.raises(ConfigError) as info:
        cls(**{name: bad})
    msg = str(info.value)
    assert msg.startswith(f"{cls.section}.{name} = "), msg
    assert "must" in msg


@pytest.mark.parametrize("cls", SECTIONS)
def test_defaults_are_valid_and_documented(cls):
    section = cls()
    for f in dataclasses.fields(cls):
        assert f.metadata.get("doc"), f"{cls.section}.{f.name} has no doc"
        assert f.metadata.get("rule") is not None, f"{cls.section}.{f.name} has no rule"
    assert section is not None


CROSS_FIELD = [
    ("[mpc]\nsampling_time = 0.01\ncontrol_horizon = 1.005", "mpc.control_horizon = 1.005: must be a positive multiple of mpc.sampling_time"),
    ("[mpc]\nsampling_time = 0.01\npreview_horizon = 2.013", "mpc.preview_horizon = 2.013: must be a positive multiple"),
    ("[mpc]\ncontrol_horizon = 1.6\npreview_horizon = 1.0", "mpc.preview_horizon = 1.0: must be >= mpc.control_horizon = 1.6"),
    ("[mpc]\nsampling_time = 0.01\nresolve_period = 0.02", "mpc.resolve_period = 0.02: must be <= mpc.sampling_time"),
    ("[gait]\ncruise_step_length = 0.2", "gait.cruise_step_length = 0.2: must equal cruise_velocity × cruise_step_duration"),
    ("[gait]\ncoronal_distance = 0.03", "gait.kinematic_box_y = 0.07: must be < 2 ℓ"),
    ("[robot]\nzmp_box_x = 0.5", "robot.zmp_box_x = 0.5: must not exceed robot.foot_length"),
    ("[robot]\nzmp_box_y = 0.5", "robot.zmp_box_y = 0.5: must not exceed robot.foot_width"),
    ("[gait]\ntiming = 'fixed'\nstep_duration = 0.005", "gait.step_duration = 0.005: must be >= mpc.sampling_time"),
    ("[gait]\ntiming = 'fixed'\nstep_duration = 0.5\nsingle_support_fraction = 0.99", "gait.single_support_fraction = 0.99: single and double support must each last"),
    ("[gait]\ncruise_step_duration = 0.004\ncruise_step_length = 0.0006", "gait.cruise_step_duration = 0.004: must be >= mpc.sampling_time"),
    ("[simulation]\nduration = 0.001", "simulation.duration = 0.001: must be >= mpc.sampling_time"),
    ("[mpc]\nmax_footsteps = 3", "mpc.max_footsteps = 3: too small"),
    ("[reference]\ntimes = [0.0, 1.0]\nvx = [0.1]\nvy = [0.0, 0.0]\nomega = [0.0, 0.0]", "reference.vx = [0.1]: must have one entry per reference.times entry (2)"),
    ("[reference]\ntimes = [0.0, 2.0, 1.0]\nvx = [0, 0, 0]\nvy = [0, 0, 0]\nomega = [0, 0, 0]", "reference.times = [0., 2., 1.]: must be strictly increasing"),
    ("[reference]\ntimes = [0.5]", "reference.times = [0.5]: must start at 0"),
    ("[reference]\ntimes = []\nvx = []\nvy = []\nomega = []", "reference.times = []: must have at least 1 entry"),
    ("[footsteps]\nmode = 'given'", "footsteps.x = []: must list at least one footstep"),
    ("[footsteps]\nx = [0.0, 0.1]\ny = [0.0]", "footsteps.y = [0.]: must have as many entries as footsteps.x (2)"),
    ("[footsteps]\nx = [0.0, 0.1]\ny = [0.0, 0.1]\ntheta = [0.0]", "footsteps.theta = [0.]: must be empty or have as many entries"),
    ("[robot]\ncom_height = inf", "robot.com_height = inf: must be finite and > 0"),
    ("[robot]\ncom_height = 'tall'", "robot.com_height = 'tall': must be a number (> 0), not a string"),
    ("[solver]\nadaptive_rho = 1", "solver.adaptive_rho = 1: must be true or false"),
]


@pytest.mark.parametrize("text,expected", CROSS_FIELD)
def test_cross_field_rules(text, expected):
    with pytest.raises(ConfigError) as info:
        config.loads(text)
    assert expected in str(info.value), str(info.value)


def test_unknown_keys_name_the_closest_valid_one():
    with pytest.raises(ConfigError, match=r"unknown key in \[mpc\]: 'contrl_horizon'; did you mean 'control_horizon'\?"):
        config.loads("[mpc]\ncontrl_horizon = 1.0")
    with pytest.raises(ConfigError, match=r"unknown section 'robt'; did you mean 'robot'\?"):
        config.loads("[robt]\ncom_height = 1.0")
    with pytest.raises(ConfigError, match=r"mpc.tail = 'periodc': must be one of .* \(did you mean 'periodic'\?\)"):
        config.loads("[mpc]\ntail = 'periodc'")
    with pytest.raises(ConfigError, match=r"unknown preset 'hrp5'; did you mean 'hrp4'\?"):
        config.preset("hrp5")
    with pytest.raises(ConfigError, match="must be a table"):
        config.loads("robot = 3")


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="invalid TOML"):
        config.loads("[mpc\nx=1")
    with pytest.raises(ConfigError, match="does not exist"):
        config.load(tmp_path / "nope.toml")


def test_presets_hold_the_chapter_10_values():
    nao, hrp4 = config.preset("nao"), config.preset("hrp4")
    assert (nao.mpc.sampling_time, nao.mpc.control_horizon, nao.mpc.preview_horizon) == (0.01, 1.0, 2.0)
    assert nao.robot.com_height == 0.23 and nao.robot.zmp_box_x == 0.03 and nao.gait.coronal_distance == 0.1
    assert (nao.gait.cruise_step_length, nao.gait.cruise_step_duration, nao.gait.cruise_velocity) == (0.075, 0.5, 0.15)
    assert (nao.gait.kinematic_box_x, nao.gait.kinematic_box_y) == (0.1, 0.05)
    assert (hrp4.mpc.sampling_time, hrp4.mpc.control_horizon, hrp4.mpc.preview_horizon) == (0.005, 1.6, 3.2)
    assert hrp4.robot.com_height == 0.78 and hrp4.gait.coronal_distance == 0.18
    assert hrp4.gait.single_support_fraction == 0.6
    assert hrp4.gait.max_step_rotation == pytest.approx(math.pi / 8)
    assert hrp4.mpc.tail == nao.mpc.tail == "anticipative"
    assert hrp4.footstep_placement.weight == 1e4
    assert nao.mpc.control_samples == 100 and hrp4.mpc.control_samples == 320 and hrp4.mpc.preview_samples == 640


def test_config_files_match_embedded_presets():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "configs"
    for name in ("nao", "hrp4"):
        assert config.to_toml(config.load(root / f"{name}.toml")) == config.to_toml(config.preset(name))


def test_every_shipped_config_loads():
    from pathlib import Path

    files = sorted((Path(__file__).resolve().parents[1] / "configs").rglob("*.toml"))
    assert len(files) >= 2
    for path in files:
        if "sweeps" in path.parts:
            continue  # sweep specs: tests/test_sweep.py loads them
        sections = _sections(path)
        if "mjx" in sections:
            from ismpc_jax.sim import options

            options.load(path)  # an MJX experiment: the core config plus its [mjx] section
        elif "tune" in sections:
            from ismpc_jax import tune

            tune.load_spec(path)  # a tuning spec: base config, overrides and the optimizer
        else:
            config.load(path)


def _sections(path):
    """Top-level keys of a config file and of the files it extends (a preset parent adds none)."""
    data = tomllib.loads(path.read_text())
    parent = data.get("extends")
    if isinstance(parent, str) and parent.endswith(".toml"):
        return set(data) | _sections(path.parent / parent)
    return set(data)


def test_toml_round_trip_and_extends(tmp_path):
    cfg = config.preset("hrp4")
    assert config.to_toml(config.loads(config.to_toml(cfg))) == config.to_toml(cfg)
    child = config.loads('extends = "hrp4"\n[mpc]\ncontrol_horizon = 1.0')
    assert child.mpc.control_horizon == 1.0 and child.robot.com_height == 0.78
    base = tmp_path / "base.toml"
    base.write_text('extends = "nao"\n[robot]\ncom_height = 0.3')
    top = tmp_path / "top.toml"
    top.write_text('extends = "base.toml"\n[mpc]\ntail = "periodic"')
    cfg = config.load(top)
    assert cfg.robot.com_height == 0.3 and cfg.mpc.tail == "periodic" and cfg.robot.name == "nao"
    loop = tmp_path / "loop.toml"
    loop.write_text('extends = "loop.toml"')
    with pytest.raises(ConfigError, match="circular"):
        config.load(loop)
    with pytest.raises(ConfigError, match="neither a preset"):
        config.loads('extends = "missing.toml"')


def test_override_validates():
    cfg = config.override(config.preset("nao"), {"mpc.control_horizon": 0.5, "robot.com_height": 0.26})
    assert cfg.mpc.control_horizon == 0.5 and cfg.robot.com_height == 0.26
    with pytest.raises(ConfigError, match="robot.com_height = -0.1"):
        config.override(cfg, {"robot.com_height": -0.1})
    with pytest.raises(ConfigError, match="expected 'section.key'"):
        config.override(cfg, {"com_height": 1.0})


def test_static_fields_are_metadata_and_traced_fields_are_leaves():
    cfg = config.preset("nao")
    leaves = jax.tree.leaves(cfg)
    assert all(not isinstance(v, (str, bool)) for v in leaves)
    # a traced change reuses the compiled function; a static change recompiles
    f = jax.jit(lambda c: c.robot.com_height * c.mpc.control_samples)
    f(cfg)
    f(config.override(cfg, {"robot.com_height": 0.3}))
    assert f._cache_size() == 1
    f(config.override(cfg, {"mpc.control_horizon": 0.5}))
    assert f._cache_size() == 2


def test_stack_and_vmap_over_traced_fields():
    base = config.preset("nao")
    cfgs = [config.override(base, {"robot.com_height": z}) for z in (0.23, 0.26, 0.33)]
    batch = config.stack(cfgs)
    out = jax.vmap(lambda c: jnp.sqrt(c.robot.gravity / c.robot.com_height))(batch)
    np.testing.assert_allclose(out, np.sqrt(9.81 / np.array([0.23, 0.26, 0.33])))
    with pytest.raises(ConfigError, match="static field"):
        config.stack([base, config.override(base, {"mpc.tail": "periodic"})])
    with pytest.raises(ConfigError, match="at least one"):
        config.stack([])


def test_unflatten_skips_validation():
    """JAX rebuilds configs with tracers and axis specs; that must not trigger validation."""
    cfg = config.preset("nao")
    axes = jax.tree.map(lambda _: None, cfg)
    assert isinstance(axes, config.Config)
    spec = jax.tree.map(lambda _: 0, cfg)
    assert spec.robot.com_height == 0


# --------------------------------------------------------------------------------------
# validation gaps: lists for numbers, files named in errors, whole MPC periods, the speed first
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["[robot]\ncom_height = [0.2, 0.3]", "[mpc]\nsampling_time = [0.01]",
                                  "[simulation]\nseed = [1, 2]", "[gait]\ntiming_alpha = [[0.1]]"])
def test_a_list_where_a_number_belongs_is_rejected(text):
    with pytest.raises(ConfigError, match=r"must be a single number, not a list"):
        config.loads(text)


def test_a_list_for_a_number_in_override_and_the_batched_override():
    nao = config.preset("nao")
    with pytest.raises(ConfigError, match=r"robot.com_height = \[0.2, 0.3\]: must be a single number"):
        config.override(nao, {"robot.com_height": [0.2, 0.3]})
    with pytest.raises(ConfigError, match=r"robot.com_height = \[0.2, 0.3\]: must be a single number"):
        config.override(nao, {"robot.com_height": np.array([0.2, 0.3])})
    batch = config.override(nao, {"robot.com_height": np.array([0.2, 0.3])}, batch=True)  # one batch axis, checked
    np.testing.assert_array_equal(batch.robot.com_height, [0.2, 0.3])
    with pytest.raises(ConfigError, match=r"robot.com_height = \[ 0.2, -0.3\]: must be > 0"):
        config.override(nao, {"robot.com_height": np.array([0.2, -0.3])}, batch=True)
    with pytest.raises(ConfigError, match="must be a single number"):  # static fields select the program: never batched
        config.override(nao, {"mpc.sampling_time": np.array([0.01, 0.02])}, batch=True)
    stacked = config.stack([nao, config.override(nao, {"robot.com_height": 0.3})])  # stack stays the way to batch
    assert np.shape(stacked.robot.com_height) == (2,)


def test_a_broken_extends_target_is_named(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text('[robot]\ncom_height = 0.3\nname = "nao\n')  # unterminated string on line 3
    top = tmp_path / "top.toml"
    top.write_text('extends = "broken.toml"\n')
    with pytest.raises(ConfigError) as info:
        config.load(top)
    msg = str(info.value)
    assert str(top) in msg and "extends = 'broken.toml'" in msg and str(broken) in msg and "line 3" in msg
    with pytest.raises(ConfigError, match="broken.toml.*invalid TOML"):  # the API raises ConfigError, not TOMLDecodeError
        config.loads('extends = "broken.toml"', origin=top)


def test_a_non_utf8_file_is_named_with_its_line(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[robot]\n# hauteur du centre de masse, z\u0304\n# \u00e9t\u00e9\ncom_height = 0.3\n'.encode("latin-1", "replace"))
    with pytest.raises(ConfigError, match=rf"{path}: not UTF-8 text \(byte 0x\w\w at line \d\)"):
        config.load(path)
    top = tmp_path / "top.toml"
    top.write_text('extends = "latin1.toml"\n')
    with pytest.raises(ConfigError, match=rf"extends = 'latin1.toml': {path}: not UTF-8"):
        config.load(top)


def test_extends_a_folder(tmp_path):
    path = tmp_path / "dot.toml"
    path.write_text('extends = "."')
    with pytest.raises(ConfigError, match=r"extends = '\.': .* is a folder, not a TOML file"):
        config.load(path)


def test_a_duration_must_be_a_whole_number_of_periods():
    with pytest.raises(ConfigError, match=r"simulation.duration = 1.003: must be a whole number of MPC periods of "
                                          r"0.01 s \(mpc.sampling_time\); the nearest valid durations are 1 and 1.01 s"):
        config.loads('extends = "nao"\n[simulation]\nduration = 1.003')
    with pytest.raises(ConfigError, match=r"of 0.004 s \(mpc.resolve_period\); the nearest valid durations are 0.996 and 1 s"):
        config.loads('extends = "nao"\n[mpc]\nresolve_period = 0.004\n[simulation]\nduration = 0.998')
    assert config.loads('extends = "nao"\n[simulation]\nduration = 0.3').simulation.duration == 0.3  # 0.3/0.01 in floats


def _speed(vx, **more):
    return config.override(config.preset("nao"), {"reference.times": [0.0], "reference.vx": [vx], "reference.vy": [0.0],
                                                  "reference.omega": [0.0], **more})


def test_a_huge_reference_speed_is_named_before_max_footsteps():
    limit = config.preset("nao").speed_limit()
    assert 0.2 < limit < 0.3  # nao: T̄_s = 0.5 s, α = 0.1 m/s, v̄ = 0.15 m/s, T_p = 2 s, 8 slots
    _speed(0.99 * limit)
    with pytest.raises(ConfigError) as info:
        _speed(1e3)
    msg = str(info.value)
    assert msg.startswith("reference.vx = [1000.]: a reference speed of 1000 m/s is too fast")
    assert f"allows at most {limit:.4g} m/s" in msg and "mpc.max_footsteps = 8" in msg
    with pytest.raises(ConfigError, match=r"reference.vx = \[0.3\].*raise mpc.max_footsteps to 9"):
        _speed(0.3)
    assert _speed(0.3, **{"mpc.max_footsteps": 9}).mpc.max_footsteps == 9
    with pytest.raises(ConfigError, match=r"^mpc.max_footsteps = 3: too small"):  # at cruise speed the slots are the cause
        _speed(0.1, **{"mpc.max_footsteps": 3})


def test_check_inputs_names_the_speed_of_a_stacked_batch():
    from ismpc_jax import footsteps
    from ismpc_jax._pytree import replace

    batch = config.stack([_speed(0.1), _speed(0.2)])  # stack skips the constructors' checks
    fast = replace(batch, reference=replace(batch.reference, vx=batch.reference.vx * 50))
    with pytest.raises(ConfigError, match=r"^reference.vx = .*a reference speed of 10 m/s is too fast"):
        footsteps.check_inputs(fast)
    footsteps.check_inputs(batch)


# --------------------------------------------------------------------------------------
# no silent stubs: sections of chapters not implemented are refused with what to use instead
# --------------------------------------------------------------------------------------
def test_a_warm_start_switch_that_nothing_reads_is_refused():
    with pytest.raises(ConfigError, match=r"solver.warm_start = false: not implemented, the closed loop always warm-starts"):
        config.loads("[solver]\nwarm_start = false")
    assert config.loads("[solver]\nwarm_start = true").solver.warm_start


# --------------------------------------------------------------------------------------
# presets: shipped for a user without a checkout, identical to the configs/ copies
# --------------------------------------------------------------------------------------
_ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
_PRESET_COPIES = {"": "configs", "sweeps": "configs/sweeps", "mjx": "configs", "tune": "configs"}


@pytest.mark.parametrize("kind", ["", "mjx", "sweeps", "tune"])
def test_presets_are_identical_to_their_configs_copies(kind):
    names = config.preset_names(kind)
    assert names, kind
    for name in names:
        shipped = config.preset_path(f"{kind}/{name}" if kind else name)
        copy = _ROOT / _PRESET_COPIES[kind] / f"{name}.toml"
        assert shipped.read_bytes() == copy.read_bytes(), (
            f"{shipped} differs from {copy}: the package ships the first; copy the second over it")


def test_every_preset_loads_and_names_resolve():
    from ismpc_jax import sweep, tune
    from ismpc_jax.sim import options

    for name in config.preset_names():
        config.preset(name)
        assert config.to_toml(config.load(name)) == config.to_toml(config.preset(name))
    for name in config.preset_names("sweeps"):
        sweep.load_spec(config.find_config(name, "sweeps"))
    for name in config.preset_names("mjx"):
        options.load(config.find_config(name, "mjx"))
    assert config.find_config("nao", "mjx") == config.preset_path("nao")  # a robot preset is an MJX experiment too
    for name in config.preset_names("tune"):
        tune.load_spec(config.find_config(name, "tune"))
    assert {"verify_regions", "verify_preview", "verify_prop7"} <= set(config.preset_names("sweeps"))
    assert {"mjx_nao_walk", "mjx_hrp4_walk"} <= set(config.preset_names("mjx"))
    with pytest.raises(ConfigError, match=r"unknown sweeps preset 'verify_prop8'; did you mean 'verify_prop7'\?"):
        config.preset_path("sweeps/verify_prop8")
    with pytest.raises(ConfigError, match="does not exist, and it is not the name of a preset"):
        config.find_config("nao", "sweeps")

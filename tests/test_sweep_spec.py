"""Sweep declarations: axes, reproducible draws, validation messages, the shipped sweep configs."""

from pathlib import Path

import jax
import numpy as np
import pytest
from sweep_helpers import TOY, toy_spec

from ismpc_jax import sweep
from ismpc_jax.sweep import SweepError, materialize

ROOT = Path(__file__).resolve().parents[1]


def test_draws_do_not_depend_on_chunking_or_other_axes():
    spec = toy_spec()
    g = spec.groups()[1]
    full = spec.params(g, np.arange(g.start, g.stop))
    parts = [spec.params(g, np.arange(a, min(a + 3, g.stop))) for a in range(g.start, g.stop, 3)]
    for k in full:
        np.testing.assert_array_equal(full[k], np.concatenate([p[k] for p in parts]))
    # dropping another random axis leaves this axis's draws unchanged
    fewer = sweep.loads_spec(TOY.format(seed=1).replace('[axes."toyfam.scale"]\nnormal = [0.0, 1.0]\n', ""))
    np.testing.assert_array_equal(fewer.params(fewer.groups()[1], np.arange(8, 16))["simulation.initial_com[1]"],
                                  full["simulation.initial_com[1]"])
    u = full["simulation.initial_com[1]"]
    assert np.all((u >= -0.01) & (u <= 0.01)) and len(np.unique(u)) == u.size


BAD = [
    ('[axes."robot.com_hieght"]\nvalues = [0.2]', r"unknown axis 'robot.com_hieght'.*did you mean 'robot.com_height'"),
    ('[axes."robto.com_height"]\nvalues = [0.2]', r"neither a config section nor a registered family.*did you mean 'robot'"),
    ('[axes."toyfam.scal"]\nvalues = [0.2]', r"family 'toyfam' has no parameter 'scal'.*toyfam.scale"),
    ('[axes."robot.com_height"]\nvalues = []', r"empty range \(values = \[\]\)"),
    ('[axes."robot.com_height"]\nlinspace = [0.2, 0.3, 0]', r"empty range \(linspace count = 0\)"),
    ('[axes."robot.com_height"]\nuniform = [0.3, 0.2]', r"empty range \(uniform = \[0.3, 0.2\], low > high\)"),
    ('[axes."robot.com_height"]\nchoice = []', r"empty range \(choice = \[\]\)"),
    ('[axes."robot.com_height"]\nuniform = [0.2, 0.3]\n', r"samples: required when an axis is random"),
    ('[axes."mpc.control_horizon"]\nuniform = [0.5, 1.0]', r"mpc.control_horizon is static .* not a random distribution"),
    ('[axes."robot.com_height"]\nrange = [0.2, 0.3]', r"unknown key 'range'"),
    ('[axes."robot.com_height"]\nvalues = [0.2]\nuniform = [0.1, 0.2]', r"give exactly one of"),
    ('[axes."reference.vx"]\nvalues = [0.1]', r"is a vector of 2 entries; sweep one entry"),
    ('[axes."reference.vx[5]"]\nvalues = [0.1]', r"index 5 out of range"),
    ('[axes."robot.com_height"]\nvalues = [0.2, 0.2]', r"values repeat"),
    ('[axes."mpc.control_horizon"]\nvalues = [0.8, 0.805]', r"group 1 \(mpc.control_horizon = 0.805\).*multiple of mpc.sampling_time"),
    ('[axes."robot.com_height"]\nlogspace = [0.0, 1.0, 3]', r"logspace needs start, stop > 0"),
]


@pytest.mark.parametrize("extra,match", BAD)
def test_bad_sweep_declarations_are_rejected_with_a_clear_message(extra, match):
    head = '[sweep]\nbase = "nao"\ntask = "toy"\n'
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec(head + extra)


@pytest.mark.parametrize("sweep_lines,match", [
    ("chunk_size = 0", r"chunk_size = 0: a batch of zero"),
    ("samples = 0", r"samples = 0: a batch of zero"),
    ("chunk_size = 2.5", r"chunk_size = 2.5: must be an integer"),
    ("seed = -1", r"seed = -1: must be >= 0"),
    ('task = "closedloop"', r"task = 'closedloop': unknown \(did you mean 'closed_loop'\?\)"),
    ("chunksize = 4", r"unknown key 'chunksize' \(did you mean 'chunk_size'\?\)"),
    ('dtype = "float16"', r"dtype = 'float16'"),
    ('plugins = ["no_such_module_xyz"]', r"cannot import 'no_such_module_xyz'"),
])
def test_bad_sweep_tables_are_rejected(sweep_lines, match):
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec(f'[sweep]\nbase = "nao"\n{sweep_lines}\n')


def test_bad_tables_and_instances_are_rejected():
    with pytest.raises(SweepError, match=r"base = 'naoo': neither a preset \(hrp4, nao, nao_robust, nao_robust_prop7\) nor an existing file"):
        sweep.loads_spec('[sweep]\nbase = "naoo"')
    with pytest.raises(SweepError, match=r"unknown table \[axis\] \(did you mean \[axes\]\?\)"):
        sweep.loads_spec('[sweep]\nbase = "nao"\n[axis."robot.com_height"]\nvalues = [0.2]')
    with pytest.raises(SweepError, match=r"missing \[sweep\] table"):
        sweep.loads_spec('[axes."robot.com_height"]\nvalues = [0.2]')
    with pytest.raises(SweepError, match=r"\[config\]: .*robot.com_height = -0.1: must be > 0"):
        sweep.loads_spec('[sweep]\nbase = "nao"\n[config]\nrobot.com_height = -0.1')
    with pytest.raises(SweepError, match=r"\[family.toyfam\] scale: also swept"):
        sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."toyfam.scale"]\nvalues = [1.0]\n'
                         '[family.toyfam]\nscale = 2.0')
    # an instance whose value breaks a config rule is named, with its parameters
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."robot.com_height"]\nvalues = [0.2, -0.1]')
    with pytest.raises(SweepError, match=r"instance 1 \(robot.com_height = -0.1\): robot.com_height = .*must be > 0"):
        materialize(spec, spec.groups()[0], np.arange(2))
    # a cross-field rule checked on the batch: zmp box larger than the foot
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."robot.zmp_box_x"]\nvalues = [0.03, 0.5]')
    with pytest.raises(SweepError, match=r"instance 1 \(robot.zmp_box_x = 0.5\).*must not exceed robot.foot_length"):
        materialize(spec, spec.groups()[0], np.arange(2))


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_sweep_config_validates_and_materializes(path):
    spec = sweep.load_spec(path)
    assert spec.n_instances > 0 and spec.n_chunks >= len(spec.groups())
    for g in spec.groups():
        b = materialize(spec, g, np.arange(g.start, min(g.start + 3, g.stop)))
        assert all(np.shape(leaf)[0] == b.index.size for leaf in jax.tree.leaves(b.cfg))


def test_a_registered_spec_check_runs_on_every_spec():
    """Domain rules on axes live with their domain: a module registers a check, and every spec runs it."""
    from ismpc_jax.sweep import registry, standard_families

    seen = []

    def refuse_by_name(spec):  # harmless to the other tests: it refuses one name only
        seen.append(spec.name)
        if spec.name == "refused_by_check":
            raise SweepError("this check refuses the sweep 'refused_by_check'")

    registry.register_spec_check(refuse_by_name)
    with pytest.raises(SweepError, match="this check refuses the sweep 'refused_by_check'"):
        sweep.loads_spec('[sweep]\nname = "refused_by_check"\nbase = "nao"\n')
    sweep.loads_spec('[sweep]\nname = "plain"\nbase = "nao"\n')
    assert seen[-1] == "plain"
    checks = registry.spec_checks()
    assert standard_families.check_robust_axes in checks and standard_families.check_push_timing in checks


def test_sweep_and_mjx_files_that_are_not_utf8_are_config_errors_naming_the_file(tmp_path):
    """The sweep and MJX loaders read through config.read_text, as config.load does (no UnicodeDecodeError)."""
    from ismpc_jax.config import ConfigError
    from ismpc_jax.sim import options

    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'x = "\xff"\n')
    for load in (sweep.load_spec, options.load):
        with pytest.raises(ConfigError, match=r"bad\.toml: not UTF-8 text \(byte 0xff at line 1\)"):
            load(bad)

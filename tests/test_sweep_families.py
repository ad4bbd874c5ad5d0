"""The built-in families and their axis rules: config disturbances and per-instance draws reaching the closed loop,
the push phase, axes that would sweep nothing."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import ismpc, sweep
from ismpc_jax.sweep import SweepError, materialize
from ismpc_jax.sweep.standard_families import push_time
from ismpc_jax.sweep.closed_loop import zmp_box_margin

ROOT = Path(__file__).resolve().parents[1]


ROBUST = """
[sweep]
base = "{base}"
seed = 5
dtype = "float64"
[config]
simulation.duration = 0.6
mpc.resolve_period = 0.05
mpc.control_horizon = 0.5
mpc.preview_horizon = 1.0
mpc.max_footsteps = 5
gait.initial_double_support = 0.2
disturbance.random = "constant"
disturbance.random_range = 0.3
disturbance.random_bias = 1.0
disturbance.push_time = 0.2
"""


def test_disturbance_axes_and_per_instance_draws_reach_the_closed_loop(tmp_path):
    """Push magnitude and direction axes (config fields) and the draws family: the sweep equals simulate(cfg_i, from_config(cfg_i, key_i))."""
    from ismpc_jax import disturbances

    text = ROBUST.format(base=ROOT / "configs" / "nao_robust.toml") + (
        '[axes."disturbance.push_velocity"]\nvalues = [0.0, 0.4]\n[axes."disturbance.push_angle"]\nvalues = [0.0, 1.5708]\n'
        '[family.draws]\n')
    spec = sweep.loads_spec(text)
    r = sweep.run(spec, tmp_path / "robust", progress=False, plots=False)
    batch = materialize(spec, spec.groups()[0], np.arange(spec.n_instances))
    keys = batch.inputs["draws.key"]
    assert len({tuple(k) for k in keys}) == spec.n_instances  # a draw per instance
    sim = jax.jit(jax.vmap(lambda c, k: ismpc.simulate(c, disturbances.from_config(c, k))))
    traj = sim(batch.cfg, jnp.asarray(keys))
    np.testing.assert_array_equal(np.asarray(traj.final.failed_step), r.outcome["failed_step"])
    margins = jax.vmap(jax.vmap(zmp_box_margin))(traj.steps.zmp, traj.steps.box_center, traj.steps.box_angle,
                                                 traj.steps.box_half)
    fs = np.asarray(traj.final.failed_step)
    attempted = np.where(fs[:, None] >= 0, np.arange(margins.shape[1])[None, :] <= fs[:, None], True)
    np.testing.assert_allclose(np.min(np.where(attempted, margins, np.inf), axis=1), r.outcome["zmp_margin"], atol=1e-12)
    # the push does reach the plant: without it, a push-free draw of the same key walks otherwise
    assert len(set(np.round(r.outcome["zmp_margin"], 9))) == spec.n_instances
    assert r.outcome["feasible"][0] and not r.outcome["feasible"].all()


def test_push_phase_family_places_the_push_in_the_gait_cycle():
    base = ROOT / "configs" / "nao_robust.toml"  # fixed timing: 0.2 s initial double support (ROBUST), 0.5 s steps
    text = ROBUST.format(base=base) + '[axes."push.step"]\nvalues = [1, 3]\n[axes."push.phase"]\nvalues = [0.0, 0.5]\n'
    spec = sweep.loads_spec(text)
    batch = materialize(spec, spec.groups()[0], np.arange(4))
    np.testing.assert_allclose(batch.cfg.disturbance.push_time, [0.2, 0.45, 1.2, 1.45], atol=1e-12)
    np.testing.assert_allclose(batch.derived["push.time"], batch.cfg.disturbance.push_time)
    assert push_time(spec.base, np.array(2.0), np.array(0.0)) == pytest.approx(0.7)
    with pytest.raises(SweepError, match=r"push.phase = 1.0: must lie in \[0, 1\)"):
        bad = sweep.loads_spec(ROBUST.format(base=base) + '[axes."push.phase"]\nvalues = [1.0]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="needs gait.timing = 'fixed'"):
        bad = sweep.loads_spec('[sweep]\nbase = "nao"\n[axes."push.phase"]\nvalues = [0.5]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="do not sweep"):
        sweep.loads_spec(text + '[axes."gait.step_duration"]\nvalues = [0.4, 0.6]\n')
    with pytest.raises(SweepError, match="which an axis sweeps"):
        bad = sweep.loads_spec(text + '[axes."disturbance.push_time"]\nvalues = [0.3]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="nothing to draw"):
        bad = sweep.loads_spec('[sweep]\nbase = "nao"\n[family.draws]\n')
        materialize(bad, bad.groups()[0], np.arange(1))


@pytest.mark.parametrize("extra, match", [
    ('[config]\nrobust.restriction = "linear"\nrobust.slope_rule = "prop7"\n[axes."robust.restriction_slope"]\n'
     'values = [0.01]\n', "slope_rule = 'prop7'"),
    ('[axes."robust.restriction_slope"]\nvalues = [0.01]\n', "restriction = 'none'"),
    ('[axes."robust.disturbance_range"]\nvalues = [0.1]\n', "Δ_max does not reach r"),
])
def test_axes_that_would_sweep_nothing_are_rejected(extra, match):
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec('[sweep]\nbase = "nao"\n' + extra)

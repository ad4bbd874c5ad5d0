"""The MJX feasibility map: the kick family and task (sim.kick_sweep), its sweep TOML, and the map's scores and
figure (sim.feasibility_map) on synthetic outcomes (the MJX rollouts themselves run in experiments/)."""

from pathlib import Path

import numpy as np
import pytest

from ismpc_jax import config, sweep
from ismpc_jax.sim import feasibility_map, kick_sweep
from ismpc_jax.sweep.registry import FamilyBatch

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "configs" / "sweeps" / "mjx_feasibility_region.toml"


@pytest.fixture(scope="module")
def nao_robust():
    return config.load(ROOT / "configs" / "nao_robust.toml")


def _batch(cfg, **params):
    n = len(next(iter(params.values())))
    full = {"vx": np.zeros(n), "vy": np.zeros(n), "step": np.ones(n), "phase": np.zeros(n)}
    full.update({k: np.asarray(v, float) for k, v in params.items()})
    return FamilyBatch(cfg, full, {}, 0, np.arange(n))


def test_kick_family_places_the_kick(nao_robust):
    out = kick_sweep.KICK.apply(_batch(nao_robust, vx=[0.1, -0.2], vy=[0.3, 0.0], step=[3, 1], phase=[0.4, 0.9]))
    # nao-robust: the initial double support 0.5 s, steps of 0.5 s; on the MPC period (0.01 s) nearest
    assert out.inputs["kick.time"] == pytest.approx([1.5 + 0.2, 0.5 + 0.45])
    assert np.allclose(out.inputs["kick.velocity"], [[0.1, 0.3], [-0.2, 0.0]])
    assert out.derived["time"] == pytest.approx(out.inputs["kick.time"])
    with pytest.raises(sweep.SweepError, match="kick.phase = 1.0"):
        kick_sweep.KICK.apply(_batch(nao_robust, phase=[1.0]))
    with pytest.raises(sweep.SweepError, match="kick.step = 0.5"):
        kick_sweep.KICK.apply(_batch(nao_robust, step=[0.5]))
    with pytest.raises(sweep.SweepError, match="simulation.duration"):
        kick_sweep.KICK.apply(_batch(nao_robust, step=[12]))
    with pytest.raises(sweep.SweepError, match="gait.timing = 'fixed'"):
        kick_sweep.KICK.apply(_batch(config.preset("nao"), phase=[0.1]))
    opts = kick_sweep.mjx_options({"feedback": "com", "kv_scale": 1.8, "step": 3})
    assert opts.feedback == "com" and opts.kv_scale == 1.8 and not opts.record


def test_sweep_toml_is_full_size_and_shipped():
    spec = sweep.load_spec(SPEC)
    assert spec.task == "mjx_kick" and spec.n_instances >= 10_000 and spec.active_families == ("kick",)
    assert (ROOT / "ismpc_jax" / "presets" / "sweeps" / SPEC.name).read_bytes() == SPEC.read_bytes()
    # the [mjx] options it binds validate against its config; a bad one is named
    assert callable(kick_sweep.MJX_KICK.bind(spec))
    bad = sweep.loads_spec(SPEC.read_text().replace("timestep = 0.002", "timestep = 0.003"), origin=SPEC)
    with pytest.raises(sweep.SweepError, match="timestep"):
        kick_sweep.MJX_KICK.bind(bad)


def _outcomes(vx, vy, survived_rect, region, eta=5.0):
    """Per-instance outcomes on a kick grid: survived inside ``survived_rect``; the region (x_u) is ``region``
    mapped back through x_u = x_u⁰ + Δv/η with x_u⁰ = (0.01, −0.02)."""
    X, Y = np.meshgrid(vx, vy)
    X, Y = X.ravel(), Y.ravel()
    x0, x1, y0, y1 = survived_rect
    survived = (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
    xu0 = np.array([0.01, -0.02])
    xu_x, xu_y = xu0[0] + X / eta, xu0[1] + Y / eta
    lo = xu0 + np.array([region[0], region[2]]) / eta
    hi = xu0 + np.array([region[1], region[3]]) / eta
    inside = (xu_x >= lo[0]) & (xu_x <= hi[0]) & (xu_y >= lo[1]) & (xu_y <= hi[1])
    n = X.size
    out = {"survived": survived, "fallen": ~survived & (Y > 0), "mpc_failed": ~survived & (Y <= 0),
           "predicted_feasible": inside, "xu_x": xu_x, "xu_y": xu_y,
           "region_lo_x": np.full(n, lo[0]), "region_lo_y": np.full(n, lo[1]),
           "region_hi_x": np.full(n, hi[0]), "region_hi_y": np.full(n, hi[1])}
    return X, Y, out


def test_agreement_scores_the_overlap_and_boundaries():
    v = np.linspace(-0.4, 0.4, 41)  # 0.02 m/s cells; the edges below lie between cells
    region = (-0.11, 0.11, -0.13, 0.13)
    X, Y, out = _outcomes(v, v, region, region)
    same = feasibility_map.from_arrays(0.2, 1.6, X, Y, out)
    assert same.region == pytest.approx(region) and same.eta == pytest.approx(5.0)
    a = feasibility_map.agreement(same)
    assert a["agree"] == 1.0 and a["iou"] == 1.0 and a["boundary_mean"] < 1e-9 and a["hausdorff"] <= 0.015  # corners
    # the robot survives a set shifted by 0.1 m/s in x: 6 of 16 columns overlap, boundaries 0.1 apart
    X, Y, out = _outcomes(v, v, (-0.01, 0.21, -0.13, 0.13), region)
    a = feasibility_map.agreement(feasibility_map.from_arrays(0.2, 1.6, X, Y, out))
    assert a["iou"] == pytest.approx(6 / 16) and a["agree"] == pytest.approx(1 - 10 * 13 / 41**2)
    assert a["overlap_area"] == pytest.approx(6 * 13 * 0.02**2)
    assert a["hausdorff"] == pytest.approx(0.1, abs=0.011)
    assert a["survived_not_predicted"] > 0 and a["predicted_not_survived"] > 0
    # the synthetic failures above the x axis are falls, the others failed QPs; outside the region, 10 columns
    assert a["inside_fell"] == 5 * 6 and a["inside_mpc_failed"] == 5 * 7
    assert a["outside_mpc_failed"] == pytest.approx(np.mean(out["mpc_failed"][~out["predicted_feasible"]]))
    assert np.isnan(a["outside_failed_at_kick"])  # no failure times given
    # failure times: those at the kick's time count as failed at the kick
    out["mpc_failed_time"] = np.where(out["mpc_failed"], np.where(X < 0, 1.6, 2.0), -1.0)
    a = feasibility_map.agreement(feasibility_map.from_arrays(0.2, 1.6, X, Y, out))
    outside = ~out["predicted_feasible"]
    assert a["outside_failed_at_kick"] == pytest.approx(np.mean((out["mpc_failed"] & (X < 0))[outside]))
    with pytest.raises(ValueError, match="grid"):
        feasibility_map.from_arrays(0.2, 1.6, X[:-1], Y[:-1], {k: v[:-1] for k, v in out.items()})


def test_draw_and_table():
    v = np.linspace(-0.4, 0.4, 9)
    region = (-0.1, 0.1, -0.12, 0.12)
    maps = [feasibility_map.from_arrays(p, 1.5 + p / 2, *_outcomes(v, v, (-0.2, 0.1, -0.1, 0.2), region)) for p in (0.2, 0.8)]
    fig = feasibility_map.draw(maps, title="synthetic")
    assert len([ax for ax in fig.axes if ax.get_title()]) == 2
    text = feasibility_map.table(maps)
    assert text.count("\n") == 3 and "| 0.80 |" in text

"""MJX robustness margins (issue 13, map 2): the impulse family and task (sim.impulse_sweep), the sweep TOMLs,
and the margins' analysis (sim.margin_map) on synthetic outcomes (the MJX rollouts themselves run in experiments/)."""

from pathlib import Path

import numpy as np
import pytest

from ismpc_jax import config, sweep
from ismpc_jax.sim import impulse_sweep, margin_map
from ismpc_jax.sweep.registry import FamilyBatch
from ismpc_jax.sweep.results import Results

ROOT = Path(__file__).resolve().parents[1]
SPECS = [ROOT / "configs" / "sweeps" / f"mjx_robustness_margins{s}.toml" for s in ("", "_force", "_slope")]


@pytest.fixture(scope="module")
def nao_robust():
    return config.load(ROOT / "configs" / "nao_robust.toml")


def _batch(cfg, settings=None, **params):
    n = len(next(iter(params.values())))
    full = {k: np.full(n, v) for k, v in impulse_sweep.IMPULSE.params.items()}
    full.update({k: np.asarray(v, float) for k, v in params.items()})
    return FamilyBatch(cfg, full, settings or {}, 0, np.arange(n))


def test_impulse_family_places_the_push_and_rejects_bad_values(nao_robust):
    out = impulse_sweep.IMPULSE.apply(_batch(nao_robust, direction=[0.0, np.pi / 2], impulse=[0.5, 1.0],
                                             step=[3, 1], phase=[0.4, 0.9]))
    assert out.inputs["impulse.time"] == pytest.approx([1.7, 0.95])  # as the kick family: on the nearest MPC period
    assert out.inputs["impulse.impulse"] == pytest.approx([0.5, 1.0]) and out.derived["time"] == pytest.approx([1.7, 0.95])
    with pytest.raises(sweep.SweepError, match="impulse.impulse = -0.1"):
        impulse_sweep.IMPULSE.apply(_batch(nao_robust, impulse=[-0.1]))
    with pytest.raises(sweep.SweepError, match="impulse.force = -2.0"):
        impulse_sweep.IMPULSE.apply(_batch(nao_robust, force=[-2.0]))
    with pytest.raises(sweep.SweepError, match="impulse.slope = 0.8"):
        impulse_sweep.IMPULSE.apply(_batch(nao_robust, slope=[0.8]))
    with pytest.raises(sweep.SweepError, match="kick.phase = 1.0"):
        impulse_sweep.IMPULSE.apply(_batch(nao_robust, phase=[1.0]))
    with pytest.raises(sweep.SweepError, match="known = 'yes'"):
        impulse_sweep.IMPULSE.apply(_batch(nao_robust, {"known": "yes"}, phase=[0.1]))


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_sweep_tomls_are_shipped_and_bind(path):
    spec = sweep.load_spec(path)
    assert spec.task == "mjx_impulse" and spec.active_families == ("impulse",)
    assert spec.family_settings["impulse"]["known"] is False and spec.family_settings["impulse"]["feedback"] == "com"
    assert (ROOT / "ismpc_jax" / "presets" / "sweeps" / path.name).read_bytes() == path.read_bytes()
    assert callable(impulse_sweep.MJX_IMPULSE.bind(spec))
    if path == SPECS[0]:
        assert spec.n_instances >= 10_000


def test_bind_names_a_bad_option():
    text = SPECS[0].read_text()
    with pytest.raises(sweep.SweepError, match="timestep"):
        impulse_sweep.MJX_IMPULSE.bind(sweep.loads_spec(text.replace("timestep = 0.002", "timestep = 0.003"), origin=SPECS[0]))
    with pytest.raises(sweep.SweepError, match="known = 1"):
        impulse_sweep.MJX_IMPULSE.bind(sweep.loads_spec(text.replace("known = false", "known = 1"), origin=SPECS[0]))


def test_largest_surviving_and_violations():
    m = np.array([0.4, 0.0, 0.2, 0.6, 0.8, 1.0])  # unsorted on purpose
    s = np.array([True, True, True, False, True, False])
    assert margin_map.largest_surviving(m, s) == (0.4, 0.8, 1, False)
    assert margin_map.largest_surviving(m, np.ones(6, bool)) == (1.0, 1.0, 0, True)
    largest, any_, v, sat = margin_map.largest_surviving(m, m == 0.4)
    assert np.isnan(largest) and any_ == 0.4 and v == 1 and not sat
    with pytest.raises(ValueError, match="empty"):
        margin_map.largest_surviving(np.zeros(0), np.zeros(0, bool))


def test_region_ray():
    lo, hi = np.array([-0.02, -0.03]), np.array([0.04, 0.01])
    # x_u moves by Δv/η: forward it reaches hi_x after η (0.04 − 0.01) = 0.15 m/s at η = 5
    assert margin_map.region_ray([0.01, 0.0], lo, hi, 0.0, 5.0) == pytest.approx(0.15)
    assert margin_map.region_ray([0.01, 0.0], lo, hi, np.pi / 2, 5.0) == pytest.approx(0.05)
    assert margin_map.region_ray([0.01, 0.0], lo, hi, np.pi, 5.0) == pytest.approx(0.15)
    diag = margin_map.region_ray([0.01, 0.0], lo, hi, -np.pi / 4, 5.0)  # y hits lo first: 5 · 0.03 · √2
    assert diag == pytest.approx(5 * 0.03 * np.sqrt(2))
    assert margin_map.region_ray([0.05, 0.0], lo, hi, 0.0, 5.0) == 0.0  # already outside


def _results(eta=5.0, mass=5.0):
    """A synthetic impulse sweep: schemes nominal / restriction (a traced slope axis) x observer (a static axis),
    4 directions, 1 phase, impulses 0 ... 1 N s. Survival: J ≤ limit(scheme, direction), with one violation."""
    comps, slopes = ["none", "observer"], [0.0, 0.1]
    dirs, J = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2]), np.linspace(0.0, 1.0, 11)
    C, S, D, M = (a.ravel() for a in np.meshgrid(np.arange(2), slopes, dirs, J, indexing="ij"))
    limit = 0.3 + 0.2 * (S > 0) + 0.1 * C + 0.1 * (D == np.pi)
    survived = M <= limit + 1e-9
    survived[(C == 0) & (S == 0) & (D == 0) & np.isclose(M, 0.9)] = True  # one survivor above the first failure
    dv = M / mass
    u = np.stack([np.cos(D), np.sin(D)], -1)
    xu0 = np.array([0.01, 0.0])
    xu = xu0 + dv[:, None] * u / eta
    n = M.size
    outcome = {"survived": survived, "fallen": ~survived, "mpc_failed": np.zeros(n, bool), "delta_v": dv,
               "xu_x": xu[:, 0], "xu_y": xu[:, 1], "region_lo_x": np.full(n, -0.02), "region_lo_y": np.full(n, -0.03),
               "region_hi_x": np.full(n, 0.04), "region_hi_y": np.full(n, 0.01)}
    params = {"robust.compensation": C.astype(float), "robust.restriction_slope": S, "impulse.direction": D,
              "impulse.phase": np.full(n, 0.2), "impulse.impulse": M}
    axes = [{"name": "robust.compensation", "values": comps, "static": True},
            {"name": "robust.restriction_slope", "values": slopes, "static": False},
            {"name": "impulse.direction", "values": dirs.tolist(), "static": False},
            {"name": "impulse.impulse", "values": J.tolist(), "static": False}]
    manifest = {"name": "synthetic", "axes": axes, "task": {"success": "survived"}}
    return Results(Path("."), manifest, np.arange(n), C.astype(int), params, {}, outcome, [])


def test_margins_per_scheme_with_the_lip_prediction():
    res = _results()
    found = margin_map.margins(res, "impulse.impulse", lip=margin_map.impulse_prediction(5.0))
    by = {(m.scheme, round(np.degrees(m.direction))): m for m in found}
    assert sorted({m.scheme for m in found}) == ["nominal", "observer", "observer+restriction", "restriction"]
    assert [m.scheme for m in found][:4] == ["nominal"] * 4  # nominal first
    assert by["nominal", 0].largest == pytest.approx(0.3) and by["nominal", 0].violations == 1
    assert by["nominal", 180].largest == pytest.approx(0.4) and by["restriction", 90].largest == pytest.approx(0.5)
    assert by["observer+restriction", 180].largest == pytest.approx(0.7)
    # Prop. 4 in impulse: m η (hi_x − x_u⁰) = 5 · 5 · 0.03 forward, 5 · 5 · 0.01 to the left
    assert by["nominal", 0].lip == pytest.approx(0.75) and by["restriction", 90].lip == pytest.approx(0.25)
    assert by["observer", 270].lip == pytest.approx(5 * 5 * 0.03)
    text = margin_map.table(found, unit="N s", prop7={0.1: 0.02})
    assert text.count("\n") == 5 and "| nominal | 0.20 | 0.3 *1 (0.75) |" in text and text.count("| 0.02 |") == 2
    fig = margin_map.draw([("impulse [N s]", found)], title="synthetic")
    assert len([ax for ax in fig.axes if ax.get_title()]) == 1
    # a constant prediction (the box's static bound) and a saturated series
    flat = margin_map.margins(res, "impulse.impulse", lip=margin_map.constant(3.9))
    assert {m.lip for m in flat} == {3.9}
    assert margin_map.scheme_name({"robust.compensation": "observer", "footstep_placement.automatic": "True",
                                   "robust.restriction_slope": "0"}) == "observer+placement"

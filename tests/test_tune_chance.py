"""The chance-constrained tuner (ismpc_jax.tune with a target failure): CVaR surrogate, certification, CLI."""

import json
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import cli, config, stats, tune

from test_tune import TINY

ROOT = Path(__file__).resolve().parents[1]
CHANCE = {"tune": {**TINY["tune"], "target_failure": 0.5, "training_fraction": 1.0, "chunk": 2},
          "config": TINY["config"]}  # CVaR at α = 0.5: with B = 3 the largest x (weight 2/3) and half the second


@pytest.fixture(scope="module")
def chance():
    spec = tune.spec_from_dict(CHANCE)
    cfg = config.cast(spec.base)
    keys = tune.training_keys(spec)
    return spec, cfg, keys, tune.value_and_grad_fn(spec, cfg, keys)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_cvar_is_the_mean_of_the_worst_share_under_jit_and_vmap(dtype):
    x = jnp.asarray([0.3, 2.0, 0.0, 1.0], dtype)
    f = jax.jit(tune.cvar)
    assert float(f(x, 0.25)) == pytest.approx(2.0)  # the worst draw
    assert float(f(x, 0.5)) == pytest.approx(1.5)  # the worst two
    assert float(f(x, 0.375)) == pytest.approx((2.0 + 0.5 * 1.0) / 1.5)  # the worst one and a half
    assert float(f(x, 1.0)) == pytest.approx(float(jnp.mean(x)))
    assert float(f(x, 0.1)) == pytest.approx(2.0)  # αB < 1: the maximum
    assert f(x, 0.5).dtype == dtype
    batched = jax.vmap(tune.cvar, in_axes=(0, None))(jnp.stack([x, x[::-1]]), 0.5)
    np.testing.assert_allclose(batched, [1.5, 1.5], rtol=1e-6)
    # its gradient is the CVaR weights: 1/(αB) on the worst, the remainder on the next
    np.testing.assert_allclose(jax.grad(tune.cvar)(x, 0.375), [0.0, 1 / 1.5, 0.0, 0.5 / 1.5], rtol=1e-6)


def test_cvar_gradient_through_the_closed_loop_matches_central_differences(chance):
    """d J / d r of the chunked CVaR objective (per-draw implicit gradients, padded chunks), float64."""
    spec, cfg, keys, vg = chance
    r0, h = 0.02, 1e-6
    (J, aux), g = vg(jnp.array([r0]))
    x = np.log1p(np.asarray(aux["violation"]) / spec.violation_scale)
    assert float(J) == pytest.approx(spec.violation_weight * float(tune.cvar(jnp.asarray(x), 0.5))
                                     + spec.area_weight * float(aux["area"]), rel=1e-12)
    assert float(jnp.max(aux["violation"])) > spec.violation_scale  # the CVaR term is active
    (Jp, _), _ = vg(jnp.array([r0 + h]))
    (Jm, _), _ = vg(jnp.array([r0 - h]))
    fd = float((Jp - Jm) / (2 * h))
    area_slope = float(jax.grad(lambda r: tune.conservativeness(cfg, r))(r0))
    assert abs(float(g[0]) - spec.area_weight * area_slope) > 1.0
    assert float(g[0]) == pytest.approx(fd, rel=5e-4)


def test_chunked_evaluation_equals_the_whole_batch_objective(chance):
    """The chunks (B = 3 draws in padded chunks of 2, per-draw gradients) give the whole batch's J and violations."""
    spec, cfg, keys, vg = chance
    theta = jnp.array([0.02])
    (J1, a1), _ = vg(theta)
    J0, a0 = jax.jit(lambda th: tune.objective(spec, cfg, th, keys))(theta)
    assert a1["violation"].shape == (3,) and float(J1) == pytest.approx(float(J0), rel=1e-10)
    np.testing.assert_allclose(np.asarray(a1["violation"]), np.asarray(a0["violation"]), rtol=1e-8, atol=1e-12)
    assert bool(jnp.all(a1["status_ok"]))


def test_training_and_certification_keys_are_disjoint_by_index():
    keys = np.asarray(tune.indexed_keys(7, 0, 5000))
    assert len({tuple(k) for k in keys}) == 5000
    np.testing.assert_array_equal(np.asarray(tune.indexed_keys(7, 1000, 10)), keys[1000:1010])  # a key is its index's


def _bernoulli(p_of_r):
    """failure(θ, keys): draw b fails with probability p(r) (known), from its own key."""
    def failure(theta, keys):
        u = jax.vmap(lambda k: jax.random.uniform(k))(keys)
        return u < p_of_r(theta[0])
    return jax.jit(failure)


def _certify_many(failure, runs, **kw):
    return [tune.certify(failure, np.array([0.01]), seed=m, start=0, chunk=256,
                         raise_margin=lambda th: th * 1.25, **kw) for m in range(runs)]


def test_the_certificate_errs_at_most_beta_over_many_rounds():
    """A failure probability p = 1.03 ε at every r (raising the margin never helps: every round tests p > ε):
    the share of runs that certify (wrongly) stays ≤ β within 3 binomial standard deviations, with
    Bonferroni over the rounds; testing each round at β instead errs about twice as often."""
    eps, conf, rounds, n, runs = 0.1, 0.8, 4, 200, 400
    failure = _bernoulli(lambda r: 1.03 * eps)
    beta = 1 - conf
    tolerance = beta * runs + 3 * np.sqrt(runs * beta * (1 - beta))
    wrong = sum(c.certified for c in _certify_many(failure, runs, target_failure=eps, confidence=conf, draws=n,
                                                   rounds=rounds))
    assert wrong <= tolerance, (wrong, tolerance)
    # the same rounds each tested at β (confidence 1 − Rβ splits to 1 − β per round): no multiplicity correction
    loose = sum(c.certified for c in _certify_many(failure, runs, target_failure=eps, confidence=1 - beta * rounds,
                                                   draws=n, rounds=rounds))
    assert loose > tolerance, (loose, tolerance)


def test_the_certificate_has_power_and_reports_every_round():
    """p(r) = 0.3 e^{−r/0.01}: from r = 0.01 (p = 0.11 > ε = 0.05) the margin rule raises r until U ≤ ε."""
    failure = _bernoulli(lambda r: 0.3 * jnp.exp(-r / 0.01))
    c = tune.certify(failure, np.array([0.01]), target_failure=0.05, confidence=0.95, draws=2000, rounds=5, seed=1,
                     start=100, chunk=512, raise_margin=lambda th: th * 1.5)
    assert c.certified and c.verdict == "certified"
    assert len(c.rounds) >= 2 and not c.rounds[0].certified
    assert [r.first_draw for r in c.rounds] == [100 + 2000 * j for j in range(len(c.rounds))]
    for rnd in c.rounds:
        assert rnd.upper == pytest.approx(stats.upper_bound(rnd.failures, rnd.draws, 1 - 0.05 / 5))
        assert 0.3 * np.exp(-rnd.r / 0.01) < 0.05 or not rnd.certified  # no wrong certificate here
    d = c.as_dict()
    assert d["verdict"] == "certified" and len(d["rounds"]) == len(c.rounds) and d["per_round_confidence"] == 0.99


@pytest.mark.parametrize("flags, match", [
    (["--target-failure", "0"], r"target_failure = 0.0 \(--target-failure\): must be a number in \(0, 1\)"),
    (["--target-failure", "1.2"], r"target_failure = 1.2 \(--target-failure\): must be a number in \(0, 1\)"),
    (["--target-failure", "0.01", "--confidence", "1.0"], r"confidence = 1.0 \(--confidence\): must be a number in \(0, 1\)"),
    (["--target-failure", "0.01", "--confidence", "0.95", "--certify-draws", "100"],
     r"certify_draws = 100 \(--certify-draws\): too few to ever certify.*needs certify_draws >= 408"),
    (["--target-failure", "0.01", "--certify-draws", "407"], r"certify_draws = 407 .*needs certify_draws >= 408"),
    (["--confidence", "0.9"], r"need --target-failure"),
])
def test_cli_rejects_bad_chance_input_before_anything_runs(tmp_path, capsys, flags, match):
    path = tmp_path / "t.toml"
    path.write_text(_toml({**TINY["tune"], "steps": 1, "base": str(ROOT / "configs" / "nao_robust_prop7.toml")},
                          TINY["config"]))
    code = cli.main(["tune", str(path), "--out", str(tmp_path / "out"), *flags])
    err = capsys.readouterr().err
    assert code == 2, err
    assert re.search(match, err), err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_a_parameter_that_is_not_traced_is_rejected():
    for path, match in (("mpc.control_horizon", "static field"), ("robust.observer_rate", "static field"),
                        ("robust.observer_poles", "only acts with robust.compensation = 'observer'")):
        data = {"tune": {**CHANCE["tune"], "params": ["robust.restriction_slope", path], "initial": []},
                "config": CHANCE["config"]}
        with pytest.raises(tune.TuneError, match=match):
            tune.spec_from_dict(data)


def test_min_certify_draws_is_the_smallest_n_that_can_certify():
    for eps, conf in ((0.01, 0.95), (0.2, 0.9), (0.05, 0.99)):
        n = tune.min_certify_draws(eps, conf)
        assert stats.upper_bound(0, n, conf) <= eps < stats.upper_bound(0, n - 1, conf)
        assert n == int(np.ceil(np.log(1 - conf) / np.log(1 - eps)))


def _toml(t, c):
    def v(x):
        return json.dumps(x)
    lines = ["[tune]"] + [f"{k} = {v(x)}" for k, x in t.items()] + ["[config]"] + [f"{k} = {v(x)}" for k, x in c.items()]
    return "\n".join(lines) + "\n"


def test_cli_tunes_and_certifies_end_to_end(tmp_path, capsys, chance):
    """ismpc tune --target-failure on the tiny case: result.json with every round, disjoint key ranges, the verdict."""
    t = {**CHANCE["tune"], "base": str(ROOT / "configs" / "nao_robust_prop7.toml"), "steps": 6,
         "bisection_iterations": 0, "training_fraction": 0.5}
    t.pop("target_failure")
    path = tmp_path / "t.toml"
    path.write_text(_toml(t, CHANCE["config"]))
    code = cli.main(["tune", str(path), "--out", str(tmp_path / "out"), "--target-failure", "0.2", "--confidence", "0.9",
                     "--certify-draws", "16", "--certify-rounds", "2", "--certify-chunk", "8", "--quiet"])
    out = capsys.readouterr().out
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert code == (0 if res["verdict"] == "certified" else 1), out
    assert res["verdict"] in out and res["target_failure"] == 0.2 and res["confidence"] == 0.9
    rounds = res["certification"]["rounds"]
    assert 1 <= len(rounds) <= 2 and res["training"]["key_indices"] == [0, 3]
    assert [r["key_indices"] for r in rounds] == [[3 + 16 * j, 19 + 16 * j] for j in range(len(rounds))]
    for r in rounds:
        assert r["upper"] == pytest.approx(stats.upper_bound(r["failures"], 16, 1 - 0.1 / 2))
        assert r["certified"] == (r["upper"] <= 0.2)
    assert res["upper_bound"] == rounds[-1]["upper"] and res["certified"]["r"] == rounds[-1]["r"]
    assert rounds[0]["r"] == res["tuned"]["r"]
    if len(rounds) == 2:
        assert rounds[1]["r"] == pytest.approx(max(1.25 * rounds[0]["r"], 0.0025))
    for name in ("config.toml", "tune.toml", "history.npz", "summary.json", "tune.md", "tune.png"):
        assert (tmp_path / "out" / name).exists()
    again = tune.load_spec(tmp_path / "out" / "tune.toml")  # the saved declaration reloads, target included
    assert again.target_failure == 0.2 and again.certify_draws == 16


def test_several_parameters_lay_out_theta_project_it_and_scale_their_steps():
    """r, the margin and the observer poles (a vector) in one θ: layout, nested initial values, projection, steps."""
    data = {"tune": {**CHANCE["tune"], "params": ["robust.restriction_slope", "robust.restriction_margin",
                                                  "robust.observer_poles"],
                     "initial": [0.01, 0.002, [-20.0, -21.0, -22.0, -23.0, -24.0]], "step_scale": [1.0, 0.5, 1000.0]},
            "config": {**CHANCE["config"], "robust.compensation": "observer", "robust.restriction": "saturated"}}
    spec = tune.spec_from_dict(data)
    assert tune.parameter_sizes(spec.base, spec.params) == (1, 1, 5) and spec.initial[2:] == (-20, -21, -22, -23, -24)
    np.testing.assert_array_equal(tune.step_scales(spec), [1, 0.5, 1000, 1000, 1000, 1000, 1000])
    theta = jnp.asarray([-0.01, 0.5, -20.0, 3.0, -22.0, -0.5, -24.0])
    p = np.asarray(tune.project(spec, theta))
    np.testing.assert_allclose(p, [0.0, 0.025, -20.0, -1.0, -22.0, -1.0, -24.0])  # r ≥ 0, margin ≤ d/2, poles ≤ −1
    c = jax.jit(lambda th: tune.with_params(config.cast(spec.base), spec.params, th))(jnp.asarray(p))
    np.testing.assert_allclose(np.asarray(c.robust.observer_poles), p[2:])
    assert float(c.robust.restriction_margin) == pytest.approx(0.025) and float(c.robust.restriction_slope) == 0.0
    bad = {"tune": {**data["tune"], "step_scale": [1.0, 0.0, 1.0]}, "config": data["config"]}
    with pytest.raises(tune.TuneError, match=r"step_scale = \[1.0, 0.0, 1.0\]: must give one finite number > 0"):
        tune.spec_from_dict(bad)
    short = {"tune": {**data["tune"], "initial": [0.01, 0.002, -20.0]}, "config": data["config"]}
    with pytest.raises(tune.TuneError, match=r"one value per params entry, per element for a vector field \(7 in all"):
        tune.spec_from_dict(short)

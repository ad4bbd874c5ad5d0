"""The 3-D IS-MPC on uneven ground (Sect. 8.2): the 3-D LIP (3.21), the box (8.1), the z stability row (8.2)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, constraints, ismpc, lip, schemes
from ismpc_jax.config import ConfigError
from ismpc_jax.schemes import StepOptions, vertical
from ismpc_jax.terrain_walk import box_records
from terrain_helpers import COM_HEIGHT, ETA, G
import terrain_helpers

TOML = terrain_helpers.TOML + """[simulation]
duration = 8.0
"""

UP = 0.05  # a step up onto a platform, four footsteps on it, and down again


def stairs(height=UP):
    """(N, 4) footsteps (x, y, z, θ): the right foot swings first, the left supports first, 0.2 m steps."""
    x = [0.0, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.6]
    z = [0.0, 0.0, 0.0, height, height, height, height, 0.0, 0.0, 0.0, 0.0]
    y = [-0.09 if i % 2 == 0 else 0.09 for i in range(len(x))]
    return np.stack([x, y, z, np.zeros(len(x))], axis=-1)


@pytest.fixture(scope="module")
def cfg():
    return vertical.given_footsteps(config.loads(TOML), stairs())


def _derivative(s, u, eta):
    """(3.21) in z with the ZMP velocity u as input: (ż_c, z̈_c, ż_z)."""
    return np.array([s[1], eta**2 * (s[0] - s[2]) - G, u])


def _rk4(state, zmp_velocity, eta, duration, n):
    """Fine RK4 integration of (3.21) in z with a constant ż_z over ``duration`` (n steps)."""
    s, h = np.array(state, float), duration / n
    for _ in range(n):
        k1 = _derivative(s, zmp_velocity, eta)
        k2 = _derivative(s + h / 2 * k1, zmp_velocity, eta)
        k3 = _derivative(s + h / 2 * k2, zmp_velocity, eta)
        k4 = _derivative(s + h * k3, zmp_velocity, eta)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_vertical_step_matches_an_integration_of_3_21():
    state = np.array([0.80, 0.05, 0.02])
    for u in (0.0, 0.3, -0.2):
        exact = np.asarray(lip.vertical_step(state, u, ETA, 0.1, G))
        np.testing.assert_allclose(exact, _rk4(state, u, ETA, 0.1, 200), atol=1e-12)
    # at rest iff z_c − z_z = g/η²
    rest = np.array([0.1 + COM_HEIGHT, 0.0, 0.1])
    np.testing.assert_allclose(np.asarray(lip.vertical_step(rest, 0.0, ETA, 0.5, G)), rest, atol=1e-12)


def _constant_timeline(height, C):
    """A timeline whose box centres sit at z = height for samples 0…C (the anticipative tail reads only these)."""
    n = C + 1
    zeros = jnp.zeros(n)
    return ismpc.Timeline(zeros, zeros.astype(jnp.int32), zeros, zeros.astype(bool), jnp.full((n, 1), height), zeros,
                          jnp.zeros((n, 1)))


@pytest.mark.parametrize("tail", ["truncated", "anticipative"])
def test_z_stability_row_keeps_the_com_height_bounded(tail):
    """ż_z that meet (8.2) keep z_c − z_z at g/η² over a long integration of (3.21); 1 mm/s off, it diverges.

    After T_c the ZMP is what the tail assumes: held where it is (truncated), or at the box centre (anticipative).
    """
    C, delta = 10, 0.1
    state = np.array([0.78, 0.1, 0.01])  # not at rest: z_u − z_z − g/η² ≠ 0
    held = 0.03  # the box centre the anticipative tail assumes after T_c
    a = np.asarray(constraints.stability_weights(ETA, delta, C, tail))
    zu = state[0] + state[1] / ETA
    b = float(constraints.stability_rhs(jnp.array([zu]), jnp.array([state[2]]), _constant_timeline(held, C), ETA,
                                        delta, C, C, tail, "truncated", jnp.array([-G]))[0])
    u0 = 0.05 * np.random.default_rng(0).standard_normal(C)
    u0[-1] = (b - a[:-1] @ u0[:-1]) / a[-1]  # aᵀU = b

    def deviation(offset):
        s = state
        for i, ui in enumerate(u0):
            s = _rk4(s, ui + (offset if i == 0 else 0.0), ETA, delta, 50)
        if tail == "anticipative":
            s[2] = held
        s = _rk4(s, 0.0, ETA, 2.0, 1000)
        # the unstable part z_u − z_z − g/η² (the stable part decays on its own), and z_c − z_z − g/η²
        return s[0] + s[1] / ETA - s[2] - COM_HEIGHT, s[0] - s[2] - COM_HEIGHT

    unstable, height = deviation(0.0)
    assert abs(unstable) < 1e-6 and abs(height) < 1e-3
    unstable, height = deviation(1e-3)
    assert abs(unstable) > 0.1 and abs(height) > 0.05


def _walk_records(cfg, dtype=None):
    """(outputs, the box (8.1)'s centre z, its reduced x, y half sizes, the swing tuple of _swing_records) per step."""
    box = box_records(cfg)

    def reduce(carry, state, out, detail):
        carry, r = box(carry, state, out, detail)
        return carry, (r, _swing_records(state, out, detail))

    r, swing = ismpc.rollout(cfg, reduce=reduce, dtype=dtype).records
    return r.output, r.height_center, r.half_size, swing


def _swing_records(state, out, detail):
    """(swing pose, step count, step start, next double support start, support side, time) of a step."""
    g = state.gait
    return out.swing, g.step_count, g.step_start, detail.plan.ds_start[0], g.support_side, out.time


_records = jax.jit(_walk_records)
_records32 = jax.jit(lambda cfg: _walk_records(cfg, jnp.float32))


def _check_walk(cfg, out, z_box, half, atol):
    assert not bool(np.any(np.asarray(out.failed)))
    assert set(np.unique(np.asarray(out.status)).tolist()) == {int(ismpc.qp.Status.SOLVED)}
    zmp, com = np.asarray(out.zmp, float), np.asarray(out.com, float)
    assert zmp.shape == com.shape == (out.time.shape[0], 3)
    # (8.1): x, y in the reduced box, rotated into the support frame; z within d_zz/2 of the box's z_f
    c, s = np.cos(np.asarray(out.box_angle)), np.sin(np.asarray(out.box_angle))
    rel = zmp[:, :2] - np.asarray(out.box_center)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)
    assert np.all(np.abs(local) <= np.asarray(half) + atol)
    assert np.all(np.abs(zmp[:, 2] - np.asarray(z_box)) <= cfg.terrain.vertical_zmp_box / 2 + atol)
    return zmp, com


@pytest.fixture(scope="module")
def walk(cfg):
    return _records(cfg)


def test_walk_up_and_down_a_step(cfg, walk):
    """Feasible throughout, the ZMP inside (8.1), the CoM height z_f + g/η² within 3 mm on each level.

    On each level means from 1 s after the support moved onto it until 0.7 s before the next
    double support, from which the anticipative tail prepares the next height.
    """
    out, z_box, half, _ = walk
    zmp, com = _check_walk(cfg, out, z_box, half, 1e-3)
    k = np.round(np.asarray(out.time) / cfg.mpc.sampling_time).astype(int)  # t = 0.1 k
    # the box is reduced as in (8.1): d̃ = d (1 − d_zz/(2 z_c^min)) with z_c^min = g/η², Δx_c = 0
    np.testing.assert_allclose(np.asarray(half)[-1], 0.045 * (1 - 0.015 / COM_HEIGHT), rtol=1e-9)
    # supports (0.8 s steps, the last 0.3 s double support): ground until 2.4, the platform 2.4–5.6, ground after
    on = (k >= 34) & (k <= 46)
    off = k >= 66
    before = k <= 14
    assert on.sum() == 13 and off.sum() == 14 and before.sum() == 15
    assert np.all(np.abs(com[on, 2] - (UP + COM_HEIGHT)) < 3e-3)
    assert np.all(np.abs(com[off, 2] - COM_HEIGHT) < 3e-3)
    assert np.all(np.abs(com[before, 2] - COM_HEIGHT) < 3e-3)
    assert com[on, 2].min() > COM_HEIGHT + 0.6 * UP  # it did climb (a flat-ground run would fail this)
    # z_c − z_z stays near g/η² (the 3-D LIP's equilibrium): the CoM height is bounded w.r.t. the ZMP
    assert np.all(np.abs(com[:, 2] - zmp[:, 2] - COM_HEIGHT) < 0.03)
    assert float(np.abs(zmp[on, 2] - UP).max()) < 3e-3  # β pulls z_z to z_f


def test_float32_walk_matches_float64(cfg, walk):
    out, z_box, half, _ = _records32(cfg)
    assert out.com.dtype == jnp.float32
    _, com32 = _check_walk(cfg, out, z_box, half, 2e-3)
    com64 = np.asarray(walk[0].com)
    assert float(np.abs(com32 - com64).max()) < 5e-3


def test_vmap_over_heights_and_weights_matches_single_runs(cfg, walk):
    feet = np.stack([stairs(UP), stairs(0.08), stairs(UP), stairs(UP)])
    feet[3, 5, 2] = np.nan  # a bad height (config.load refuses it; traced data is not checked): that instance fails
    higher = vertical.given_footsteps(cfg, feet[1])
    variants = [cfg, higher, config.override(cfg, {"terrain.height_weight": 100.0}), cfg]
    out = jax.jit(jax.vmap(lambda c, f: _records(vertical.given_footsteps(c, f))[0]))(config.stack(variants),
                                                                                      jnp.asarray(feet))
    batched = np.asarray(out.com)
    np.testing.assert_allclose(batched[0], np.asarray(walk[0].com), atol=1e-9)
    for i in (1, 2):
        np.testing.assert_allclose(batched[i], np.asarray(_records(variants[i])[0].com), atol=1e-9)
    # the platform height shows in the CoM height; β changes the walk
    assert float(np.max(batched[1, :, 2] - batched[0, :, 2])) > 0.025
    assert float(np.abs(batched[2] - batched[0]).max()) > 1e-3
    # the bad instance is flagged, its outputs stay finite, its batch-mates are unaffected (compared above)
    assert np.all(np.isfinite(batched))
    assert not np.any(np.asarray(out.failed)[:3]) and bool(np.asarray(out.failed)[3, -1])
    assert int(ismpc.qp.Status.NON_FINITE) in np.asarray(out.status)[3].tolist()


def test_grad_of_com_height_wrt_platform_height_matches_central_differences(cfg):
    """d/dh of the CoM height after a short run through the implicitly differentiated QPs, float64."""
    short = config.override(cfg, {"simulation.duration": 2.0})
    base = stairs(0.0)

    def loss(h):
        f = jnp.asarray(base).at[3:7, 2].set(h)
        traj = ismpc.simulate(vertical.given_footsteps(short, f), options=StepOptions("factored"))
        return traj.final.lip[2, 0] + jnp.sum(traj.steps.failed)

    value_and_grad = jax.jit(jax.value_and_grad(loss))
    value, grad = value_and_grad(0.05)
    eps = 1e-5
    fd = (float(value_and_grad(0.05 + eps)[0]) - float(value_and_grad(0.05 - eps)[0])) / (2 * eps)
    assert float(grad) > 0.1  # the CoM rises with the platform
    assert float(grad) == pytest.approx(fd, rel=1e-3, abs=1e-5)


def test_periodic_vertical_tail_is_refused_with_the_reason():
    with pytest.raises(ConfigError, match=r"terrain\.vertical_tail = 'periodic'.*cyclic"):
        config.loads(TOML.replace("[terrain]\n", '[terrain]\nvertical_tail = "periodic"\n'))
    cfg = config.loads(TOML.replace("[terrain]\n", '[terrain]\nvertical_tail = "truncated"\n'))
    assert cfg.terrain.vertical_tail == "truncated"


def test_config_selects_the_scheme_and_checks_its_inputs(cfg):
    assert schemes.scheme_name(cfg) == "ismpc3d"
    assert schemes.scheme_name(config.override(cfg, {"terrain.enabled": False})) == "ismpc"
    with pytest.raises(ConfigError, match="footstep_placement.automatic"):
        schemes.scheme_name(config.override(cfg, {"footstep_placement.automatic": True}))
    with pytest.raises(ConfigError, match="mpc.scheme"):
        schemes.scheme_name(config.override(cfg, {"mpc.scheme": "standard"}))
    with pytest.raises(ConfigError, match="footstep_heights has 3 entries"):
        ismpc.prepare(config.override(cfg, {"terrain.footstep_heights": [0.0, 0.0, 0.1]}))
    with pytest.raises(ConfigError, match="robust.compensation = 'observer'"):
        ismpc.prepare(config.override(cfg, {"robust.compensation": "observer"}))
    with pytest.raises(ConfigError, match=r"shape \(3, 3\)"):
        vertical.given_footsteps(cfg, np.zeros((3, 3)))
    # the planner's padded (capacity, 4) and count: rows past count repeat the last footstep
    padded = np.concatenate([stairs(), np.full((3, 4), 9.0)])
    used = vertical.given_footsteps(cfg, padded, count=len(stairs()))
    np.testing.assert_array_equal(np.asarray(used.footsteps.x)[-4:], [1.6] * 4)
    np.testing.assert_array_equal(np.asarray(used.terrain.footstep_heights), list(stairs()[:, 2]) + [0.0] * 3)
    assert ismpc.qp_size(cfg) == (30, 33)
    lip0 = np.asarray(ismpc.initial_state(config.override(cfg, {"terrain.footstep_heights": [0.1] * 11})).lip)
    np.testing.assert_allclose(lip0[2], [0.1 + COM_HEIGHT, 0.0, 0.1])


def test_planar_config_runs_the_planar_scheme_unchanged(cfg):
    """terrain.* other than enabled do not touch a planar run: bitwise the same outputs, zmp still (K, 2)."""
    base = config.override(cfg, {"terrain.enabled": False, "terrain.footstep_heights": [],
                                 "simulation.duration": 2.4})
    other = config.override(base, {"terrain.height_weight": 7.0, "terrain.vertical_zmp_box": 0.05,
                                   "terrain.com_displacement": 0.02, "terrain.min_com_height": 0.5})
    assert schemes.scheme_name(base) == "ismpc"
    run = jax.jit(ismpc.simulate)
    a, b = run(base), run(other)
    assert a.steps.zmp.shape[-1] == 2 and a.steps.com.shape[-1] == 3
    assert not bool(a.final.failed)
    for leaf_a, leaf_b in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(leaf_a), np.asarray(leaf_b))


def test_planar_disturbances_act_on_x_and_y_only(cfg):
    """A planar w (2,) and push (2, 3) reach the 3-D plant on x and y; z sees none (``ismpc.on_axes``)."""
    c = config.cast(cfg)
    scheme, model = schemes.get("ismpc3d"), ismpc.prepare(c)
    state = ismpc.initial_state(c).lip
    np.testing.assert_array_equal(np.asarray(ismpc.on_axes(jnp.ones((2, 3)), 3)), [[1.0] * 3] * 2 + [[0.0] * 3])
    assert ismpc.on_axes(jnp.ones(2), 2).shape == (2,) and ismpc.on_axes(None, 3) is None
    u = jnp.array([0.1, 0.0, 0.05])
    pushed = scheme.integrate(c, model, state, u, jnp.array([0.5, -0.3]), 0.1)
    calm = scheme.integrate(c, model, state, u, jnp.zeros(3), 0.1)
    np.testing.assert_array_equal(np.asarray(pushed), np.asarray(scheme.integrate(c, model, state, u, ismpc.on_axes(
        jnp.array([0.5, -0.3]), 3), 0.1)))
    assert float(jnp.abs(pushed[:2, 1] - calm[:2, 1]).max()) > 1e-2
    np.testing.assert_array_equal(np.asarray(pushed[2]), np.asarray(calm[2]))
    np.testing.assert_allclose(np.asarray(calm[2]), np.asarray(lip.vertical_step(state[2], 0.05, model.eta, 0.1, G)))


def test_swing_foot_goes_between_the_footstep_heights_with_the_plans_apex(cfg, walk):
    """StepOutput.swing on uneven ground is planner.swing_trajectory from z_f^{k−1} to z_f^{k+1} with apex h_{k+1},
    timed over the single support; it rests before the first step and once no footstep is left."""
    from ismpc_jax.planner import swing_trajectory

    f = stairs()
    apex = np.array([0.0, 0.0] + [0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.02, 0.04, 0.06])

    # the apexes' run: its own program (terrain.swing_apexes (N,) against the empty one of cfg)
    run = jax.jit(lambda c: ismpc.rollout(c, reduce=lambda carry, *step: (carry, _swing_records(*step))).records)

    def expected(records, apex):
        _, count, start, ds_start, side, time = records
        rows, swinging = [], []
        for i in range(len(time)):
            k = int(count[i])
            if side[i] == 0 or k + 1 > len(f) - 1:
                rows.append(f[max(k - 1, 0)])
                continue
            s = np.clip((time[i] - start[i]) / (ds_start[i] - start[i]), 0.0, 1.0)
            rows.append(np.asarray(swing_trajectory(jnp.asarray(f[k - 1]), jnp.asarray(f[k + 1]), apex[k + 1], s)))
            swinging.append(k)
        return np.stack(rows), swinging

    records = [np.asarray(a) for a in run(vertical.given_footsteps(cfg, f, apex=apex))]
    swing, count = records[0], records[1]
    want, swinging = expected(records, apex)
    np.testing.assert_allclose(swing, want, atol=1e-9)
    assert set(swinging) == set(range(1, len(f) - 1))  # every step swings, nothing after the last footstep
    # up onto the platform (k = 2: entry 1 at 0 → entry 3 at 0.05) the sole lifts off the ground, rises above the
    # platform and lands on it; between two footsteps on it (k = 4) it stays above it
    up = swing[count == 2, 2]
    assert up[0] == 0.0 and up.max() > UP and up[-1] == pytest.approx(UP, abs=1e-9)
    assert np.all(swing[count == 4, 2] >= UP - 1e-9) and swing[count == 4, 2].max() > UP
    # without the plan's apexes the apex is gait.step_height: cfg walks f = stairs() already (the walk fixture's run,
    # whose reduction records the same swing tuple)
    assert np.size(cfg.terrain.swing_apexes) == 0
    plain = [np.asarray(a) for a in walk[3]]
    np.testing.assert_allclose(plain[0], expected(plain, np.full(len(f), float(cfg.gait.step_height)))[0], atol=1e-9)

"""The two-mass model (Sect. 3.5, 9.1) and IS-MPC on it (Sect. 9.2): helpers against first principles, the scheme
against basic IS-MPC at m = 0, a batch over the mass fraction in float32 and float64, gradients in the fraction."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, ismpc, lip, schemes, two_mass
from ismpc_jax.config import ConfigError
from ismpc_jax.schemes import standard
from ismpc_jax.schemes import two_mass as scheme
from two_mass_helpers import ACCURATE, check_fraction_gradient
from xla_env import RUN_BOUND

G = 9.81
CONFIG = "configs/nao_two_mass.toml"
FRACTIONS = (0.0, 0.15, 0.3, 0.45)
SIM = jax.jit(ismpc.simulate, static_argnames=("steps", "differentiable"))


def _cfg(**changes):
    cfg = config.load(CONFIG)
    return config.override(cfg, changes) if changes else cfg


def test_total_zmp_is_the_moment_balance_of_two_point_masses():
    """(3.32) with the ratio m(z̈_m + g)/(M(z̈_M + g)) zeroes the moment balance (3.24) of two moving point masses."""
    M, m, z_M = 3.5, 1.5, 0.25

    def primary(t):  # constant height (Sect. 3.5's equivalent LIP)
        return jnp.stack([0.02 * jnp.sin(3 * t) + 0.05 * t, 0.03 * jnp.cos(2 * t), z_M + 0 * t])

    def secondary(t):  # any smooth path with a varying height
        return jnp.stack([0.1 * t**2 - 0.02, 0.04 * jnp.sin(4 * t), 0.03 + 0.01 * jnp.sin(5 * t)])

    acc = lambda f: jax.jacfwd(jax.jacfwd(f))  # noqa: E731
    for t in jnp.linspace(0.0, 1.0, 7):
        pM, aM, pm, am = primary(t), acc(primary)(t), secondary(t), acc(secondary)(t)
        zmp_M = pM[:2] - pM[2] * aM[:2] / G  # (3.25) with z̈_M = 0
        zmp_m = two_mass.secondary_zmp(pm, am, G)
        assert np.allclose(zmp_m, pm[:2] - pm[2] * am[:2] / (G + am[2]))
        tot = two_mass.total_zmp(zmp_M, zmp_m, m / M, am[2], G)
        # (3.24) per axis: M z_M ẍ_M − M(g + z̈_M)(x_M − x_tot) + m z_m ẍ_m − m(g + z̈_m)(x_m − x_tot) = 0
        balance = (M * pM[2] * aM[:2] - M * (G + aM[2]) * (pM[:2] - tot)
                   + m * pm[2] * am[:2] - m * (G + am[2]) * (pm[:2] - tot))
        assert np.max(np.abs(balance)) < 1e-12, balance
        # the CoM's own IP ZMP (3.29) is not the total ZMP: the second mass's moment is what the LIP misses
        com = two_mass.whole_body_com(pM, pm, m / M)
        acc_c = (M * aM + m * am) / (M + m)
        zmp_ip = com[:2] - com[2] * acc_c[:2] / (G + acc_c[2])
        assert np.max(np.abs(zmp_ip - tot)) > 1e-5


def test_swing_polynomial_boundary_conditions_apex_and_analytic_derivatives():
    """(9.1): ends at origin and target with zero velocity and acceleration; (9.2): apex z_m^max at mid-swing."""
    origin, target, apex, t_ss = jnp.array([0.1, -0.06]), jnp.array([0.14, 0.065]), 0.02, 0.3
    at = lambda t: two_mass.swing_position(origin, target, apex, t_ss, jnp.asarray(t))  # noqa: E731
    for t, xy in ((0.0, origin), (t_ss, target)):
        pos, _, _ = at(t)
        assert np.allclose(pos[:2], xy, atol=1e-15) and abs(float(pos[2])) < 1e-15
        # one-sided limits inside the swing: the x, y velocity and acceleration vanish, z̈ = −8 z_m^max / t_ss²
        _, vel, acc = at(t + (1e-7 if t == 0 else -1e-7))
        assert np.max(np.abs(vel[:2])) < 1e-9 and np.max(np.abs(acc[:2])) < 1e-4
        assert float(acc[2]) == pytest.approx(-8 * apex / t_ss**2)
    pos, vel, _ = at(t_ss / 2)
    assert float(pos[2]) == pytest.approx(apex) and abs(float(vel[2])) < 1e-15
    assert np.allclose(pos[:2], (origin + target) / 2)
    for t in (0.05, 0.13, 0.22):  # the analytic derivatives against automatic ones
        d1 = jax.jacfwd(lambda s: at(s)[0])(jnp.asarray(t))
        d2 = jax.jacfwd(jax.jacfwd(lambda s: at(s)[0]))(jnp.asarray(t))
        _, vel, acc = at(t)
        assert np.allclose(vel, d1, rtol=1e-12, atol=1e-14) and np.allclose(acc, d2, rtol=1e-12, atol=1e-12)
    # at rest outside the swing
    for t, xy in ((-0.1, origin), (0.5, target)):
        pos, vel, acc = at(t)
        assert np.allclose(pos, jnp.concatenate([xy, jnp.zeros(1)])) and not np.any(vel) and not np.any(acc)
    # (9.3) with the weights of (9.1) (docs/errata.md, eq-9-3): x_f^j (p − k p̈) + x_f^{j−2} (1 − p + k p̈)
    t = 0.1
    pos, _, acc = at(t)
    p, _, ddp = two_mass.quintic(t / t_ss)
    k = pos[2] / (G + acc[2])
    expected = target * (p - k * ddp / t_ss**2) + origin * (1 - p + k * ddp / t_ss**2)
    assert np.allclose(two_mass.secondary_zmp(pos, acc, G), expected, atol=1e-15)


def test_config_selects_the_scheme_and_refuses_what_it_does_not_implement():
    """Fixed footsteps: two_mass; with automatic placement: two_mass_placement (tests/test_two_mass_placement.py)."""
    cfg = _cfg()
    assert schemes.scheme_name(cfg) == "two_mass"
    assert schemes.scheme_name(config.override(cfg, {"footstep_placement.automatic": True})) == "two_mass_placement"
    with pytest.raises(ConfigError, match="terrain.enabled"):
        config.override(cfg, {"terrain.enabled": True})
    with pytest.raises(ConfigError, match="mpc.scheme"):
        config.override(cfg, {"mpc.scheme": "standard"})
    with pytest.raises(ConfigError, match=r"two_mass.secondary_mass_fraction = 1.0: must be in \[0, 1\)"):
        config.override(cfg, {"two_mass.secondary_mass_fraction": 1.0})
    with pytest.raises(ConfigError, match="two_mass.swing_apex = 0.2: must be < g t_ss²/8"):
        config.override(cfg, {"two_mass.swing_apex": 0.2})


def test_the_scheme_reduces_to_basic_ismpc_at_zero_secondary_mass():
    """m = 0 and k_v = 0: the same QPs as IS-MPC, so the same trajectory (float64) to rounding."""
    cfg = _cfg(**{"two_mass.secondary_mass_fraction": 0.0, "two_mass.velocity_gain": 0.0,
                  "simulation.duration": 1.2})
    basic = config.override(cfg, {"two_mass.enabled": False})
    a, b = SIM(cfg), SIM(basic)
    assert int(a.final.failed_step) == -1 and int(b.final.failed_step) == -1
    for name in ("com", "com_velocity", "zmp", "zmp_velocity"):
        x, y = np.asarray(getattr(a.steps, name)), np.asarray(getattr(b.steps, name))
        assert np.max(np.abs(x - y)) < 1e-9, (name, np.max(np.abs(x - y)))
    assert np.array_equal(np.asarray(a.steps.iterations), np.asarray(b.steps.iterations))


@functools.lru_cache(maxsize=2)  # one compile and run per dtype for the tests below
def _batch_run(dtype, fractions):
    cfg = _cfg(**{"simulation.duration": 1.2})
    batch = config.stack([config.override(cfg, {"two_mass.secondary_mass_fraction": f}) for f in fractions])
    # run-bound (float32: 17 of its 24 s at level 0 ran the loop): LLVM level 2 (RUN_BOUND)
    return cfg, jax.jit(jax.vmap(lambda c: ismpc.simulate(c, dtype=dtype)), compiler_options=RUN_BOUND)(batch)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_closed_loop_under_vmap_over_the_mass_fraction(dtype):
    """A batch over m/(m + M): every instance walks, its total ZMP (3.32) stays in the box (9.6), (3.28) holds."""
    fractions = FRACTIONS
    cfg, traj = _batch_run(dtype, fractions)
    s = traj.steps
    assert s.com.dtype == dtype
    assert np.all(np.asarray(traj.final.failed_step) == -1)
    # the total ZMP at t_k in the box at t_k (it was constrained as sample 1 of the previous step)
    rel = np.asarray(s.zmp) - np.asarray(s.box_center)
    ang = np.asarray(s.box_angle)
    local = np.stack([np.cos(ang) * rel[..., 0] + np.sin(ang) * rel[..., 1],
                      -np.sin(ang) * rel[..., 0] + np.cos(ang) * rel[..., 1]], -1)
    tol = 1e-4  # ADMM tolerance (measured: 3e-5 in both dtypes)
    assert np.all(np.abs(local) <= np.asarray(s.box_half) + tol)
    # the secondary mass moves the total ZMP away from the primary's, more the heavier it is
    primary_zmp = np.asarray(s.prediction)[..., 2]  # x_{z,M} after one period, against the total ZMP one step on
    gap = np.max(np.abs(np.asarray(s.zmp)[:, 1:] - primary_zmp[:, :-1]), axis=(1, 2))
    assert gap[0] < 1e-4 and np.all(np.diff(gap) > 1e-3), gap
    # the whole-body CoM height (3.28): (1 − f) z_M while the secondary mass is on the ground
    z = np.asarray(s.com)[:, :, 2]
    f = np.asarray(fractions)[:, None]
    assert np.allclose(np.min(z, axis=1), (1 - f[:, 0]) * cfg.robot.com_height, atol=1e-6)
    assert np.all(z >= (1 - f) * cfg.robot.com_height - 1e-6)
    assert np.allclose(np.max(z[1:] - (1 - f[1:]) * cfg.robot.com_height, axis=1), f[1:, 0] * 0.02, atol=2e-4)


def test_the_whole_body_com_is_smooth_across_double_support_and_lift_off():
    """The legs are relabelled at lift-off (docs/deviations.md#two-mass-relabel): the whole-body CoM (3.28) moves
    like a LIP's CoM through the double support and the switch, while the primary mass jumps by (m/M)(p_1 − p_0).

    Measured (float64, 1.2 s): max |c̈| of the whole-body CoM 1.3 m/s² at 45 %; the secondary mass sliding from the
    landed foot to the lifting one over the double support (the previous model) gave 4.6 m/s² at 30 % (a CoM that
    reverses sideways in the double support), and a relabelling without the primary's shift a 37 mm jump at 30 %.
    """
    cfg, traj = _batch_run(jnp.float64, FRACTIONS)
    s = traj.steps
    delta = float(cfg.mpc.sampling_time)
    com = np.asarray(s.com)[..., :2]  # (B, K, 2)
    acc = np.diff(com, 2, axis=1) / delta**2
    assert np.max(np.abs(acc)) < 2.0, np.max(np.abs(acc), axis=(1, 2))
    # the relabelling: at the switch from p_0 to p_1 (not the initial midpoint's) x_M moves by (m/M)(p_1 − p_0) more
    # than the LIP, the whole-body CoM by its velocity only
    count = np.asarray(s.support_side)
    switch = np.flatnonzero((count[0, 1:] != count[0, :-1]) & (count[0, :-1] != 0))
    assert switch.size >= 1
    k = int(switch[0])  # the step from t_k to t_{k+1} crosses the lift-off
    primary = np.asarray(s.prediction)[..., 0]  # (B, K, 2) x_M at t_{k+1}
    landed, support = np.asarray(s.next_footstep)[:, k, :2], np.asarray(s.support)[:, k, :2]
    mu = np.asarray([float(two_mass.mass_ratio(f)) for f in FRACTIONS])[:, None]
    lip_move = primary[:, k - 1] - primary[:, k - 2]  # x_M's step before the switch: ~ its step over the switch
    assert np.allclose(primary[:, k] - primary[:, k - 1] - lip_move, mu * (landed - support), atol=5e-4)
    assert np.max(np.abs(np.diff(com, axis=1)[:, k])) < 2e-3


def test_gradient_in_the_mass_fraction_matches_central_differences():
    """d loss / d f through the loop (implicit differentiation of each QP in its bounds), float64, default KKT solve.

    The active-set KKT systems are ill-conditioned: diff_regularization 1e-10 alone biased d/df by 1.3e-4 (1e-8:
    2.3 %, 1e-12: 1.2e-6, 1e-15: 3.5e-7); its refinement passes remove that bias (1, 2, 3, 4 = the default: 3.9e-5, 6.0e-6,
    5.4e-7, 2.3e-7; docs/deviations.md#kkt-refinement). Without them this check (rel 3e-6) fails (run on the old code).
    """
    check_fraction_gradient(config.cast(_cfg(**ACCURATE)))


def test_velocity_maps_of_the_cost_match_the_primary_lip():
    """ẋ_M at samples 1…C = Φ s + G U (the k_v term of the cost), against stepping the LIP (5.7)."""
    eta, delta, C = 6.5, 0.01, 12
    rng = np.random.default_rng(3)
    s0, U = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=C))
    Phi = standard.velocity_map(eta, delta, C + 1)[1:]
    G = scheme.velocity_input_map(eta, delta, C)
    state, velocities = s0, []
    for u in U:
        state = lip.step(state, u, eta, delta)
        velocities.append(state[1])
    assert np.allclose(Phi @ s0 + G @ U, np.asarray(velocities), rtol=1e-12, atol=1e-14)

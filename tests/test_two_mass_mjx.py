"""The two-mass scheme (with automatic footstep placement) in the MJX rollout: a reduced NAO-like walk, a batch of two
mass fractions (configs/mjx_nao_two_mass.toml, 1.5 s, float32). One compile for the module (the vmapped rollout)."""

import jax
import numpy as np
import pytest

from ismpc_jax import config, two_mass
from ismpc_jax.config import ConfigError
from ismpc_jax.sim import options, rollout

CONFIG = "configs/mjx_nao_two_mass.toml"
FRACTIONS = (0.0, 0.3)


@pytest.fixture(scope="module")
def walk():
    cfg, opts = options.load(CONFIG)
    cfg, opts = options.override(cfg, opts, {"simulation.duration": 1.5})
    batch = config.stack([options.override(cfg, opts, {"two_mass.secondary_mass_fraction": f})[0] for f in FRACTIONS])
    result = jax.jit(jax.vmap(rollout.rollout, in_axes=(None, 0, None)))(rollout.robot("nao"), batch, opts)
    return cfg, rollout.to_numpy(result)


# the two-mass MJX walk is its own program (~3 min of CI): extended tier (docs/testing.md#tiers)
@pytest.mark.extended
def test_the_two_mass_walk_survives_with_the_zmp_in_the_polygon(walk):
    _, a = walk
    assert not np.any(a["fallen"]) and not np.any(a["mpc_failed"]), a["status"]
    # measured: 100 % at f = 0 and at f = 0.3 (93 % at f = 0.3 while the secondary mass slid between the legs over
    # the double support, before the relabelling at lift-off: docs/deviations.md#two-mass-relabel)
    assert np.all(a["zmp_inside_fraction"] > 0.99), a["zmp_inside_fraction"]
    assert a["tracking_error_ss_rms"][0] < 0.003  # f = 0: the inner loop realizes the motion (measured 1.3 mm)


@pytest.mark.extended
def test_the_controller_places_the_whole_body_com_with_the_secondary_mass_on_the_swing_foot(walk):
    """CoM reference (3.28): p_M + f (p_m − p_M); in single support p_m is the swing foot's (x, y), within tracking."""
    cfg, a = walk
    primary = a["record_mpc_state"][..., 0]  # (B, K, 2) x_M at t_k
    com = a["record_com_reference"][..., :2]
    # f = 0: the LIP's CoM and ZMP
    assert np.max(np.abs(com[0] - primary[0])) < 1e-6
    assert np.max(np.abs(a["record_zmp_reference"][0] - a["record_mpc_state"][0, :, :, 2])) < 1e-6
    f = FRACTIONS[1]
    secondary = primary[1] + (com[1] - primary[1]) / f
    side = a["record_support_side"][1]
    single = ~a["record_double_support"][1].astype(bool) & (side != 0)
    swing = np.where((side > 0)[:, None], a["record_soles"][1][:, 1, :2], a["record_soles"][1][:, 0, :2])
    gap = np.linalg.norm(secondary - swing, axis=-1)
    first = single & (a["record_time"][1] < 0.8)  # the first single support, 0.5-0.8 s
    # measured: 1.4 mm in both single supports (the swing sole's tracking error; 0.24 mm in the first and 5.5 mm in
    # the next while the secondary mass slid between the legs over the double support)
    assert first.sum() == 30 and np.max(gap[first]) < 2e-3, np.max(gap[first])
    assert single.sum() > 50 and np.max(gap[single]) < 1e-2, np.max(gap[single])
    # the nominal ZMP the sim records is the total ZMP (3.32): it differs from the primary's by the secondary's share
    total_gap = np.abs(a["record_zmp_reference"][1] - a["record_mpc_state"][1, :, :, 2])
    assert np.max(total_gap[single]) > 5e-3
    # vertically the CoM reference keeps z̄_c (docs/deviations.md#two-mass-mjx-references)
    assert np.allclose(a["record_com_reference"][..., 2], float(cfg.robot.com_height), atol=1e-6)
    # (3.32) of the record's own quantities at t_k, in double support, where the secondary mass is on the ground
    ds = a["record_double_support"][1].astype(bool) & (side != 0)
    mu = float(two_mass.mass_ratio(f))
    expect = two_mass.total_zmp(a["record_mpc_state"][1, :, :, 2], secondary, mu, 0.0, float(cfg.robot.gravity))
    assert np.max(np.abs(np.asarray(expect) - a["record_zmp_reference"][1])[ds]) < 1e-5


def test_feedback_is_refused_with_the_two_mass_scheme():
    cfg, opts = options.load(CONFIG)
    with pytest.raises(ConfigError, match="two_mass.enabled = true with mjx.feedback = 'com'"):
        options.override(cfg, opts, {"mjx.feedback": "com"})

"""The MJX certification path (tune.physics): a random push per key, the rollout's survival, Clopper–Pearson rounds."""

import os

import numpy as np
import pytest

pytest.importorskip("mujoco")
# one MJX rollout compile: 456 s on this project's loaded 2-core CPU, beyond CI's budget; run it with ISMPC_MJX_SMOKE=1
pytestmark = pytest.mark.skipif(not os.environ.get("ISMPC_MJX_SMOKE"),
                                reason="MJX certification smoke (one rollout compile, minutes): set ISMPC_MJX_SMOKE=1")

from ismpc_jax import stats, tune  # noqa: E402
from ismpc_jax.sim import options  # noqa: E402
from ismpc_jax.tune import physics  # noqa: E402


def test_mjx_certification_smoke_at_tiny_size():
    """Two 0.3 s NAO rollouts per round: pushes within [0, 5] N survive, the certificate's arithmetic holds; a
    push of 10⁴ N for the whole run topples every instance, a failure the same function reports."""
    cfg, opts = options.load("configs/mjx_nao_push_recovery.toml")
    cfg, opts = options.override(cfg, opts, {"simulation.duration": 0.3, "mjx.push_duration": 0.3})
    keys = tune.indexed_keys(0, 0, 2)
    batch = physics.push_draws(opts, keys, 5.0, 0.0, 0.05)
    assert np.all((np.asarray(batch.push_force) >= 0) & (np.asarray(batch.push_force) <= 5.0))
    assert np.asarray(batch.push_direction).shape == (2,) and len(set(np.asarray(batch.push_direction))) == 2
    log = []
    gentle = physics.mjx_failure(cfg, opts, ("robust.restriction_slope",), 5.0, 0.0, 0.05, log=log)
    c = tune.certify(gentle, np.array([0.0]), target_failure=0.9, confidence=0.8, draws=2, rounds=1, seed=0, start=0,
                     chunk=2, raise_margin=lambda th: th)
    assert c.rounds[0].failures == 0 and c.rounds[0].upper == pytest.approx(stats.upper_bound(0, 2, 0.8))
    # the log holds each call's draws: the same pushes push_draws made, and their outcomes
    (entry,) = log
    np.testing.assert_allclose(entry["force"], np.asarray(batch.push_force))
    assert entry["survived"].all() and not entry["fallen"].any() and np.all(entry["fall_time"] == -1)
    assert c.verdict == "certified"
    brutal = physics.mjx_failure(cfg, opts, ("robust.restriction_slope",), 1e4, 0.0, 0.0)
    assert np.all(np.asarray(brutal(np.array([0.0]), tune.indexed_keys(0, 10, 2))))

"""Robust IS-MPC (Ch. 7) and automatic footstep placement (Ch. 6) coupled to MJX.

NAO walk (configs/mjx_nao_robust.toml, open loop) with the observer of Sect. 7.5, 2.5 s, vmapped over two
instances: unforced, and an unknown lateral force. The MPC's own LIP never sees the force (open loop), so an
estimate that follows it can only come from the measured CoM and ZMP. Two compiled rollouts: fixed
footsteps, and automatic footstep placement.
"""

import jax
import numpy as np
import pytest

from ismpc_jax import config
from ismpc_jax.sim import options, rollout

FORCE = 3.0  # [N] lateral, from 0.2 s rising over 0.5 s


def _runs(automatic, **mjx):
    cfg, opts = options.load("configs/mjx_nao_robust.toml")
    opts = options.from_dict(mjx, base=opts)
    cfg = config.override(cfg, {"simulation.duration": 2.5, "robust.compensation": "observer",
                                "footstep_placement.automatic": automatic})
    rb = rollout.robot("nao")
    batch = options.stack([options.from_dict({"force_constant": [0.0, f], "force_onset": 0.2, "force_ramp": 0.5}, base=opts)
                           for f in (0.0, FORCE)])
    result = jax.jit(jax.vmap(lambda o: rollout.rollout(rb, cfg, o)))(batch)
    return float(np.sum(np.asarray(rb.model.body_mass))), jax.tree.map(np.asarray, result)


@pytest.fixture(scope="module")
def fixed():
    # the observer corrects from the measured CoP less the commanded motion's own multibody ZMP excess over the MPC's
    # ZMP: with the raw CoP the 3 N run loses its MPC at 1.50 s (docs/mjx_models.md#observer-issue-12)
    return _runs(False, observer_zmp="model_corrected")


@pytest.fixture(scope="module")
def automatic():
    return _runs(True)


def test_the_observer_estimates_an_unknown_force_from_the_measurements(fixed):
    mass, r = fixed
    s, rec = r.summary, r.record
    assert not s.fallen.any() and not s.mpc_failed[0], (s.fall_time, s.mpc_failed_time)
    # from 1.5 s (the estimate has settled: poles -2 ... -3.5 1/s; measured: ŵ_y 1.03 at 1.5 s, 1.12 at 1.8–2.0 s, 1.03 at
    # 2.5 s) while the MPC runs
    window = (rec.time >= 1.5) & ~rec.mpc_failed
    assert window.sum(axis=1).min() >= 30
    w_hat = np.stack([rec.compensation[i, window[i]].mean(axis=0) for i in range(2)])  # (instance, axis)
    assert np.all(np.abs(w_hat[0]) < 0.15)
    assert abs(w_hat[1, 0]) < 0.15
    # the right sign and size: the force acts at the torso's centre of mass, 1.43 times higher than the robot's,
    # so its moment moves the measured ZMP as w ≈ 1.43 F/m would (measured: ŵ ≈ 1.45 F/m at 4.5 N on the old models;
    # on today's, 1.93 F/m over this window, still decaying: 1.58 F/m at 3.8 s)
    assert 0.7 < w_hat[1, 1] / (FORCE / mass) < 2.0


# its own MJX program (~3 min of CI): extended tier; automatic placement in MJX is in the default tier through
# test_mjx_ch6.py's walk-to
@pytest.mark.extended
def test_automatic_placement_moves_the_footsteps_and_the_swing_foot_lands_on_them(automatic):
    _, r = automatic
    rec, s = r.record, r.summary
    assert not s.fallen[0] and not s.mpc_failed[0]
    # under the force the MPC chose other footsteps (the candidates are the same in both runs)
    running = ~rec.mpc_failed[1]
    assert np.abs(rec.next_footstep[1, running, 1] - rec.next_footstep[0, running, 1]).max() > 0.005
    # at the last sample of every double support the swing foot of the unforced walk is where the MPC put it
    ds, side = rec.double_support[0].astype(bool), rec.support_side[0]
    ends = np.nonzero(ds[:-1] & ~ds[1:] & (side[:-1] != 0))[0]
    assert ends.size >= 2
    for k in ends:
        landed = rec.soles[0, k, 1 if side[k] > 0 else 0, :2]  # the foot that swung: right when the left supports
        np.testing.assert_allclose(landed, rec.next_footstep[0, k, :2], atol=0.015, err_msg=f"t = {rec.time[0, k]}")

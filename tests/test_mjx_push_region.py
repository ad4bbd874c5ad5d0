"""experiments/mjx_push_region.py's LIP check (docs/mjx_models.md#walks-under-push-why), at reduced size: the MPC of
the HRP-4-like walk under the ZMP-equivalent push (11.7 N, told 90 %) on the exact LIP plant, no humanoid.

The restricted scheme at the thesis's r = 0.071 m/s loses its QP on the LIP itself (2.84 s in float32 over 10 s; 2.8x s here, float64), so
the MJX feedback walk's failure is the scheme's; the nominal scheme holds on the LIP (its MJX failure is the
humanoid's).
"""

import sys
from pathlib import Path

import pytest

from ismpc_jax.sim import options

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import fig7_common  # noqa: E402
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_common as common  # noqa: E402
import mjx_push_region as region  # noqa: E402
import mjx_walks_10s as walks  # noqa: E402

DURATION = 3.2  # [s]: the push from 2.5 s, the restricted failure at 2.84 s


def lip_config(r: float):
    """The LIP config of the variant's push on the HRP-4-like walk's ``known`` program at restriction slope r [m/s]."""
    cfg, opts = options.load(ROOT / walks.CONFIGS["hrp4"])
    force = walks.push_force("hrp4", float(cfg.robot.com_height), "zmp")
    cfg, _ = options.override(cfg, opts, {**common.PROGRAMS["known"], **common.known("", r, fig4.TOLD, dmax=fig4.DMAX).config})
    return region.lip_config(cfg, {"force_y_N": force, "model_mass_kg": common.model_mass("hrp4"),
                                   "duration_s": DURATION, "onset_s": fig4.ONSET, "ramp_s": fig4.RAMP})


def test_the_lip_push_is_the_variants():
    cfg = lip_config(0.0)
    w = cfg.disturbance.force[1] / cfg.robot.mass
    assert w == pytest.approx(3.2 / 4.5 * 0.33 / 0.78, rel=1e-3)  # the thesis's w × its z̄_c / the walk's: 0.301 m/s²
    assert tuple(cfg.disturbance.seen_gain) == (fig4.TOLD, fig4.TOLD) and cfg.disturbance.seen == "affine"


def test_the_restricted_scheme_loses_its_qp_on_the_lip_itself():
    cfg = lip_config(fig4.R_THESIS)
    text = fig7_common.failure_text(fig7_common.run(cfg)[0])
    assert text.startswith("infeasible at t = 2.8"), text


def test_the_nominal_scheme_holds_on_the_lip():
    text = fig7_common.failure_text(fig7_common.run(lip_config(0.0))[0])
    assert text == "feasible throughout", text

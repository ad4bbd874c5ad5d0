"""Issue 12: the NAO-like feedback walk under Fig. 7.4's lateral push, at reduced size (experiments/mjx_walks_10s.py
--push's instances: configs/mjx_nao_walk.toml, feedback "com" at the config's gain, the push scaled to the model's
mass through the CoM and 90 % of it told to the MPC, from 0.5 s instead of 2.5 s, 2 s instead of 10).

The nominal and the restricted (r = 0.071 m/s, Δ_max = 0.08 m/s²) feedback walks, vmapped in one compiled program of
the ``known`` scheme (robust.compensation = "known", restriction "saturated"), a program no default-tier test
compiles: the extended tier (docs/testing.md#tiers).
"""

import sys
from pathlib import Path

import pytest

from ismpc_jax.sim import options

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_common as common  # noqa: E402
import mjx_walks_10s as walks  # noqa: E402

DURATION = 2.0  # [s]: the push is whole from 1.0 s, so a second of it
ONSET = 0.5  # [s]
FEEDBACK = f"/{walks.MODES[1]}"

pytestmark = pytest.mark.extended


@pytest.fixture(scope="module")
def runs():
    _, opts = options.load(ROOT / walks.CONFIGS["nao"])
    batch = [i for i in walks.push_instances("nao", float(opts.feedback_gain), ONSET) if i.name.endswith(FEEDBACK)]
    out, walls = common.run(batch, ROOT / walks.CONFIGS["nao"], DURATION)
    assert list(walls) == ["known"]  # one compiled program for both schemes
    return out


def test_the_push_acts_and_the_mpc_is_told_90_percent_of_it(runs):
    d = runs["restricted" + FEEDBACK]
    force = fig4.FORCE * common.force_scale("nao")
    assert d["record_force"][-1, 1] == pytest.approx(force, rel=1e-6)
    w = force / common.model_mass("nao")
    assert w == pytest.approx(fig4.FORCE / common.THESIS_MASS, rel=1e-9)  # the thesis's w = 0.711 m/s²
    assert d["record_compensation"][-1, 1] == pytest.approx(fig4.TOLD * w, rel=1e-6)


def test_the_restricted_feedback_walk_survives_the_push(runs):
    d = runs["restricted" + FEEDBACK]
    assert d["survived"] and d["status"] == 0, common.outcome(d)
    assert float(d["zmp_inside_fraction"]) >= 0.99


def test_the_nominal_feedback_walk_loses_its_mpc_under_the_push(runs):
    # measured (experiments/results/mjx_walks_10s/push_cpu_nao_10s/, 10 s): the nominal scheme, told 90 % of w,
    # loses its QP within a few tenths of a second of the push, as the thesis's nominal IS-MPC does in Fig. 7.4
    d = runs["nominal" + FEEDBACK]
    assert bool(d["mpc_failed"]) and ONSET < float(d["mpc_failed_time"]) < DURATION, common.outcome(d)

"""Ch. 7's MJX figures (experiments/mjx_fig7_*.py) at reduced size: one compiled run per program, shared by the checks.

The figures' own instances (thesis forces scaled to the 5.3 kg model, thesis r values, feedback gain 0.1) with the
walk shortened to 2.5 s and the push and forces from 0.5 s (experiments/mjx_fig7_all.py --reduced): the ``known``
program (the nominal and restricted runs of Figs 7.4, 7.5, the nominal runs of 7.6, 7.7) and the ``observer``
program, each compiled once for the four figures.
"""

import sys
from pathlib import Path

import jax
import pytest

from ismpc_jax.config import ConfigError
from ismpc_jax.sim import options

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_5_slope as fig5  # noqa: E402
import mjx_fig7_6_observer_constant as fig6  # noqa: E402
import mjx_fig7_7_observer_varying as fig7  # noqa: E402
import mjx_fig7_all as everything  # noqa: E402
import mjx_fig7_common as common  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    jax.config.update("jax_enable_x64", True)
    out, walls = common.run(everything.instances(reduced=True), duration=everything.REDUCED_DURATION)
    assert set(walls) == {"known", "observer"}  # two compiled programs for the four figures
    return out


def test_the_mjx_known_scheme_refuses_a_midrange_it_cannot_form():
    cfg, opts = options.load(common.CONFIG)
    with pytest.raises(ConfigError, match="midrange"):
        options.override(cfg, opts, {"robust.compensation": "known", "disturbance.seen": "midrange"})

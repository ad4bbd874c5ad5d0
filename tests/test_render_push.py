"""experiments/render_push.py --figure 7.4: the pictured runs are the Fig. 7.4 verdict's, saved as `ismpc render` reads them.

No rollout and no GL: the instances are compared with the figure's own builder, and a saved run is read back.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_common as common  # noqa: E402
import render_push  # noqa: E402


def test_the_pictured_runs_are_the_fig7_4_verdicts_instances():
    instances, duration = render_push.figure_instances()
    verdict = [i for i in fig4.instances(common.force_scale()) if i.name.endswith(f"/{common.VERDICT}")]
    assert instances == verdict  # same names, programs, traced config changes and MJX options, same order
    assert duration == 6.0  # the thesis's 6 s (mjx_fig7_all.py's default)
    by_name = {i.name: i for i in instances}
    scale = common.model_mass() / common.THESIS_MASS
    for run, r in (("push_robust/com", 0.071), ("push_nominal/com", 0.0)):
        i = by_name[run]
        assert i.program == "known"
        assert i.config["robust.restriction_slope"] == pytest.approx(r)
        assert i.config["disturbance.seen_gain"] == [0.9, 0.9]  # the MPC is told 90 % of w
        assert i.mjx["feedback_gain"] == 0.1 and i.mjx["force_onset"] == 2.5 and i.mjx["force_ramp"] == 0.5
        assert i.mjx["force_constant"] == pytest.approx([0.0, 3.2 * scale])  # the thesis's w = 3.2 N / 4.5 kg
    assert list(render_push.figure_runs()) == ["push_robust/com", "push_nominal/com"]
    assert set(render_push.figure_runs()) <= set(by_name)


def test_a_saved_run_reads_back_as_ismpc_render_reads_it(tmp_path):
    from ismpc_jax import config
    from ismpc_jax.sim import options

    cfg, opts = options.override(*options.load(common.CONFIG), {"robust.restriction_slope": 0.071,
                                                                "mjx.feedback_gain": 0.1})
    d = {"config": options.to_toml(cfg, opts), "survived": np.asarray(True), "mpc_failed_time": np.asarray(-1.0),
         "record_time": np.arange(3) * 0.01, "record_qpos": np.zeros((3, 4))}
    render_push.save_run(d, tmp_path / "push_robust_com")
    back_cfg, back_opts = options.load(tmp_path / "push_robust_com" / "config.toml")
    assert float(back_cfg.robust.restriction_slope) == pytest.approx(0.071)
    assert float(back_opts.feedback_gain) == pytest.approx(0.1)
    assert config.to_dict(back_cfg) == config.to_dict(cfg)
    with np.load(tmp_path / "push_robust_com" / "trajectory.npz") as data:
        assert set(data.files) == {"survived", "mpc_failed_time", "record_time", "record_qpos"}
        np.testing.assert_array_equal(data["record_time"], d["record_time"])
    summary = (tmp_path / "push_robust_com" / "summary.json").read_text()
    assert '"survived": true' in summary and "record_" not in summary

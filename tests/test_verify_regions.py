"""Study 1 of `ismpc verify` at reduced size: Prop. 4's region agrees with the QP except at the boundary."""

import numpy as np

from ismpc_jax import verify

REGIONS = verify.DEFAULT_SPECS["regions"]


def test_regions_agree_with_the_qp_except_at_the_boundary(tmp_path):
    spec = verify.load_spec_with(REGIONS, verify.QUICK["regions"])
    report, results = verify.regions(spec, tmp_path / "regions", progress=False)
    o = results.outcome
    dist, agree = o["distance"], o["agree"]
    assert results.index.size == 96 and np.all(o["box_angle_max"] == 0)  # Assumption 4 holds
    eps = 1e-7  # the quick check's solver tolerance
    decided = o["decided"]
    # a wrong decision (solved outside / certified infeasible inside) only within the tolerance of the boundary;
    # a QP left undecided by the iteration cap only close to it
    assert np.all(np.abs(dist[decided & ~agree]) < eps), np.sort(np.abs(dist[decided & ~agree]))
    assert np.all(np.abs(dist[~decided]) < 1000 * eps), np.sort(np.abs(dist[~decided]))
    far = np.abs(dist) >= 1000 * eps
    assert far.sum() > 40 and np.all(agree[far])
    assert report.far.k == report.far.n > 40 and report.wrong_ratio < 1.0
    assert report.overall.value > 0.7
    assert {b["label"] for b in report.bands}  # distance bands reported
    for name in ("report.md", "report.json", "regions.png"):
        assert (tmp_path / "regions" / name).exists()
    assert "Prop. 4" in (tmp_path / "regions" / "report.md").read_text()

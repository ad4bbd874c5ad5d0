"""Reduced runs of the experiment scripts whose verdict is not a plain REPRODUCED (experiments/)."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_script(name: str, *args: str, out: Path) -> subprocess.CompletedProcess:
    """Run experiments/<name>.py in a fresh interpreter (the scripts set JAX's dtype globally)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, str(ROOT / "experiments" / f"{name}.py"), *args, "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=900)


def test_fig7_7_at_the_thesis_force_is_not_reproduced_and_says_why(tmp_path):
    """At k = 1 the observer-based run fails: NOT REPRODUCED, with the gait's margin and ẇ/η³ measured."""
    done = run_script("fig7_7_observer_varying", "--quick", out=tmp_path)
    text = done.stdout
    assert done.returncode == 1, text + done.stderr
    verdict = text.strip().splitlines()[-1]
    assert verdict.startswith("NOT REPRODUCED: at the thesis's force observer-based IS-MPC goes infeasible")
    rate = float(re.search(r"misses ẇ/η³ up to ([\d.]+) mm", verdict).group(1))
    margin = float(re.search(r"keeps ([\d.]+) mm from the region's bound", verdict).group(1))
    # (2 + 3.8) N over m = 4.5 kg faded in over 1 s, η = sqrt(9.81/0.33): ẇ/η³ ≈ 8 mm; the gait keeps ≈ 4 mm in y
    assert 7.0 < rate < 9.0 and 3.0 < margin < 5.5 and rate > margin
    assert "observer_rate infeasible" in text and "known         infeasible" in text
    assert (tmp_path / "fig7_7_observer_varying" / "fig7_7_observer_varying.npz").exists()

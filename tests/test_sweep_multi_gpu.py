"""experiments/benchmarks/multi_gpu.py at a tiny size on two emulated CPU devices: it runs end to end, so that it is
known to work when a multi-GPU machine is lent."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_multi_gpu_script_runs_on_emulated_devices(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, str(ROOT / "experiments" / "benchmarks" / "multi_gpu.py"), "--quick",
                           "--devices", "2", "--draws", "12", "--calls", "1", "--out", str(tmp_path)],
                          capture_output=True, text=True, env=env, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    data = json.loads((tmp_path / "multi_gpu.json").read_text())
    assert data["devices"] == 2 and data["emulated"] and data["draws"] == 12
    assert data["identical"] and data["compared"] == {"1 vs N": 1, "1 vs resumed": 1, "N vs resumed": 2}
    assert data["lost"] == [] and data["repeated"] == [] and 1 <= len(data["killed_chunks"]) < 3
    assert [r["devices"]["count"] for r in data["runs"]][:2] == [2, 1]  # killed on 2 devices, resumed on 1
    assert data["rate_1"]["rate"] > 0 and data["rate_n"]["rate"] > 0 and data["efficiency"] > 0
    assert "# Multi-device Prop. 7 check" in (tmp_path / "multi_gpu.md").read_text()

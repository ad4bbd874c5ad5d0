"""The sweep engine: chunking, sharding over emulated devices (bitwise identical on 1 and 2, the last call padded;
also test_sweep_processes.py, test_sweep_multi_gpu.py), resume after SIGKILL on another device count,
reproducibility, compiles per group.

The closed-loop runs go through the CLI: the one-device runs in this process (``cli.main``), the runs on two
emulated devices and the one that is killed in subprocesses (emulated devices need their own process, and killing
needs one; they are also the tests of the real entry point, ``python -m ismpc_jax.sweep.cli``). Every run shares the
test session's persistent compilation cache, so each program compiles once: one per emulated device on the CPU (JAX
keys a CPU executable by its device), which is why two devices and not more. Storage and protocol details
use a trivial task, in process.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from sweep_helpers import Stream, meta, toy_spec
from xla_env import xla_flags

from ismpc_jax import cli, config, ismpc, sweep
from ismpc_jax.sweep import SweepError, materialize
from ismpc_jax.sweep.closed_loop import zmp_box_margin

ROOT = Path(__file__).resolve().parents[1]

# a closed-loop sweep small enough for the CPU: 6 instances, 30 MPC steps; some start outside the
# feasibility region (large initial CoM velocity) and fail at step 0
TINY = """
[sweep]
name = "tiny"
base = "nao"
seed = 7
samples = 3
chunk_size = {chunk}
dtype = "float64"

[config]
simulation.duration = 0.3
mpc.control_horizon = 0.3
mpc.preview_horizon = 0.6
mpc.max_footsteps = 5

[axes."robot.com_height"]
values = [0.21, 0.26]

[axes."simulation.initial_com_velocity[1]"]
uniform = [-0.8, 0.8]
"""


def _env(devices: int = 1, delay: float = 0.0) -> dict:
    """A subprocess's environment: the session's compilation cache (tests/conftest.py), where the in-process runs
    leave their programs, every program cached."""
    env = dict(os.environ)
    env.update({
        "PYTHONPATH": str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
        "JAX_ENABLE_X64": "1",  # as tests/conftest.py
        "JAX_PLATFORMS": "cpu",
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
        "XLA_FLAGS": xla_flags(*([f"--xla_force_host_platform_device_count={devices}"] if devices > 1 else [])),
        sweep.CHUNK_DELAY_ENV: str(delay),
    })
    return env


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "ismpc_jax.sweep.cli", "sweep", *map(str, args), "--no-plots", "--quiet"]


def _check(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _in_process(*args) -> None:
    """``ismpc sweep`` in this process (one device: the session's), as a subprocess would run it."""
    assert cli.main(["sweep", *map(str, args), "--no-plots", "--quiet"]) == 0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Folders: 'chunked' (3 chunks), 'whole' (1 chunk), 'two_devices' (3 chunks on 2 devices: two calls, the second
    one's second slot padding), 'resumed' (killed after its first chunk on 1 device, then resumed on 2)."""
    base = tmp_path_factory.mktemp("sweeps")
    for chunk in (2, 6):
        (base / f"tiny{chunk}.toml").write_text(TINY.format(chunk=chunk))
    out = {name: base / name for name in ("chunked", "whole", "two_devices", "resumed")}
    _in_process(base / "tiny2.toml", "--out", out["chunked"])
    _in_process(base / "tiny6.toml", "--out", out["whole"])
    _check(subprocess.run(_cli(base / "tiny2.toml", "--out", out["two_devices"]), env=_env(devices=2),
                          capture_output=True, text=True, timeout=600))
    # kill -9 once the first chunk is on disk (each chunk is followed by a pause, so the kill lands mid-sweep); its
    # program is the 'chunked' run's, from the compilation cache
    proc = subprocess.Popen(_cli(base / "tiny2.toml", "--out", out["resumed"]), env=_env(delay=3.0),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = out["resumed"] / "chunks" / "g0000_c000000.npz"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    killed = sorted(p.name for p in (out["resumed"] / "chunks").glob("*.npz"))
    lock_left = (out["resumed"] / "lock.json").exists()
    # resumed on 2 devices: another count, whose executables the 'two_devices' run left in the compilation cache
    resumed = subprocess.run(_cli("--resume", out["resumed"]), env=_env(devices=2), capture_output=True,
                             text=True, timeout=600)
    _check(resumed)
    return {"out": out, "killed_chunks": killed, "lock_left": lock_left, "resume_stdout": resumed.stdout,
            "specs": {c: base / f"tiny{c}.toml" for c in (2, 6)}}


def _chunk_bytes(folder: Path) -> dict[str, dict[str, bytes]]:
    """Every array of every chunk file (meta aside), as dtype and raw bytes."""
    out = {}
    for path in sorted((folder / "chunks").glob("*.npz")):
        with np.load(path) as data:
            out[path.stem] = {k: (str(data[k].dtype), data[k].tobytes()) for k in data.files if k != "meta"}
    return out


FLOAT_OUTCOMES = ("zmp_margin", "xu_margin", "com_offset_max", "iterations_mean", "primal_residual_max")
EXACT_OUTCOMES = ("feasible", "failed_step", "failed_status", "steps")


def _assert_same(a: sweep.Results, b: sweep.Results, exact: bool) -> None:
    np.testing.assert_array_equal(a.index, b.index)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
    for k in EXACT_OUTCOMES:
        np.testing.assert_array_equal(a.outcome[k], b.outcome[k], err_msg=k)
    for k in FLOAT_OUTCOMES:
        if exact:
            np.testing.assert_array_equal(a.outcome[k], b.outcome[k], err_msg=k)
        else:
            np.testing.assert_allclose(a.outcome[k], b.outcome[k], rtol=1e-7, atol=1e-10, err_msg=k)


def test_the_tiny_sweep_has_feasible_and_failing_instances(runs):
    r = sweep.load(runs["out"]["chunked"])
    assert r.complete and r.index.tolist() == list(range(6))
    feasible = r.outcome["feasible"]
    assert feasible.any() and not feasible.all()
    # Prop. 4 along the closed loop: a run solved at every step kept x_u inside the region; a failure
    # happened with x_u outside it
    assert np.all(r.outcome["xu_margin"][feasible] > 0)
    assert np.all(r.outcome["xu_margin_at_failure"][~feasible] < 0)
    assert np.all(r.outcome["zmp_margin"] > -2e-4)  # ZMP in its box to the solver's tolerance


def test_chunked_results_equal_unchunked(runs):
    _assert_same(sweep.load(runs["out"]["chunked"]), sweep.load(runs["out"]["whole"]), exact=False)


def test_two_emulated_devices_give_bitwise_the_same_chunks_as_one(runs):
    two = sweep.load(runs["out"]["two_devices"])
    assert two.manifest["runs"][-1]["devices"]["count"] == 2
    assert sweep.load(runs["out"]["chunked"]).manifest["runs"][-1]["devices"]["count"] == 1
    assert two.index.tolist() == list(range(6))  # the padding slot was not stored
    assert _chunk_bytes(runs["out"]["two_devices"]) == _chunk_bytes(runs["out"]["chunked"])


def test_killed_then_resumed_equals_uninterrupted_without_lost_or_repeated_chunks(runs):
    killed = runs["killed_chunks"]
    assert 1 <= len(killed) < 3, killed  # the kill landed mid-way
    assert runs["lock_left"]  # SIGKILL left its lock; resume took it over
    r = sweep.load(runs["out"]["resumed"])
    assert r.complete
    assert [x["devices"]["count"] for x in r.manifest["runs"]] == [1, 2]  # resumed on another device count
    _assert_same(sweep.load(runs["out"]["chunked"]), r, exact=True)
    assert _chunk_bytes(runs["out"]["resumed"]) == _chunk_bytes(runs["out"]["chunked"])  # bitwise
    m = r.manifest
    assert len(m["runs"]) == 2 and m["complete"] and m["done"] == ["g0000_c000000", "g0000_c000001", "g0000_c000002"]
    # the chunks present before the kill were not recomputed, the others were computed once, by the resume
    runs_of = {p.stem: meta(p)["run"] for p in (runs["out"]["resumed"] / "chunks").glob("*.npz")}
    for name, run in runs_of.items():
        assert run == (0 if f"{name}.npz" in killed else 1), (name, run)
    assert m["runs"][1]["chunks_computed"] == 3 - len(killed)
    assert not (runs["out"]["resumed"] / "lock.json").exists()
    assert not list((runs["out"]["resumed"] / "chunks").glob(".*"))  # no temporary file left


def test_folder_holds_config_seed_versions_and_devices(runs):
    folder = runs["out"]["chunked"]
    m = json.loads((folder / "manifest.json").read_text())
    assert m["seed"] == 7 and m["dtype"] == "float64" and m["chunk_size"] == 2
    assert m["software"]["jax"] == jax.__version__ and m["software"]["ismpc_jax"]
    assert m["runs"][0]["devices"]["kinds"] == ["cpu:cpu"]
    cfg = config.load(folder / "config.toml")
    assert cfg.simulation.duration == 0.3 and cfg.robot.name == "nao"
    assert sweep.load_spec(folder / "sweep.toml").hash == m["hash"] == sweep.load_spec(runs["specs"][2]).hash
    assert (folder / "summary.md").read_text().startswith("## Sweep `tiny`")


def test_closed_loop_task_matches_ismpc_simulate(runs):
    """The sweep's own loop (mpc_step under scan, with reductions) against simulate's trajectories."""
    spec = sweep.load_spec(runs["specs"][6])
    group = spec.groups()[0]
    batch = materialize(spec, group, np.arange(6))
    traj = jax.jit(jax.vmap(ismpc.simulate))(batch.cfg)
    r = sweep.load(runs["out"]["whole"])
    np.testing.assert_array_equal(np.asarray(traj.final.failed_step), r.outcome["failed_step"])
    s = traj.steps
    margins = jax.vmap(jax.vmap(zmp_box_margin))(s.zmp, s.box_center, s.box_angle, s.box_half)
    K = margins.shape[1]
    fs = np.asarray(traj.final.failed_step)
    attempted = np.where(fs[:, None] >= 0, np.arange(K)[None, :] <= fs[:, None], True)
    np.testing.assert_allclose(np.min(np.where(attempted, margins, np.inf), axis=1), r.outcome["zmp_margin"], atol=1e-12)
    offset = np.max(np.where(attempted[..., None], np.abs(np.asarray(s.com)[..., :2] - np.asarray(s.zmp)), 0), axis=(1, 2))
    np.testing.assert_allclose(offset, r.outcome["com_offset_max"], atol=1e-12)


def test_toy_sweep_groups_params_families_and_one_compile_per_group(tmp_path):
    spec = toy_spec()
    assert spec.n_instances == 16 and len(spec.groups()) == 2 and spec.n_chunks == 6
    stream = Stream()
    r = sweep.run(spec, tmp_path / "a", stream=stream, plots=True)
    assert r.complete and r.index.tolist() == list(range(16))
    tc = r.params["mpc.control_horizon"]
    assert np.all(tc[:8] == 0.8) and np.all(tc[8:] == 1.0) and np.all(r.outcome["tc"] == tc)
    np.testing.assert_array_equal(r.params["robot.com_height"][:8], [0.2] * 4 + [0.3] * 4)
    np.testing.assert_allclose(r.outcome["y"], 2 * r.params["robot.com_height"] + r.params["simulation.initial_com[1]"]
                               + 10 * r.params["toyfam.scale"])
    np.testing.assert_allclose(r.derived["toyfam.twice"], 2 * r.params["toyfam.scale"])
    assert set(r.manifest["runs"][0]["compile_s"]) == {"0", "1"}  # one program per group, reused by its chunks
    assert "inst/s" in stream.text and "ETA" in stream.text
    text = sweep.summarize(r)
    assert "ok:" in text and "By `robot.com_height`" in text
    assert sorted(p.name for p in (tmp_path / "a").glob("*.png"))


def test_same_seed_same_results_other_seed_other_draws(tmp_path):
    a = sweep.run(toy_spec(1), tmp_path / "a", progress=False, plots=False)
    b = sweep.run(toy_spec(1), tmp_path / "b", progress=False, plots=False)
    c = sweep.run(toy_spec(2), tmp_path / "c", progress=False, plots=False)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
    np.testing.assert_array_equal(a.outcome["y"], b.outcome["y"])
    assert not np.array_equal(a.params["simulation.initial_com[1]"], c.params["simulation.initial_com[1]"])


def test_a_float64_sweep_needs_x64():
    spec = toy_spec()
    assert spec.dtype == "float64"  # tests run with x64 (conftest); the default follows JAX's mode
    with jax.enable_x64(False):
        with pytest.raises(SweepError, match="x64"):
            sweep.run(spec, "/nonexistent/never/created", progress=False)


def test_family_disturbances_reach_the_task_and_add_up(tmp_path):
    """The plant family's model error w = (η_true² − η²)(x_c − x_z), plus a second family's constant w."""
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy_w"\n[axes."plant.height_error"]\nvalues = [0.0, 0.02]\n'
                            '[axes."toyw.w"]\nvalues = [0.0, 0.5]')
    r = sweep.run(spec, tmp_path / "w", progress=False, plots=False)
    g, z = 9.81, 0.23
    gain = g / (z + r.params["plant.height_error"]) - g / z
    np.testing.assert_allclose(r.outcome["wx"], gain * 0.1 + r.params["toyw.w"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.outcome["wy"], gain * -0.05 + r.params["toyw.w"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.outcome["kx"], r.params["toyw.w"])  # only the second family is known
    with pytest.raises(SweepError, match="plant's CoM height"):
        bad = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy_w"\n[axes."plant.height_error"]\nvalues = [-0.3]')
        materialize(bad, bad.groups()[0], np.arange(1))

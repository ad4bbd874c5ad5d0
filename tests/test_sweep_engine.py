"""The sweep engine: chunking, sharding, resume after SIGKILL, reproducibility, storage, bad declarations.

The closed-loop runs go through the CLI in subprocesses (two emulated devices need their own
process, and killing needs one); they share a persistent compilation cache, so the same
program compiles once. Storage and protocol details use a trivial task, in process.
"""

import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, ismpc, sweep
from ismpc_jax.sweep_spec import Family, FamilyOutput, SweepError, Task, materialize, register_family, register_task
from ismpc_jax.sweep_store import Store
from ismpc_jax.sweep_tasks import zmp_box_margin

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


def _env(tmp_cache: Path, devices: int = 1, delay: float = 0.0) -> dict:
    env = dict(os.environ)
    env.update({
        "PYTHONPATH": str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
        "JAX_ENABLE_X64": "1",  # as tests/conftest.py
        "JAX_PLATFORMS": "cpu",
        "JAX_COMPILATION_CACHE_DIR": str(tmp_cache),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
        "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}" if devices > 1 else "",
        sweep.CHUNK_DELAY_ENV: str(delay),
    })
    return env


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "ismpc_jax.sweep_cli", "sweep", *map(str, args), "--no-plots", "--quiet"]


def _check(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Folders: 'chunked' (3 chunks), 'whole' (1 chunk), 'two_devices' (3 chunks on 2 devices), 'resumed'
    (killed after its first chunk, then resumed)."""
    base = tmp_path_factory.mktemp("sweeps")
    cache = base / "jax_cache"
    for chunk in (2, 6):
        (base / f"tiny{chunk}.toml").write_text(TINY.format(chunk=chunk))
    out = {name: base / name for name in ("chunked", "whole", "two_devices", "resumed")}
    _check(subprocess.run(_cli(base / "tiny2.toml", "--out", out["chunked"]), env=_env(cache), capture_output=True,
                          text=True, timeout=600))
    _check(subprocess.run(_cli(base / "tiny6.toml", "--out", out["whole"]), env=_env(cache), capture_output=True,
                          text=True, timeout=600))
    _check(subprocess.run(_cli(base / "tiny2.toml", "--out", out["two_devices"]), env=_env(cache, devices=2),
                          capture_output=True, text=True, timeout=600))
    # kill -9 once the first chunk is on disk (each chunk is followed by a pause, so the kill lands mid-sweep)
    proc = subprocess.Popen(_cli(base / "tiny2.toml", "--out", out["resumed"]), env=_env(cache, delay=3.0),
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
    resumed = subprocess.run(_cli("--resume", out["resumed"]), env=_env(cache), capture_output=True, text=True,
                             timeout=600)
    _check(resumed)
    return {"out": out, "killed_chunks": killed, "lock_left": lock_left, "resume_stdout": resumed.stdout,
            "specs": {c: base / f"tiny{c}.toml" for c in (2, 6)}}


def _meta(path: Path) -> dict:
    with np.load(path) as data:
        return json.loads(str(data["meta"]))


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


def test_two_emulated_devices_give_the_same_results_as_one(runs):
    two = sweep.load(runs["out"]["two_devices"])
    assert two.manifest["runs"][-1]["devices"]["count"] == 2
    assert sweep.load(runs["out"]["chunked"]).manifest["runs"][-1]["devices"]["count"] == 1
    _assert_same(sweep.load(runs["out"]["chunked"]), two, exact=False)


def test_killed_then_resumed_equals_uninterrupted_without_lost_or_repeated_chunks(runs):
    killed = runs["killed_chunks"]
    assert 1 <= len(killed) < 3, killed  # the kill landed mid-way
    assert runs["lock_left"]  # SIGKILL left its lock; resume took it over
    r = sweep.load(runs["out"]["resumed"])
    assert r.complete
    _assert_same(sweep.load(runs["out"]["chunked"]), r, exact=True)  # same program, same chunks: identical
    m = r.manifest
    assert len(m["runs"]) == 2 and m["complete"] and m["done"] == ["g0000_c000000", "g0000_c000001", "g0000_c000002"]
    # the chunks present before the kill were not recomputed, the others were computed once, by the resume
    runs_of = {p.stem: _meta(p)["run"] for p in (runs["out"]["resumed"] / "chunks").glob("*.npz")}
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


# --------------------------------------------------------------------------------------
# in process, with a trivial task: storage, resume protocol, reproducibility, declarations
# --------------------------------------------------------------------------------------
def _toy(cfg, inputs, disturbance):
    y = cfg.robot.com_height * 2 + cfg.simulation.initial_com[1] + inputs.get("toyfam.offset", 0.0)
    return {"ok": cfg.robot.com_height < 0.25, "y": y, "tc": jnp.asarray(cfg.mpc.control_horizon, y.dtype)}


register_task(Task("toy", _toy, success="ok", margins=("y",)))


def _toyfam_apply(b):
    return FamilyOutput(changes={"robot.mass": 5.0 + b.params["scale"]}, inputs={"toyfam.offset": 10 * b.params["scale"]},
                        derived={"twice": 2 * b.params["scale"]})


register_family(Family("toyfam", {"scale": 0.0}, _toyfam_apply))

TOY = """
[sweep]
name = "toy"
base = "nao"
seed = {seed}
samples = 4
chunk_size = 3
task = "toy"

[axes."mpc.control_horizon"]
values = [0.8, 1.0]
[axes."robot.com_height"]
values = [0.2, 0.3]
[axes."simulation.initial_com[1]"]
uniform = [-0.01, 0.01]
[axes."toyfam.scale"]
normal = [0.0, 1.0]
"""


def _toy_spec(seed=1, text=TOY):
    return sweep.loads_spec(text.format(seed=seed))


def test_toy_sweep_groups_params_families_and_one_compile_per_group(tmp_path):
    spec = _toy_spec()
    assert spec.n_instances == 16 and len(spec.groups()) == 2 and spec.n_chunks == 6
    stream = _Stream()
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


class _Stream:
    def __init__(self):
        self.text = ""

    def write(self, s):
        self.text += s

    def flush(self):
        pass

    def isatty(self):
        return False


def test_same_seed_same_results_other_seed_other_draws(tmp_path):
    a = sweep.run(_toy_spec(1), tmp_path / "a", progress=False, plots=False)
    b = sweep.run(_toy_spec(1), tmp_path / "b", progress=False, plots=False)
    c = sweep.run(_toy_spec(2), tmp_path / "c", progress=False, plots=False)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
    np.testing.assert_array_equal(a.outcome["y"], b.outcome["y"])
    assert not np.array_equal(a.params["simulation.initial_com[1]"], c.params["simulation.initial_com[1]"])


def test_draws_do_not_depend_on_chunking_or_other_axes():
    spec = _toy_spec()
    g = spec.groups()[1]
    full = spec.params(g, np.arange(g.start, g.stop))
    parts = [spec.params(g, np.arange(a, min(a + 3, g.stop))) for a in range(g.start, g.stop, 3)]
    for k in full:
        np.testing.assert_array_equal(full[k], np.concatenate([p[k] for p in parts]))
    # dropping another random axis leaves this axis's draws unchanged
    fewer = sweep.loads_spec(TOY.format(seed=1).replace('[axes."toyfam.scale"]\nnormal = [0.0, 1.0]\n', ""))
    np.testing.assert_array_equal(fewer.params(fewer.groups()[1], np.arange(8, 16))["simulation.initial_com[1]"],
                                  full["simulation.initial_com[1]"])
    u = full["simulation.initial_com[1]"]
    assert np.all((u >= -0.01) & (u <= 0.01)) and len(np.unique(u)) == u.size


def test_stop_and_resume_in_process_and_the_manifest_protocol(tmp_path):
    spec = _toy_spec()
    whole = sweep.run(spec, tmp_path / "whole", progress=False, plots=False)
    part = sweep.run(spec, tmp_path / "part", progress=False, plots=False, max_chunks=2)
    assert not part.complete and len(part.missing) == 4
    store = Store(tmp_path / "part")
    store.read_manifest()
    # a kill between the chunk's rename and the manifest update: the file is trusted, not recomputed
    store.manifest["done"] = store.manifest["done"][:1]
    store.write_manifest()
    # a kill mid-write: a temporary file is left behind
    (store.chunks / ".g0000_c000002.npz.tmp-99999").write_bytes(b"partial")
    # a listed chunk whose file vanished: recomputed, with a warning
    done_before = sorted(p.name for p in store.chunks.glob("*.npz"))
    stream = _Stream()
    r = sweep.resume(tmp_path / "part", stream=stream, plots=False)
    assert r.complete and not list(store.chunks.glob(".*"))
    for k in ("y", "ok", "tc"):
        np.testing.assert_array_equal(r.outcome[k], whole.outcome[k])
    m = r.manifest
    assert m["runs"][1]["chunks_computed"] == 4  # exactly the missing ones
    for name in done_before:
        assert _meta(store.chunks / name)["run"] == 0
    (store.chunks / "g0001_c000000.npz").unlink()
    stream = _Stream()
    r = sweep.resume(tmp_path / "part", stream=stream, plots=False)
    assert r.complete and "recomputed" in stream.text and r.manifest["runs"][2]["chunks_computed"] == 1


def test_resume_refuses_other_sweeps_edited_folders_and_live_locks(tmp_path):
    sweep.run(_toy_spec(1), tmp_path / "a", progress=False, plots=False, max_chunks=1)
    with pytest.raises(SweepError, match=r"holds another sweep .* Choose a new --out"):
        sweep.run(_toy_spec(2), tmp_path / "a", progress=False)
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        (tmp_path / "a" / "lock.json").write_text(json.dumps({"pid": sleeper.pid, "host": os.uname().nodename}))
        with pytest.raises(SweepError, match=f"in use by process {sleeper.pid}"):
            sweep.resume(tmp_path / "a", progress=False)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert sweep.resume(tmp_path / "a", progress=False, plots=False).complete  # the dead holder's lock is taken over
    text = (tmp_path / "a" / "sweep.toml").read_text()
    (tmp_path / "a" / "sweep.toml").write_text(text.replace("seed = 1", "seed = 5"))
    with pytest.raises(SweepError, match="does not match the manifest"):
        sweep.resume(tmp_path / "a", progress=False)
    with pytest.raises(SweepError, match="not a sweep results folder"):
        sweep.resume(tmp_path / "nothing", progress=False)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("")
    with pytest.raises(SweepError, match="not empty"):
        sweep.run(_toy_spec(1), tmp_path / "busy", progress=False)


def test_a_float64_sweep_needs_x64():
    spec = _toy_spec()
    assert spec.dtype == "float64"  # tests run with x64 (conftest); the default follows JAX's mode
    with jax.enable_x64(False):
        with pytest.raises(SweepError, match="x64"):
            sweep.run(spec, "/nonexistent/never/created", progress=False)


BAD = [
    ('[axes."robot.com_hieght"]\nvalues = [0.2]', r"unknown axis 'robot.com_hieght'.*did you mean 'robot.com_height'"),
    ('[axes."robto.com_height"]\nvalues = [0.2]', r"neither a config section nor a registered family.*did you mean 'robot'"),
    ('[axes."toyfam.scal"]\nvalues = [0.2]', r"family 'toyfam' has no parameter 'scal'.*toyfam.scale"),
    ('[axes."robot.com_height"]\nvalues = []', r"empty range \(values = \[\]\)"),
    ('[axes."robot.com_height"]\nlinspace = [0.2, 0.3, 0]', r"empty range \(linspace count = 0\)"),
    ('[axes."robot.com_height"]\nuniform = [0.3, 0.2]', r"empty range \(uniform = \[0.3, 0.2\], low > high\)"),
    ('[axes."robot.com_height"]\nchoice = []', r"empty range \(choice = \[\]\)"),
    ('[axes."robot.com_height"]\nuniform = [0.2, 0.3]\n', r"samples: required when an axis is random"),
    ('[axes."mpc.control_horizon"]\nuniform = [0.5, 1.0]', r"mpc.control_horizon is static .* not a random distribution"),
    ('[axes."robot.com_height"]\nrange = [0.2, 0.3]', r"unknown key 'range'"),
    ('[axes."robot.com_height"]\nvalues = [0.2]\nuniform = [0.1, 0.2]', r"give exactly one of"),
    ('[axes."reference.vx"]\nvalues = [0.1]', r"is a vector of 2 entries; sweep one entry"),
    ('[axes."reference.vx[5]"]\nvalues = [0.1]', r"index 5 out of range"),
    ('[axes."robot.com_height"]\nvalues = [0.2, 0.2]', r"values repeat"),
    ('[axes."mpc.control_horizon"]\nvalues = [0.8, 0.805]', r"group 1 \(mpc.control_horizon = 0.805\).*multiple of mpc.sampling_time"),
    ('[axes."robot.com_height"]\nlogspace = [0.0, 1.0, 3]', r"logspace needs start, stop > 0"),
]


@pytest.mark.parametrize("extra,match", BAD)
def test_bad_sweep_declarations_are_rejected_with_a_clear_message(extra, match):
    head = '[sweep]\nbase = "nao"\ntask = "toy"\n'
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec(head + extra)


@pytest.mark.parametrize("sweep_lines,match", [
    ("chunk_size = 0", r"chunk_size = 0: a batch of zero"),
    ("samples = 0", r"samples = 0: a batch of zero"),
    ("chunk_size = 2.5", r"chunk_size = 2.5: must be an integer"),
    ("seed = -1", r"seed = -1: must be >= 0"),
    ('task = "closedloop"', r"task = 'closedloop': unknown \(did you mean 'closed_loop'\?\)"),
    ("chunksize = 4", r"unknown key 'chunksize' \(did you mean 'chunk_size'\?\)"),
    ('dtype = "float16"', r"dtype = 'float16'"),
    ('plugins = ["no_such_module_xyz"]', r"cannot import 'no_such_module_xyz'"),
])
def test_bad_sweep_tables_are_rejected(sweep_lines, match):
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec(f'[sweep]\nbase = "nao"\n{sweep_lines}\n')


def test_bad_tables_and_instances_are_rejected():
    with pytest.raises(SweepError, match=r"base = 'naoo': neither a preset \(hrp4, nao\) nor an existing file"):
        sweep.loads_spec('[sweep]\nbase = "naoo"')
    with pytest.raises(SweepError, match=r"unknown table \[axis\] \(did you mean \[axes\]\?\)"):
        sweep.loads_spec('[sweep]\nbase = "nao"\n[axis."robot.com_height"]\nvalues = [0.2]')
    with pytest.raises(SweepError, match=r"missing \[sweep\] table"):
        sweep.loads_spec('[axes."robot.com_height"]\nvalues = [0.2]')
    with pytest.raises(SweepError, match=r"\[config\]: .*robot.com_height = -0.1: must be > 0"):
        sweep.loads_spec('[sweep]\nbase = "nao"\n[config]\nrobot.com_height = -0.1')
    with pytest.raises(SweepError, match=r"\[family.toyfam\] scale: also swept"):
        sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."toyfam.scale"]\nvalues = [1.0]\n'
                         '[family.toyfam]\nscale = 2.0')
    # an instance whose value breaks a config rule is named, with its parameters
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."robot.com_height"]\nvalues = [0.2, -0.1]')
    with pytest.raises(SweepError, match=r"instance 1 \(robot.com_height = -0.1\): robot.com_height = .*must be > 0"):
        materialize(spec, spec.groups()[0], np.arange(2))
    # a cross-field rule checked on the batch: zmp box larger than the foot
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\ntask = "toy"\n[axes."robot.zmp_box_x"]\nvalues = [0.03, 0.5]')
    with pytest.raises(SweepError, match=r"instance 1 \(robot.zmp_box_x = 0.5\).*must not exceed robot.foot_length"):
        materialize(spec, spec.groups()[0], np.arange(2))


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_sweep_config_validates_and_materializes(path):
    spec = sweep.load_spec(path)
    assert spec.n_instances > 0 and spec.n_chunks >= len(spec.groups())
    for g in spec.groups():
        b = materialize(spec, g, np.arange(g.start, min(g.start + 3, g.stop)))
        assert all(np.shape(leaf)[0] == b.index.size for leaf in jax.tree.leaves(b.cfg))


def _toy_w(cfg, inputs, disturbance):
    offset = jnp.array([0.1, -0.05])  # x_c − x_z
    lip_state = jnp.stack([offset, jnp.zeros(2), jnp.zeros(2)], axis=-1)
    w, known = disturbance(jnp.asarray(0.0), types.SimpleNamespace(lip=lip_state))
    return {"ok": jnp.asarray(True), "wx": w[0], "wy": w[1], "kx": known[0]}


register_task(Task("toy_w", _toy_w, success="ok"))
register_family(Family("toyw", {"w": 0.0}, lambda b: FamilyOutput(inputs={"toyw.w": b.params["w"]}),
                       disturbance=lambda cfg, p: (lambda t, s: (jnp.full(2, p["w"]), jnp.full(2, p["w"])))))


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


# --------------------------------------------------------------------------------------
# the robust scheme's axes: disturbances from the config, per-instance draws, push phase
# --------------------------------------------------------------------------------------
ROBUST = """
[sweep]
base = "{base}"
seed = 5
dtype = "float64"
[config]
simulation.duration = 0.6
mpc.resolve_period = 0.05
mpc.control_horizon = 0.5
mpc.preview_horizon = 1.0
mpc.max_footsteps = 5
gait.initial_double_support = 0.2
disturbance.random = "constant"
disturbance.random_range = 0.3
disturbance.random_bias = 1.0
disturbance.push_time = 0.2
"""


def test_disturbance_axes_and_per_instance_draws_reach_the_closed_loop(tmp_path):
    """Push magnitude and direction axes (config fields) and the draws family: the sweep equals simulate(cfg_i, from_config(cfg_i, key_i))."""
    from ismpc_jax import disturbances

    text = ROBUST.format(base=ROOT / "configs" / "nao_robust.toml") + (
        '[axes."disturbance.push_velocity"]\nvalues = [0.0, 0.4]\n[axes."disturbance.push_angle"]\nvalues = [0.0, 1.5708]\n'
        '[family.draws]\n')
    spec = sweep.loads_spec(text)
    r = sweep.run(spec, tmp_path / "robust", progress=False, plots=False)
    batch = materialize(spec, spec.groups()[0], np.arange(spec.n_instances))
    keys = batch.inputs["draws.key"]
    assert len({tuple(k) for k in keys}) == spec.n_instances  # a draw per instance
    sim = jax.jit(jax.vmap(lambda c, k: ismpc.simulate(c, disturbances.from_config(c, k))))
    traj = sim(batch.cfg, jnp.asarray(keys))
    np.testing.assert_array_equal(np.asarray(traj.final.failed_step), r.outcome["failed_step"])
    margins = jax.vmap(jax.vmap(zmp_box_margin))(traj.steps.zmp, traj.steps.box_center, traj.steps.box_angle,
                                                 traj.steps.box_half)
    fs = np.asarray(traj.final.failed_step)
    attempted = np.where(fs[:, None] >= 0, np.arange(margins.shape[1])[None, :] <= fs[:, None], True)
    np.testing.assert_allclose(np.min(np.where(attempted, margins, np.inf), axis=1), r.outcome["zmp_margin"], atol=1e-12)
    # the push does reach the plant: without it, a push-free draw of the same key walks otherwise
    assert len(set(np.round(r.outcome["zmp_margin"], 9))) == spec.n_instances
    assert r.outcome["feasible"][0] and not r.outcome["feasible"].all()


def test_push_phase_family_places_the_push_in_the_gait_cycle():
    from ismpc_jax.sweep_families import push_time

    base = ROOT / "configs" / "nao_robust.toml"  # fixed timing: 0.2 s initial double support (ROBUST), 0.5 s steps
    text = ROBUST.format(base=base) + '[axes."push.step"]\nvalues = [1, 3]\n[axes."push.phase"]\nvalues = [0.0, 0.5]\n'
    spec = sweep.loads_spec(text)
    batch = materialize(spec, spec.groups()[0], np.arange(4))
    np.testing.assert_allclose(batch.cfg.disturbance.push_time, [0.2, 0.45, 1.2, 1.45], atol=1e-12)
    np.testing.assert_allclose(batch.derived["push.time"], batch.cfg.disturbance.push_time)
    assert push_time(spec.base, np.array(2.0), np.array(0.0)) == pytest.approx(0.7)
    with pytest.raises(SweepError, match=r"push.phase = 1.0: must lie in \[0, 1\)"):
        bad = sweep.loads_spec(ROBUST.format(base=base) + '[axes."push.phase"]\nvalues = [1.0]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="needs gait.timing = 'fixed'"):
        bad = sweep.loads_spec('[sweep]\nbase = "nao"\n[axes."push.phase"]\nvalues = [0.5]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="do not sweep"):
        sweep.loads_spec(text + '[axes."gait.step_duration"]\nvalues = [0.4, 0.6]\n')
    with pytest.raises(SweepError, match="which an axis sweeps"):
        bad = sweep.loads_spec(text + '[axes."disturbance.push_time"]\nvalues = [0.3]\n')
        materialize(bad, bad.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match="nothing to draw"):
        bad = sweep.loads_spec('[sweep]\nbase = "nao"\n[family.draws]\n')
        materialize(bad, bad.groups()[0], np.arange(1))


@pytest.mark.parametrize("extra, match", [
    ('[config]\nrobust.restriction = "linear"\nrobust.slope_rule = "prop7"\n[axes."robust.restriction_slope"]\n'
     'values = [0.01]\n', "slope_rule = 'prop7'"),
    ('[axes."robust.restriction_slope"]\nvalues = [0.01]\n', "restriction = 'none'"),
    ('[axes."robust.disturbance_range"]\nvalues = [0.1]\n', "Δ_max does not reach r"),
])
def test_axes_that_would_sweep_nothing_are_rejected(extra, match):
    with pytest.raises(SweepError, match=match):
        sweep.loads_spec('[sweep]\nbase = "nao"\n' + extra)

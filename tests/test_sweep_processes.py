"""Several processes writing one results folder: chunk ownership, per-process locks, the manifest merge, a killed
process resumed with another process count, and real jax.distributed processes on the CPU.

The processes are real (spawned, or the CLI in subprocesses); the task is the trivial toy one, so that
what is timed is the protocol, not a closed loop.
"""

import json
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import TOY, meta, toy_spec
from xla_env import xla_flags

from ismpc_jax import distributed, sweep
from ismpc_jax.config import ConfigError
from ismpc_jax.sweep import SweepError
from ismpc_jax.sweep.store import Store

ROOT = Path(__file__).resolve().parents[1]
NAMES = [f"g{g:04d}_c{c:06d}" for g in range(2) for c in range(3)]  # the toy sweep's chunks, in ownership order


def _worker(folder: str, index: int, count: int, delay: float) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)  # as conftest.py, which a spawned process does not run
    os.environ[sweep.CHUNK_DELAY_ENV] = str(delay)
    sweep.run(toy_spec(), folder, process=distributed.given(index, count), progress=False, plots=False)


def _spawn(folder: Path, count: int, delay=lambda i: 0.0) -> list:
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_worker, args=(str(folder), i, count, delay(i))) for i in range(count)]
    for p in procs:
        p.start()
    return procs


def _join(procs) -> None:
    for p in procs:
        p.join(timeout=300)
    assert [p.exitcode for p in procs] == [0] * len(procs)


def _owner(folder: Path, name: str) -> str:
    return meta(folder / "chunks" / f"{name}.npz")["run"]


def _assert_same(a: sweep.Results, b: sweep.Results) -> None:
    np.testing.assert_array_equal(a.index, b.index)
    for table in ("params", "derived", "outcome"):
        for k, v in getattr(a, table).items():
            np.testing.assert_array_equal(v, getattr(b, table)[k], err_msg=k)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """'single': one process; 'killed': two processes, process 1 killed after its first chunk, then resumed by three
    at once."""
    base = tmp_path_factory.mktemp("processes")
    out = {n: base / n for n in ("single", "killed")}
    sweep.run(toy_spec(), out["single"], progress=False, plots=False)
    procs = _spawn(out["killed"], 2, delay=lambda i: 60.0 * i)  # process 1 sleeps after each chunk
    first = out["killed"] / "chunks" / f"{NAMES[1]}.npz"
    deadline = time.monotonic() + 120
    while not first.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(procs[1].pid, signal.SIGKILL)
    _join(procs[:1])
    procs[1].join()
    state = {"chunks": sorted(p.stem for p in (out["killed"] / "chunks").glob("*.npz")),
             "manifest": json.loads((out["killed"] / "manifest.json").read_text()),
             "locks": sorted(p.name for p in (out["killed"] / "locks").glob("process-*.json"))}
    _join(_spawn(out["killed"], 3))
    return out, state


def test_a_killed_process_resumed_by_another_count_loses_and_repeats_nothing(folders):
    out, state = folders
    # the kill: process 0 finished its chunks and merged an incomplete manifest; process 1 left one chunk and its lock
    assert state["chunks"] == sorted([NAMES[0], NAMES[2], NAMES[4], NAMES[1]])
    # process 0's merge records the chunks on disk when it merges: process 1's chunk may land after it (a race the
    # protocol allows; the resume's scan finds it), never a chunk that is not on disk
    assert set(state["manifest"]["done"]) <= set(state["chunks"]) and not state["manifest"]["complete"]
    assert state["locks"] == ["process-0001.json"]
    r = sweep.load(out["killed"])
    assert r.complete and r.manifest["complete"] and r.manifest["done"] == NAMES
    _assert_same(sweep.load(out["single"]), r)
    first = {x["record"] for x in r.manifest["runs"] if x["processes"] == 2}
    second = [x for x in r.manifest["runs"] if x["processes"] == 3]
    assert len(first) == 2 and len(second) == 3
    for k, name in enumerate(NAMES):  # the chunks on disk before the resume kept their writer, the others by k mod 3
        if name in state["chunks"]:
            assert _owner(out["killed"], name) in first
        else:
            assert _owner(out["killed"], name).startswith(f"p{k % 3:04d}-") and _owner(out["killed"], name) not in first
    assert sum(x["chunks_computed"] for x in second) == 2  # exactly the missing chunks, once each
    assert sorted(x["process"] for x in second) == [0, 1, 2] and all(x["finished"] for x in r.manifest["runs"]
                                                                     if x["processes"] == 3)
    assert sorted(p.stem for p in (out["killed"] / "runs").glob("*.json")) == sorted(x["record"] for x in r.manifest["runs"])
    assert not list((out["killed"] / "locks").glob("process-*.json"))  # the resume's processes released theirs
    assert not list((out["killed"] / "chunks").glob(".*"))
    assert (out["killed"] / "summary.md").exists()


def test_locks_refuse_a_duplicate_id_another_count_and_a_one_process_run(tmp_path):
    sweep.run(toy_spec(), tmp_path, progress=False, plots=False, max_chunks=1)
    holder = Store(tmp_path)
    holder.acquire(distributed.given(0, 2))  # flock: another descriptor conflicts even within this process
    try:
        with pytest.raises(SweepError, match=r"being written by a run of 2 processes .*process-\*\.json"):
            Store(tmp_path).acquire()
        with pytest.raises(SweepError, match="process 0 is already running"):
            Store(tmp_path).acquire(distributed.given(0, 2))
        with pytest.raises(SweepError, match="a run of 2 processes; this one has 3"):
            Store(tmp_path).acquire(distributed.given(2, 3))
        other = Store(tmp_path)
        other.acquire(distributed.given(1, 2))  # the run's other process
        lock = json.loads((tmp_path / "locks" / "process-0001.json").read_text())
        assert lock["pid"] == os.getpid() and lock["process"] == 1 and lock["processes"] == 2
        other.release()
    finally:
        holder.release()
    one = Store(tmp_path)
    one.acquire()  # free again for one process
    with pytest.raises(SweepError, match=f"being written by pid {os.getpid()}"):
        Store(tmp_path).acquire(distributed.given(1, 2))
    one.release()
    with pytest.raises(ConfigError, match=r"process id = 3: must be an integer in \[0, 2\]"):
        distributed.given(3, 3)
    with pytest.raises(ConfigError, match="process count = 0"):
        distributed.given(0, 0)


def test_the_merge_is_idempotent_and_follows_the_chunk_files(folders, tmp_path):
    shutil.copytree(folders[0]["killed"], tmp_path / "copy")
    store = Store(tmp_path / "copy")
    before = (tmp_path / "copy" / "manifest.json").read_text()
    every = set(NAMES)
    assert store.merge(lambda: every, every) and (tmp_path / "copy" / "manifest.json").read_text() == before
    assert not store.merge(lambda: every - {NAMES[0]}, every)  # a scan that finds a chunk gone says so
    assert store.merge(lambda: every, every) and (tmp_path / "copy" / "manifest.json").read_text() == before


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_jax_distributed_processes_on_the_cpu_write_one_folder(tmp_path):
    """Two processes joined by jax.distributed (coordinator on localhost), two emulated CPU devices each."""
    spec = tmp_path / "toy.toml"
    spec.write_text(TOY.format(seed=1).replace('task = "toy"', 'task = "toy"\nplugins = ["sweep_helpers"]'))
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")]),
               JAX_PLATFORMS="cpu", JAX_ENABLE_X64="1", XLA_FLAGS=xla_flags("--xla_force_host_platform_device_count=2"),
               ISMPC_DISTRIBUTED="1", JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES="2")
    procs = [subprocess.Popen([sys.executable, "-m", "ismpc_jax.sweep.cli", "sweep", str(spec), "--out",
                               str(tmp_path / "out"), "--no-plots", "--quiet"], env=dict(env, JAX_PROCESS_ID=str(i)),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    r = sweep.load(tmp_path / "out")
    assert r.complete and r.manifest["complete"]
    records = sorted(r.manifest["runs"], key=lambda x: x["process"])
    assert [(x["process"], x["processes"], x["devices"]["count"]) for x in records] == [(0, 2, 2), (1, 2, 2)]
    for k, name in enumerate(NAMES):
        assert _owner(tmp_path / "out", name).startswith(f"p{k % 2:04d}-")
    one = sweep.run(sweep.load_spec(spec), tmp_path / "one", progress=False, plots=False)
    _assert_same(one, r)


def test_importing_the_package_and_its_cli_starts_no_jax_backend():
    """jax.distributed.initialize must precede any JAX computation, and `ismpc sweep --distributed` calls it after
    importing the sweep package."""
    code = ("import ismpc_jax.cli, ismpc_jax.sweep.cli, ismpc_jax.verify\n"
            "from jax._src import xla_bridge\n"
            "assert not xla_bridge.backends_are_initialized()\n")
    proc = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu"),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr

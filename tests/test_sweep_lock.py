"""The results folder's lock excludes: real concurrent processes (spawned), fresh locks and locks left by SIGKILL."""

import json
import multiprocessing as mp
import os
import signal
import socket
import time
from pathlib import Path

import pytest

try:  # the store moves into the sweep package; the lock does not depend on where it lives
    from ismpc_jax.sweep import store as store_module
except ImportError:
    from ismpc_jax import sweep_store as store_module

WORKERS = 4
TRIALS = 30
HOLD = 0.05  # [s] a holder keeps the lock this long, so that a second holder would overlap it


def _contend(folders, barrier, active, peaks, hold):
    """In each folder in turn: all workers try at once; a holder counts itself in ``active`` while it holds."""
    for t, folder in enumerate(folders):
        barrier.wait()
        store = store_module.Store(folder)
        try:
            store.acquire()
        except store_module.SweepError:
            barrier.wait()
            continue
        with active.get_lock():
            active.value += 1
            peaks[t] = max(peaks[t], active.value)
        time.sleep(hold)
        with active.get_lock():
            active.value -= 1
        store.release()
        barrier.wait()


def _hold_all_then_wait(folders, ready):
    """Take every folder's lock, report, and wait to be killed (leaving stale locks)."""
    stores = [store_module.Store(f) for f in folders]
    for s in stores:
        s.acquire()
    ready.set()
    time.sleep(600)


def _race(folders) -> list[int]:
    """Peak number of simultaneous holders per folder, WORKERS spawned processes contending."""
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(WORKERS)
    active = ctx.Value("i", 0)
    peaks = ctx.Array("i", len(folders))
    procs = [ctx.Process(target=_contend, args=(folders, barrier, active, peaks, HOLD)) for _ in range(WORKERS)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=300)
    assert all(p.exitcode == 0 for p in procs), [p.exitcode for p in procs]
    return list(peaks)


def _folders(root: Path, name: str) -> list[str]:
    out = []
    for t in range(TRIALS):
        f = root / f"{name}{t:02d}"
        f.mkdir()
        out.append(str(f))
    return out


def test_exactly_one_holder_at_a_time_for_fresh_and_stale_locks(tmp_path):
    fresh = _folders(tmp_path, "fresh")
    stale = _folders(tmp_path, "stale")
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    victim = ctx.Process(target=_hold_all_then_wait, args=(stale, ready))
    victim.start()
    try:
        assert ready.wait(timeout=120)
    finally:
        os.kill(victim.pid, signal.SIGKILL)
        victim.join()
    for f in stale:  # the killed process left its lock files, naming it
        assert json.loads((Path(f) / "lock.json").read_text())["pid"] == victim.pid
    peaks = _race(fresh + stale)  # one set of spawned workers for both (each spawn imports jax)
    fresh_peaks, stale_peaks = peaks[:TRIALS], peaks[TRIALS:]
    # exactly one: at most one holder at any time, and someone always gets a lock that nobody holds
    assert fresh_peaks == [1] * TRIALS, fresh_peaks
    assert stale_peaks == [1] * TRIALS, stale_peaks
    for f in fresh + stale:  # every holder released its lock
        assert not (Path(f) / "lock.json").exists()


def _hold_one(folder, ready, release):
    s = store_module.Store(folder)
    s.acquire()
    ready.set()
    release.wait(timeout=120)
    s.release()


def test_a_held_lock_names_its_holder_and_is_free_after_release(tmp_path):
    ctx = mp.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold_one, args=(str(tmp_path), ready, release))
    holder.start()
    try:
        assert ready.wait(timeout=120)
        with pytest.raises(store_module.SweepError) as info:
            store_module.Store(tmp_path).acquire()
        msg = str(info.value)
        assert f"results folder {tmp_path} is being written by pid {holder.pid} on host {socket.gethostname()} since " in msg
    finally:
        release.set()
        holder.join(timeout=120)
    assert holder.exitcode == 0
    s = store_module.Store(tmp_path)
    s.acquire()  # free again
    assert json.loads((tmp_path / "lock.json").read_text())["pid"] == os.getpid()
    s.release()
    assert not (tmp_path / "lock.json").exists()

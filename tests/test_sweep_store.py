"""The results folder of a sweep: the manifest and chunk-file resume protocol, temporary files, locks, refusals."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from sweep_helpers import Stream, meta, toy_spec

from ismpc_jax import sweep
from ismpc_jax.sweep import SweepError
from ismpc_jax.sweep.store import Store


def test_stop_and_resume_in_process_and_the_manifest_protocol(tmp_path):
    spec = toy_spec()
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
    stream = Stream()
    r = sweep.resume(tmp_path / "part", stream=stream, plots=False)
    assert r.complete and not list(store.chunks.glob(".*"))
    for k in ("y", "ok", "tc"):
        np.testing.assert_array_equal(r.outcome[k], whole.outcome[k])
    m = r.manifest
    assert m["runs"][1]["chunks_computed"] == 4  # exactly the missing ones
    for name in done_before:
        assert meta(store.chunks / name)["run"] == 0
    (store.chunks / "g0001_c000000.npz").unlink()
    stream = Stream()
    r = sweep.resume(tmp_path / "part", stream=stream, plots=False)
    assert r.complete and "recomputed" in stream.text and r.manifest["runs"][2]["chunks_computed"] == 1


def test_resume_refuses_other_sweeps_edited_folders_and_live_locks(tmp_path):
    sweep.run(toy_spec(1), tmp_path / "a", progress=False, plots=False, max_chunks=1)
    with pytest.raises(SweepError, match=r"holds another sweep .* Choose a new --out"):
        sweep.run(toy_spec(2), tmp_path / "a", progress=False)
    # a live holder: another process with the folder's lock.json flock'ed (a pid written by hand is no lock)
    holder = subprocess.Popen([sys.executable, "-c",
                               "import fcntl, os, sys, time\n"
                               "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
                               "fcntl.flock(fd, fcntl.LOCK_EX)\n"
                               "os.write(fd, ('{\"pid\": %d, \"host\": \"h\", \"since\": \"t\"}' % os.getpid()).encode())\n"
                               "print('ready', flush=True)\n"
                               "time.sleep(60)\n", str(tmp_path / "a" / "lock.json")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        with pytest.raises(SweepError, match=f"is being written by pid {holder.pid}"):
            sweep.resume(tmp_path / "a", progress=False)
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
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
        sweep.run(toy_spec(1), tmp_path / "busy", progress=False)

"""Results folder of a sweep: atomic chunk files, a manifest, a lock, and the resume protocol.

Layout of ``DIR``::

    manifest.json        what the sweep is (hash, axes, groups, seed, chunk size, dtype), the
                         software and devices of every run, the chunks done; rewritten atomically
    sweep.toml           the resolved sweep; ``base = "config.toml"`` makes the folder self-contained
    config.toml          the resolved base config (with [config] overrides)
    groups/gNNNN.toml    the resolved config of each static group
    chunks/gNNNN_cNNNNNN.npz   one per chunk: instance numbers, parameters, derived values, outcomes
    summary.md, *.png    written at the end
    lock.json            while a process works on the folder: flock'ed by it, with its pid, host and start

Every file is written to a hidden temporary name in the same folder, flushed to disk and then
renamed over the target (``os.replace`` is atomic on POSIX), so a reader, or a process killed at
any point, only ever sees complete files. Chunk identity is (group, chunk index), which the
sweep's hash fixes. Resuming trusts the chunk files, not the manifest: a chunk whose file exists
and carries the right hash, group, chunk and instance numbers is done (the manifest may lag by
the one chunk written just before a kill), any other chunk is computed, so none is lost or
computed twice. Temporary files left by a killed process are deleted.
"""

from __future__ import annotations

import datetime as _dt
import json
import fcntl
import os
import socket
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ismpc_jax.sweep.base import FORMAT, SweepError

__all__ = ["Store", "atomic_write", "atomic_write_text", "chunk_name", "read_chunk"]

MANIFEST = "manifest.json"
LOCK = "lock.json"


def chunk_name(group: int, chunk: int) -> str:
    return f"g{group:04d}_c{chunk:06d}"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """Write ``path`` through ``write(fileobj)`` to a temporary file, fsync it, rename it over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def read_chunk(path: Path) -> dict[str, np.ndarray]:
    """All arrays of a chunk file, plus its ``meta`` as a dict."""
    # opened here: np.load(path) leaves its file open when the archive is torn
    with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
        out = {k: data[k] for k in data.files}
    out["meta"] = json.loads(str(out["meta"]))
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _holder(path: Path) -> str:
    """"pid P on host H since T" from a held lock file; its holder may not have written it yet."""
    for _ in range(20):
        try:
            other = json.loads(path.read_text() or "null")
        except (OSError, json.JSONDecodeError):
            other = None
        if isinstance(other, dict):
            return f"pid {other.get('pid')} on host {other.get('host')} since {other.get('since')}"
        time.sleep(0.01)
    return "another process (it has not recorded its pid yet)"


class Store:
    """One results folder (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.chunks = self.root / "chunks"
        self.manifest: dict[str, Any] = {}
        self._locked = False
        self._lock_fd: int | None = None

    # ---- manifest
    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    def exists(self) -> bool:
        return self.manifest_path.exists()

    def read_manifest(self) -> dict[str, Any]:
        if not self.exists():
            raise SweepError(f"{self.root}: not a sweep results folder (no {MANIFEST})")
        try:
            self.manifest = json.loads(self.manifest_path.read_text())
        except json.JSONDecodeError as exc:
            raise SweepError(f"{self.manifest_path}: unreadable ({exc})") from None
        if self.manifest.get("format") != FORMAT:
            raise SweepError(f"{self.root}: results format {self.manifest.get('format')!r}, this version reads {FORMAT}")
        return self.manifest

    def write_manifest(self) -> None:
        atomic_write_text(self.manifest_path, json.dumps(self.manifest, indent=1, sort_keys=False) + "\n")

    # ---- lock
    def acquire(self) -> None:
        """Take the folder's lock: ``flock`` on ``lock.json``, held until ``release`` or the process's death.

        The kernel's lock is the only arbiter (atomic, and released when the holder dies, SIGKILL
        included); the file's content (pid, host, start time) only names the holder in the error.
        """
        path = self.root / LOCK
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise SweepError(f"results folder {self.root} is being written by {_holder(path)}; "
                                 f"wait for it, or stop it and resume") from None
            # a holder that released between our open and our flock unlinked the file we locked: start over
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": _now()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        os.fsync(fd)
        self._lock_fd = fd
        self._locked = True
        self.clean_temporaries()

    def release(self) -> None:
        if self._locked:
            # unlink while still holding the lock, then close (which unlocks): see the inode check in acquire
            (self.root / LOCK).unlink(missing_ok=True)
            os.close(self._lock_fd)
            self._lock_fd = None
            self._locked = False

    def clean_temporaries(self) -> list[Path]:
        """Delete temporary files of interrupted writes (only call while holding the lock)."""
        removed = []
        for folder in (self.root, self.chunks, self.root / "groups"):
            if folder.is_dir():
                for p in folder.glob(".*.tmp-*"):
                    p.unlink(missing_ok=True)
                    removed.append(p)
        return removed

    # ---- chunks
    def chunk_path(self, group: int, chunk: int) -> Path:
        return self.chunks / f"{chunk_name(group, chunk)}.npz"

    def write_chunk(self, group: int, chunk: int, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
        path = self.chunk_path(group, chunk)
        payload = {k: np.asarray(v) for k, v in arrays.items()}
        payload["meta"] = np.asarray(json.dumps(meta, sort_keys=True))
        atomic_write(path, lambda f: np.savez(f, **payload))
        return path

    def valid_chunk(self, group: int, chunk: int, expected_index: np.ndarray) -> bool:
        """The chunk's file exists and belongs to this sweep (hash, group, chunk, instance numbers)."""
        path = self.chunk_path(group, chunk)
        if not path.exists():
            return False
        try:
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                index = data["index"]
        except Exception:  # noqa: BLE001 - unreadable: recompute it
            return False
        return (meta.get("hash") == self.manifest.get("hash") and meta.get("group") == group
                and meta.get("chunk") == chunk and np.array_equal(index, expected_index))

    def record_done(self, names: list[str]) -> None:
        done = set(self.manifest.get("done", []))
        done.update(names)
        self.manifest["done"] = sorted(done)
        self.write_manifest()

    def stray_chunks(self, expected: set[str]) -> list[Path]:
        """Chunk files that the sweep does not define (e.g. copied from another folder)."""
        if not self.chunks.is_dir():
            return []
        return [p for p in sorted(self.chunks.glob("*.npz")) if p.stem not in expected]

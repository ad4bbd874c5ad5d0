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
    locks/, runs/        several processes (``Store.acquire(process)``): each one's own lock and run
                         record, the count and merge locks (docs/architecture.md#sweeps-past-one-host)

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
from ismpc_jax.distributed import SINGLE, Process

__all__ = ["Store", "atomic_write", "atomic_write_text", "chunk_name", "read_chunk"]

MANIFEST = "manifest.json"
LOCK = "lock.json"
LOCKS = "locks"  # several processes: their own locks, the count lock, the merge lock
RUNS = "runs"  # several processes: one run record per process and run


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
        if isinstance(other, dict) and "pid" in other:
            return f"pid {other.get('pid')} on host {other.get('host')} since {other.get('since')}"
        if isinstance(other, dict) and "processes" in other:
            return (f"a run of {other['processes']} processes since {other.get('since')} (each named in "
                    f"{path.parent / LOCKS}/process-*.json)")
        time.sleep(0.01)
    return "another process (it has not recorded its pid yet)"


def _held(path: Path) -> bool:
    """Whether some process holds a flock on ``path`` (probed with a non-blocking exclusive lock, at once undone)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing drops the probe's lock
    return False


class Store:
    """One results folder (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.chunks = self.root / "chunks"
        self.manifest: dict[str, Any] = {}
        self._locked = False
        self._lock_fd: int | None = None
        self._shared_fds: list[int] = []
        self.process: Process = SINGLE
        self.owned_chunks: set[str] = set()  # several processes: the chunk names this one owns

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
    @property
    def locks(self) -> Path:
        return self.root / LOCKS

    def acquire(self, process: Process = SINGLE, owned: set[str] | frozenset = frozenset()) -> None:
        """Take the folder's lock(s); held until ``release`` or the process's death.

        One process: ``flock`` LOCK_EX on ``lock.json`` (a second run of the folder is refused).
        One of P > 1 processes: LOCK_SH on ``lock.json`` (a one-process run is refused while any
        of them lives, and they are refused while it lives; each writes the run's process count
        into it), LOCK_SH on ``locks/count-P.lock`` (a live run of another process count is
        refused: its chunk ownership would overlap) and LOCK_EX on its own
        ``locks/process-NNNN.json`` (a second process with the same id is refused), which holds its
        pid, host and heartbeat; ``owned``: the names of its chunks (their temporaries are its own
        to delete). The kernel's locks are the only arbiter (atomic, released when the holder
        dies, SIGKILL included); the files' content only names the holder in the error.
        """
        if process.single:
            self._lock_fd = self._take(self.root / LOCK, fcntl.LOCK_EX, lambda path: (
                f"results folder {self.root} is being written by {_holder(path)}; wait for it, or stop it and resume"))
            self._lock_path = self.root / LOCK
            self._identity = {"pid": os.getpid(), "host": socket.gethostname(), "since": _now()}
            self._write_identity()
            self._locked = True
            self.clean_temporaries()
            return
        self._shared_fds = []
        try:
            shared = self._take(self.root / LOCK, fcntl.LOCK_SH, lambda path: (
                f"results folder {self.root} is being written by {_holder(path)} (one process); wait for it, or stop "
                f"it, before starting process {process.index} of {process.count}"))
            self._shared_fds.append(shared)
            os.ftruncate(shared, 0)  # names the run in a one-process run's refusal (every process: same content)
            os.pwrite(shared, json.dumps({"processes": process.count, "since": _now()}).encode(), 0)
            self.locks.mkdir(exist_ok=True)
            count_path = self.locks / f"count-{process.count}.lock"
            self._shared_fds.append(self._take(count_path, fcntl.LOCK_SH, lambda path: (
                f"results folder {self.root}: a run of another process count is starting beside this one "
                f"({process.count} processes); run one process count at a time")))
            for other in sorted(self.locks.glob("count-*.lock")):
                if other != count_path and _held(other):
                    raise SweepError(f"results folder {self.root} is being written by a run of "
                                     f"{other.stem.split('-', 1)[1]} processes; this one has {process.count}: wait "
                                     "for it, or stop it and resume with any process count")
            path = self.locks / f"process-{process.index:04d}.json"
            self._lock_fd = self._take(path, fcntl.LOCK_EX, lambda path: (
                f"results folder {self.root}: process {process.index} is already running ({_holder(path)}); "
                "each process needs its own id"))
        except BaseException:
            for fd in self._shared_fds:
                os.close(fd)
            self._shared_fds = []
            raise
        self._lock_path = path
        self._identity = {"pid": os.getpid(), "host": socket.gethostname(), "since": _now(),
                          "process": process.index, "processes": process.count}
        self._write_identity()
        self._locked = True
        self.process = process
        self.owned_chunks = set(owned)
        self.clean_temporaries()

    def _take(self, path: Path, mode: int, busy: Callable[[Path], str]) -> int:
        """An fd of ``path`` flock'ed with ``mode`` (non-blocking; SweepError(busy(path)) when held)."""
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, mode | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise SweepError(busy(path)) from None
            # a holder that released between our open and our flock unlinked the file we locked: start over
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(path))
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)

    def _write_identity(self, **extra: Any) -> None:
        text = json.dumps({**self._identity, **extra}).encode()
        os.ftruncate(self._lock_fd, 0)
        os.pwrite(self._lock_fd, text, 0)
        os.fsync(self._lock_fd)

    def heartbeat(self, **info: Any) -> None:
        """Rewrite the held lock file with the time and ``info`` (e.g. chunks computed), for whoever watches."""
        if self._locked:
            self._write_identity(heartbeat=_now(), **info)

    def release(self) -> None:
        if self._locked:
            # unlink while still holding the lock, then close (which unlocks): see the inode check in _take
            self._lock_path.unlink(missing_ok=True)
            os.close(self._lock_fd)
            for fd in getattr(self, "_shared_fds", []):  # shared locks: others may hold them, the files stay
                os.close(fd)
            self._shared_fds = []
            self._lock_fd = None
            self._locked = False
            self.process = SINGLE
            self.owned_chunks = set()

    def clean_temporaries(self) -> list[Path]:
        """Delete temporary files of interrupted writes that no live process may still be writing.

        One process (the folder's only writer): all of them. One of several: those of the chunks
        it owns; the merge, under its own lock, deletes the rest.
        """
        removed = []
        owned = None if self.process.single else self._owned_temporary
        for folder in (self.root, self.chunks, self.root / "groups", self.root / RUNS):
            if folder.is_dir():
                for p in folder.glob(".*.tmp-*"):
                    if owned is None or owned(p):
                        p.unlink(missing_ok=True)
                        removed.append(p)
        return removed

    def _owned_temporary(self, path: Path) -> bool:
        name = path.name[1:].split(".tmp-", 1)[0]  # ".g0000_c000002.npz.tmp-123" -> "g0000_c000002.npz"
        if path.parent == self.chunks:
            return name.removesuffix(".npz") in self.owned_chunks
        return path.parent == self.root / RUNS and name.startswith(f"p{self.process.index:04d}-")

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

    # ---- several processes: run records and the manifest merge
    def write_record(self, name: str, info: dict[str, Any]) -> None:
        """This process's run record ``runs/NAME.json`` (rewritten atomically as it goes)."""
        (self.root / RUNS).mkdir(exist_ok=True)
        atomic_write_text(self.root / RUNS / f"{name}.json", json.dumps({**info, "record": name}, indent=1) + "\n")

    def records(self) -> list[dict[str, Any]]:
        """Every run record of ``runs/``, by start time and process."""
        out = []
        for path in sorted((self.root / RUNS).glob("*.json")):
            try:
                out.append(json.loads(path.read_text()))
            except (OSError, json.JSONDecodeError):  # written atomically: only a hand-edited file gets here
                continue
        return sorted(out, key=lambda r: (str(r.get("started")), r.get("process", 0), r.get("record", "")))

    def merge(self, scan: Callable[[], set[str]], expected: set[str]) -> bool:
        """Fold the run records and the chunks that ``scan()`` finds valid into manifest.json; True if complete.

        Under an exclusive flock on ``locks/merge.lock``, so merges never interleave; the chunks are
        scanned inside it (a merge never records fewer chunks than an earlier one). The manifest
        is recomputed from the files (records and chunks), not updated, so a merge is idempotent
        and any process may run it any number of times; it is written atomically.
        """
        self.locks.mkdir(exist_ok=True)
        fd = os.open(self.locks / "merge.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)  # blocking: a merge takes milliseconds
            self.read_manifest()
            done = scan()
            own = [r for r in self.manifest.get("runs", []) if "record" not in r]  # one-process runs
            self.manifest["runs"] = sorted(own + self.records(), key=lambda r: str(r.get("started")))
            self.manifest["done"] = sorted(done)
            self.manifest["complete"] = done == expected
            self.write_manifest()
            for p in self.root.glob(f".{MANIFEST}.tmp-*"):  # only merges write the manifest now
                p.unlink(missing_ok=True)
            return self.manifest["complete"]
        finally:
            os.close(fd)

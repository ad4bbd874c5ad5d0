"""Sweeps: many closed-loop instances, chunked, sharded over every device, resumable.

    spec = sweep.load_spec("configs/sweeps/nao_height_speed.toml")
    results = sweep.run(spec, "results/nao_height_speed")     # or sweep.resume("results/...")
    print(sweep.summarize(results))

* **Declaration** (``sweep.spec``): a base config, axes over any config field or family
  parameter (grid or random), a seed. Instances are numbered; a random value depends only on
  (seed, axis, instance number).
* **Groups**: static axes (T_c, T_p, tail, solver settings…) fix the program, so the instances
  are grouped by static values, one compiled program per group, compiled ahead of time
  (``jit(...).lower(...).compile()``) with its compile time reported apart.
* **Chunks**: each group is cut into chunks of ``chunk_size`` instances (the last one padded
  by repeating its last instance, the padding dropped on return). A chunk is one device's share
  of a device call, so a device's memory is bounded by the chunk, whatever the sweep's size.
  The next call is prepared and dispatched before the previous one is fetched and written
  (JAX's asynchronous dispatch), so the host work overlaps the device's.
* **Sharding**: a ``Mesh`` over this process's devices with one axis, ``batch``; every input
  leaf and output is sharded along its leading (instance) axis with ``NamedSharding(mesh,
  P("batch"))``. A call on D devices holds D chunks, one per device (a call short of chunks is
  filled with copies of its last one, never stored), and each device runs the same
  single-device executable on its ``chunk_size`` rows (``DevicePrograms``: no SPMD
  partitioning, whose optimizations change the round-off), so an instance's result does not
  depend on D. The same code runs on one CPU, one GPU or several.
  ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` emulates two CPU devices.
* **Storage and resume** (``sweep.store``): one ``.npz`` per chunk written atomically, a
  manifest, the resolved spec and config, the versions and devices; an interrupted sweep
  resumes from the chunk files, computing exactly the missing ones, on any device count.
* **Several processes** (``ismpc_jax.distributed``, ``run(..., process=)``): P processes (hosts)
  write one folder; chunk k is computed by process k mod P, each with its own lock and run
  record, and the manifest is merged from the files (docs/architecture.md#sweeps-past-one-host).

Results are reproducible from the seed. On any device count (and process count) they are
bitwise identical, the per-device executable and shapes being the same (on a GPU, given the
same XLA autotuning choices: the persistent compilation cache makes every device load one
compile); across chunk sizes they agree to floating-point round-off in the batched kernels
(tests compare both).
"""

from __future__ import annotations

import os
import platform
import socket
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ismpc_jax import config
from ismpc_jax.config import Config
from ismpc_jax.sweep.base import FORMAT, SweepError
from ismpc_jax.sweep.batch import materialize
from ismpc_jax.sweep.registry import families, tasks
from ismpc_jax.sweep.results import Results, load
from ismpc_jax.sweep.spec import Group, SweepSpec, load_spec
from ismpc_jax.distributed import SINGLE, Process
from ismpc_jax.sweep.store import Store, atomic_write_text, chunk_name
from ismpc_jax.sweep.summary import summarize
from ismpc_jax.sweep.closed_loop import compose_disturbances, task_inputs

__all__ = ["run", "resume", "device_description", "instance_function", "make_program", "put_batch", "Progress",
           "DevicePrograms",
           "CHUNK_DELAY_ENV", "JOIN_TIMEOUT_ENV"]

CHUNK_DELAY_ENV = "ISMPC_SWEEP_CHUNK_DELAY"  # seconds to sleep after each device call (tests: a window to kill in)
JOIN_TIMEOUT_ENV = "ISMPC_SWEEP_JOIN_TIMEOUT"  # seconds a process other than 0 waits for the folder's creation


# --------------------------------------------------------------------------------------
# devices and programs
# --------------------------------------------------------------------------------------
def _devices(devices: Any = None) -> list:
    """This process's devices: every local one of the default backend, of a named backend, or a given list."""
    import jax

    if devices is None or devices == "all":
        return list(jax.local_devices())
    if isinstance(devices, str):
        try:
            return list(jax.local_devices(backend=devices))
        except RuntimeError as exc:
            raise SweepError(f"devices = {devices!r}: no such backend here ({exc})") from None
    devs = list(devices)
    if not devs:
        raise SweepError("devices: the list is empty")
    foreign = [d for d in devs if d.process_index != jax.process_index()]
    if foreign:
        raise SweepError(f"devices: {foreign[0]} belongs to process {foreign[0].process_index}; a process computes "
                         "on its own (local) devices only")
    return devs


def device_description(devices: Sequence) -> dict[str, Any]:
    import jax

    kinds = sorted({f"{d.platform}:{getattr(d, 'device_kind', '?')}" for d in devices})
    return {"count": len(devices), "kinds": kinds, "backend": devices[0].platform, "jax": jax.__version__,
            "host": socket.gethostname(), "python": platform.python_version()}


def _check_dtype(spec: SweepSpec) -> None:
    import jax

    x64 = bool(jax.config.read("jax_enable_x64"))
    if spec.dtype == "float64" and not x64:
        raise SweepError("this sweep runs in float64 ([sweep] dtype): enable JAX's x64 mode before any JAX work "
                         "(JAX_ENABLE_X64=1, or jax.config.update('jax_enable_x64', True); the CLI does it)")


def instance_function(spec: SweepSpec):
    """The per-instance function ``f(cfg, inputs) -> {outcome: scalar}`` of a sweep (traced, one instance).

    It casts the config to the sweep's dtype, builds the active families' disturbances and calls
    the task. The engine jits and vmaps it; other users (e.g. gradient tuning) can vmap and
    differentiate it over batches from ``materialize``.
    """
    import jax.numpy as jnp

    task = tasks()[spec.task]
    fams = [families()[n] for n in spec.active_families]
    dtype = jnp.dtype(spec.dtype)
    fn = task.fn if task.bind is None else task.bind(spec)

    def instance(cfg: Config, inputs: dict):
        cfg = config.cast(cfg, dtype)
        makers = []
        for fam in fams:
            if fam.disturbance is not None:
                makers.append(lambda fam=fam: fam.disturbance(cfg, task_inputs(inputs, fam.name)))
        return dict(fn(cfg, inputs, compose_disturbances(makers)))

    return instance


class DevicePrograms:
    """One group's program on D devices: the same single-device executable on each, on its own rows.

    Called like a jitted function on arrays sharded along the instance axis with ``sharding``
    (``put_batch``), it hands device d its shard (rows d·n to (d+1)·n), dispatches the D
    executables (asynchronously: the devices run at once) and returns the outputs as arrays
    with the same sharding, assembled without a copy. No SPMD partitioning: a multi-device
    compile optimizes differently from a single-device one (round-off differences in the
    closed loop), so the per-device executable is compiled for one device, and an instance's
    result is bitwise the same on any device count.
    """

    def __init__(self, executables: Sequence, sharding, rows: int):
        self.executables = list(executables)
        self.sharding = sharding
        self.rows = rows  # instances per device

    def __call__(self, cfg, inputs):
        import jax

        leaves, tree = jax.tree.flatten((cfg, inputs))
        parts: list[list] = [[None] * len(leaves) for _ in self.executables]
        for j, leaf in enumerate(leaves):
            for shard in leaf.addressable_shards:
                parts[(shard.index[0].start or 0) // self.rows][j] = shard.data
        outs = [exe(*jax.tree.unflatten(tree, part)) for exe, part in zip(self.executables, parts)]
        n = len(self.executables) * self.rows
        return jax.tree.map(lambda *pieces: jax.make_array_from_single_device_arrays(
            (n,) + pieces[0].shape[1:], self.sharding, list(pieces)), *outs)

    def memory_analysis(self):
        """XLA's memory analysis of one device's executable (``rows`` instances)."""
        return self.executables[0].memory_analysis()


def make_program(spec: SweepSpec, group: Group, devices: Sequence, batch) -> tuple[Any, Any, float]:
    """Compile the group's program for ``batch``'s shapes: (program, sharding, compile seconds).

    ``batch`` holds D · n instances for the D ``devices``; the program (``DevicePrograms``) runs
    ``jit(vmap(instance))`` compiled for n instances on each device, taking and returning arrays
    sharded on the instance axis over a one-axis mesh of ``devices`` (``sharding``). The first
    device's executable is compiled alone, the others' then at once (threads; with JAX's
    persistent compilation cache on a GPU they are loaded from the first one's entry).
    """
    import concurrent.futures

    import jax
    import jax.numpy as jnp
    from jax.sharding import Mesh, NamedSharding, PartitionSpec, SingleDeviceSharding

    dtype = jnp.dtype(spec.dtype)
    instance = instance_function(spec)
    mesh = Mesh(np.asarray(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    total = batch.index.shape[0]
    if total % len(devices):
        raise SweepError(f"make_program: a batch of {total} instances does not split over {len(devices)} devices")
    rows = total // len(devices)
    cfg_shape = jax.tree.map(lambda a: jax.ShapeDtypeStruct((rows,) + a.shape[1:], dtype), batch.cfg)
    in_shape = {k: jax.ShapeDtypeStruct((rows,) + v.shape[1:], _input_dtype(v, dtype)) for k, v in batch.inputs.items()}

    def compile_for(device):
        one = SingleDeviceSharding(device)
        return jax.jit(jax.vmap(instance), in_shardings=one, out_shardings=one).lower(cfg_shape, in_shape).compile()

    t0 = time.perf_counter()
    try:
        first = compile_for(devices[0])
    except TypeError as exc:
        if spec.dtype == "float32" and bool(jax.config.read("jax_enable_x64")):
            raise SweepError(f"float32 sweep with x64 on failed to trace ({exc}); the core loop mixes dtypes under "
                             "x64: run float32 sweeps with x64 off, or set [sweep] dtype = 'float64'") from None
        raise
    rest = []
    if len(devices) > 1:
        with concurrent.futures.ThreadPoolExecutor(len(devices) - 1) as pool:
            rest = list(pool.map(compile_for, devices[1:]))
    return DevicePrograms([first, *rest], sharding, rows), sharding, time.perf_counter() - t0


def _input_dtype(value: np.ndarray, dtype) -> Any:
    return dtype if np.issubdtype(value.dtype, np.floating) else value.dtype


def put_batch(batch, sharding, dtype):
    """A Batch's config and inputs cast to ``dtype`` (float leaves) and placed on the devices with ``sharding``."""
    import jax

    cfg = jax.tree.map(lambda a: np.asarray(a, dtype=dtype), batch.cfg)
    inputs = {k: np.asarray(v, dtype=_input_dtype(v, dtype)) for k, v in batch.inputs.items()}
    return jax.device_put(cfg, sharding), jax.device_put(inputs, sharding)


# --------------------------------------------------------------------------------------
# progress
# --------------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar: instances done, rate (instances/s, compile excluded) and ETA."""

    def __init__(self, total: int, done: int, stream=None, enabled: bool = True, width: int = 28):
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.width = width
        self.busy = 0.0  # seconds of steady-state computing (compiles excluded)
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_print = 0.0
        self._last_len = 0
        self.compiles_left = 0  # groups still to compile (their compile time joins the ETA)
        self.compile_times: list[float] = []

    def compiled(self, seconds: float) -> None:
        self.compiles_left = max(0, self.compiles_left - 1)
        self.compile_times.append(seconds)

    @property
    def rate(self) -> float:
        n = self.done - self.start_done
        return n / self.busy if self.busy > 0 and n > 0 else float("nan")

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        rate = self.rate
        left = self.total - self.done
        eta = left / rate if rate == rate and rate > 0 else float("nan")
        if self.compile_times and self.compiles_left:
            eta += self.compiles_left * sum(self.compile_times) / len(self.compile_times)
        eta_s = "--:--" if eta != eta else _clock(eta)
        rate_s = "  -- inst/s" if rate != rate else f"{rate:8.1f} inst/s"
        return f"[{bar}] {self.done}/{self.total} {100 * frac:5.1f}% {rate_s} ETA {eta_s}"

    def start_clock(self) -> None:
        """Start timing steady-state work (after a compile)."""
        self._mark = time.perf_counter()

    def update(self, n: int) -> None:
        """``n`` more instances are done; the time since the last update (or start_clock) counts as busy."""
        now = time.perf_counter()
        mark = getattr(self, "_mark", None)
        if mark is not None:
            self.busy += now - mark
        self._mark = now
        self.done += n
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            text = self.line()
            pad = max(0, self._last_len - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._last_len = len(text)
            self.stream.flush()
        elif now - self._last_print > 2.0 or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last_print = now

    def note(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty and self._last_len:
            self.stream.write("\n")
            self._last_len = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._last_len:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


# --------------------------------------------------------------------------------------
# creating / opening a results folder
# --------------------------------------------------------------------------------------
def _package_version() -> str:
    import ismpc_jax

    return getattr(ismpc_jax, "__version__", "?")


def _new_manifest(spec: SweepSpec) -> dict[str, Any]:
    import jax

    groups = []
    for g in spec.groups():
        groups.append({"index": g.index, "static": {k: v for k, v in g.static.items()}, "start": g.start,
                       "stop": g.stop, "chunks": g.chunks, "config": f"groups/g{g.index:04d}.toml"})
    task = tasks()[spec.task]
    return {
        "format": FORMAT,
        "hash": spec.hash,
        "name": spec.name,
        "description": spec.description,
        "task": {"name": task.name, "version": task.version, "success": task.success, "margins": list(task.margins)},
        "families": {n: families()[n].version for n in spec.active_families},
        "seed": spec.seed,
        "samples": spec.samples,
        "chunk_size": spec.chunk_size,
        "dtype": spec.dtype,
        "instances": spec.n_instances,
        "chunks": spec.n_chunks,
        "axes": [{"name": a.name, "kind": a.kind, "static": a.static, "random": a.random,
                  "values": list(a.values), "args": list(a.args), "label": a.label} for a in spec.axes],
        "groups": groups,
        "plots": spec.plots,
        "spec": "sweep.toml",
        "config": "config.toml",
        "base_source": spec.base_source,
        "created": _dt_now(),
        "software": {"ismpc_jax": _package_version(), "jax": jax.__version__,
                     "jaxlib": getattr(__import__("jaxlib"), "__version__", "?"), "numpy": np.__version__,
                     "python": platform.python_version()},
        "runs": [],
        "done": [],
        "complete": False,
    }


def _dt_now() -> str:
    import datetime as dt

    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def _create(store: Store, spec: SweepSpec) -> None:
    store.root.mkdir(parents=True, exist_ok=True)
    (store.root / "groups").mkdir(exist_ok=True)
    store.chunks.mkdir(exist_ok=True)
    atomic_write_text(store.root / "config.toml", config.to_toml(spec.base))
    for g in spec.groups():
        atomic_write_text(store.root / "groups" / f"g{g.index:04d}.toml", config.to_toml(g.cfg))
    atomic_write_text(store.root / "sweep.toml", spec.to_toml("config.toml"))
    store.manifest = _new_manifest(spec)
    store.write_manifest()


def _stored_spec(store: Store) -> SweepSpec:
    path = store.root / "sweep.toml"
    if not path.exists():
        raise SweepError(f"{store.root}: sweep.toml is missing; the folder cannot be resumed")
    return load_spec(path)


def _open(out: Path, spec: SweepSpec | None) -> tuple[Store, SweepSpec]:
    """Open ``out`` for writing: create it for ``spec``, or reopen it (checking the hash)."""
    store = Store(out)
    if store.exists():
        manifest = store.read_manifest()
        stored = _stored_spec(store)
        if stored.hash != manifest["hash"]:
            raise SweepError(f"{out}: sweep.toml (hash {stored.hash}) does not match the manifest (hash "
                             f"{manifest['hash']}); the folder was edited, start a new one")
        if spec is not None and spec.hash != manifest["hash"]:
            raise SweepError(f"{out} holds another sweep (hash {manifest['hash']}, '{manifest.get('name')}'); "
                             f"this config's hash is {spec.hash}. Choose a new --out, or delete the folder to start over")
        return store, stored
    if spec is None:
        raise SweepError(f"{out}: not a sweep results folder (no manifest.json); start it with a sweep config")
    if out.exists() and any(out.iterdir()):
        raise SweepError(f"{out} exists and is not empty (and is not a sweep folder); choose a new --out")
    _create(store, spec)
    return store, spec


# --------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------
def run(spec: SweepSpec | str | Path, out: str | Path, *, devices: Any = None, progress: bool = True,
        stream=None, plots: bool = True, max_chunks: int | None = None, process: Process = SINGLE) -> Results:
    """Run (or continue) a sweep into the folder ``out``; returns its results.

    ``spec``: a SweepSpec or the path of a sweep TOML. An existing folder of the same sweep
    (same hash) is resumed; a folder of another sweep is refused. ``max_chunks``: stop after
    computing that many chunks (the folder can be resumed later). ``devices``: None or "all"
    (every local device of the default backend), a backend name ("cpu", "gpu"), or a list of
    local devices. ``process``: this process's place among several writing ``out``
    (``ismpc_jax.distributed``): it computes the chunks it owns; process 0 creates the folder, the
    others wait for it.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    _check_dtype(spec)
    if process.index > 0:
        _wait_for_manifest(Path(out), process)
    store, spec = _open(Path(out), spec)
    return _run(store, spec, devices=devices, progress=progress, stream=stream, plots=plots, max_chunks=max_chunks,
                process=process)


def resume(out: str | Path, **kwargs) -> Results:
    """Continue the sweep stored in ``out`` (its own sweep.toml and config.toml); see ``run``."""
    store, spec = _open(Path(out), None)
    return _run(store, spec, **kwargs)


def _wait_for_manifest(out: Path, process: Process) -> None:
    """A process other than 0 waits (up to ISMPC_SWEEP_JOIN_TIMEOUT s, default 600) for process 0 to create ``out``."""
    timeout = float(os.environ.get(JOIN_TIMEOUT_ENV, "600") or 600)
    deadline = time.monotonic() + timeout
    while not (out / "manifest.json").exists():
        if time.monotonic() > deadline:
            raise SweepError(f"{out}: no manifest.json after {timeout:g} s; {process.describe()} waits for process 0 "
                             f"to create the folder (is it running, with the same --out?)")
        time.sleep(0.1)


def _valid_chunks(store: Store, groups: Sequence[Group]) -> set[str]:
    """Names of the chunks whose files are complete and belong to this sweep (the resume protocol's truth)."""
    done = set()
    for g in groups:
        for c in range(g.chunks):
            a, b = g.chunk_range(c)
            if store.valid_chunk(g.index, c, np.arange(a, b, dtype=np.int64)):
                done.add(chunk_name(g.index, c))
    return done


def _call_index(spec: SweepSpec, g: Group, call: Sequence[int], n_dev: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The instance numbers of each chunk of one device call, and the call's (n_dev · chunk_size,) padded index.

    Device d computes slot d, ``chunk_size`` rows: chunk ``call[d]`` padded by repeating its last
    instance, or, past the call's chunks, a copy of the last slot. Every device thus runs the
    same program on the same shapes whatever the device count, and an instance's result does
    not depend on it; padding rows are never stored.
    """
    size = spec.chunk_size
    indices, slots = [], []
    for c in call:
        a, b = g.chunk_range(c)
        index = np.arange(a, b, dtype=np.int64)
        indices.append(index)
        slots.append(np.concatenate([index, np.full(size - index.size, index[-1], np.int64)]))
    slots += [slots[-1]] * (n_dev - len(slots))
    return indices, np.concatenate(slots)


def _run(store: Store, spec: SweepSpec, *, devices=None, progress=True, stream=None, plots=True,
         max_chunks=None, process: Process = SINGLE) -> Results:
    import jax

    _check_dtype(spec)
    devs = _devices(devices)
    n_dev = len(devs)
    size = spec.chunk_size
    groups = spec.groups()
    ordinal = [(g, c) for g in groups for c in range(g.chunks)]  # the ownership order (docs/architecture.md)
    expected = {chunk_name(g.index, c) for g, c in ordinal}
    owned = {chunk_name(g.index, c) for k, (g, c) in enumerate(ordinal) if process.owns(k)}
    store.acquire(process, owned)
    try:
        stray = store.stray_chunks(expected)
        if stray:
            raise SweepError(f"{store.root}: chunk files that this sweep does not define: "
                             f"{', '.join(p.name for p in stray[:3])}{' …' if len(stray) > 3 else ''}")
        done = _valid_chunks(store, groups)
        dev = device_description(devs)
        run_info = {"started": _dt_now(), "pid": os.getpid(), "devices": dev, "ismpc_jax": _package_version(),
                    "jax": jax.__version__, "chunks_computed": 0, "instances_computed": 0, "busy_s": 0.0,
                    "compile_s": {}, "finished": None}
        lost: list[str] = []
        if process.single:
            lost = sorted(set(store.manifest.get("done", [])) - done)
            store.manifest["done"] = sorted(done)
            store.manifest.setdefault("runs", []).append(run_info)
            store.write_manifest()
            run_id: int | str = len(store.manifest["runs"]) - 1
            save = store.write_manifest  # run_info is in the manifest
        else:
            run_info.update(process=process.index, processes=process.count, host=socket.gethostname())
            run_id = f"p{process.index:04d}-{run_info['started'].replace(':', '')}-{os.getpid()}"
            save = lambda: store.write_record(run_id, run_info)  # noqa: E731
            save()
        mine = {g.index: [c for c in range(g.chunks) if chunk_name(g.index, c) in owned] for g in groups}
        total = sum(g.chunk_range(c)[1] - g.chunk_range(c)[0] for g in groups for c in mine[g.index])
        done_instances = sum(g.chunk_range(c)[1] - g.chunk_range(c)[0] for g in groups for c in mine[g.index]
                             if chunk_name(g.index, c) in done)
        bar = Progress(total, done_instances, stream=stream, enabled=progress)
        share = "" if process.single else f"; {process.describe()}, owning {len(owned)} chunk(s)"
        bar.note(f"sweep '{spec.name}' ({spec.hash}): {spec.n_instances} instances in {len(groups)} group(s), "
                 f"{spec.n_chunks} chunk(s) of {size}; {len(done)} done; "
                 f"{n_dev} device(s) {', '.join(dev['kinds'])}; {spec.dtype}{share}")
        if lost:
            bar.note(f"warning: {len(lost)} chunk(s) listed as done have no valid file and are recomputed: "
                     f"{', '.join(lost[:4])}{' …' if len(lost) > 4 else ''}")
        bar.compiles_left = sum(1 for g in groups if any(chunk_name(g.index, c) not in done for c in mine[g.index]))
        delay = float(os.environ.get(CHUNK_DELAY_ENV, "0") or 0)
        computed = 0
        dtype = np.dtype(spec.dtype)
        for g in groups:
            pending = [c for c in mine[g.index] if chunk_name(g.index, c) not in done]
            if max_chunks is not None:
                pending = pending[: max(0, max_chunks - computed)]
            if not pending:
                continue
            program = sharding = None
            inflight = None
            for first in range(0, len(pending), n_dev):
                call = pending[first:first + n_dev]  # one chunk per device
                indices, padded = _call_index(spec, g, call, n_dev)
                batch = materialize(spec, g, padded)
                if program is None:
                    where = ", ".join(f"{k} = {v!r}" for k, v in g.static.items()) or "base"
                    bar.note(f"group {g.index} ({where}): compiling for {size} instances on each of {n_dev} "
                             "device(s)…")
                    program, sharding, secs = make_program(spec, g, devs, batch)
                    run_info["compile_s"][str(g.index)] = round(secs, 3)
                    bar.compiled(secs)
                    bar.note(f"group {g.index}: compiled in {secs:.1f} s")
                    bar.start_clock()
                args = put_batch(batch, sharding, dtype)
                outputs = program(*args)  # asynchronous: the device starts while we write the previous call's chunks
                if inflight is not None:
                    _finish(store, spec, bar, run_info, run_id, save, *inflight, delay=delay)
                inflight = (g, call, indices, batch, outputs)
                computed += len(call)
            _finish(store, spec, bar, run_info, run_id, save, *inflight, delay=delay)
        bar.close()
        run_info["finished"] = _dt_now()
        if process.single:
            store.manifest["complete"] = set(store.manifest["done"]) == expected
            store.write_manifest()
            complete = store.manifest["complete"]
        else:
            save()
            # process 0 always records the folder's state; another only when it sees the sweep complete
            complete = _valid_chunks(store, groups) == expected
            if process.index == 0 or complete:
                complete = store.merge(lambda: _valid_chunks(store, groups), expected)
    finally:
        store.release()
    results = load(store.root)
    if complete and results.complete:
        atomic_write_text(store.root / "summary.md", summarize(results))
        if plots:
            try:
                from ismpc_jax.sweep import plots as sweep_plots  # matplotlib only when plotting

                sweep_plots.default_plots(results, store.root)
            except ImportError as exc:  # pragma: no cover - matplotlib missing
                print(f"plots skipped: {exc}", file=sys.stderr)
    return results


def _finish(store: Store, spec: SweepSpec, bar: Progress, run_info: dict, run_id: int | str, save, g: Group,
            call: Sequence[int], indices: Sequence[np.ndarray], batch, outputs, delay: float = 0.0) -> None:
    """Fetch one call's outputs and write each of its chunks (slot d: rows d·chunk_size + [0, n_d)), then the record."""
    host = {k: np.asarray(v) for k, v in outputs.items()}
    for slot, (c, index) in enumerate(zip(call, indices)):
        rows = slice(slot * spec.chunk_size, slot * spec.chunk_size + index.size)
        assert np.array_equal(batch.index[rows], index), (c, slot)  # the slot holds this chunk's instances
        arrays: dict[str, np.ndarray] = {"index": index}
        for k, v in batch.params.items():
            arrays[f"param:{k}"] = v[rows]
        for k, v in batch.derived.items():
            arrays[f"derived:{k}"] = v[rows]
        for k, v in host.items():
            arrays[f"out:{k}"] = v[rows]
        store.write_chunk(g.index, c, arrays, {"hash": spec.hash, "group": g.index, "chunk": c, "run": run_id})
        run_info["chunks_computed"] += 1
        run_info["instances_computed"] += int(index.size)
        bar.update(index.size)
        run_info["busy_s"] = round(bar.busy, 4)  # steady-state seconds so far (compiles excluded)
        if store.process.single:
            store.record_done([chunk_name(g.index, c)])
    if not store.process.single:
        save()
        store.heartbeat(chunks_computed=run_info["chunks_computed"])
    if delay > 0:
        time.sleep(delay)

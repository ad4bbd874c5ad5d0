"""Shared helpers of the speed benchmarks: machine description, median timing, Markdown and JSON output.

Every benchmark reports compile time apart from steady-state time, names the device and takes medians
(docs/architecture.md#performance). Times are seconds of ``now()`` (wall clock, ``time.perf_counter``; or process CPU
time, ``time.process_time``, after ``use_clock("process")``: on a shared machine the less noisy one) around a call whose JAX
outputs are waited for with ``jax.block_until_ready``.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

__all__ = ["CLOCKS", "now", "use_clock", "compile_timed", "cpu_model", "format_ratio", "format_time", "header_lines", "machine_info",
           "markdown_table", "median_time", "timed", "write_report"]


def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (falls back to ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(device: jax.Device, dtype: Any, extra: dict | None = None) -> dict:
    """Machine, software and run description for the report header."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    info = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv]),
        "cpu": cpu_model(),
        "cpu_cores": cores,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "jax": jax.__version__,
        "backend": device.platform,
        "device": getattr(device, "device_kind", str(device)),
        "dtype": str(np.dtype(dtype)),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "unset"),
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
        "load average at start (1, 5, 15 min)": ", ".join(f"{v:.2f}" for v in os.getloadavg()),
    }
    info.update(extra or {})
    return info


def header_lines(info: dict) -> list[str]:
    """Markdown bullet lines for the machine header."""
    return [f"- **{key}**: `{value}`" if key in ("command", "XLA_FLAGS") else f"- **{key}**: {value}"
            for key, value in info.items() if value != ""]


CLOCKS = {"wall": time.perf_counter, "process": time.process_time}
_clock = ["wall"]


def use_clock(name: str) -> None:
    """Time with ``CLOCKS[name]`` from now on: "wall" (default) or "process" (CPU time of this process, all threads)."""
    if name not in CLOCKS:
        raise ValueError(f"clock {name!r}: valid: {', '.join(CLOCKS)}")
    _clock[0] = name


def now() -> float:
    """Seconds on the clock in use (``use_clock``)."""
    return CLOCKS[_clock[0]]()


def timed(fn: Callable, *args) -> tuple[float, Any]:
    """Seconds of one call ``fn(*args)``, waiting for its JAX outputs; returns (seconds, output)."""
    start = now()
    out = jax.block_until_ready(fn(*args))
    return now() - start, out


def median_time(fn: Callable, *args, repeats: int = 5, warmup: int = 1) -> tuple[float, list[float], Any]:
    """Median seconds of ``repeats`` calls after ``warmup`` untimed ones; returns (median, samples, last output)."""
    out = None
    for _ in range(warmup):
        out = jax.block_until_ready(fn(*args))
    samples = []
    for _ in range(repeats):
        seconds, out = timed(fn, *args)
        samples.append(seconds)
    return float(np.median(samples)), samples, out


def compile_timed(fn: Callable, *args) -> tuple[Callable, float]:
    """Ahead-of-time ``jax.jit(fn).lower(*args).compile()``; returns (compiled, seconds of tracing + compiling)."""
    start = now()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, now() - start


def format_time(seconds: float | None) -> str:
    """'812 µs', '3.41 ms', '1.20 s'; '–' for None."""
    if seconds is None or not np.isfinite(seconds):
        return "–"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def format_ratio(ratio: float | None) -> str:
    """'2.31×'; '–' for None."""
    if ratio is None or not np.isfinite(ratio):
        return "–"
    return f"{ratio:.2f}×" if ratio < 100 else f"{ratio:.0f}×"


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub Markdown table; cells are str()-ed."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


def write_report(path: Path, markdown: str, data: dict) -> tuple[Path, Path]:
    """Write ``path`` (.md) and the raw numbers next to it (.json); creates the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(markdown)
    json_path = path.with_suffix(".json")
    json_path.write_text(json.dumps(_jsonable(data), indent=1))
    return path, json_path


def bench_device(gpu: bool) -> jax.Device:
    """The first CUDA device with ``--gpu`` (a clear exit without one), else the CPU."""
    if not gpu:
        return jax.devices("cpu")[0]
    try:
        return jax.devices("gpu")[0]
    except RuntimeError as e:
        raise SystemExit(f"--gpu: no CUDA device visible to JAX ({e})") from e


def contention_notes(start: tuple, end: tuple, cores: int = 1) -> list[str]:
    """A warning when other work shared the CPU (this run itself keeps the 1-minute load near ``cores``/2)."""
    if start[0] <= 0.5 * cores and end[0] <= 0.5 * cores + 1:
        return []
    return [f"Other processes shared the CPU: 1-minute load average {start[0]:.2f} at the start and {end[0]:.2f} at the "
            f"end on {cores} core(s) in use. Timings carry that noise; compare ratios within a run."]

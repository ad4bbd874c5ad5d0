"""The Prop. 7 check (`ismpc verify prop7`) at 10⁶ draws on N devices beside one: throughput, scaling, identity,
resume.

One call, on the N devices JAX sees (GPUs; ``--quick``: N emulated CPU devices), each phase a fresh process:

1. **Scaling**: the same sweep on 1 device for ``--calls`` device calls (that many chunks) and on N devices for
   ``--calls`` calls (N times the chunks). Throughput is steady state (compile excluded: the engine's ``busy_s``);
   per device, and the scaling efficiency (N-device rate / N) / (1-device rate).
2. **Identity**: the chunk files both runs computed are compared byte for byte (every array but ``meta``).
3. **Kill and resume**: the full sweep on N devices, SIGKILLed once its first call's chunks are on disk, resumed on
   N // 2 devices (another device count) for two calls, then on N devices to the end. Checked: the folder is
   complete, no chunk was computed twice (each finished run's ``chunks_computed`` equals the chunk files that name
   it), and its chunks equal the 1- and N-device runs' bitwise.
4. **The check**: the Prop. 7 report (``verify.analyze_prop7``) of the complete folder.

    PYTHONPATH=. python experiments/benchmarks/multi_gpu.py                    # every visible GPU, 10⁶ draws
    PYTHONPATH=. python experiments/benchmarks/multi_gpu.py --draws 200000 --calls 2
    PYTHONPATH=. python experiments/benchmarks/multi_gpu.py --quick --devices 2   # CPU, emulated devices, seconds

Writes ``multi_gpu.md`` and ``multi_gpu.json`` into ``--out`` (default results/benchmarks/multi_gpu), with the
sweep folders (one/, many/, full/) beside them. Exit 1 if the results differ or a chunk is lost or repeated.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
QUICK_CHUNK = 4  # --quick: draws per chunk (the check's quick size is 24 draws)
WORKER_ENV = dict(os.environ)  # the phases' environment; this process itself stays on the CPU (it only reads files)


# --------------------------------------------------------------------------------------
# the sweep (built the same way in every process, so that every folder holds the same sweep)
# --------------------------------------------------------------------------------------
def make_spec(draws: int, chunk_size: int | None, quick: bool):
    """The shipped verify_prop7 spec (``--quick``: its quick size) with ``samples`` raised to reach ``draws``."""
    from ismpc_jax import verify

    changes = dict(verify.QUICK["prop7"]) if quick else {}
    changes["sweep.samples"] = 1
    cells = verify.load_spec_with(verify.DEFAULT_SPECS["prop7"], changes).n_instances  # draws per sample
    changes["sweep.samples"] = max(1, math.ceil(draws / cells))
    if chunk_size is not None:
        changes["sweep.chunk_size"] = chunk_size
    elif quick:
        changes["sweep.chunk_size"] = QUICK_CHUNK
    return verify.load_spec_with(verify.DEFAULT_SPECS["prop7"], changes)


def worker(args: argparse.Namespace) -> int:
    """One phase: run or resume ``--folder`` on the first ``--use`` local devices (``--probe``: print the devices)."""
    import jax

    jax.config.update("jax_enable_x64", True)  # the check runs in float64, as `ismpc verify`
    from ismpc_jax import sweep

    if args.probe:
        devs = jax.local_devices()
        print(json.dumps({"count": len(devs), "kind": getattr(devs[0], "device_kind", "?"),
                          "platform": devs[0].platform}))
        return 0
    devs = jax.local_devices()[: args.use]
    folder = Path(args.folder)
    kwargs = dict(devices=devs, progress=False, plots=False, max_chunks=args.max_chunks)
    if (folder / "manifest.json").exists():
        sweep.resume(folder, **kwargs)
    else:
        sweep.run(make_spec(args.draws, args.chunk_size, args.quick), folder, **kwargs)
    return 0


# --------------------------------------------------------------------------------------
# the parent: phases in fresh processes, then the checks and the report
# --------------------------------------------------------------------------------------
def _env(args: argparse.Namespace, delay: float = 0.0) -> dict:
    env = dict(WORKER_ENV)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["JAX_COMPILATION_CACHE_DIR"] = str(Path(args.out) / "jax_cache")  # the resumes reuse the runs' programs
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    env["ISMPC_SWEEP_CHUNK_DELAY"] = str(delay)
    if args.quick:
        env["JAX_PLATFORMS"] = "cpu"
        # the caller's XLA flags (e.g. the test session's optimization level) and the emulated devices
        env["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.devices}".strip()
    return env


def _command(args: argparse.Namespace, folder: Path | None, use: int, max_chunks: int | None, probe=False) -> list[str]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--draws", str(args.draws), "--use", str(use)]
    if folder is not None:
        cmd += ["--folder", str(folder)]
    if args.chunk_size is not None:
        cmd += ["--chunk-size", str(args.chunk_size)]
    if max_chunks is not None:
        cmd += ["--max-chunks", str(max_chunks)]
    if args.quick:
        cmd.append("--quick")
    if probe:
        cmd.append("--probe")
    return cmd


def _phase(args, folder: Path | None, use: int, max_chunks: int | None = None, probe=False) -> subprocess.CompletedProcess:
    t0 = time.perf_counter()
    done = subprocess.run(_command(args, folder, use, max_chunks, probe), env=_env(args),
                          capture_output=True, text=True, timeout=args.phase_timeout)
    if done.returncode != 0:
        raise SystemExit(f"phase on {use} device(s) ({folder}) failed, exit {done.returncode}:\n{done.stderr[-4000:]}")
    print(f"  {folder.name if folder else 'probe'} on {use} device(s): {time.perf_counter() - t0:.1f} s", flush=True)
    return done


def _killed_run(args, folder: Path, use: int) -> list[str]:
    """Start the full sweep on ``use`` devices, SIGKILL it once its first call's chunks are on disk; the chunks left."""
    proc = subprocess.Popen(_command(args, folder, use, None), env=_env(args, delay=args.kill_delay),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + args.phase_timeout
    while proc.poll() is None and time.monotonic() < deadline:
        if len(list((folder / "chunks").glob("*.npz"))) >= use:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        raise SystemExit(f"the run to kill ended first (exit {proc.returncode}): {proc.stderr.read()[-4000:]}")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    return sorted(p.stem for p in (folder / "chunks").glob("*.npz"))


def chunk_bytes(folder: Path) -> dict[str, dict[str, tuple[str, bytes]]]:
    """Every array of every chunk file of ``folder`` (``meta`` aside) as (dtype, raw bytes)."""
    import numpy as np

    out = {}
    for path in sorted((folder / "chunks").glob("*.npz")):
        with np.load(path) as data:
            out[path.stem] = {k: (str(data[k].dtype), data[k].tobytes()) for k in data.files if k != "meta"}
    return out


def _differing(a: dict, b: dict) -> list[str]:
    """Chunks present in both whose arrays differ in any byte."""
    return sorted(name for name in set(a) & set(b) if a[name] != b[name])


def _rate(manifest: dict) -> dict:
    """Steady-state draws/s of each run of a folder (compile excluded), with its device count."""
    out = []
    for r in manifest["runs"]:
        busy = r.get("busy_s") or float("nan")
        out.append({"devices": r["devices"]["count"], "draws": r.get("instances_computed", 0), "busy_s": busy,
                    "rate": r.get("instances_computed", 0) / busy if busy == busy and busy > 0 else float("nan"),
                    "compile_s": sum(r["compile_s"].values()), "chunks": r["chunks_computed"]})
    return out


def _writers(folder: Path) -> dict[int, int]:
    """Chunk files per run index that wrote them (``meta.run``)."""
    import numpy as np

    count: dict[int, int] = {}
    for path in (folder / "chunks").glob("*.npz"):
        with np.load(path) as data:
            run = json.loads(str(data["meta"]))["run"]
        count[run] = count.get(run, 0) + 1
    return count


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--draws", type=int, default=None,
                   help="Prop. 7 draws in all, rounded up to whole cells (default 1,000,000; --quick 24)")
    p.add_argument("--devices", type=int, default=None, help="N (default: every visible device; --quick: 2)")
    p.add_argument("--calls", type=int, default=3, help="device calls of the scaling runs (1 device: that many chunks)")
    p.add_argument("--chunk-size", type=int, default=None, help="draws per chunk (default: the spec's 512; --quick 4)")
    p.add_argument("--quick", action="store_true", help="the check's quick size on emulated CPU devices")
    p.add_argument("--kill-delay", type=float, default=1.0, help="[s] pause after each call of the run that is killed")
    p.add_argument("--phase-timeout", type=float, default=3600.0, help="[s] limit of each phase")
    p.add_argument("--out", type=Path, default=Path("results/benchmarks/multi_gpu"))
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--folder", help=argparse.SUPPRESS)
    p.add_argument("--use", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--max-chunks", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.draws is None:
        args.draws = 24 if args.quick else 1_000_000
    if args.worker:
        return worker(args)
    os.environ["JAX_PLATFORMS"] = "cpu"  # before this process imports JAX: the devices are the phases'
    if args.quick and args.devices is None:
        args.devices = 2
    if args.devices is not None and args.devices < 1:
        p.error(f"--devices {args.devices}: must be >= 1")
    if args.calls < 1:
        p.error(f"--calls {args.calls}: must be >= 1")
    for name in ("one", "many", "full"):
        if (args.out / name).exists():
            p.error(f"--out {args.out}: {name}/ exists (a previous run); choose a new --out")
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    probe = json.loads(_phase(args, None, 1, probe=True).stdout.strip().splitlines()[-1])
    n = args.devices or probe["count"]
    if n > probe["count"]:
        raise SystemExit(f"--devices {n}: only {probe['count']} visible")
    k = args.calls
    one, many, full = args.out / "one", args.out / "many", args.out / "full"
    print(f"Prop. 7 check, {args.draws:,} draws, on 1 and {n} {probe['kind']} device(s)", flush=True)
    _phase(args, one, 1, max_chunks=k)
    _phase(args, many, n, max_chunks=k * n)
    killed = _killed_run(args, full, n)
    other = max(1, n // 2)
    _phase(args, full, other, max_chunks=2 * other)
    _phase(args, full, n)

    from ismpc_jax import sweep, verify

    results = sweep.load(full)
    bytes_one, bytes_many, bytes_full = chunk_bytes(one), chunk_bytes(many), chunk_bytes(full)
    differ = {"1 vs N": _differing(bytes_one, bytes_many), "1 vs resumed": _differing(bytes_one, bytes_full),
              "N vs resumed": _differing(bytes_many, bytes_full)}
    compared = {"1 vs N": len(set(bytes_one) & set(bytes_many)), "1 vs resumed": len(set(bytes_one) & set(bytes_full)),
                "N vs resumed": len(set(bytes_many) & set(bytes_full))}
    runs = results.manifest["runs"]
    writers = _writers(full)
    # no chunk computed twice: a finished run's chunks are all still its own; the killed run's count may lag its files
    repeated = [i for i, r in enumerate(runs) if (r["finished"] and writers.get(i, 0) != r["chunks_computed"])
                or writers.get(i, 0) < r["chunks_computed"]]
    lost = list(results.missing)
    r1, rn = _rate(sweep.load(one).manifest)[0], _rate(sweep.load(many).manifest)[0]
    per_device = rn["rate"] / n
    efficiency = per_device / r1["rate"] if r1["rate"] > 0 else float("nan")
    report = verify.analyze_prop7(results)
    identical = not any(differ.values()) and all(compared.values())
    ok = identical and not repeated and not lost and results.complete
    total_s = time.perf_counter() - started

    rows = [["draws (full sweep)", f"{results.index.size:,}", "chunks", f"{results.manifest['chunks']} × "
             f"{results.manifest['chunk_size']}"],
            ["1 device: steady draws/s", f"{r1['rate']:,.1f}", "compile", f"{r1['compile_s']:.1f} s"],
            [f"{n} devices: steady draws/s", f"{rn['rate']:,.1f}", "compile", f"{rn['compile_s']:.1f} s"],
            ["draws/s per device on N", f"{per_device:,.1f}", "scaling efficiency", f"{100 * efficiency:.1f} %"],
            ["identical chunks (bitwise)", "yes" if identical else f"NO: {differ}", "chunks compared",
             ", ".join(f"{k}: {v}" for k, v in compared.items())],
            ["killed after (chunks on disk)", len(killed), "resumed on", f"{other} device(s), then {n}"],
            ["lost chunks", len(lost), "chunks computed twice (runs)", repeated or "none"],
            ["wall time of this call", f"{total_s:.1f} s", "Prop. 7 check", "passed" if not report.problems()
             else "FAILED: " + "; ".join(report.problems())]]
    runs_table = [[i, r["devices"]["count"], r["chunks_computed"], writers.get(i, 0), r.get("instances_computed"),
                   f"{r.get('busy_s', float('nan')):.2f}", f"{sum(r['compile_s'].values()):.1f}",
                   "killed" if not r["finished"] else "finished"] for i, r in enumerate(runs)]
    sys.path.insert(0, str(ROOT))  # run as a file without PYTHONPATH
    from experiments.benchmarks import common

    lines = ["# Multi-device Prop. 7 check", "",
             f"- **machine**: {n} × {probe['kind']} ({probe['platform']}{', emulated' if args.quick else ''}), "
             f"{platform.node()}, {os.cpu_count()} CPU cores", f"- **command**: `{' '.join([Path(sys.executable).name, *sys.argv])}`",
             f"- **date**: {results.manifest['runs'][-1]['finished']}", f"- **jax**: {runs[-1]['jax']}", "",
             common.markdown_table(["quantity", "value", "quantity", "value"], rows), "",
             "Runs of the resumed folder (full/):", "",
             common.markdown_table(["run", "devices", "chunks computed", "chunk files naming it", "draws", "busy [s]",
                                    "compile [s]", "end"], runs_table), "",
             "Steady draws/s: draws computed / busy time (compile excluded, host work of writing the chunks included);"
             f" the scaling runs computed {k} call(s) each ({k} chunk(s) on 1 device, {k * n} on {n}).", "",
             report.table()]
    text = "\n".join(lines) + "\n"
    print(text)
    common.write_report(args.out / "multi_gpu.md", text, {
        "devices": n, "kind": probe["kind"], "platform": probe["platform"], "emulated": args.quick,
        "draws": int(results.index.size), "rate_1": r1, "rate_n": rn, "per_device": per_device,
        "efficiency": efficiency, "identical": identical, "differ": differ, "compared": compared,
        "killed_chunks": killed, "resumed_on": other, "lost": lost, "repeated": repeated, "runs": runs,
        "total_s": total_s, "prop7": report.as_dict()})
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

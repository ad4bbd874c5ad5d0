"""`ismpc sweep` and `ismpc verify`: argument parsing only; the work is in ``sweep`` and ``verify``.

Wire into the main parser with ``sweep.cli.add_parsers(subparsers)``; each sub-command sets
``func``, which returns an exit status.

    ismpc sweep CONFIG --out DIR        run a sweep (resumes DIR if it holds the same sweep)
    ismpc sweep --resume DIR            continue an interrupted sweep from its own files
    ismpc sweep --summary DIR           print the summary of a results folder
    ismpc sweep ... --distributed [--coordinator H:P --process-count P --process-id I]
                                        one of P processes (hosts) writing one folder
    ismpc sweep ... --process-count P --process-id I
                                        the same without jax.distributed (independent jobs)
    ismpc verify regions|preview|prop7|all [--config TOML] [--out DIR] [--quick]

CONFIG is a file or the name of a shipped spec (``ismpc_jax/presets/sweeps``); the default specs of
``verify`` are shipped too. Errors are one line with their own exit status (``ismpc_jax.exit_codes``):
a results folder that cannot be read (no manifest.json, a corrupted chunk) exits 5.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

from ismpc_jax.exit_codes import (EPILOG, ExitCode, HelpFormatter, ResultsError, UsageError, add_memory_limit,
                                  check_writable_folder, prepare_output, subcommand)
from ismpc_jax.exit_codes import run as run_command

__all__ = ["add_parsers", "main"]


def _enable_x64_if(dtype: str | None) -> None:
    """float64 sweeps need JAX's x64 mode, which must be set before any JAX computation."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def _peek_dtype_from_toml(path: Path) -> str | None:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None  # the loader reports the problem
    sweep = data.get("sweep", {})
    return sweep.get("dtype") if isinstance(sweep, dict) else None


def _peek_dtype_from_folder(folder: Path) -> str | None:
    try:
        return json.loads((folder / "manifest.json").read_text()).get("dtype")
    except (OSError, json.JSONDecodeError):
        return None


def _results_folder(folder: Path, option: str) -> Path:
    """An existing results folder with a readable manifest.json, else ResultsError (exit 5)."""
    if not folder.is_dir():
        raise ResultsError(f"{option} {folder}: no such results folder")
    manifest = folder / "manifest.json"
    if not manifest.is_file():
        raise ResultsError(f"{option} {folder}: not a sweep results folder, or an incomplete one (no manifest.json); "
                           "start it again with a sweep CONFIG and --out")
    try:
        json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{option} {folder}: manifest.json is unreadable ({exc})") from None
    return folder


def _unreadable_chunks(folder: Path, read_arrays: bool) -> list[str]:
    """Chunk files of ``folder`` that do not open as .npz archives with a ``meta`` entry (``read_arrays``:
    or whose arrays fail their CRC check)."""
    import numpy as np

    bad = []
    for path in sorted((folder / "chunks").glob("*.npz")):
        try:  # opened here, since np.load(path) leaves the file open when the archive is torn
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
                json.loads(str(data["meta"]))
                for key in data.files if read_arrays else ():
                    data[key]  # noqa: B018 - reading each array checks its CRC
        except Exception as exc:  # noqa: BLE001 - whatever numpy raises on a damaged archive
            bad.append(f"{path.relative_to(folder)} ({type(exc).__name__}: {exc})")
    return bad


def _damaged(folder: Path, what: str) -> ResultsError:
    return ResultsError(f"--summary {folder}: corrupted results folder, {what}. `ismpc sweep --resume {folder}` "
                        "recomputes damaged chunks")


def _load_results(folder: Path):
    """``sweep.load`` of a results folder; a damaged folder is a ResultsError naming the damaged files."""
    from ismpc_jax import sweep

    _results_folder(folder, "--summary")
    bad = _unreadable_chunks(folder, read_arrays=False)
    if bad:
        raise _damaged(folder, f"unreadable chunk(s): {'; '.join(bad)}")
    try:
        return sweep.load(folder)
    except Exception as exc:  # noqa: BLE001 - any failure to read the folder is a damaged folder
        bad = _unreadable_chunks(folder, read_arrays=True)
        raise _damaged(folder, f"unreadable chunk(s): {'; '.join(bad)}" if bad else f"{type(exc).__name__}: {exc}") from None


def _check_memory(spec, limit_gib: float | None) -> None:
    """The memory estimate of one chunk of each group against the limit (exit 4), before anything is traced."""
    from ismpc_jax import memory

    itemsize = 8 if spec.dtype == "float64" else 4
    for group in spec.groups():  # the tasks reduce each step as they go: no per-step outputs are kept
        memory.check(group.cfg, batch=spec.chunk_size, itemsize=itemsize, limit_gib=limit_gib, per_step_outputs=False)


def _process(args: argparse.Namespace):
    """This process's identity among those writing the folder, from the flags (``ismpc_jax.distributed``).

    Called before anything imports ``ismpc_jax.sweep`` (which starts JAX's backends):
    ``jax.distributed.initialize`` must come first.
    """
    from ismpc_jax import distributed

    if distributed.distributed_requested(args.distributed):
        return distributed.initialize(args.coordinator, args.process_count, args.process_id)
    if args.coordinator is not None:
        raise UsageError(f"--coordinator {args.coordinator}: only with --distributed (or {distributed.DISTRIBUTED_ENV}=1)")
    if args.process_count is None and args.process_id is None:
        return distributed.SINGLE
    if args.process_count is None or args.process_id is None:
        raise UsageError("--process-count and --process-id go together (or use --distributed, which asks JAX)")
    return distributed.given(args.process_id, args.process_count)


def _missing_own(results, process) -> list[str]:
    """The chunks of ``process`` missing from ``results`` (chunk k, in the manifest's order, is process k mod P's)."""
    from ismpc_jax.sweep.store import chunk_name

    missing = set(results.missing)
    names = [chunk_name(g["index"], c) for g in results.manifest["groups"] for c in range(g["chunks"])]
    return [n for k, n in enumerate(names) if process.owns(k) and n in missing]


def _sweep(args: argparse.Namespace) -> int:
    given = [x for x in (args.config, args.resume, args.summary) if x is not None]
    if len(given) != 1:
        raise UsageError("give exactly one of CONFIG (with --out), --resume DIR or --summary DIR")
    if args.summary is not None and (args.distributed or args.process_count is not None or args.process_id is not None):
        raise UsageError("--summary reads a folder: no --distributed, --process-count or --process-id")
    if args.summary is not None:
        from ismpc_jax import sweep

        print(sweep.summarize(_load_results(Path(args.summary))), end="")
        return ExitCode.OK
    from ismpc_jax import config

    if args.resume is not None:
        folder = _results_folder(Path(args.resume), "--resume")
        check_writable_folder(folder, "--resume")
        _enable_x64_if(_peek_dtype_from_folder(folder))
    else:
        if args.out is None:
            raise UsageError("--out DIR is required with a sweep CONFIG")
        spec_path = config.find_config(args.config, "sweeps")
        _enable_x64_if(_peek_dtype_from_toml(spec_path))
    process = _process(args)
    from ismpc_jax import sweep

    if args.resume is None:
        spec = sweep.load_spec(spec_path)
        _check_memory(spec, args.memory_limit)
        # process 0 creates the folder; the others find it created (or being created) by it
        folder = prepare_output(Path(args.out)) if process.index == 0 else Path(args.out)

    kwargs = dict(devices=args.devices, progress=not args.quiet, plots=not args.no_plots, max_chunks=args.max_chunks,
                  process=process)
    try:
        if args.resume is not None:
            try:
                results = sweep.resume(folder, **kwargs)
            except sweep.SweepError as exc:  # the folder is the only input: its state is at fault
                raise ResultsError(f"--resume {folder}: {exc}") from None
        else:
            results = sweep.run(spec, folder, **kwargs)
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue with: ismpc sweep --resume {folder}", file=sys.stderr)
        return ExitCode.INTERRUPTED
    if results.complete:
        print(sweep.summarize(results), end="")
        print(f"results in {folder}")
        return 0
    if not process.single and not _missing_own(results, process):
        print(f"{process.describe()}: its chunks are done; {len(results.missing)} chunk(s) of the other processes are "
              f"not in {folder} yet (the last process to finish merges the manifest; a process that failed: "
              f"ismpc sweep --resume {folder}, with any process count)")
        return 0
    print(f"{len(results.missing)} chunk(s) left; continue with: ismpc sweep --resume {folder}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)  # the checks run in float64 (their configs say so)
    from ismpc_jax import config, verify

    checks = ["regions", "preview", "prop7"] if args.check == "all" else [args.check]
    status = ExitCode.OK
    for check in checks:
        # the default specs ship with the package, so verify runs outside a checkout
        spec_path = config.find_config(args.config, "sweeps") if args.config else config.preset_path(f"sweeps/verify_{check}")
        changes = {}
        if args.quick:
            changes = verify.QUICK[check]
        spec = verify.load_spec_with(spec_path, changes)
        out = prepare_output(Path(args.out) / check if args.out else
                             Path("results") / f"verify_{check}{'_quick' if args.quick else ''}")
        fn = {"regions": verify.regions, "preview": verify.preview, "prop7": verify.prop7}[check]
        report, _ = fn(spec, out, devices=args.devices, progress=not args.quiet)
        print(report.table())
        print(f"report and figure in {out}")
        # preview: a failure above (5.48), or none below it (vacuous); prop7: a failure with the analytic r
        # within the hypotheses, or no informative draw
        problems = report.problems() if check in ("preview", "prop7") else []
        for problem in problems:
            print(f"ismpc: verify {check}: FAILED: {problem}", file=sys.stderr)
        if problems:
            status = ExitCode.RUN_FAILED
    return status


def add_parsers(subparsers) -> None:
    """Add the ``sweep`` and ``verify`` sub-commands to an argparse sub-parser group."""
    from ismpc_jax import config

    p = subcommand(subparsers, "sweep", help="run, resume or summarize a sweep of closed-loop instances",
                   description="Run a sweep declared in TOML (see ismpc_jax.sweep.spec) into a results "
                               "folder, chunk by chunk, sharded over every device; resumable.")
    p.add_argument("config", nargs="?", help="sweep TOML (configs/sweeps/*.toml), or the name of a shipped one: "
                                             + ", ".join(config.preset_names("sweeps")))
    p.add_argument("--out", help="results folder (created; a folder of the same sweep is resumed)")
    p.add_argument("--resume", metavar="DIR", help="continue the sweep stored in DIR")
    p.add_argument("--summary", metavar="DIR", help="print the summary table of DIR and exit")
    p.add_argument("--devices", default=None, help="'all' (default: every device of the default backend), 'cpu', 'gpu'")
    p.add_argument("--max-chunks", type=int, default=None, help="stop after computing this many chunks")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps and margin curves")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--distributed", action="store_true",
                   help="one of several processes (hosts) writing the folder: jax.distributed.initialize, chunk k "
                        "computed by process k mod P on its local devices (also ISMPC_DISTRIBUTED=1)")
    p.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                   help="with --distributed: process 0's address (default JAX_COORDINATOR_ADDRESS, or the cluster's)")
    p.add_argument("--process-count", type=int, default=None, metavar="P",
                   help="processes writing the folder (default with --distributed: JAX_NUM_PROCESSES, or the cluster's)")
    p.add_argument("--process-id", type=int, default=None, metavar="I",
                   help="this process, 0 to P-1 (default with --distributed: JAX_PROCESS_ID, or the cluster's); "
                        "without --distributed, --process-count and --process-id run independent jobs on one folder")
    add_memory_limit(p)
    p.set_defaults(func=_sweep)

    v = subcommand(subparsers, "verify", help="statistical verification of Props. 4, 5 and 7 (Clopper-Pearson rates)",
                   description="Check 'regions': QP feasibility against the Prop. 4 region at sampled "
                                          "states. Check 'preview': recursive feasibility against T_p - T_p,min (5.48). "
                                          "Check 'prop7': the empirical minimal restriction slope r against (7.11)/(7.21) "
                                          "over eta, delta, T_c and Delta_max.")
    v.add_argument("check", choices=["regions", "preview", "prop7", "all"])
    v.add_argument("--config", help="sweep TOML of the check (default: the shipped sweeps/verify_<check> spec, "
                                    "identical to configs/sweeps/verify_<check>.toml)")
    v.add_argument("--out", help="results folder (default results/verify_<check>)")
    v.add_argument("--quick", action="store_true", help="reduced size (what the tests run)")
    v.add_argument("--devices", default=None)
    v.add_argument("--quiet", action="store_true")
    v.set_defaults(func=_verify)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (``python -m ismpc_jax.sweep.cli``) until ``ismpc`` wires these in."""
    parser = argparse.ArgumentParser(prog="ismpc", epilog=EPILOG, formatter_class=HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    add_parsers(sub)
    args = parser.parse_args(argv)
    return run_command(lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())

"""Exit codes of the ``ismpc`` command line, the errors that select them, and the one-line reporting.

Every sub-command runs through :func:`run`: an expected error becomes one line ``ismpc: error: …`` on
stderr and its own exit code, so a script can tell an infeasible gait from a bad config, an unwritable
output folder, a refused memory estimate or a damaged results folder. Anything else is a bug: it
keeps its traceback and exits with :attr:`ExitCode.INTERNAL`. The table is docs/statuses.md.
"""

from __future__ import annotations

import argparse
import enum
import os
import sys
import tempfile
import tomllib
import traceback
from pathlib import Path
from typing import Callable

from ismpc_jax.memory import ResourceError

__all__ = [
    "ExitCode",
    "UsageError",
    "OutputError",
    "ResourceError",
    "ResultsError",
    "EnvironmentProblem",
    "EPILOG",
    "HelpFormatter",
    "subcommand",
    "add_memory_limit",
    "run",
    "prepare_output",
    "check_writable_folder",
]


class ExitCode(enum.IntEnum):
    """Exit status of ``ismpc``; the values are part of the CLI's interface."""

    OK = 0
    RUN_FAILED = 1  # the run finished and its results are written, but the gait's QP failed (or a check failed)
    USAGE = 2  # bad arguments, bad config or spec, missing input file
    OUTPUT = 3  # the output path cannot be created or written
    RESOURCE = 4  # the run's memory estimate exceeds the limit (or an allocation failed)
    RESULTS = 5  # a results folder is incomplete or corrupted (no manifest.json, unreadable chunk, …)
    ENVIRONMENT = 6  # a system facility is missing (render: no OpenGL backend)
    INTERNAL = 70  # unexpected error: a bug, reported with its traceback (sysexits' EX_SOFTWARE)
    INTERRUPTED = 130  # Ctrl-C (128 + SIGINT); a sweep can be resumed


EPILOG = """exit status:
  0    success
  1    the run finished and its results are written, but the gait's QP failed during it
       (walk, demo, simulate: a fall or a failed step) or a verify check contradicts the theory
  2    usage or configuration error (bad argument, config, spec, or a missing input file)
  3    output error: --out cannot be created or written (a file, below a file, read-only)
  4    resource error: the run's memory estimate exceeds the limit (--memory-limit or
       ISMPC_MEMORY_LIMIT, in GiB), or an allocation failed
  5    results folder incomplete or corrupted (no manifest.json, an unreadable chunk)
  6    a system facility is missing (render: no OpenGL backend, see MUJOCO_GL)
  70   internal error (a bug): the traceback is printed
  130  interrupted (Ctrl-C); continue a sweep with `ismpc sweep --resume DIR`
"""


class UsageError(ValueError):
    """Bad command-line arguments (exit 2)."""


class OutputError(OSError):
    """The output path cannot be created or written (exit 3)."""


class ResultsError(RuntimeError):
    """A results folder is incomplete or corrupted (exit 5)."""


class EnvironmentProblem(RuntimeError):
    """A system facility the command needs is missing (exit 6)."""


class HelpFormatter(argparse.HelpFormatter):
    """Wraps descriptions as usual but keeps text with line breaks (the exit-code table) as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def subcommand(subparsers, name: str, **kwargs) -> argparse.ArgumentParser:
    """A sub-parser whose --help ends with the table of exit codes."""
    return subparsers.add_parser(name, epilog=EPILOG, formatter_class=HelpFormatter, **kwargs)


def add_memory_limit(parser: argparse.ArgumentParser) -> None:
    """The ``--memory-limit GiB`` option of the commands that estimate their memory before tracing."""
    parser.add_argument("--memory-limit", type=float, default=None, metavar="GiB",
                        help="refuse a run whose memory estimate exceeds this many GiB (default: $ISMPC_MEMORY_LIMIT, "
                             "else 90 %% of the available memory of the default device)")


def _classify(exc: BaseException) -> ExitCode | None:
    from ismpc_jax.config import ConfigError

    if isinstance(exc, ResultsError):
        return ExitCode.RESULTS
    if isinstance(exc, (ConfigError, UsageError, UnicodeDecodeError, tomllib.TOMLDecodeError)):  # bad input files
        return ExitCode.USAGE
    if isinstance(exc, (ResourceError, MemoryError)):
        return ExitCode.RESOURCE
    if isinstance(exc, EnvironmentProblem):
        return ExitCode.ENVIRONMENT
    if isinstance(exc, OSError):  # OutputError, and any failed read or write (disk full, permissions)
        return ExitCode.OUTPUT
    return None


def _message(exc: BaseException) -> str:
    if isinstance(exc, UnicodeDecodeError):
        return f"an input file is not UTF-8 text ({exc}); save it as UTF-8"
    if isinstance(exc, tomllib.TOMLDecodeError):
        return f"an input file is not valid TOML: {exc}"
    if isinstance(exc, MemoryError):
        return f"out of memory ({exc or 'allocation failed'}); lower the duration, horizons or batch"
    if isinstance(exc, OSError) and not isinstance(exc, OutputError):
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return f"I/O error: {where}{exc.strerror or exc}"
    return " ".join(str(exc).split("\n"))  # one line


def run(func: Callable[[], int | None]) -> int:
    """Call ``func`` and turn its outcome into an exit code; expected errors print one line on stderr."""
    try:
        return int(func() or 0)
    except KeyboardInterrupt:
        print("\nismpc: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - every error gets a code; unexpected ones keep their traceback
        code = _classify(exc)
        if code is None:
            traceback.print_exc()
            print(f"ismpc: internal error ({type(exc).__name__}): this is a bug, please report it with the "
                  f"traceback above (exit {int(ExitCode.INTERNAL)})", file=sys.stderr)
            return ExitCode.INTERNAL
        print(f"ismpc: error: {_message(exc)}", file=sys.stderr)
        return code


def check_writable_folder(folder: Path, option: str = "--out") -> None:
    """Raise OutputError unless files can be created in the existing folder ``folder``."""
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {folder}: the folder is not writable")
    try:  # os.access does not see read-only mounts, and root passes it everywhere
        fd, probe = tempfile.mkstemp(prefix=".ismpc-probe-", dir=folder)
    except OSError as exc:
        raise OutputError(f"{option} {folder}: cannot write in the folder ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def prepare_output(path: str | Path, option: str = "--out", create: bool = True) -> Path:
    """Check (and with ``create`` make) the output folder ``path``; raise OutputError naming the problem."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: exists and is not a folder")
    parent = path
    while not parent.exists():  # the nearest existing ancestor must be a folder we can write in
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{option} {path}: {parent} is a file, so no folder can be created below it")
    if not create:
        if path.is_dir():
            check_writable_folder(path, option)
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot create the folder ({exc.strerror or exc})") from None
    check_writable_folder(path, option)
    return path

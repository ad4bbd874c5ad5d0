"""Several processes writing one results folder: who each one is, and which chunks it owns.

A sweep run by P processes (one per host, or several per host) cuts the same chunk list P ways:
the chunk of ordinal k (chunks numbered group by group, in the manifest's order) belongs to
process k mod P, so no two processes ever write one chunk and nothing needs to be agreed on at
run time. A process is identified either by ``jax.distributed`` (``initialize``: coordinator
address, process count and id from the arguments, else the standard environment variables
``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``, else JAX's cluster
detection: SLURM, Open MPI, …), or given outright (``given``: independent jobs of a batch
system sharing a folder, no coordinator). Each process computes on its own local devices only;
see docs/architecture.md#sweeps-past-one-host. Outside the sweep package, whose import starts
JAX's backends: ``jax.distributed.initialize`` must come first.
"""

from __future__ import annotations

import dataclasses
import os

from ismpc_jax.config import ConfigError

__all__ = ["Process", "SINGLE", "given", "initialize", "distributed_requested", "DISTRIBUTED_ENV",
           "PROCESS_COUNT_ENV", "PROCESS_ID_ENV", "COORDINATOR_ENV"]

DISTRIBUTED_ENV = "ISMPC_DISTRIBUTED"  # "1": initialize jax.distributed (as --distributed)
COORDINATOR_ENV = "JAX_COORDINATOR_ADDRESS"
PROCESS_COUNT_ENV = "JAX_NUM_PROCESSES"
PROCESS_ID_ENV = "JAX_PROCESS_ID"


@dataclasses.dataclass(frozen=True)
class Process:
    """This process's place among the ``count`` processes writing one results folder."""

    index: int = 0
    count: int = 1
    distributed: bool = False  # identified by jax.distributed (else given, or the only one)

    def owns(self, ordinal: int) -> bool:
        """Whether the chunk of this ordinal (over all groups) is this process's to compute."""
        return ordinal % self.count == self.index

    @property
    def single(self) -> bool:
        return self.count == 1

    def describe(self) -> str:
        how = "jax.distributed" if self.distributed else "given"
        return "one process" if self.single else f"process {self.index} of {self.count} ({how})"


SINGLE = Process()


def given(index: int, count: int) -> Process:
    """A process identity stated outright (no coordinator); checked: 1 <= count, 0 <= index < count."""
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ConfigError(f"process count = {count!r}: must be an integer >= 1")
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < count:
        raise ConfigError(f"process id = {index!r}: must be an integer in [0, {count - 1}] (process count {count})")
    return Process(index, count, False)


def distributed_requested(flag: bool = False) -> bool:
    """``flag``, or ISMPC_DISTRIBUTED set to 1/true/yes."""
    value = os.environ.get(DISTRIBUTED_ENV, "").strip().lower()
    if value not in ("", "0", "1", "true", "false", "yes", "no"):
        raise ConfigError(f"{DISTRIBUTED_ENV} = {value!r}: expected 1/true/yes or 0/false/no")
    return flag or value in ("1", "true", "yes")


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text is None or text.strip() == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"{name} = {text!r}: expected an integer") from None


def initialize(coordinator: str | None = None, count: int | None = None, index: int | None = None,
               local_device_ids: list[int] | None = None) -> Process:
    """``jax.distributed.initialize`` (before any other JAX work), then this process's identity from JAX.

    Missing arguments come from JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES and JAX_PROCESS_ID,
    and what is still missing from JAX's cluster detection.
    """
    import jax

    coordinator = coordinator or os.environ.get(COORDINATOR_ENV) or None
    count = count if count is not None else _env_int(PROCESS_COUNT_ENV)
    index = index if index is not None else _env_int(PROCESS_ID_ENV)
    if count is not None and index is not None:
        given(index, count)  # the range check, before JAX waits for a coordinator
    try:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=count, process_id=index,
                                   local_device_ids=local_device_ids)
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(f"jax.distributed.initialize failed ({exc}); give --coordinator HOST:PORT, --process-count "
                         f"and --process-id (or {COORDINATOR_ENV}, {PROCESS_COUNT_ENV}, {PROCESS_ID_ENV}) where no "
                         "cluster is detected") from None
    return Process(jax.process_index(), jax.process_count(), True)

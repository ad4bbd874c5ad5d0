"""Sweeps: many closed-loop instances, chunked, sharded over every device, resumable.

    from ismpc_jax import sweep
    spec = sweep.load_spec("configs/sweeps/nao_height_speed.toml")
    results = sweep.run(spec, "results/nao_height_speed")     # or sweep.resume("results/...")
    print(sweep.summarize(results))

Modules, each importing only the ones above it:

* ``base``: SweepError and the storage format number;
* ``streams``: reproducible random numbers, by (seed, stream, instance number);
* ``registry``: families, tasks and whole-sweep checks, registered by the modules that define them;
* ``standard_families``: the built-in families (plant, draws, push) and their rules on axes;
* ``closed_loop``: the default task, IS-MPC's closed loop reduced to margins and solver statistics;
* ``spec``: the TOML declaration, axes, groups, the sweep's hash;
* ``batch``: a chunk's parameters mapped onto a batched config and task inputs;
* ``store``: the results folder (atomic chunk files, manifest, lock);
* ``results``, ``summary``, ``plots``: reading, summarizing and drawing results;
* ``engine``: compile, shard, run and resume;
* ``cli``: ``ismpc sweep`` and ``ismpc verify``.
"""

from ismpc_jax.sweep.base import FORMAT, SweepError
from ismpc_jax.sweep.batch import Batch, materialize
from ismpc_jax.sweep.engine import (
    CHUNK_DELAY_ENV,
    Progress,
    device_description,
    instance_function,
    make_program,
    put_batch,
    resume,
    run,
)
from ismpc_jax.sweep.registry import (
    Family,
    FamilyBatch,
    FamilyOutput,
    Task,
    families,
    register_family,
    register_spec_check,
    register_task,
    tasks,
)
from ismpc_jax.sweep.results import Results, load
from ismpc_jax.sweep.spec import Axis, Group, SweepSpec, flatten_table, load_spec, loads_spec, spec_from_dict
from ismpc_jax.sweep.streams import random_words, uniforms
from ismpc_jax.sweep.summary import summarize

__all__ = [
    "SweepError",
    "SweepSpec",
    "Axis",
    "Family",
    "FamilyBatch",
    "FamilyOutput",
    "Task",
    "Group",
    "Results",
    "register_family",
    "register_task",
    "register_spec_check",
    "families",
    "tasks",
    "load_spec",
    "loads_spec",
    "spec_from_dict",
    "flatten_table",
    "random_words",
    "uniforms",
    "run",
    "resume",
    "load",
    "summarize",
    "device_description",
    "make_program",
    "instance_function",
    "put_batch",
    "materialize",
    "Batch",
    "FORMAT",
    "CHUNK_DELAY_ENV",
    "Progress",
]

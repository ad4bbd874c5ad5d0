"""The memory estimate of a closed-loop run (ismpc_jax.memory): its terms against what the run allocates."""

import jax
import numpy as np
import pytest

from ismpc_jax import config, ismpc, memory
from ismpc_jax.config import ConfigError


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_outputs_term_is_the_size_of_the_outputs(dtype):
    cfg = config.override(config.preset("nao"), {"simulation.duration": 0.3})
    # the outputs' shapes and dtypes are the traced program's (eval_shape: no compile, no run)
    traj = jax.eval_shape(lambda c: ismpc.simulate(c, dtype=dtype), cfg)
    real = sum(np.prod(leaf.shape, dtype=int) * leaf.dtype.itemsize for leaf in jax.tree.leaves(traj.steps))
    assert real > 0
    est = memory.estimate(cfg, batch=3, itemsize=np.dtype(dtype).itemsize)
    assert est.terms["per-step outputs"] == 3 * real


@pytest.mark.parametrize("preset,changes,batch", [
    ("nao", {}, 1), ("hrp4", {}, 1),  # a batch of 16 is covered by the two cases below
    ("nao", {"mpc.scheme": "standard"}, 16), ("nao", {"footstep_placement.automatic": True}, 16),
])
def test_the_estimate_covers_what_xla_allocates_without_overshooting_much(preset, changes, batch):
    cfg = config.override(config.preset(preset), {"simulation.duration": 0.5, **changes})
    arg = config.stack([cfg] * batch)
    compiled = jax.jit(jax.vmap(lambda c: ismpc.simulate(c, dtype="float32"))).lower(arg).compile()
    stats = compiled.memory_analysis()
    xla = stats.temp_size_in_bytes + stats.output_size_in_bytes
    est = memory.estimate(cfg, batch, itemsize=4)
    assert est.total >= xla, (est.terms, xla)
    assert est.total <= 4 * (xla + est.terms["QP matrices"]), (est.terms, xla)  # the trace-time matrices are host memory


def test_check_refuses_above_the_limit_with_the_numbers(monkeypatch):
    long = config.override(config.preset("nao"), {"simulation.duration": 1e9})
    with pytest.raises(memory.ResourceError) as info:
        memory.check(long)
    msg = str(info.value)
    assert "100000000000 MPC steps × 1 instance(s)" in msg and "per-step outputs" in msg and "the limit is" in msg
    small = config.override(config.preset("nao"), {"simulation.duration": 0.1})
    assert memory.check(small).total > 0
    with pytest.raises(memory.ResourceError, match=r"the limit is 9.31e-10 GiB \(--memory-limit\)"):
        memory.check(small, limit_gib=1e-9)
    monkeypatch.setenv(memory.ENV_LIMIT, "2")
    assert memory.limit_bytes() == (2 * memory.GiB, memory.ENV_LIMIT)
    assert memory.limit_bytes(3.0) == (3 * memory.GiB, "--memory-limit")  # the option wins
    for bad in ("-1", "nan", "many"):
        monkeypatch.setenv(memory.ENV_LIMIT, bad)
        with pytest.raises(ConfigError, match=memory.ENV_LIMIT):
            memory.limit_bytes()
    monkeypatch.delenv(memory.ENV_LIMIT)
    limit, source = memory.limit_bytes()
    assert limit > 0 and "available memory" in source

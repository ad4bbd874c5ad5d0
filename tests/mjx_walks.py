"""The NAO-like MJX walk that test_sim_walk.py and test_sim_realize.py assert different things about, compiled and
run once per test process (configs/mjx_nao_walk.toml, 3 s, float64).

The MJX compile dominates those files, so they share two programs: the single-instance rollout (``SINGLE``) and its
vmap over the instances of ``BATCH`` (``batch()``). Both use the static option ``mjx.feedback = "com"``: at
``feedback_gain`` 0 the MPC propagates its own LIP (the blend x += 0 · (measured − x) leaves it bit for bit: the open
loop of the config's ``feedback = "none"``), at the config's gain it starts from the filtered measured CoM. The files
that use it (and test_sim_render.py, whose `ismpc simulate` runs SINGLE's program) run on one xdist worker (``SHARED_GROUPS`` in tests/conftest.py), so each program is
compiled once per test session. No side effects at import: everything runs on first use.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from ismpc_jax.sim import options, rollout

CONFIG = "configs/mjx_nao_walk.toml"
PUSH_START = 1.2  # [s], in the single support of the third step
# 40 N for 0.15 s on a 5.3 kg robot: 6 N s, a 1.1 m/s change of the CoM velocity, sideways; on a gravity slope of 0.02
PUSH = dict(push_force=40.0, push_direction=np.pi / 2, push_start=PUSH_START, push_duration=0.15, slope=0.02)
# the vmapped instances, by name: the first four are test_sim_realize's (open loop, the config's feedback gain, a CoM
# out of the legs' reach, a robot 4x heavier than its model), "pushed" is test_sim_walk's fall
BATCH = {
    "walk": {},
    "feedback": None,  # the config's feedback_gain (filled in by setup())
    "unreachable": {"com_height_error": 0.2},
    "heavy": {"mass_scale": 4.0},
    "pushed": PUSH,
}
TRACES = []  # one entry per trace of SINGLE


def _single(rb, cfg, opts):
    TRACES.append(None)
    return rollout.rollout(rb, cfg, opts)


# a lambda: the program and its name are those of rollout.simulate's jit, so that `ismpc simulate` of the same
# config (test_sim_render.py) finds this executable in the session's persistent compilation cache
SINGLE = jax.jit(lambda rb, cfg, opts: _single(rb, cfg, opts))
_BATCH_ROLLOUT = jax.jit(jax.vmap(rollout.rollout, in_axes=(None, None, 0)))


@functools.lru_cache(maxsize=None)
def setup():
    """(robot, cfg, opts, config_gain): the walk config with feedback "com" at gain 0, and the config's own gain."""
    cfg, opts = options.load(CONFIG)
    gain = float(opts.feedback_gain)
    cfg, opts = options.override(cfg, opts, {"mjx.feedback": "com", "mjx.feedback_gain": 0.0})
    return rollout.robot("nao"), cfg, opts, gain


def instance(name: str) -> options.Mjx:
    """The options of the named instance of BATCH."""
    _, _, opts, gain = setup()
    changes = {"feedback_gain": gain} if BATCH[name] is None else BATCH[name]
    return options.from_dict(changes, base=opts)


@functools.lru_cache(maxsize=None)
def single(name: str):
    """SINGLE's rollout of the named instance of BATCH (computed once)."""
    rb, cfg, _, _ = setup()
    return SINGLE(rb, cfg, instance(name))


@functools.lru_cache(maxsize=None)
def batch():
    """The vmapped rollout of every instance of BATCH, in its order (computed once)."""
    rb, cfg, _, _ = setup()
    return _BATCH_ROLLOUT(rb, cfg, options.stack([instance(name) for name in BATCH]))


def index(name: str) -> int:
    """The position of the named instance in batch()."""
    return list(BATCH).index(name)

"""Shared by the sweep tests: a trivial task and family (registered on import), the toy sweep, a captured stream."""

import json
import types
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ismpc_jax import sweep
from ismpc_jax.sweep import Family, FamilyOutput, Task, register_family, register_task


def toy(cfg, inputs, disturbance):
    y = cfg.robot.com_height * 2 + cfg.simulation.initial_com[1] + inputs.get("toyfam.offset", 0.0)
    return {"ok": cfg.robot.com_height < 0.25, "y": y, "tc": jnp.asarray(cfg.mpc.control_horizon, y.dtype)}


register_task(Task("toy", toy, success="ok", margins=("y",)))


def toyfam_apply(b):
    return FamilyOutput(changes={"robot.mass": 5.0 + b.params["scale"]}, inputs={"toyfam.offset": 10 * b.params["scale"]},
                        derived={"twice": 2 * b.params["scale"]})


register_family(Family("toyfam", {"scale": 0.0}, toyfam_apply))

TOY = """
[sweep]
name = "toy"
base = "nao"
seed = {seed}
samples = 4
chunk_size = 3
task = "toy"

[axes."mpc.control_horizon"]
values = [0.8, 1.0]
[axes."robot.com_height"]
values = [0.2, 0.3]
[axes."simulation.initial_com[1]"]
uniform = [-0.01, 0.01]
[axes."toyfam.scale"]
normal = [0.0, 1.0]
"""


def _toy_spec(seed=1, text=TOY):
    return sweep.loads_spec(text.format(seed=seed))


def toy_spec(seed=1, text=TOY):
    return sweep.loads_spec(text.format(seed=seed))


class Stream:
    def __init__(self):
        self.text = ""

    def write(self, s):
        self.text += s

    def flush(self):
        pass

    def isatty(self):
        return False


def meta(path: Path) -> dict:
    with np.load(path) as data:
        return json.loads(str(data["meta"]))


def toy_w(cfg, inputs, disturbance):
    offset = jnp.array([0.1, -0.05])  # x_c − x_z
    lip_state = jnp.stack([offset, jnp.zeros(2), jnp.zeros(2)], axis=-1)
    w, known = disturbance(jnp.asarray(0.0), types.SimpleNamespace(lip=lip_state))
    return {"ok": jnp.asarray(True), "wx": w[0], "wy": w[1], "kx": known[0]}


register_task(Task("toy_w", toy_w, success="ok"))
register_family(Family("toyw", {"w": 0.0}, lambda b: FamilyOutput(inputs={"toyw.w": b.params["w"]}),
                       disturbance=lambda cfg, p: (lambda t, s: (jnp.full(2, p["w"]), jnp.full(2, p["w"])))))

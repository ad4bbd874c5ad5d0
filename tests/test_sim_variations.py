"""Batched model variations in MJX: one vmapped 1 s standing rollout of NAO over 6 instances.

Each instance checks the physics its variation must change: heavier robot → heavier soles, slope →
friction carries g sin(slope) and the CoP moves downhill, low friction on the slope → the robot
slides, softer servos → more sag, and a shifted CoM target → the CoP follows it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from sim_helpers import coronal_distance

from ismpc_jax.sim import ik, model, variations, zmp

STEPS = 500  # 1 s
SLOPE = 0.05  # rad, downhill towards +x
CASES = {  # name: (Variation fields, CoM target offset (x, y) [m])
    "nominal": ({}, (0.0, 0.0)),
    "heavier": ({"mass_scale": 1.3}, (0.0, 0.0)),
    "slope": ({"slope": SLOPE}, (0.0, 0.0)),
    "slippery_slope": ({"slope": SLOPE, "friction_scale": 0.02}, (0.0, 0.0)),  # μ = 0.02 < tan(slope)
    "soft_servos": ({"kp_scale": 0.5}, (0.0, 0.0)),
    "shifted_com": ({}, (0.02, 0.01)),
}


@pytest.fixture(scope="module")
def batch():
    mj_model, mx = model.load("nao")
    geometry, layout = model.leg_geometry(mj_model), model.sensor_layout(mj_model)
    names = list(CASES)
    fields = {f: jnp.array([CASES[n][0].get(f, default) for n in names]) for f, default in
              [("mass_scale", 1.0), ("friction_scale", 1.0), ("kp_scale", 1.0), ("slope", 0.0)]}
    models, in_axes = variations.batch(mx, variations.Variation(**fields))
    ell, height = coronal_distance("nao"), 0.23
    targets = jnp.array([[*CASES[n][1], height] for n in names])

    def rollout(m, target):
        posture = ik.whole_body_ik(geometry, target, jnp.array([0.0, ell / 2, 0.0]), 0.0, jnp.array([0.0, -ell / 2, 0.0]), 0.0)
        data = mjx.make_data(m).replace(qpos=posture.qpos, ctrl=posture.qpos[7:])

        def step(data, _):
            data = mjx.step(m, data)
            return data, None

        final = jax.lax.scan(step, data, None, length=STEPS)[0]
        return final.sensordata, final.qpos, posture.qpos

    sensordata, qpos, qpos0 = jax.jit(jax.vmap(rollout, in_axes=(in_axes, 0)))(models, targets)
    readout = jax.vmap(lambda d: zmp.measured_zmp(d, layout))(sensordata)
    com = jax.vmap(lambda d: zmp.measured_com(d, layout))(sensordata)
    tangential = jax.vmap(lambda d: _tangential_force(d, layout))(sensordata)
    case = lambda x: dict(zip(names, np.asarray(x)))  # noqa: E731
    return dict(weight=mj_model.body_subtreemass[1] * 9.81, zmp=case(readout.zmp), force=case(readout.foot_force.sum(-1)),
                com=case(com), tangential=case(tangential), qpos=case(qpos), qpos0=case(qpos0), targets=case(targets))


def _tangential_force(sensordata, layout):
    """|Σ tangential contact force| [N]; both soles touch the same plane, so all share one contact frame."""
    size = layout.contact_slots * model.SensorLayout.SLOT_SIZE
    slots = jnp.concatenate([sensordata[a : a + size].reshape(-1, model.SensorLayout.SLOT_SIZE) for a in layout.contact])
    return jnp.linalg.norm(slots[:, 2:4].sum(axis=0))


def test_heavier_robot_loads_the_soles_more(batch):
    assert batch["force"]["nominal"] == pytest.approx(batch["weight"], rel=5e-3)
    assert batch["force"]["heavier"] == pytest.approx(1.3 * batch["weight"], rel=5e-3)


def test_slope_tilts_gravity_friction_holds_and_the_cop_moves_downhill(batch):
    w = batch["weight"]
    assert batch["force"]["slope"] == pytest.approx(w * np.cos(SLOPE), rel=5e-3)
    assert batch["tangential"]["slope"] == pytest.approx(w * np.sin(SLOPE), rel=0.02)
    assert batch["tangential"]["nominal"] < 1e-2 * w * np.sin(SLOPE)
    # static balance in tilted gravity: the CoP is where the gravity line through the CoM meets the floor
    com, cop = batch["com"]["slope"], batch["zmp"]["slope"]
    np.testing.assert_allclose(cop[:2], [com[0] + com[2] * np.tan(SLOPE), com[1]], atol=2e-3)
    assert cop[0] - com[0] > 0.01  # 11.5 mm downhill: not the flat-ground answer
    np.testing.assert_allclose(batch["qpos"]["slope"][:2], batch["qpos0"]["slope"][:2], atol=3e-3)  # no sliding


def test_low_friction_on_the_slope_slides(batch):
    """μ = 0.02 < tan(0.05): the robot slides downhill; with μ = 1 it stays within 3 mm.

    Exact sliding would cover g (sin − μ cos)/2 · 1 s² = 0.147 m (C MuJoCo and MJX both give it with 20
    solver iterations). With the model's 3 Newton iterations sliding contacts are under-resolved (C:
    0.08 m, MJX: 0.02–0.06 m), so only a clear slide is asserted.
    """
    slid = batch["qpos"]["slippery_slope"][0] - batch["qpos0"]["slippery_slope"][0]
    assert 0.01 < slid < 0.147 + 0.01


def test_softer_servos_sag_more(batch):
    sag = {n: batch["qpos0"][n][2] - batch["qpos"][n][2] for n in ("nominal", "soft_servos")}
    assert sag["nominal"] > 0 and sag["soft_servos"] > 1.5 * sag["nominal"]


def test_cop_follows_a_shifted_com(batch):
    com, cop = batch["com"]["shifted_com"], batch["zmp"]["shifted_com"]
    np.testing.assert_allclose(cop[:2], com[:2], atol=2e-3)
    np.testing.assert_allclose(com[:2], batch["targets"]["shifted_com"][:2], atol=5e-3)

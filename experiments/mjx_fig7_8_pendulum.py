"""Fig. 7.8 in MJX: a 0.2 kg pendulum hanging from the arm while walking; observer-based IS-MPC, no restriction.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model). The thesis: "A 0.2 kg pendulum is attached to
the humanoid arm (this could represent, e.g., an oscillating shopping bag)", "the disturbance is not directly applied
to the CoM". It gives the mass only. Here (docs/mjx_models.md#pendulum): a 0.2 kg point mass on a massless 0.1 m rod
(the length is chosen: a bag's handle to its centre) hanging from the right hand by a passive universal joint with 5 %
of critical damping (``mjx.pendulum_mass``, ``mjx.pendulum_length``), hanging still at t = 0. The mass is the
thesis's, not scaled to the 5.3 kg model (0.2 / 5.3 = 3.8 % of the robot; the thesis's 0.2 / 4.5 = 4.4 %). The MPC,
its observer and the IK know the robot without it; the measured CoM is the robot's own. Runs, each at feedback gain
0.1 and 0:

- observer: the ``observer`` program (Sect. 7.5: ŵ from the measured CoM and ZMP in (7.3)), no restriction, the
  poles −20 … −24 1/s of the LIP-level runs (the thesis says "simple pole placement");
- nominal: the ``known`` program told w = 0 with r = 0 (nominal IS-MPC), carrying the same pendulum: reported, not
  judged (the thesis does not say how nominal IS-MPC fares here);
- observer_slow, a VARIANT with a changed parameter, reported beside the thesis-setting run and never judged: the
  observer with the slow poles −2 … −3.5, −20 1/s of configs/mjx_nao_robust.toml (the same compiled program: the
  poles are traced);
- controls 0kg_observer, 0kg_observer_slow: both observers on the robot without the pendulum (what the pendulum
  changes), not judged.

Verdict (exit 1 otherwise), at feedback gain 0.1: the observer survives. The plot (the thesis's bottom panel): the
observed disturbances ŵ_x, ŵ_y over time, beside the pendulum's own w: its force on the hand as the LIP sees it
(``pendulum_motion``, from the recorded pendulum motion; its weight at the right hand is most of it).

    python experiments/mjx_fig7_8_pendulum.py [--out results] [--duration 6]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_8_pendulum"
PREFIX = "pendulum_"  # of its run names
MASS = 0.2  # [kg] the thesis's
LENGTH = 0.1  # [m] not in the thesis: chosen (docs/mjx_models.md#pendulum)
# the variant's observer poles [1/s] (configs/mjx_nao_robust.toml, experiments/mjx_robust.py): NOT the thesis's setting
SLOW_POLES = [-2.0, -2.5, -3.0, -3.5, -20.0]


def instances(nominal: bool = True, control: bool = True) -> list[common.Instance]:
    """The observer run, the slow-pole variant (and, with ``nominal``, nominal IS-MPC) carrying the pendulum, and with
    ``control`` both observers without it (the plain model's observer program), at every feedback gain."""
    carried = dict(pendulum_mass=MASS, pendulum_length=LENGTH)
    runs = [common.observer("pendulum_observer", **carried),
            common.Instance("pendulum_observer_slow", "observer", {"robust.observer_poles": SLOW_POLES}, carried)]
    if nominal:
        runs.append(common.known("pendulum_nominal", 0.0, **carried))
    if control:
        runs += [common.observer("pendulum_0kg_observer"),
                 common.Instance("pendulum_0kg_observer_slow", "observer", {"robust.observer_poles": SLOW_POLES}, {})]
    return common.with_feedback(runs)


def verdict(runs) -> list[str]:
    """The thesis's outcome: the observer survives (a batch without that run fails: it was not shown)."""
    name = f"pendulum_observer/{common.VERDICT}"
    return common.judge(runs, [], [name]) if name in runs else [f"{name} was not run"]


def _pendulum_points(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (K, 3) [m] of the pivot (the hand) and of the point mass at the recorded postures (K, nq)."""
    import mujoco

    from ismpc_jax.sim import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf.mjcf("nao", carried=(MASS, LENGTH)))
    d = mujoco.MjData(m)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.PENDULUM_BODY)
    pivot, bob = np.empty((len(qpos), 3)), np.empty((len(qpos), 3))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pivot[k], bob[k] = d.xpos[body], d.xipos[body]
    return pivot, bob


def pendulum_motion(d, com_height: float = 0.33, gravity: float = 9.81) -> dict[str, np.ndarray]:
    """The pendulum's motion and its disturbance, from a run's record.

    ``time`` (K,) [s] of the postures (each period's end); ``angle`` (K,) [rad], the rod's tilt from the vertical;
    ``force`` (K, 3) [N] on the hand, m_p (g − a_bob) (central differences of the bob's positions); ``w`` (K, 2)
    [m/s²], that force as the LIP's w of (7.4): with no angular momentum about the robot's CoM c, a force f at the
    hand p adds (p_z f_xy − f_z (p_xy − c_xy)) / (M z̄_c) to ẍ_c (M the robot's own mass; the ZMP plane z = 0). Its
    weight at the right hand alone gives w_y = −m_p g |p_y − c_y| / (M z̄_c), about −0.15 m/s² here.
    """
    t = np.asarray(d["record_time"]) + (d["record_time"][1] - d["record_time"][0])  # qpos is at the period's end
    qpos = np.asarray(d["record_qpos"])
    # its x then y hinge are the last two qpos entries (model._check_layout): the rod's tilt is arccos(cos a cos b)
    angle = np.arccos(np.clip(np.cos(qpos[:, -2]) * np.cos(qpos[:, -1]), -1.0, 1.0))
    pivot, bob = _pendulum_points(qpos)
    accel = np.gradient(np.gradient(bob, t, axis=0), t, axis=0)
    force = MASS * (np.array([0.0, 0.0, -gravity]) - accel)
    com = np.stack([np.interp(t, d["record_time"], d["record_com"][:, i]) for i in range(2)], axis=1)
    w = (pivot[:, 2:3] * force[:, :2] - force[:, 2:3] * (pivot[:, :2] - com)) / (common.model_mass() * com_height)
    return dict(time=t, angle=angle, force=force, w=w)


def _lower(ax, name, d) -> None:
    """The thesis's bottom panel: ŵ_x and ŵ_y (the w the MPC compensated, until its QP fails: the observer runs on
    without a plan after that) beside the pendulum's w (until a fall)."""
    t, valid = d["record_time"], d["record_valid"].astype(bool)
    planned = valid & ~d["record_mpc_failed"].astype(bool)
    motion = pendulum_motion(d)
    keep = np.interp(motion["time"], t, valid.astype(float)) > 0.5
    observed = "nominal" not in name  # the nominal scheme has no observer: its compensation is 0, not a ŵ
    for axis, colour in ((0, "tab:blue"), (1, "tab:orange")):
        if observed:
            ax.plot(t[planned], d["record_compensation"][planned, axis], color=colour, lw=1.0, label=f"ŵ_{'xy'[axis]}")
        ax.plot(motion["time"][keep], motion["w"][keep, axis], color=colour, ls=":", lw=0.9,
                label=f"pendulum's w_{'xy'[axis]}")
    if float(d["mpc_failed_time"]) >= 0:
        ax.axvline(float(d["mpc_failed_time"]), color="0.3", ls="--", lw=0.8)
    ax.set_ylabel("w [m/s²]")


def write(runs, walls, out, start, note: str = "") -> tuple[list[str], str]:
    """The figure's table, verdict, files and plot under out (``note`` heads the text); (failures, text)."""
    failures = verdict(runs)
    rows = {}
    for fb, g in common.FEEDBACK.items():
        rows[f"pendulum_observer/{fb}"] = f"observer (poles −20 … −24), no restriction, gain {g:g}"
        rows[f"pendulum_observer_slow/{fb}"] = (f"VARIANT, not judged: observer poles −2 … −3.5, −20 (CHANGED from "
                                                f"−20 … −24), no restriction, gain {g:g}")
        rows[f"pendulum_nominal/{fb}"] = f"nominal (not judged), feedback gain {g:g}"
        rows[f"pendulum_0kg_observer/{fb}"] = f"control, not judged: observer (poles −20 … −24) WITHOUT the pendulum, gain {g:g}"
        rows[f"pendulum_0kg_observer_slow/{fb}"] = (f"control, not judged: the slow-pole VARIANT WITHOUT the pendulum, "
                                                    f"gain {g:g}")
    header = [f"Pendulum {MASS} kg (thesis) on a {LENGTH} m rod (chosen; the thesis gives no length) from the right "
              f"hand, 5 % of critical damping, hanging still at t = 0; the MJX model {common.model_mass():.2f} kg "
              f"without it ({MASS / common.model_mass():.1%} of it; the thesis's NAO: {MASS / common.THESIS_MASS:.1%}). "
              "z̄_c 0.33, d 0.05, δ 0.05 every 0.01 s, T_c 1, T_p 2 (thesis)."]
    for name in rows:
        if name not in runs or "_0kg_" in name:  # a reduced run without some runs; a control has no pendulum
            continue
        d = runs[name]
        motion = pendulum_motion(d)
        t, valid = d["record_time"], d["record_valid"].astype(bool)
        ok = valid & ~d["record_mpc_failed"].astype(bool)
        w_hat = d["record_compensation"][ok].mean(axis=0) if ok.any() else np.full(2, np.nan)
        w = motion["w"][np.interp(motion["time"], t, ok.astype(float)) > 0.5]
        w = w.mean(axis=0) if len(w) else np.full(2, np.nan)
        end = float(t[ok][-1]) if ok.any() else 0.0
        # the swing while the MPC still plans (after its QP fails the robot staggers and the rod swings with it)
        swing = np.degrees(motion["angle"][ok].max()) if ok.any() else np.nan
        after = (f" ({np.degrees(motion['angle'][valid].max()):.1f}° until the run's end)"
                 if (valid & ~ok).any() else "")
        w_text = (f"of ŵ ({w_hat[0]:.3f}, {w_hat[1]:.3f}) m/s², " if "nominal" not in name else "")
        header.append(f"- {name}: swing up to {swing:.1f}° from the vertical before any failure{after}; mean "
                      f"over 0 … {end:.2f} s (before any failure) {w_text}of the pendulum's w ({w[0]:.3f}, {w[1]:.3f}) "
                      "m/s²")
    text = common.report(NAME, "Fig. 7.8 in MJX: a 0.2 kg pendulum on the arm, observer", runs, rows, header, walls,
                         failures, out, start, note)
    common.save(out, NAME, runs, text)
    names = [f"pendulum_{n}/{fb}" for fb in common.FEEDBACK for n in ("observer", "observer_slow", "nominal")]
    if any(n in runs for n in names):  # the controls (no pendulum) are in the table only: the plot is the pendulum's
        common.plot(out / f"{NAME}.png", runs, names, 1, "Fig. 7.8 (MJX): 0.2 kg pendulum, right hand\n(top: y; "
                    "bottom: observed w)", common.model_mass(), lower=_lower)
    return failures, text


def main(argv=None) -> None:
    common.figure_main(__doc__, NAME, instances, write, argv)


if __name__ == "__main__":
    main()

"""The `ismpc` command line: `walk` writes its files and reports; a bad config is one error line and exit 2."""

import numpy as np
import pytest

from ismpc_jax import cli, config


def test_walk_writes_trajectories_config_and_plots(tmp_path, capsys):
    path = tmp_path / "short_nao.toml"
    path.write_text('extends = "nao"\n\n[mpc]\ncontrol_horizon = 0.8\n')  # simulation.duration stays the preset's 10 s
    out = tmp_path / "out"
    rc = cli.main(["walk", "--config", str(path), "--duration", "1.0", "--out", str(out)])
    assert rc == 0
    for name in ("walk.npz", "config.toml", "top_view.png", "time_series.png"):
        assert (out / name).stat().st_size > 0, name
    data = np.load(out / "walk.npz")
    assert data["time"].shape == (100,) and data["zmp"].shape == (100, 2) and int(data["failed_step"]) == -1
    # the resolved config: only what was passed is overridden
    resolved = config.load(out / "config.toml")
    expected = config.override(config.load(path), {"simulation.duration": 1.0})
    assert config.to_toml(resolved) == config.to_toml(expected)
    assert resolved.simulation.duration == 1.0 and resolved.mpc.control_horizon == 0.8
    assert resolved.robot.name == "nao"
    text = capsys.readouterr().out
    assert "feasible throughout" in text
    assert "distance walked" in text and "solver iterations: mean" in text and "MPC steps/s" in text


def test_bad_config_is_one_error_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('extends = "nao"\n\n[mpc]\ntail = "periodc"\n')
    rc = cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("ismpc: error: ") and "mpc.tail" in err[0] and "did you mean 'periodic'" in err[0]
    assert not (tmp_path / "out").exists()


def test_missing_config_and_bad_duration_exit_2(tmp_path, capsys):
    assert cli.main(["walk", "--config", str(tmp_path / "nope.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["demo", "--duration", "-1", "--out", str(tmp_path / "demo")]) == 2
    assert "simulation.duration" in capsys.readouterr().err


def test_parser_defaults():
    parser = cli.build_parser()
    args = parser.parse_args(["demo"])
    assert args.duration is None and args.out is None and args.dtype is None
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["walk"])  # --config is required
    assert exc.value.code == 2


def test_demo_runs_the_embedded_preset(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "--duration", "0.2", "--out", str(out)]) == 0
    assert (out / "walk.npz").exists() and (out / "top_view.png").exists() and (out / "time_series.png").exists()
    expected = config.override(config.preset("hrp4"), {"simulation.duration": 0.2})
    assert (out / "config.toml").read_text() == config.to_toml(expected)
    assert "demo (preset hrp4)" in capsys.readouterr().out

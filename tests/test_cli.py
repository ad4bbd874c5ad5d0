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


# --------------------------------------------------------------------------------------
# exit codes: one line on stderr and a code per kind of error (ismpc_jax.exit_codes, docs/statuses.md)
# --------------------------------------------------------------------------------------
import json  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402

# the exit codes are the CLI's interface: the tests spell out their values (ismpc_jax.exit_codes.ExitCode)
OK, RUN_FAILED, USAGE, OUTPUT, RESOURCE, RESULTS, INTERNAL = 0, 1, 2, 3, 4, 5, 70

SHORT_NAO = 'extends = "nao"\n\n[simulation]\nduration = 0.1\n'
TINY_SWEEP = """
[sweep]
name = "cli_tiny"
base = "nao"
seed = 0
samples = 1
chunk_size = 2
task = "closed_loop"

[config]
simulation.duration = 0.1
mpc.control_horizon = 0.5
mpc.preview_horizon = 1.0

[axes."robot.com_height"]
values = [0.22, 0.24, 0.26, 0.28]
"""


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("ismpc: error: "), err
    return err[0]


def test_every_subcommand_help_lists_the_exit_codes():
    from ismpc_jax.exit_codes import EPILOG, ExitCode

    assert [OK, RUN_FAILED, USAGE, OUTPUT, RESOURCE, RESULTS, INTERNAL] == [
        ExitCode.OK, ExitCode.RUN_FAILED, ExitCode.USAGE, ExitCode.OUTPUT, ExitCode.RESOURCE, ExitCode.RESULTS,
        INTERNAL]
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.choices and "walk" in a.choices)  # argparse keeps them here
    names = set(sub.choices)
    assert {"walk", "demo", "tune", "sweep", "verify", "simulate", "render"} <= names
    for name in [None, *sorted(names)]:
        text = (parser if name is None else sub.choices[name]).format_help()
        assert "exit status:" in text, name
        for code in ExitCode:
            assert f"\n  {int(code)} " in text, (name, code)
    import re

    assert sorted(int(c) for c in re.findall(r"\n  (\d+) ", EPILOG)) == sorted(int(c) for c in ExitCode)


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("not a folder")
    return path


def _commands(tmp_path, out):
    config_path = tmp_path / "short_nao.toml"
    config_path.write_text(SHORT_NAO)
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY_SWEEP)
    return {"demo": ["demo", "--duration", "0.1", "--out", str(out)],
            "walk": ["walk", "--config", str(config_path), "--out", str(out)],
            "sweep": ["sweep", str(spec), "--out", str(out)]}


@pytest.mark.parametrize("command", ["demo", "walk", "sweep"])
@pytest.mark.parametrize("where", ["existing file", "below a file"])
def test_out_that_cannot_be_a_folder_exits_3(tmp_path, a_file, capsys, command, where):
    out = a_file if where == "existing file" else a_file / "sub" / "out"
    assert cli.main(_commands(tmp_path, out)[command]) == OUTPUT
    line = _error_line(capsys)
    assert "--out" in line and str(a_file) in line
    assert ("is not a folder" if where == "existing file" else "is a file, so no folder can be created") in line
    assert a_file.read_text() == "not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the other cases cover root")
@pytest.mark.parametrize("command", ["demo", "walk", "sweep"])
def test_out_in_a_read_only_folder_exits_3(tmp_path, capsys, command):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert cli.main(_commands(tmp_path, locked / "out")[command]) == OUTPUT
    finally:
        locked.chmod(0o755)
    assert "--out" in _error_line(capsys)


@pytest.mark.parametrize("command", ["demo", "walk", "sweep"])
def test_out_on_a_read_only_file_system_exits_3(tmp_path, capsys, monkeypatch, command):
    """Root passes os.access everywhere; the probe write is what fails on a read-only mount (simulated)."""
    from ismpc_jax import exit_codes

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(exit_codes.tempfile, "mkstemp", read_only)
    assert cli.main(_commands(tmp_path, tmp_path / "out")[command]) == OUTPUT
    line = _error_line(capsys)
    assert "--out" in line and "Read-only file system" in line


def test_extends_a_folder_exits_2_naming_it(tmp_path, capsys):
    path = tmp_path / "dot.toml"
    path.write_text('extends = "."\n')
    assert cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "out")]) == USAGE
    line = _error_line(capsys)
    assert "extends = '.'" in line and "is a folder, not a TOML file" in line and str(path) in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,what", [
    (["demo", "--duration", "1e9"], "per-step outputs"),  # 2e11 MPC steps
    (["walk", "--config", "{nao_fine}"], "QP matrices"),  # δ = 1e-5: C = 1e5, C×C matrices
])
def test_a_run_too_large_for_memory_exits_4_before_tracing(tmp_path, capsys, args, what):
    fine = tmp_path / "nao_fine.toml"
    fine.write_text('extends = "nao"\n[mpc]\nsampling_time = 1e-5\n')
    args = [a.replace("{nao_fine}", str(fine)) for a in args]
    assert cli.main([*args, "--out", str(tmp_path / "out")]) == RESOURCE
    line = _error_line(capsys)
    assert "the run needs about" in line and what in line and "GiB" in line and "the limit is" in line
    assert "--memory-limit" in line and "ISMPC_MEMORY_LIMIT" in line
    assert not (tmp_path / "out").exists()  # refused before the output folder, before tracing


def test_a_sweep_whose_chunk_is_too_large_exits_4(tmp_path, capsys):
    spec = tmp_path / "fine.toml"
    spec.write_text(TINY_SWEEP.replace("mpc.preview_horizon = 1.0", "mpc.preview_horizon = 1.0\nmpc.sampling_time = 1e-5"))
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == RESOURCE
    line = _error_line(capsys)
    assert "QP matrices" in line and "× 2 instance(s)" in line and "per-step outputs" not in line
    assert not (tmp_path / "out").exists()


def test_memory_limit_option_and_environment(tmp_path, capsys, monkeypatch):
    assert cli.main(["demo", "--duration", "0.1", "--memory-limit", "1e-6", "--out", str(tmp_path / "a")]) == 4
    assert "(--memory-limit)" in _error_line(capsys)
    monkeypatch.setenv("ISMPC_MEMORY_LIMIT", "1e-6")
    assert cli.main(["demo", "--duration", "0.1", "--out", str(tmp_path / "b")]) == 4
    assert "(ISMPC_MEMORY_LIMIT)" in _error_line(capsys)
    monkeypatch.setenv("ISMPC_MEMORY_LIMIT", "lots")
    assert cli.main(["demo", "--duration", "0.1", "--out", str(tmp_path / "c")]) == 2
    assert "ISMPC_MEMORY_LIMIT = 'lots'" in _error_line(capsys)


def test_an_internal_error_keeps_its_traceback_and_exits_70(capsys):
    from ismpc_jax import exit_codes

    def bug():
        raise KeyError("oops")

    assert exit_codes.run(bug) == INTERNAL
    err = capsys.readouterr().err
    assert "Traceback" in err and "KeyError: 'oops'" in err and "this is a bug" in err


def test_failed_gait_exits_1_with_results_written(tmp_path, capsys):
    """The config's [disturbance] reaches the plant (it used to be ignored by walk), and a failure exits 1."""
    path = tmp_path / "fall.toml"  # a push far beyond what the nao gait recovers from
    path.write_text('extends = "nao"\n[simulation]\nduration = 0.5\n[disturbance]\npush_time = 0.1\npush_velocity = 2.0\n')
    assert cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "out")]) == RUN_FAILED
    assert "FAILED at t =" in capsys.readouterr().out
    assert int(np.load(tmp_path / "out" / "walk.npz")["failed_step"]) >= 0


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """A complete 4-instance results folder of `ismpc sweep`, made once (copy it before damaging it)."""
    base = tmp_path_factory.mktemp("cli_sweep")
    spec = base / "tiny.toml"
    spec.write_text(TINY_SWEEP)
    out = base / "done"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--quiet", "--no-plots"]) == 0
    return out


def _copy(folder, tmp_path):
    dest = tmp_path / "results"
    shutil.copytree(folder, dest)
    return dest


# np.load(path) leaves the file of a torn archive open; sweep_store's resume check opens chunks that way
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_sweep_summary_of_a_corrupted_chunk_exits_5_naming_it(tiny_sweep, tmp_path, capsys):
    assert cli.main(["sweep", "--summary", str(tiny_sweep)]) == OK  # the intact folder
    assert "cli_tiny" in capsys.readouterr().out
    folder = _copy(tiny_sweep, tmp_path)
    chunk = sorted((folder / "chunks").glob("*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])  # a torn write
    assert cli.main(["sweep", "--summary", str(folder)]) == RESULTS
    line = _error_line(capsys)
    assert "corrupted results folder" in line and f"chunks/{chunk.name}" in line and "--resume" in line
    # and the advice holds: resume recomputes the chunk, then the summary reads
    assert cli.main(["sweep", "--resume", str(folder), "--quiet", "--no-plots"]) == 0
    capsys.readouterr()
    assert cli.main(["sweep", "--summary", str(folder)]) == 0


@pytest.mark.parametrize("mode", ["--summary", "--resume"])
def test_results_folder_without_manifest_exits_5(tiny_sweep, tmp_path, capsys, mode):
    folder = _copy(tiny_sweep, tmp_path)
    (folder / "manifest.json").unlink()
    assert cli.main(["sweep", mode, str(folder)]) == RESULTS
    line = _error_line(capsys)
    assert "no manifest.json" in line and str(folder) in line
    (folder / "manifest.json").write_text("{ torn")
    assert cli.main(["sweep", mode, str(folder)]) == RESULTS
    assert "manifest.json is unreadable" in _error_line(capsys)


def test_resume_of_a_file_or_a_missing_folder_exits_5(tmp_path, a_file, capsys):
    for target in (a_file, tmp_path / "missing"):
        assert cli.main(["sweep", "--resume", str(target)]) == RESULTS
        assert "no such results folder" in _error_line(capsys)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_resume_of_a_read_only_folder_exits_3(tiny_sweep, tmp_path, capsys):
    folder = _copy(tiny_sweep, tmp_path)
    folder.chmod(0o555)
    try:
        assert cli.main(["sweep", "--resume", str(folder)]) == OUTPUT
    finally:
        folder.chmod(0o755)
    assert "not writable" in _error_line(capsys)


def test_resume_of_a_results_folder_that_is_not_writable_exits_3_as_root_too(tiny_sweep, tmp_path, capsys, monkeypatch):
    """Root passes os.access; the probe write is what fails on a read-only mount (simulated here)."""
    from ismpc_jax import exit_codes

    folder = _copy(tiny_sweep, tmp_path)

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(exit_codes.tempfile, "mkstemp", read_only)
    assert cli.main(["sweep", "--resume", str(folder)]) == OUTPUT
    assert "Read-only file system" in _error_line(capsys)
    assert json.loads((folder / "manifest.json").read_text())["complete"] is True


def test_preset_names_are_accepted_where_a_config_is_asked_for(tmp_path, capsys):
    # 0.5 s: the static config of test_failed_gait_exits_1_with_results_written's run (the push is traced), so the
    # session's compilation cache has its program (the run length is static: 0.1 s would compile anew)
    assert cli.main(["walk", "--config", "nao", "--duration", "0.5", "--out", str(tmp_path / "w")]) == 0
    assert "robot nao" in capsys.readouterr().out
    assert cli.main(["walk", "--config", "nao_typo", "--out", str(tmp_path / "x")]) == 2
    line = _error_line(capsys)
    assert "does not exist, and it is not the name of a preset" in line and "nao_robust" in line

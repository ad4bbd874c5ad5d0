"""The README's Quick start and CI agree; the console script exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _quick_start_commands():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", text, re.S)
    assert block, "README.md needs a Quick start bash block"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def test_quick_start_has_exactly_two_commands():
    commands = _quick_start_commands()
    assert len(commands) == 2
    assert commands[0].endswith("ismpc demo")
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_command = _quick_start_commands()[1]
    assert ci[-1].strip() == test_command


def test_console_script_is_declared():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["scripts"]["ismpc"] == "ismpc_jax.cli:main"
    assert set(project["optional-dependencies"]["test"]) >= {"pytest>=8", "osqp>=1.0"}


# --------------------------------------------------------------------------------------
# a user without a checkout: an installed copy, run from a folder outside the repository
# --------------------------------------------------------------------------------------
import os  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

import pytest  # noqa: E402
from xla_env import xla_flags  # noqa: E402


@pytest.fixture(scope="session")
def installed(tmp_path_factory):
    """``pip install --no-deps --target`` of a copy of the package; the dependencies come from this environment."""
    base = tmp_path_factory.mktemp("installed")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "ismpc_jax", src / "ismpc_jax", ignore=shutil.ignore_patterns("__pycache__"))
    site = base / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(src)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    elsewhere = base / "elsewhere"  # the user's folder: no configs/ in sight
    elsewhere.mkdir()
    return site, elsewhere


def _run(installed, *args):
    site, cwd = installed
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "XLA_FLAGS")}
    env.update(PYTHONPATH=str(site), JAX_PLATFORMS="cpu", XLA_FLAGS=xla_flags())  # the session's level only
    return subprocess.run([str(site / "bin" / "ismpc"), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_walk_accepts_a_preset_name_outside_the_checkout(installed):
    proc = _run(installed, "walk", "--config", "nao", "--duration", "0.1", "--out", "walk")
    assert proc.returncode == 0, proc.stderr
    assert "robot nao" in proc.stdout and (installed[1] / "walk" / "walk.npz").is_file()


def test_verify_finds_its_shipped_specs_outside_the_checkout(installed):
    proc = _run(installed, "verify", "prop7", "--quick", "--quiet", "--out", "verify")
    assert proc.returncode in (0, 1), proc.stderr  # 1 would be a contradiction of Prop. 7, not a missing file
    assert "No such file" not in proc.stderr and (installed[1] / "verify" / "prop7").is_dir()


def test_every_shipped_preset_resolves_in_the_installed_copy(installed):
    site, cwd = installed
    code = """
from ismpc_jax import config, sweep, tune
from ismpc_jax.sim import options
for kind in config.PRESET_KINDS:
    assert config.preset_names(kind), kind
for name in config.preset_names():
    config.preset(name)
for name in config.preset_names("sweeps"):
    sweep.load_spec(config.find_config(name, "sweeps"))
for name in config.preset_names("mjx"):
    options.load(config.find_config(name, "mjx"))
for name in config.preset_names("tune"):
    tune.load_spec(config.find_config(name, "tune"))
print(config.preset_path("sweeps/verify_prop7"))
"""
    env = {**os.environ, "PYTHONPATH": str(site), "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    # the installed copy is the one imported, with its presets (mujoco may print about warp first)
    assert out.stdout.strip().splitlines()[-1].startswith(str(site)) and not (cwd / "configs").exists()
    # the MJX walk presets reach `ismpc simulate` (a too-short duration stops it before the rollout is compiled)
    proc = _run(installed, "simulate", "--config", "mjx_nao_walk", "--duration", "0.005", "--out", "sim")
    assert proc.returncode == 2 and "simulation.duration = 0.005: must be >=" in proc.stderr, proc.stderr
    proc = _run(installed, "sweep", "--help")
    assert proc.returncode == 0 and "verify_prop7" in proc.stdout and "exit status:" in proc.stdout

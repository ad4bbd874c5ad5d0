"""The persistent compilation cache option (ismpc --compilation-cache DIR, ISMPC_COMPILATION_CACHE)."""

import jax
import jax.numpy as jnp
import pytest
from jax.experimental.compilation_cache.compilation_cache import reset_cache

from ismpc_jax import cli, compilation_cache
from ismpc_jax.exit_codes import ExitCode


@pytest.fixture
def restore_cache_config():
    keys = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    before = {k: getattr(jax.config, k) for k in keys}
    yield
    for k, v in before.items():
        jax.config.update(k, v)
    reset_cache()


def test_enabled_cache_receives_the_compiled_programs(tmp_path, restore_cache_config):
    jax.jit(lambda x: x + 1.0)(jnp.ones(3))  # a compile before: JAX has decided on the cache once already
    folder = compilation_cache.enable(tmp_path / "cache")
    jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.0).lower(jnp.ones(7)).compile()
    assert folder.is_dir() and any(folder.iterdir())


def test_the_environment_variable_names_the_folder(tmp_path, monkeypatch, restore_cache_config):
    monkeypatch.setenv(compilation_cache.ENVIRONMENT, str(tmp_path / "env"))
    assert compilation_cache.from_environment() == tmp_path / "env"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "env")
    monkeypatch.setenv(compilation_cache.ENVIRONMENT, "")
    assert compilation_cache.from_environment() is None


def test_a_cache_path_that_is_a_file_is_an_output_error_before_any_work(tmp_path, capsys, restore_cache_config):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = cli.main(["--compilation-cache", str(blocker), "demo", "--out", str(tmp_path / "out")])
    assert code == ExitCode.OUTPUT
    assert "--compilation-cache" in capsys.readouterr().err and not (tmp_path / "out").exists()

"""Solver settings (qp.settings): dtype-aware infeasibility tolerances, validation, the config's [solver] section."""

import ast
from pathlib import Path

import jax.numpy as jnp
import pytest

from ismpc_jax import config, qp
from ismpc_jax.errors import ConfigError


@pytest.mark.parametrize("dtype,expected", [(jnp.float32, 1e-4), (jnp.float64, 1e-5)])
def test_auto_infeasibility_tolerances_follow_the_dtype_and_explicit_values_are_kept(dtype, expected):
    auto = qp.Settings().resolve(dtype)
    assert auto.eps_primal_infeasible == auto.eps_dual_infeasible == expected
    explicit = qp.Settings(eps_primal_infeasible=3e-6, eps_dual_infeasible=2e-3).resolve(dtype)
    assert (explicit.eps_primal_infeasible, explicit.eps_dual_infeasible) == (3e-6, 2e-3)
    assert qp.Settings().eps_primal_infeasible == "auto"  # resolved at solve time, not at construction


def test_the_solver_section_is_the_qp_settings_and_keeps_its_toml_keys_and_messages():
    assert config.Solver is qp.Settings
    cfg = config.loads('[solver]\nrho = 0.2\neps_primal_infeasible = 1e-6\neps_dual_infeasible = "auto"')
    assert cfg.solver.rho == 0.2 and cfg.solver.eps_primal_infeasible == 1e-6 and cfg.solver.eps_dual_infeasible == "auto"
    assert config.loads(config.to_toml(cfg)).solver.eps_primal_infeasible == 1e-6
    assert config.override(cfg, {"solver.max_iter": 10}).solver.max_iter == 10
    for text, message in [("rho = 0", "solver.rho = 0: must be > 0"),
                          ("rho = [0.1, 0.2]", "solver.rho = [0.1, 0.2]: must be a number (> 0), not a list"),
                          ("eps_primal_infeasible = 'tight'", "solver.eps_primal_infeasible = 'tight': must be a number (> 0) or \"auto\""),
                          ("linear_solver = 'inverze'", "(did you mean 'inverse'?)"),
                          ("max_iter = 0", "solver.max_iter = 0: must be an integer >= 1")]:
        with pytest.raises(ConfigError) as info:
            config.loads(f"[solver]\n{text}")
        assert message in str(info.value), str(info.value)
    with pytest.raises(ConfigError, match=r"solver.alpha = 2.0: must be in \(0, 2\)"):
        qp.Settings(alpha=2.0)


def test_qp_does_not_import_config():
    """config imports qp's settings: qp importing config back would be a cycle."""
    for path in (Path(qp.__file__).parent).glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert node.module != "ismpc_jax.config" and not (node.module == "ismpc_jax" and
                                                                   any(a.name == "config" for a in node.names)), path
            elif isinstance(node, ast.Import):
                assert all(a.name != "ismpc_jax.config" for a in node.names), path

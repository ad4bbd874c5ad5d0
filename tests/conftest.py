"""Test-wide settings: float64 on (accuracy tests compare against references in float64), a compilation cache.

Tests that exercise float32 pass float32 arrays explicitly; the solver and models follow
the dtype of their inputs. Warnings are errors (pyproject.toml).

The suite is compile-bound and several files (and the CLI subprocesses they start) compile the
same programs, so the test session shares one persistent JAX compilation cache: a fresh temporary
folder per run, made by the first pytest process (the xdist controller), inherited by its workers
and subprocesses through the environment, removed at the end. It is a pure speed-up: it starts
empty, a cached executable is the compilation of the same program, and nothing outside the test
session sees it.
"""

import os
import shutil
import tempfile

import pytest

# The suite is compile-bound (a closed loop: ~10 s of XLA compile, ~0.1 s of run; an MJX walk: ~100 s and ~1 s), and
# most of XLA's CPU compile is LLVM optimizing the kernels it emits: at LLVM level 0 the suite's CPU time falls by
# about a quarter (measured: docs/testing.md#compile-bound), the kernels run 2–4x slower, and the arithmetic is the
# same (XLA CPU does not reassociate floating point at any level). So the tests, and the CLI subprocesses they start,
# compile at level 0 unless ISMPC_JAX_TEST_OPTIMIZE=1 or XLA_FLAGS already chooses a level.
TEST_OPTIMIZE_ENV = "ISMPC_JAX_TEST_OPTIMIZE"
_LEVEL_FLAG = "--xla_backend_optimization_level"
if os.environ.get(TEST_OPTIMIZE_ENV) != "1" and _LEVEL_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" {_LEVEL_FLAG}=0").strip()
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see ismpc_jax/__init__.py

CACHE_OWNER_ENV = "ISMPC_JAX_TEST_CACHE_OWNER"  # pid of the process that made this run's cache folder
# workers and subprocesses inherit both variables
_OWNS_CACHE = CACHE_OWNER_ENV not in os.environ or "JAX_COMPILATION_CACHE_DIR" not in os.environ
if _OWNS_CACHE:
    os.environ[CACHE_OWNER_ENV] = str(os.getpid())
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="ismpc-jax-test-cache-")
    # programs that compile in under 0.2 s are not worth a cache write and read (thousands of small ones)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.2"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# read again here: jax may have been imported (by a plugin) before the variables were set
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
jax.config.update("jax_persistent_cache_min_entry_size_bytes", int(os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"]))


# Compile accounting, opt-in: with ISMPC_JAX_TEST_COMPILE_STATS=FOLDER every test process (the workers; not the CLI
# subprocesses) writes FOLDER/compile-<pid>.json: per test node id [XLA compile seconds, compiles, persistent-cache
# hits]. It tells compile time from run time in --durations and shows whether programs are shared (a hit is an
# executable another process, or an earlier test of this one, compiled). A hit's seconds are its load time.
STATS_ENV = "ISMPC_JAX_TEST_COMPILE_STATS"
_STATS: dict[str, list] = {}
_CURRENT = ["(collection)"]


def _on_duration(event, duration_secs, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        row = _STATS.setdefault(_CURRENT[0], [0.0, 0, 0])
        row[0] += duration_secs
        row[1] += 1


def _on_event(event, **kwargs):
    if event == "/jax/compilation_cache/cache_hits":
        _STATS.setdefault(_CURRENT[0], [0.0, 0, 0])[2] += 1


if os.environ.get(STATS_ENV):
    jax.monitoring.register_event_duration_secs_listener(_on_duration)
    jax.monitoring.register_event_listener(_on_event)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Attribute compiles to the running test (its fixtures' setup included)."""
    _CURRENT[0] = item.nodeid
    try:
        return (yield)
    finally:
        _CURRENT[0] = "(between tests)"


def pytest_unconfigure(config):
    """Write this process's compile accounting (opt-in); the process that made the cache folder removes it (after
    its xdist workers have stopped)."""
    if os.environ.get(STATS_ENV) and _STATS:
        import json

        folder = os.environ[STATS_ENV]
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, f"compile-{os.getpid()}.json"), "w") as f:
            json.dump(_STATS, f, indent=0)
    if _OWNS_CACHE and os.environ.get(CACHE_OWNER_ENV) == str(os.getpid()):
        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)


# The slowest files (measured on the full suite, most compile-bound), started first: xdist's loadgroup hands
# whole files (groups, below) to the workers in collection order (with --no-loadscope-reorder, pyproject.toml), so a long
# file started late would run alone at the end while the other core idles. Files not named keep their
# order after these. A stale list only costs balance, never correctness.
SLOWEST_FIRST = (  # per-file seconds of the idle fresh-clone run on 2 cores (2026-12-22 evening, 1110 s of pytest), the
    # files changed since (#ci-2026-12-22-night) at their measured share of that
    "test_sim_walk.py",  # 252; its group (SHARED_GROUPS) starts here: test_sim_realize, test_sim_render with it
    "test_ismpc.py",  # 120 (about 108 after #ci-2026-12-22-night)
    "test_sim_robust.py",  # 120: the MJX observer test
    "test_mjx_ch7.py",  # 115: Fig. 7.4's verdict
    "test_two_mass_placement.py",  # 81
    "test_placement.py",  # 72
    "test_two_mass.py",  # 86 (about 75)
    "test_mjx_ch6.py",  # 68
    "test_qp_admm.py",  # 65
    "test_qp_rho_update.py",  # 104 (about 63)
    "test_planner.py",  # 78 (about 60)
    "test_sweep_engine.py",  # 57
    "test_tune_chance.py",  # 55
    "test_robust.py",  # 46
    "test_sim_controller.py",  # 45
    "test_qp_compaction.py",  # 45
    "test_sweep_multi_gpu.py",  # 44
    "test_packaging.py",  # 42
    "test_tune.py",  # 37
    "test_vertical.py",  # 37
    "test_feasibility.py",  # 39 (about 25)
    "test_sim_dynamics.py",  # the files below: under 37 s in that run, in the order of the loaded run before it
    "test_cli.py",
    "test_memory.py",
    "test_sim_standing.py",
    "test_sim_variations.py",
    "test_mjx_push_region.py",
)


# Files that share session-wide compiled programs and their results (a helper module's cached functions, one per
# process): each group goes to one xdist worker as one unit, so the programs compile and run once. Every other
# file is a group of its own (xdist's loadgroup, pyproject.toml: loadfile with these files merged).
SHARED_GROUPS = {
    "test_sim_walk.py": "mjx_nao_walk",  # tests/mjx_walks.py
    "test_sim_realize.py": "mjx_nao_walk",
    "test_sim_render.py": "mjx_nao_walk",  # `ismpc simulate` of mjx_walks' single walk: a compilation cache hit
}


# The extended tier (marker ``extended``): tests whose compiled programs cost minutes of CI's 15 (an MJX rollout of a
# model or scheme the default tier already covers in another program), run only with ISMPC_JAX_EXTENDED=1. The
# default tier keeps one MJX program family per concern (docs/testing.md#tiers says which test covers what).
EXTENDED_ENV = "ISMPC_JAX_EXTENDED"


def pytest_collection_modifyitems(session, config, items):
    """Put the files of SLOWEST_FIRST first, in its order (a stable sort: tests inside a file keep theirs); give
    every test its xdist group: its file's, or its file's entry of SHARED_GROUPS; skip the extended tier unless
    ISMPC_JAX_EXTENDED=1."""
    if os.environ.get(EXTENDED_ENV) != "1":
        skip = pytest.mark.skip(reason=f"extended tier (an MJX program of minutes): set {EXTENDED_ENV}=1 "
                                       "(docs/testing.md#tiers)")
        for item in items:
            if "extended" in item.keywords:
                item.add_marker(skip)
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    for item in items:
        item.add_marker(pytest.mark.xdist_group(SHARED_GROUPS.get(item.path.name, item.nodeid.split("::", 1)[0])))


# Per-file time (setup + call + teardown of its tests, summed on the controller from every worker's reports), printed
# at the end of the run: the figures SLOWEST_FIRST is ordered by (docs/testing.md#per-file-times)
_FILE_SECONDS: dict[str, float] = {}


def pytest_runtest_logreport(report):
    name = report.nodeid.split("::", 1)[0].rsplit("/", 1)[-1]
    _FILE_SECONDS[name] = _FILE_SECONDS.get(name, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter):
    if not _FILE_SECONDS:
        return
    ranked = sorted(_FILE_SECONDS.items(), key=lambda kv: -kv[1])
    terminalreporter.write_sep("-", f"per-file seconds, slowest 30 of {len(ranked)} (sum {sum(_FILE_SECONDS.values()):.0f} s)")
    for name, seconds in ranked[:30]:
        terminalreporter.write_line(f"{seconds:8.1f}  {name}")

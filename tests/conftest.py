"""Shared fixtures: a private Minari store holding the embedded quickstart dataset, made once per `pytest` session
for all its xdist workers (`-n auto` in pyproject.toml), and one compilation cache that they all use."""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from rlpd_cli.agents.xla_flags import CPU_XLA_FLAGS, apply_cpu_xla_flags

# The tests compile with LLVM's optimisation off (TEST_XLA_FLAGS): the same optimised HLO programs (XLA's passes
# and fusion decisions, its library calls for dots and convolutions; the RLPD update's `compile().as_text()` is
# identical line for line), machine code made in half the time that runs slower (~10x at the quickstart's
# size), which tiny networks run for a few hundred steps do not feel: most of the suite's time was compiling
# (docs/results/speed.md, "The test suite"). `XLA_FLAGS=--xla_backend_optimization_level=3 pytest` runs it
# as a user's runs compile; tests/test_install.py's README-install run always does.
# (`--xla_cpu_use_fusion_emitters=false` would compile faster still, but changes the fused HLO: not kept.)
TEST_XLA_FLAGS: tuple[str, ...] = ("--xla_backend_optimization_level=0",)
# The test process compiles with the workers' XLA flags (which inherit this environment's), so that a program
# compiled here and the same program compiled by a worker subprocess are one entry of the shared compilation
# cache (its key holds the flags).
apply_cpu_xla_flags(flags=TEST_XLA_FLAGS + CPU_XLA_FLAGS)


def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """This session's folder that all its xdist workers see (each worker's basetemp is popen-gwN inside it)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def made_once(tmp_path_factory: pytest.TempPathFactory, name: str, make: Callable[[Path], None]) -> Path:
    """`session_dir()/name`, filled by make(path) in whichever worker asks first; the others wait on a file
    lock and get the finished folder (a failed make leaves no marker, so the next one tries again)."""
    root = session_dir(tmp_path_factory)
    path, done = root / name, root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(path, ignore_errors=True)
            path.mkdir()
            make(path)
            done.touch()
    return path


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests that use a module-scoped fixture go to one xdist worker with the rest of their module's users
    (`--dist loadgroup`), so that fixture (a real training run in some modules) is computed once, not per worker."""
    for item in items:
        defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        if any(defs.get(name) and defs[name][-1].scope == "module" for name in item.fixturenames):
            item.add_marker(pytest.mark.xdist_group(f"module-fixture:{item.module.__name__}"))


@pytest.fixture(scope="session", autouse=True)
def _compile_cache(request, tmp_path_factory):
    """The compilation cache of the test processes (every xdist worker) and of the run workers and scripts the
    tests start, never the user's ~/.cache/rlpd/xla: .pytest_cache/d/rlpd-xla, kept from one `pytest` to the
    next, so a contributor's next run loads the programs instead of compiling them (`pytest --cache-clear`
    starts cold, as CI's clean clone does); without pytest's cache plugin, a fresh folder for this session."""
    from rlpd_cli.agents.xla_flags import COMPILE_CACHE_MAX_BYTES, apply_compile_cache

    cache = getattr(request.config, "cache", None)
    if cache is not None:
        path = cache.mkdir("rlpd-xla")
    else:
        path = made_once(tmp_path_factory, "xla_cache", lambda path: None)
    names = ("RLPD_COMPILE_CACHE", "JAX_COMPILATION_CACHE_DIR", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS",
             "JAX_COMPILATION_CACHE_MAX_SIZE")
    previous = {name: os.environ.get(name) for name in names}
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)  # a user's own cache stays out of the tests
    os.environ["RLPD_COMPILE_CACHE"] = str(path)
    host_dir = apply_compile_cache()
    # The same folder for the scripts the tests start that turn on no cache themselves (benchmarks/): JAX reads
    # these at import. The size limit too: a process without one writes entries without their access-time
    # file, and every process with one (ours) then fails to write any entry to the folder (JAX's LRU eviction
    # reads every entry's access time).
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(host_dir)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] = str(COMPILE_CACHE_MAX_BYTES)
    yield
    for name, value in previous.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


def _generate_embedded(root: Path) -> None:
    from rlpd_cli.datagen import generate_dataset

    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        generate_dataset("pointmaze-umaze")
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


@pytest.fixture(scope="session")
def _embedded_store(tmp_path_factory):
    """The store with pointmaze-umaze, generated once for all workers; tests only read it (see minari_store)."""
    return made_once(tmp_path_factory, "minari_store", _generate_embedded)


@pytest.fixture
def minari_store(_embedded_store, monkeypatch):
    """MINARI_DATASETS_PATH (inherited by worker subprocesses) pointing at a store with pointmaze-umaze."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(_embedded_store))
    return _embedded_store


@pytest.fixture
def own_minari_store(_embedded_store, tmp_path, monkeypatch):
    """Like minari_store, but a private copy: for a test that writes datasets into it (the shared one is read by
    other workers at the same time)."""
    root = tmp_path / "minari"
    shutil.copytree(_embedded_store, root, ignore=shutil.ignore_patterns(".rlpd-cache"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture
def store(tmp_path, monkeypatch):
    """An empty, private Minari store, D4RL directory and cache for one test."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    monkeypatch.setenv("D4RL_DATASET_DIR", str(tmp_path / "d4rl"))
    monkeypatch.setenv("RLPD_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path

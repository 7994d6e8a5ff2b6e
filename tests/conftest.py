"""Shared fixtures: a private Minari store holding the embedded quickstart dataset, generated once."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compile_cache(tmp_path_factory):
    """Workers started by tests share one fresh compilation cache, never the user's ~/.cache/rlpd/xla."""
    previous = os.environ.get("RLPD_COMPILE_CACHE")
    os.environ["RLPD_COMPILE_CACHE"] = str(tmp_path_factory.mktemp("xla_cache"))
    yield
    if previous is None:
        os.environ.pop("RLPD_COMPILE_CACHE", None)
    else:
        os.environ["RLPD_COMPILE_CACHE"] = previous


@pytest.fixture(scope="session")
def _embedded_store(tmp_path_factory):
    from rlpd_cli.datagen import generate_dataset

    root = tmp_path_factory.mktemp("minari_store")
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        generate_dataset("pointmaze-umaze")
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous
    return root


@pytest.fixture
def minari_store(_embedded_store, monkeypatch):
    """MINARI_DATASETS_PATH (inherited by worker subprocesses) pointing at a store with pointmaze-umaze."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(_embedded_store))
    return _embedded_store


@pytest.fixture
def store(tmp_path, monkeypatch):
    """An empty, private Minari store, D4RL directory and cache for one test."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    monkeypatch.setenv("D4RL_DATASET_DIR", str(tmp_path / "d4rl"))
    monkeypatch.setenv("RLPD_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path

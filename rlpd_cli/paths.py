"""Where rlpd keeps its own files on this host (not run directories, not datasets: those are the user's)."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "RLPD_CACHE_DIR"


def user_cache_root() -> Path:
    """$RLPD_CACHE_DIR, else ~/.cache/rlpd: compiled XLA programs, dataset caches a dataset folder cannot hold."""
    return Path(os.environ.get(CACHE_ENV, Path.home() / ".cache" / "rlpd"))

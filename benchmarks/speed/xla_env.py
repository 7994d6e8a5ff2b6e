"""Imported first by the speed benchmarks: sets XLA_FLAGS to the learner's CPU flags (or to `--xla-flags '...'` from
the command line) before JAX's backend starts, which is when XLA reads them. Importing jax does not start it."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from rlpd_cli.agents.xla_flags import CPU_XLA_FLAGS


def set_xla_flags(argv: list[str]) -> str:
    """Append `--xla-flags` (default: rlpd's CPU flags) to XLA_FLAGS; return the flags added."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--xla-flags", default=None)
    known, _ = pre.parse_known_args(argv)
    flags = " ".join(CPU_XLA_FLAGS) if known.xla_flags is None else known.xla_flags
    os.environ["XLA_FLAGS"] = " ".join(x for x in (os.environ.get("XLA_FLAGS", ""), flags) if x)
    return flags


def machine_record() -> dict[str, Any]:
    """What every in-process speed record starts with: the CPU model, its count, jax's version, the XLA flags."""
    import jax

    from benchmarks.speed.quickstart_split import cpu_name
    return {"cpu": cpu_name(), "cpus": os.cpu_count(), "jax": jax.__version__,
            "xla_flags": os.environ.get("XLA_FLAGS", "")}


set_xla_flags(sys.argv[1:])

"""XLA flags that make the learner faster on CPU. The worker applies them before JAX's first computation.

Each flag is kept only for a measured gain (docs/platform.md, "JAX on a CPU"). XLA reads XLA_FLAGS once,
when the backend starts (the first computation, not `import jax`), and aborts on a flag it does not know,
so keep this list to flags of the pinned jaxlib (0.10.x).
"""

from __future__ import annotations

import hashlib
import os
import platform
from pathlib import Path

from rlpd_cli.paths import user_cache_root

# YNNPACK takes only the dots; row reductions (LayerNorm statistics, bias gradients) stay with XLA's own
# emitters, which are faster for them here.
CPU_XLA_FLAGS: tuple[str, ...] = ("--xla_cpu_experimental_ynn_fusion_type=individual_dot",)


def apply_cpu_xla_flags(environ: dict[str, str] | None = None, flags: tuple[str, ...] = CPU_XLA_FLAGS) -> str:
    """Add `flags` (the worker's CPU_XLA_FLAGS unless given) to XLA_FLAGS; flags already set there win.
    Returns the new XLA_FLAGS."""
    env = os.environ if environ is None else environ
    current = env.get("XLA_FLAGS", "").split()
    names = {flag.split("=")[0] for flag in current}
    merged = current + [flag for flag in flags if flag.split("=")[0] not in names]
    env["XLA_FLAGS"] = " ".join(merged)
    return env["XLA_FLAGS"]


# The persistent compilation cache: a suite's runs compile the same update (seeds differ only in data), and
# compiling is a sizeable part of a short run (docs/platform.md, "JAX on a CPU").
# Entries are keyed by JAX on the program, jaxlib, XLA flags and device; the directory adds the host CPU's
# feature flags, so a cache on a shared home is never loaded by a node with another instruction set.
COMPILE_CACHE_ENV = "RLPD_COMPILE_CACHE"  # "off", or a directory instead of $RLPD_CACHE_DIR/xla
COMPILE_CACHE_MAX_BYTES = 2 * 1024**3  # a size limit also makes JAX lock the directory (concurrent workers)


def compile_cache_dir() -> Path | None:
    """Where this host's compiled programs go, or None when RLPD_COMPILE_CACHE=off."""
    setting = os.environ.get(COMPILE_CACHE_ENV, "").strip()
    if setting.lower() in ("off", "0", "false", "no"):
        return None
    if setting:
        root = Path(setting).expanduser()
    else:
        root = user_cache_root() / "xla"
    return root / f"{platform.machine()}-{_cpu_fingerprint()}"


def apply_compile_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in compile_cache_dir (imports jax; the backend stays unstarted).

    A JAX_COMPILATION_CACHE_DIR the user set wins. Every program is cached (JAX's default skips those that
    compile in under 1 s: most of a run's acting and evaluation functions).
    """
    import jax

    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        path = Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    else:
        path = compile_cache_dir()
        if path is None:
            return None
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:  # a read-only home: compile as before
            return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_compilation_cache_max_size", COMPILE_CACHE_MAX_BYTES)
    return path


def _cpu_fingerprint() -> str:
    """A short hash of the CPU model and feature flags (/proc/cpuinfo; platform.processor() elsewhere)."""
    text = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "model name", "Features")):
                text += line
                if line.startswith(("flags", "Features")):
                    break
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()[:12]

"""XLA flags that make the learner faster on CPU. The worker applies them before JAX's first computation.

Measured with benchmarks/learner_throughput.py (see benchmarks/README.md, "Learner"). XLA reads XLA_FLAGS once,
when the backend starts (the first computation, not `import jax`), and aborts on a flag it does not know,
so keep this list to flags of the pinned jaxlib (0.10.x).
"""

from __future__ import annotations

import os

# YNNPACK takes only the dots; row reductions (LayerNorm statistics, bias gradients) stay with XLA's own
# emitters, which are faster for them here.
CPU_XLA_FLAGS: tuple[str, ...] = ("--xla_cpu_experimental_ynn_fusion_type=individual_dot",)


def apply_cpu_xla_flags(environ: dict[str, str] | None = None) -> str:
    """Add CPU_XLA_FLAGS to XLA_FLAGS (flags already set there win). Returns the new XLA_FLAGS."""
    env = os.environ if environ is None else environ
    current = env.get("XLA_FLAGS", "").split()
    names = {flag.split("=")[0] for flag in current}
    merged = current + [flag for flag in CPU_XLA_FLAGS if flag.split("=")[0] not in names]
    env["XLA_FLAGS"] = " ".join(merged)
    return env["XLA_FLAGS"]

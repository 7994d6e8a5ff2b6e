"""rlpd: an experiment runner for RLPD (Ball, Smith, Kostrikov, Levine, ICML 2023).

The Python API is the module rlpd_cli.api (`from rlpd_cli import api as rlpd`); this package itself stays
import-free, because every worker imports it before it configures JAX.
"""

import os as _os

# Headless MuJoCo rendering (pixel tasks, rlpd_cli/envs/dmc.py). MuJoCo and dm_control read MUJOCO_GL once,
# when first imported, so it is set here, before anything of ours can import them; a user's choice wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

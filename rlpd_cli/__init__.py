"""rlpd: an experiment runner for RLPD (Ball, Smith, Kostrikov, Levine, ICML 2023).

The Python API is the module rlpd_cli.api (`from rlpd_cli import api as rlpd`); this package itself stays
import-free, because every worker imports it before it configures JAX.
"""

__version__ = "0.1.0"

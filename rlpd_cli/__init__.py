"""rlpd: an experiment runner for RLPD (Ball, Smith, Kostrikov, Levine, ICML 2023)."""

__version__ = "0.1.0"

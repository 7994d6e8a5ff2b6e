"""Offline datasets, the online replay buffer, the symmetric sampler, and the dataset store.

Import-light (numpy only): minari, h5py and gymnasium are imported where they are used.
"""

from rlpd_cli.data.buffer import MixedSampler, ReplayBuffer
from rlpd_cli.data.offline import OfflineData

__all__ = ["MixedSampler", "OfflineData", "ReplayBuffer"]

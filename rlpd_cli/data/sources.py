"""Reading datasets from disk: Minari datasets and D4RL-layout HDF5 files -> RawEpisodes.

Both readers produce per-episode observation rows s_0..s_T (T + 1 rows for T transitions; see offline.py).

Minari: an episode's `observations` already has T + 1 entries. Dict observations are flattened in
`DICT_OBS_ORDER` (observation, achieved_goal, desired_goal), the order the env wrapper uses.

D4RL HDF5 (observations, actions, rewards, terminals, timeouts[, next_observations][, infos/...]):
- an episode ends at a terminal, a timeout, the end of the file, or (when next_observations is present)
  wherever next_observations[t] != observations[t + 1];
- timeouts are NOT terminals: masks come from `terminals` only;
- with next_observations, each episode's last next observation is taken from it;
- without next_observations, an episode that ends by timeout (or at the end of the file) has no next state
  in the file, so its last transition is DROPPED (what D4RL's qlearning_dataset does too); an episode that
  ends at a terminal keeps its last transition, and its next-observation row is a copy of the last
  observation (masked out by mask = 0, so the value never enters a target).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rlpd_cli.data.offline import RawEpisodes
from rlpd_cli.errors import DatasetError

_SUCCESS_KEYS = ("success", "goal_achieved")


def _flatten_episode_obs(obs, order) -> np.ndarray:
    if isinstance(obs, dict):
        keys = [k for k in order if k in obs] + sorted(k for k in obs if k not in order)
        parts = [np.asarray(obs[k], np.float32).reshape(len(obs[k]), -1) for k in keys]
        return np.concatenate(parts, axis=1)
    obs = np.asarray(obs, np.float32)
    return obs.reshape(len(obs), -1)


def minari_data_path(path: Path) -> Path | None:
    """`<dataset dir>/data` for a Minari dataset dir (or the data dir itself); None when it isn't one."""
    for candidate in (path / "data", path):
        if (candidate / "metadata.json").is_file():
            return candidate
    return None


def read_minari(path: Path, label: str) -> RawEpisodes:
    """Every episode of the Minari dataset at `path` (its directory, holding data/)."""
    from rlpd_cli.envs.wrappers import DICT_OBS_ORDER

    data_path = minari_data_path(path)
    if data_path is None:
        raise DatasetError(f"{label}: {path} is not a Minari dataset (no data/metadata.json)",
                           hint="import it again with `rlpd data import PATH`")
    try:
        from minari.dataset.minari_dataset import MinariDataset

        dataset = MinariDataset(data_path)
        total = dataset.total_episodes
    except Exception as exc:  # h5py/json/minari raise many types for a damaged dataset
        raise DatasetError(f"{label}: cannot read {data_path}: {type(exc).__name__}: {exc}",
                           hint="the file is corrupt or truncated; delete it and fetch or generate it again") from None
    if total == 0:
        raise DatasetError(f"{label}: {data_path} holds zero episodes",
                           hint="regenerate it (`rlpd data generate NAME`) or fetch it again")
    obs, actions, rewards, terms, lengths, successes = [], [], [], [], [], []
    has_success = True
    try:
        for ep in dataset.iterate_episodes():
            o = _flatten_episode_obs(ep.observations, DICT_OBS_ORDER)
            a = np.asarray(ep.actions, np.float32).reshape(len(ep.rewards), -1)
            t = len(ep.rewards)
            if t == 0:
                continue
            if o.shape[0] != t + 1:
                raise DatasetError(f"{label}: episode {ep.id} in {data_path} has {o.shape[0]} observations "
                                   f"for {t} steps (expected {t + 1})", hint="the dataset is malformed")
            obs.append(o)
            actions.append(a)
            rewards.append(np.asarray(ep.rewards, np.float32))
            terms.append(np.asarray(ep.terminations, bool))
            lengths.append(t)
            infos = ep.infos or {}
            key = next((k for k in _SUCCESS_KEYS if k in infos), None)
            if key is None or len(infos[key]) < t:
                has_success = False
            else:
                # Minari stores infos for s_0..s_T (T + 1 entries); step t's success is entry t + 1.
                s = np.asarray(infos[key], bool).reshape(-1)
                successes.append(s[1:t + 1] if len(s) == t + 1 else s[:t])
    except DatasetError:
        raise
    except Exception as exc:
        raise DatasetError(f"{label}: cannot read episodes from {data_path}: {type(exc).__name__}: {exc}",
                           hint="the file is corrupt or truncated; delete it and fetch or generate it again") from None
    if not lengths:
        raise DatasetError(f"{label}: {data_path} holds zero non-empty episodes",
                           hint="regenerate it or fetch it again")
    return RawEpisodes(
        observations=np.concatenate(obs), actions=np.concatenate(actions), rewards=np.concatenate(rewards),
        terminals=np.concatenate(terms), episode_lengths=np.asarray(lengths, np.int64),
        success=np.concatenate(successes) if has_success else None,
    )


def read_d4rl_hdf5(path: Path, label: str) -> RawEpisodes:
    """A D4RL-layout HDF5 file -> episodes (rules in the module docstring)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            missing = [k for k in ("observations", "actions", "rewards", "terminals") if k not in f]
            if missing:
                raise DatasetError(f"{label}: {path} has no {', '.join(missing)}",
                                   hint="a D4RL file holds observations, actions, rewards, terminals, timeouts")
            obs = np.asarray(f["observations"][:], np.float32)
            actions = np.asarray(f["actions"][:], np.float32)
            rewards = np.asarray(f["rewards"][:], np.float32).reshape(-1)
            terminals = np.asarray(f["terminals"][:], bool).reshape(-1)
            timeouts = np.asarray(f["timeouts"][:], bool).reshape(-1) if "timeouts" in f else \
                np.zeros_like(terminals)
            next_obs = np.asarray(f["next_observations"][:], np.float32) if "next_observations" in f else None
            success = None
            for key in _SUCCESS_KEYS:
                if f"infos/{key}" in f:
                    success = np.asarray(f[f"infos/{key}"][:], bool).reshape(-1)
                    break
    except DatasetError:
        raise
    except Exception as exc:
        raise DatasetError(f"{label}: cannot read {path}: {type(exc).__name__}: {exc}",
                           hint="the file is corrupt or truncated; download it again") from None
    n = len(rewards)
    if n == 0:
        raise DatasetError(f"{label}: {path} holds zero transitions", hint="download the file again")
    if not (len(obs) == len(actions) == n == len(terminals) == len(timeouts)) or \
            (next_obs is not None and len(next_obs) != n) or (success is not None and len(success) != n):
        raise DatasetError(f"{label}: {path}: arrays have different lengths "
                           f"(observations {len(obs)}, actions {len(actions)}, rewards {n})",
                           hint="the file is corrupt or truncated; download it again")
    obs = obs.reshape(n, -1)
    actions = actions.reshape(n, -1)
    ends = terminals | timeouts
    ends[-1] = True
    if next_obs is not None:
        next_obs = next_obs.reshape(n, -1)
        # A discontinuity is an episode boundary even where the file flags none (old D4RL files).
        ends[:-1] |= np.any(next_obs[:-1] != obs[1:], axis=1)
    end_idx = np.flatnonzero(ends)
    starts = np.concatenate([[0], end_idx[:-1] + 1])
    obs_parts, keep_parts, lengths = [], [], []
    for s, e in zip(starts, end_idx, strict=True):  # e is the episode's last transition (inclusive)
        if next_obs is not None:
            last_next, keep_end = next_obs[e], e + 1
        elif terminals[e]:
            last_next, keep_end = obs[e], e + 1  # masked out: mask = 0
        else:
            last_next, keep_end = obs[e], e  # timeout / end of file: no next state, drop transition e
        if keep_end <= s:
            continue
        obs_parts.append(obs[s:keep_end])
        obs_parts.append(last_next[None] if keep_end == e + 1 else obs[e:e + 1])
        keep_parts.append(np.arange(s, keep_end))
        lengths.append(keep_end - s)
    if not lengths:
        raise DatasetError(f"{label}: {path} holds no complete transition", hint="download the file again")
    keep = np.concatenate(keep_parts)
    return RawEpisodes(
        observations=np.concatenate(obs_parts), actions=actions[keep], rewards=rewards[keep],
        terminals=terminals[keep], episode_lengths=np.asarray(lengths, np.int64),
        success=None if success is None else success[keep],
    )

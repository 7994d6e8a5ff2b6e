"""V-D4RL-style pixel data made here: a state SAC behaviour policy, rolled out while rendering every step.

V-D4RL (Lu et al. 2022; docs/pixels.md) was made from state-based SAC behaviour policies on the
dm_control proprio observations, rolled out stochastically with every step rendered 64×64 from camera 0 at
action repeat 2. We do the same for one cheap task, with the behaviour.py pipeline (our own SAC,
`train_behaviour` / `finalize_behaviour`, NumpyActor, `rollout` with per-episode seeds):

- the behaviour actors are shipped in `rlpd_cli/data/dmc_policies/` (`<task>-{medium,expert}.msgpack` and
  the training record `<task>.json`), so generating a dataset only renders rollouts; $RLPD_BEHAVIOUR_POLICIES
  points the registry at another such dir, as for the locomotion bodies;
- retraining them is one command (RETRAIN below), the same `rlpd data train-behaviour` as for the
  locomotion bodies, on the state env `dmc:<task>` (behaviour.make_env);
- levels: random (uniform actions), medium (the snapshot nearest a third of the expert's return), expert
  (the best snapshot), as in behaviour.py; no medium-replay (the training stream holds proprio states, and
  a frame cannot be rendered back from them);
- the rollouts run in `RecordingDMCEnv` (envs/dmc.py): the state env for the policy, which renders every
  step with DMCEnv(pixels=True)'s pipeline and records V-D4RL's rows (row 0 = reset, row i = the action
  taken at i-1 and the reward on arriving at i);
- the files are the real 64px layout `<datasets root>/rlpd-vd4rl/main/<domain_task>/<level>/64px/*.npz`
  (vd4rl.py reads them, and `rlpd data import` takes the folder like V-D4RL's), one episode per file named
  `<YYYYmmddTHHMMSS>-<uuid4 hex>-<rows>.npz`. Same seed -> the same bytes: episode k resets with seed
  `seed * 1_000_003 + k` and draws its noise from `default_rng([seed, k])` (behaviour.rollout), its name's
  time stamp is a fixed epoch + k seconds and its uuid comes from `default_rng([seed, k, 1])`, and the zip
  entries carry a fixed date (np.savez_compressed would stamp the current time).

Tasks `dmc-<task>-<level>-gen` (registry.py): the pixel env of the same task, preset dmc_pixels, score =
return / 10 as V-D4RL's. Import-light (the registry lists these while validating suites).
"""

from __future__ import annotations

import os
import shutil
import uuid
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from rlpd_cli.errors import DatasetError

SHIPPED_POLICY_DIR = Path(__file__).with_name("dmc_policies")


def pixel_policy_dir() -> Path:
    """The shipped policies; $RLPD_BEHAVIOUR_POLICIES (behaviour.py) replaces them, as it replaces the
    locomotion ones: a `--policies` dir of your own `rlpd data train-behaviour cartpole-swingup ...`."""
    from rlpd_cli.data.behaviour import policy_dir

    return policy_dir(SHIPPED_POLICY_DIR)


LEVELS = ("random", "medium", "expert")
EPISODES = 20  # per level: 10k transitions (V-D4RL: 100k-200k); see `rlpd data generate`'s timing in README


@dataclass(frozen=True)
class PixelBody:
    """A dm_control task with a shipped state behaviour policy, and how it was trained (RETRAIN)."""

    task: str  # dm_control DOMAIN-TASK
    steps: int
    eval_every: int
    start_training: int

    @property
    def env_id(self) -> str:
        return f"dmc:{self.task}"

    @property
    def retrain(self) -> str:
        return (f"rlpd data train-behaviour {self.task} --env {self.env_id} --steps {self.steps} "
                f"--eval-every {self.eval_every} --start-training {self.start_training} "
                f"--policies rlpd_cli/data/dmc_policies")


BODIES: dict[str, PixelBody] = {b.task: b for b in (
    PixelBody("cartpole-swingup", steps=60_000, eval_every=2_000, start_training=2_000),
)}


@dataclass(frozen=True)
class PixelDataset:
    """`level` of the dm_control `env` task from pixels, rolled out from the behaviour policies."""

    env: str  # dm_control DOMAIN-TASK, e.g. cartpole-swingup
    level: str  # random | medium | expert
    episodes: int = EPISODES
    seed: int = 0
    image_size: int = 64  # V-D4RL's; smaller only in tests
    action_repeat: int = 2
    policy_dir: Path = field(default_factory=pixel_policy_dir)

    @property
    def dataset_id(self) -> str:
        from rlpd_cli.data.vd4rl import GENERATED_ROOT

        return f"{GENERATED_ROOT}/{self.env.replace('-', '_')}/{self.level}"

    @property
    def name(self) -> str:
        return f"dmc-{self.env}-{self.level}-gen"

    @property
    def task(self) -> str:
        return self.name

    def target(self) -> Path:
        """The 64px folder in the store."""
        from rlpd_cli.data.store import datasets_root
        from rlpd_cli.data.vd4rl import vd4rl_folders

        return vd4rl_folders(self.dataset_id, datasets_root())[0]

    def is_complete(self, path: Path) -> bool:
        from rlpd_cli.data.vd4rl import episode_files

        return len(episode_files(path)) == self.episodes

    def write(self, dataset_id: str | None = None, progress: Callable[[int, int], None] | None = None) -> str:
        if dataset_id not in (None, self.dataset_id):  # the folder is the id: write_pixels(folder=...) for others
            raise ValueError(f"{self.name} is written as {self.dataset_id}, not {dataset_id}")
        write_pixels(self, progress)
        return self.dataset_id


def pixel_datasets() -> dict[str, PixelDataset]:
    """Every level of every task whose behaviour policies are in place (pixel_policy_dir), by dataset id."""
    from rlpd_cli.data.behaviour import record_path

    out = {}
    for task in BODIES:
        if record_path(pixel_policy_dir(), task).exists():
            for level in LEVELS:
                spec = PixelDataset(task, level)
                out[spec.dataset_id] = spec
    return out


def episode_name(seed: int, k: int, rows: int) -> str:
    """V-D4RL's `<YYYYmmddTHHMMSS>-<uuid4 hex>-<rows>.npz`, a function of (seed, k): names sort by k."""
    stamp = (datetime(2024, 1, 1) + timedelta(seconds=k)).strftime("%Y%m%dT%H%M%S")
    ident = uuid.UUID(bytes=np.random.default_rng([seed, k, 1]).bytes(16), version=4)
    return f"{stamp}-{ident.hex}-{rows}.npz"


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """np.savez_compressed's format (np.load reads it) with a fixed entry date: the same arrays, the same bytes."""
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    os.replace(tmp, path)


def behaviour_actor(spec: PixelDataset):
    """The NumpyActor of `spec.level` (None for random), with a clear error when the files are missing."""
    from rlpd_cli.data.behaviour import NumpyActor, load_params, policy_path, read_record

    if spec.level not in LEVELS:
        raise DatasetError(f"unknown level {spec.level!r} for the pixel data of {spec.env}",
                           hint=f"levels: {', '.join(LEVELS)}")
    record = read_record(spec.policy_dir, spec.env)
    if spec.level == "random":
        return None, record
    path = policy_path(spec.policy_dir, spec.env, spec.level)
    if not path.exists():
        raise DatasetError(f"no {spec.level} policy for {spec.env!r} in {spec.policy_dir} ({path.name})",
                           hint=f"retrain: `{BODIES[spec.env].retrain}`" if spec.env in BODIES else None)
    params, *_ = load_params(path)
    return NumpyActor(params), record


def write_pixels(spec: PixelDataset, progress: Callable[[int, int], None] | None = None,
                 folder: Path | None = None) -> Path:
    """Roll out `spec` in RecordingDMCEnv and write its V-D4RL episodes into `folder` (default: the store's
    64px folder), atomically (a `.part` folder renamed at the end). Returns the folder."""
    from rlpd_cli.data.behaviour import rollout
    from rlpd_cli.envs.dmc import RecordingDMCEnv
    from rlpd_cli.envs.wrappers import quiet

    act, record = behaviour_actor(spec)
    env_id = f"dmc:{spec.env}"
    if record.get("env_id") != env_id:
        raise DatasetError(f"{spec.policy_dir}: the {spec.env!r} policies were trained on {record.get('env_id')!r}, "
                           f"not {env_id!r}")
    folder = Path(folder) if folder is not None else spec.target()
    tmp = folder.with_name(folder.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    base = spec.seed * 1_000_003  # behaviour.rollout's reset seed of episode k is base + k

    def save(reset_seed: int | None, rows: dict[str, np.ndarray]) -> None:
        k = int(reset_seed) - base
        save_npz(tmp / episode_name(spec.seed, k, len(rows["image"])), rows)

    with quiet():
        envs = [RecordingDMCEnv(spec.env, save, image_size=spec.image_size, action_repeat=spec.action_repeat)
                for _ in range(min(2, spec.episodes))]
    try:
        rollout(env_id, act, envs[0].action_space.shape[0], episodes=spec.episodes, seed=spec.seed, envs=envs,
                progress=progress)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        for env in envs:
            env.close()
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)
    return folder


def pixel_summary(ref: str) -> str:
    """'N episodes, M transitions, mean return R (score R/10), X MB' of a local V-D4RL-format folder."""
    from rlpd_cli.data.store import resolve
    from rlpd_cli.data.vd4rl import episode_files

    path = resolve(ref)
    files = episode_files(path) if path is not None else []
    if not files:
        return ""
    returns, steps = [], 0
    for f in files:
        with np.load(f) as ep:
            returns.append(float(ep["reward"][1:].sum()))
            steps += len(ep["reward"]) - 1
    size = sum(f.stat().st_size for f in files) / 2**20
    return (f"{len(files)} episodes, {steps} transitions, mean return {np.mean(returns):.1f} "
            f"(score {np.mean(returns) / 10:.1f}), {size:.1f} MB in {path}")

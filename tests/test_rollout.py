"""The one rollout engine (rlpd_cli/envs/rollout.py) on a toy env: episode k is a function of (seed, k) alone."""

from __future__ import annotations

import numpy as np
import pytest

from rlpd_cli.envs.rollout import rollout, stacked_obs


class Toy:
    """obs = [reset seed, t]; the episode ends after 2 + reset_seed % 4 steps, terminated when that is odd."""

    def reset(self, *, seed: int, options: dict | None = None):
        self.seed, self.t, self.options = seed, 0, options
        return np.array([seed, 0.0]), {"success": False}

    def step(self, action):
        self.t += 1
        length = 2 + self.seed % 4
        done = self.t >= length
        info = {"success": done, "dense_reward": 0.5}
        return np.array([self.seed, self.t]), float(action[0]), done and length % 2 == 1, done and length % 2 == 0, info


def noisy(live):
    return np.stack([ep.rng.standard_normal(1) + ep.obs[1] for ep in live]).astype(np.float32)


def test_episodes_reset_with_their_own_seed_and_noise_whatever_the_width():
    one = rollout([Toy()], noisy, seed=3, episodes=5)
    many = rollout([Toy() for _ in range(4)], noisy, seed=3, episodes=5)
    assert [ep.seed for ep in one] == [3 * 1_000_003 + k for k in range(5)] == [ep.seed for ep in many]
    for a, b in zip(one, many, strict=True):
        assert a.k == b.k and a.rewards == b.rewards and a.terminations == b.terminations
        assert len(a.observations) == len(a.actions) + 1 == len(a.successes)
        assert a.ret == pytest.approx(sum(a.rewards)) and a.success and a.dense == 0.5 * a.length


def test_a_transitions_budget_cuts_the_last_episode_and_marks_it_truncated():
    done = rollout([Toy() for _ in range(3)], noisy, seed=0, transitions=8)
    assert sum(ep.length for ep in done) == 8 and [ep.k for ep in done] == list(range(len(done)))
    last = done[-1]
    assert last.truncations[-1] and not any(last.terminations)
    assert len(last.observations) == last.length + 1 == len(last.successes)
    whole = rollout([Toy()], noisy, seed=0, episodes=len(done))
    assert whole[-1].length > last.length and whole[-1].rewards[: last.length] == last.rewards


def test_reset_options_come_from_the_episodes_generator_and_evaluation_records_nothing():
    envs = [Toy(), Toy()]
    seen = []

    def options(rng):
        seen.append(int(rng.integers(100)))
        return {"cell": seen[-1]}

    done = rollout(envs, lambda live: stacked_obs(live)[:, :1], seed=1, episodes=3, record=False,
                   reset_options=options)
    assert seen == [int(np.random.default_rng([1, k]).integers(100)) for k in range(3)]
    assert not hasattr(done[0], "rewards") and done[0].length == 2 + done[0].seed % 4
    with pytest.raises(ValueError, match="exactly one"):
        rollout(envs, noisy, seed=0)
    with pytest.raises(ValueError, match="2 actions for 1"):
        rollout(envs[:1], lambda live: np.zeros((2, 1)), seed=0, episodes=1)

"""Policies that act in gymnasium environments: ``reset(seed=None)`` and ``act(obs) -> action``.

* :class:`RandomPolicy`: uniform over the action space.
* :class:`QLearningPolicy`: tabular Q-learning trained through the env API only (Discrete observations).
* :class:`LMDPPolicy`: the LMDP controller; ``LMDPPolicy.for_env(env_id, **options)`` builds it for a
  registered id (grid: controlled transitions mapped to action probabilities; MuJoCo: an executor).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hlmdp.utils import as_generator

__all__ = ["QLearningPolicy", "RandomPolicy"]


class RandomPolicy:
    """Uniformly random actions from ``action_space`` (seeded through :meth:`reset`)."""

    def __init__(self, action_space: Any) -> None:
        self.action_space = action_space
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.action_space.seed(seed)

    def act(self, obs: Any) -> Any:
        return self.action_space.sample()


class QLearningPolicy:
    """Tabular Q-learning through the gymnasium API (``Discrete`` observations and actions).

    Trained with epsilon-greedy exploration, the A.5 learning-rate schedule per episode
    (``alpha_e = alpha0 / (1 + decay * e)``) and undiscounted returns (``gamma = 1``: the domains are
    first-exit shortest-path problems). Acting is greedy with random tie-breaking.
    """

    def __init__(self, Q: np.ndarray, *, seed: int | np.random.Generator | None = None) -> None:
        self.Q = np.array(Q, dtype=np.float64)
        self.rng = as_generator(seed)
        self.curve: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)

    def act(self, obs: Any) -> int:
        q = self.Q[int(obs)]
        best = np.flatnonzero(q == q.max())
        return int(best[self.rng.integers(best.size)])

    @classmethod
    def train(
        cls,
        env: Any,
        *,
        episodes: int = 1000,
        seed: int | None = 0,
        epsilon: float = 0.1,
        alpha0: float = 1.0,
        decay: float = 0.05,
        gamma: float = 1.0,
        options: dict | None = None,
        q0: float = 0.0,
    ) -> QLearningPolicy:
        """Learn Q from ``episodes`` episodes in ``env``; ``curve`` holds the steps of each training episode."""
        import gymnasium as gym

        if not isinstance(env.observation_space, gym.spaces.Discrete) or not isinstance(
            env.action_space, gym.spaces.Discrete
        ):
            raise TypeError("tabular Q-learning needs Discrete observation and action spaces")
        if not 0 <= epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        rng = as_generator(seed)
        nS, nA = int(env.observation_space.n), int(env.action_space.n)
        Q = np.full((nS, nA), float(q0))
        curve = np.zeros(episodes, dtype=np.int64)
        for e in range(episodes):
            alpha = alpha0 / (1.0 + decay * e)
            obs, _ = env.reset(seed=int(rng.integers(2**31)), options=options)
            steps = 0
            while True:
                s = int(obs)
                if rng.random() < epsilon:
                    a = int(rng.integers(nA))
                else:
                    best = np.flatnonzero(Q[s] == Q[s].max())
                    a = int(best[rng.integers(best.size)])
                obs, r, terminated, truncated, _ = env.step(a)
                steps += 1
                target = r + (0.0 if terminated else gamma * Q[int(obs)].max())
                Q[s, a] += alpha * (target - Q[s, a])
                if terminated or truncated:
                    break
            curve[e] = steps
        pol = cls(Q, seed=rng)
        pol.curve = curve
        return pol

"""The policy interface shared by every policy: ``reset(seed=None)`` and ``act(obs) -> action``.

:class:`Policy` is the abstract base: :meth:`Policy.reset` re-seeds the policy's own random stream,
:meth:`Policy.act` chooses the action for one observation, :meth:`Policy.new_episode` (called after every
``env.reset``) and :meth:`Policy.close` default to doing nothing. :class:`BatchPolicy` adds
:meth:`BatchPolicy.act_batch`, one action per row of a batch of observations (for vector envs).
:func:`as_policy` is where anything else that can act is turned into a :class:`Policy`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import gymnasium as gym
import numpy as np

__all__ = ["Action", "BatchPolicy", "Observation", "Policy", "RandomPolicy", "as_policy"]

Observation = np.ndarray | int  # a Box observation, or a Discrete state index
Action = np.ndarray | int


class Policy(ABC):
    """A policy acting in a gymnasium env: ``reset(seed=None)``, then ``act(obs) -> action`` per step."""

    @abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Re-seed the policy's own random stream (None: keep it) and start afresh."""

    @abstractmethod
    def act(self, obs: Observation) -> Action:
        """The action for observation ``obs``."""

    def new_episode(self) -> None:  # noqa: B027 - optional, with a default that does nothing
        """Called after every ``env.reset``: forget per-episode state (default: nothing to forget)."""

    def close(self) -> None:  # noqa: B027 - optional, with a default that does nothing
        """Free what the policy holds (default: nothing)."""


class BatchPolicy(Policy):
    """A :class:`Policy` that also acts on a batch of observations in one vectorised call."""

    @abstractmethod
    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """One action per row of ``obs`` (for vector envs)."""


class RandomPolicy(BatchPolicy):
    """Uniformly random actions from ``action_space`` (seeded through :meth:`reset`)."""

    def __init__(self, action_space: gym.Space) -> None:
        self.action_space = action_space
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.action_space.seed(seed)

    def act(self, obs: Observation) -> Action:
        return self.action_space.sample()

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.array([self.action_space.sample() for _ in range(len(obs))])


def as_policy(policy: Policy, what: str = "policy") -> Policy:
    """``policy`` as a :class:`Policy`; ``TypeError`` naming ``what`` otherwise."""
    if isinstance(policy, Policy):
        return policy
    raise TypeError(
        f"{what} must be a hlmdp.policies.Policy (reset(seed), act(obs)), got {type(policy).__name__}"
    )

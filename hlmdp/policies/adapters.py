"""What users already hold, as a :class:`~hlmdp.policies.base.Policy`: models, functions and factories.

:func:`as_policy` is where anything that can act becomes a policy, told apart by type and signature, never
by trying a call:

* a :class:`~hlmdp.policies.base.Policy`: itself;
* a model with ``predict(obs, deterministic=...)`` (stable-baselines3's ``PPO``, ``DQN``, ...; any
  :class:`PredictModel`), or such a ``predict`` method itself: :class:`PredictPolicy`;
* a function of one required positional argument, ``obs -> action``: :class:`FunctionPolicy`.

:class:`PolicyFactory` marks a function ``(env, seed) -> policy`` that builds (e.g. trains) a policy per
seed; :func:`hlmdp.evaluate.evaluate` also takes a bare function of exactly two required positional
arguments as one. Anything else is a ``TypeError`` saying which wrapper to use.

The adapters hand the env an action of the type its action space holds (:func:`to_action`): a Python
``int`` for ``Discrete`` spaces (stable-baselines3 returns 0-d ``int64`` arrays), an array of the space's
dtype and shape otherwise.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from hlmdp.policies.base import Action, Observation, Policy

__all__ = ["FunctionPolicy", "PolicyFactory", "PredictModel", "PredictPolicy", "as_policy", "to_action"]

_KINDS = (
    "a hlmdp.policies.Policy (reset(seed), act(obs)), a model with predict(obs, deterministic=...) "
    "(stable-baselines3), or a function obs -> action"
)


@runtime_checkable
class PredictModel(Protocol):
    """A model acting through stable-baselines3's ``predict`` (``BaseAlgorithm.predict``)."""

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]: ...


def to_action(action: object, space: gym.Space | None) -> Action:
    """``action`` as an element of ``space``: ``int`` for ``Discrete``, else an array of its dtype and shape.

    Raises:
        ValueError: an action that is not one element of ``space`` (a batch, a fractional index).
    """
    if space is None:
        return action  # type: ignore[return-value] - nothing to convert to
    a = np.asarray(action)
    if isinstance(space, gym.spaces.Discrete):
        if a.size != 1 or not np.isfinite(a).all() or a.ravel()[0] != np.round(a.ravel()[0]):
            raise ValueError(f"a Discrete action must be one integer, got {action!r}")
        return int(a.ravel()[0])
    shape = space.shape
    if shape is not None and a.size != int(np.prod(shape, dtype=np.int64)):
        raise ValueError(f"the action must have {shape} entries for {space}, got shape {a.shape}")
    return a.astype(space.dtype).reshape(shape) if shape is not None else a


class PredictPolicy(Policy):
    """A stable-baselines3-style model as a :class:`Policy`: ``act(obs)`` is ``model.predict(obs)[0]``.

    Args:
        model: anything with ``predict(obs, deterministic=...) -> (action, state)``, or that ``predict``
            method itself.
        action_space: the env's action space, to which actions are converted (:func:`to_action`); None:
            passed on as returned.
        deterministic: ask for the model's deterministic action (stable-baselines3: the mode of its
            action distribution), so the policy holds no random stream of its own.
    """

    def __init__(
        self,
        model: PredictModel | Callable[..., tuple[np.ndarray, object]],
        action_space: gym.Space | None = None,
        *,
        deterministic: bool = True,
    ) -> None:
        predict = model.predict if isinstance(model, PredictModel) else model
        if not callable(predict):
            raise TypeError(f"model must have predict(obs, deterministic=...), got {type(model).__name__}")
        self.model, self._predict = model, predict
        self.action_space, self.deterministic = action_space, bool(deterministic)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to seed: with ``deterministic=True`` the model's action is a function of ``obs``."""

    def act(self, obs: Observation) -> Action:
        out = self._predict(obs, deterministic=self.deterministic)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise TypeError(
                f"predict must return (action, state) as stable-baselines3 does, got {type(out).__name__}"
            )
        return to_action(out[0], self.action_space)


class FunctionPolicy(Policy):
    """A function ``obs -> action`` as a :class:`Policy` (it holds no random stream, so ``reset`` is a no-op).

    Args:
        fn: the function.
        action_space: the env's action space, to which actions are converted (:func:`to_action`).
    """

    def __init__(self, fn: Callable[[Observation], object], action_space: gym.Space | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"fn must be a function obs -> action, got {type(fn).__name__}")
        self.fn, self.action_space = fn, action_space

    def reset(self, seed: int | None = None) -> None:
        """Nothing to seed."""

    def act(self, obs: Observation) -> Action:
        return to_action(self.fn(obs), self.action_space)


class PolicyFactory:
    """A function ``(env, seed) -> policy`` building a policy per seed, marked as such (no signature read).

    :func:`hlmdp.evaluate.evaluate` calls it once per seed after resetting the env to the evaluation task;
    its result goes through :func:`as_policy` (so it may return a stable-baselines3 model it trained).
    """

    def __init__(self, fn: Callable[[gym.Env, int], object]) -> None:
        if not callable(fn):
            raise TypeError(f"fn must be a function (env, seed) -> policy, got {type(fn).__name__}")
        self.fn = fn

    def __call__(self, env: gym.Env, seed: int) -> object:
        return self.fn(env, seed)


def required_positional(fn: Callable[..., object]) -> int | None:
    """How many positional arguments ``fn`` requires; None when unreadable (``*args``, no signature)."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):  # builtins and C functions without a signature
        return None
    P = inspect.Parameter
    if any(p.kind is P.VAR_POSITIONAL for p in params):
        return None
    return sum(
        p.kind in (P.POSITIONAL_ONLY, P.POSITIONAL_OR_KEYWORD) and p.default is P.empty for p in params
    )


def _takes_deterministic(fn: Callable[..., object]) -> bool:
    try:
        return "deterministic" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def as_policy(policy: object, what: str = "policy", action_space: gym.Space | None = None) -> Policy:
    """``policy`` as a :class:`Policy` (see the module docstring); ``TypeError`` naming ``what`` otherwise.

    Args:
        policy: a Policy, a :class:`PredictModel` (or its ``predict``), or a function ``obs -> action``.
        what: how the error names ``policy``.
        action_space: the env's action space, for the adapters' action conversion.
    """
    if isinstance(policy, Policy):
        return policy
    if isinstance(policy, type):
        raise TypeError(f"{what} must be {_KINDS}; got the class {policy.__name__}: pass an instance")
    if isinstance(policy, PredictModel):
        return PredictPolicy(policy, action_space)
    if isinstance(policy, PolicyFactory):
        raise TypeError(f"{what} must be {_KINDS}, got a PolicyFactory (evaluate() takes those)")
    if callable(policy):
        n = required_positional(policy)
        if n == 1 and _takes_deterministic(policy):  # a bound predict(obs, ..., deterministic=...)
            return PredictPolicy(policy, action_space)
        if n == 1:
            return FunctionPolicy(policy, action_space)
        raise TypeError(
            f"{what} must be {_KINDS}; got a function of {'unreadable' if n is None else n} required "
            "positional arguments: wrap it as hlmdp.policies.FunctionPolicy(fn) (obs -> action) or "
            "hlmdp.policies.PolicyFactory(fn) ((env, seed) -> policy)"
        )
    raise TypeError(f"{what} must be {_KINDS}, got {type(policy).__name__}")

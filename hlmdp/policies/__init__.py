"""Policies that act in gymnasium environments: ``reset(seed=None)`` and ``act(obs) -> action``.

Every policy is a :class:`Policy` (:mod:`hlmdp.policies.base`):

* :class:`RandomPolicy`: uniform over the action space (any env).
* :class:`QLearningPolicy`: tabular Q-learning trained through the env API only (Discrete observations;
  :mod:`hlmdp.policies.tabular`).
* :class:`LMDPPolicy`: the LMDP controller of a grid env: controlled transitions mapped to action
  probabilities (:mod:`hlmdp.policies.tabular`).
* :class:`MuJoCoLMDPPolicy`: the LMDP controller of a MuJoCo scene (hlmdp's MuJoCo envs and dm_control's
  reacher and point_mass), an executor of the cell graph acting from the observation
  (:mod:`hlmdp.policies.mujoco`).

:func:`lmdp_policy` builds the LMDP controller of any registered env from the env's task description.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hlmdp.envs.descriptions import GridTask, MuJoCoTask
from hlmdp.policies.base import Action, BatchPolicy, Observation, Policy, RandomPolicy, as_policy
from hlmdp.policies.mujoco import MuJoCoLMDPPolicy
from hlmdp.policies.tabular import LMDPPolicy, QLearningPolicy

__all__ = [
    "Action",
    "BatchPolicy",
    "LMDPPolicy",
    "MuJoCoLMDPPolicy",
    "Observation",
    "Policy",
    "QLearningPolicy",
    "RandomPolicy",
    "as_policy",
    "lmdp_policy",
]

_GRID_SETTINGS = frozenset({"model", "temperature"})


def lmdp_policy(
    env: str | gym.Env,
    *,
    options: dict | None = None,
    seed: int | np.random.Generator | None = None,
    **settings: object,
) -> LMDPPolicy | MuJoCoLMDPPolicy:
    """The LMDP controller of a registered env (an id or an env instance), chosen by its task description.

    A grid env (:class:`~hlmdp.envs.descriptions.GridTask`) gets an :class:`LMDPPolicy`
    (:meth:`LMDPPolicy.for_env`; settings ``model``, ``temperature``); a MuJoCo env or a dm_control task
    (:class:`~hlmdp.envs.descriptions.MuJoCoTask`) a :class:`MuJoCoLMDPPolicy`
    (:meth:`MuJoCoLMDPPolicy.for_env`; settings ``executor``, ``radius``, ``graph_overrides``, ``local``).

    Args:
        env: an id such as ``"hlmdp/FourRooms-v0"`` or ``"hlmdp/DMC-reacher-easy-v0"``, or an env.
        options: the task, as for ``env.reset(options=...)``.
        seed: the policy's own random stream.
        **settings: the settings of the chosen policy's ``for_env``.
    """
    owned = isinstance(env, str)
    e = gym.make(env) if owned else env
    try:
        try:
            describe_task = e.unwrapped.task_description
        except AttributeError:
            raise ValueError(f"lmdp_policy needs an hlmdp env, not {type(e.unwrapped).__name__}") from None
        task = describe_task()
        if isinstance(task, GridTask):
            other = sorted(set(settings) - _GRID_SETTINGS)
            if other:
                raise ValueError(f"options {other} apply to the MuJoCo envs only")
            return LMDPPolicy.for_env(e, options=options, seed=seed, **settings)
        if not isinstance(task, MuJoCoTask):
            raise ValueError(f"lmdp_policy does not know the task of {type(e.unwrapped).__name__}")
        model, temperature = settings.pop("model", "thesis"), settings.pop("temperature", None)
        if model != "thesis" or temperature is not None:
            raise ValueError("the MuJoCo LMDP policy takes no model / temperature (the graph is the model)")
        return MuJoCoLMDPPolicy.for_env(e, options=options, seed=seed, **settings)
    finally:
        if owned:
            e.close()

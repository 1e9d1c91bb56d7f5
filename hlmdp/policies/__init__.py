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
* :class:`PhaseLMDPPolicy`: the average-cost LMDP of a dm_control task's own reward on a phase-space graph
  (the swing-ups; reacher and point_mass without a local controller), :mod:`hlmdp.policies.phase`.

What users already hold becomes a policy through :func:`as_policy` (:mod:`hlmdp.policies.adapters`): a
stable-baselines3-style model (:class:`PredictPolicy`), a function ``obs -> action``
(:class:`FunctionPolicy`); :class:`PolicyFactory` marks a function ``(env, seed) -> policy``.

:func:`lmdp_policy` builds the LMDP controller of any registered env from the env's task description.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hlmdp.envs.descriptions import GridTask, MuJoCoTask, PhaseTask
from hlmdp.envs.dm_control_env import DMEnvironment
from hlmdp.policies.adapters import (
    FunctionPolicy,
    PolicyFactory,
    PredictModel,
    PredictPolicy,
    as_policy,
    to_action,
)
from hlmdp.policies.base import Action, BatchPolicy, Observation, Policy, RandomPolicy
from hlmdp.policies.mujoco import MuJoCoLMDPPolicy, task_env
from hlmdp.policies.phase import PhaseLMDPPolicy
from hlmdp.policies.tabular import LMDPPolicy, QLearningPolicy

__all__ = [
    "Action",
    "BatchPolicy",
    "FunctionPolicy",
    "LMDPPolicy",
    "MuJoCoLMDPPolicy",
    "Observation",
    "PhaseLMDPPolicy",
    "Policy",
    "PolicyFactory",
    "PredictModel",
    "PredictPolicy",
    "QLearningPolicy",
    "RandomPolicy",
    "as_policy",
    "lmdp_policy",
    "to_action",
]

_GRID_SETTINGS = frozenset({"model", "temperature"})


def lmdp_policy(
    env: str | gym.Env | DMEnvironment,
    *,
    options: dict | None = None,
    seed: int | np.random.Generator | None = None,
    **settings: object,
) -> LMDPPolicy | MuJoCoLMDPPolicy | PhaseLMDPPolicy:
    """The LMDP controller of a registered env (an id or an env instance), chosen by its task description.

    A grid env (:class:`~hlmdp.envs.descriptions.GridTask`) gets an :class:`LMDPPolicy`
    (:meth:`LMDPPolicy.for_env`; settings ``model``, ``temperature``); a MuJoCo env or a dm_control task
    (:class:`~hlmdp.envs.descriptions.MuJoCoTask`) a :class:`MuJoCoLMDPPolicy`
    (:meth:`MuJoCoLMDPPolicy.for_env`; settings ``executor``, ``radius``, ``graph_overrides``, ``local``);
    a phase-space task (:class:`~hlmdp.envs.descriptions.PhaseTask`: the swing-ups) a
    :class:`PhaseLMDPPolicy` (:meth:`PhaseLMDPPolicy.for_env`; settings ``lam``, ``horizon``,
    ``graph_overrides``, ``control_term``, ``n_candidates``).

    Args:
        env: an id such as ``"hlmdp/FourRooms-v0"`` or ``"hlmdp/DMC-reacher-easy-v0"``, an env, or a
            dm_control environment (``dm_control.suite.load(...)``, or a shimmy wrapper of one).
        options: the task, as for ``env.reset(options=...)``.
        seed: the policy's own random stream.
        **settings: the settings of the chosen policy's ``for_env``.
    """
    e, owned = task_env(env)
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
        if isinstance(task, PhaseTask):
            if options:
                raise ValueError("dm_control tasks take no options: the suite draws the target")
            return PhaseLMDPPolicy.for_env(env, seed=seed, **settings)
        if not isinstance(task, MuJoCoTask):
            raise ValueError(f"lmdp_policy does not know the task of {type(e.unwrapped).__name__}")
        model, temperature = settings.pop("model", "thesis"), settings.pop("temperature", None)
        if model != "thesis" or temperature is not None:
            raise ValueError("the MuJoCo LMDP policy takes no model / temperature (the graph is the model)")
        return MuJoCoLMDPPolicy.for_env(e, options=options, seed=seed, **settings)
    finally:
        if owned:
            e.close()

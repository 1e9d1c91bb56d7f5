"""What a controller needs to know of an env's task, owned by the env: its task description.

Every hlmdp env describes its current task with :meth:`task_description` (``env.unwrapped``), so a policy
builds itself from the description alone and never reads another package's internals:

* :class:`GridTask` (:class:`hlmdp.envs.grid.GridEnv`): the domain's LMDP and action MDP, the goal states
  and the start states.
* :class:`MuJoCoTask` (:class:`hlmdp.envs.mujoco_env.MuJoCoEnv`, :class:`hlmdp.envs.dm_control_env.DMControlEnv`):
  the scene whose cell graph describes the physics, whether env steps are its macro-steps, the goal (a
  fixed region, or a target of the given radius read from each observation), the local controller of the
  arm and the executor and local hand-off the env's protocol calls for by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hlmdp.lmdp import LMDP
from hlmdp.mdp import ActionMDP
from hlmdp.mujoco.scenes import Region

__all__ = ["GridTask", "MuJoCoTask"]


@dataclass(frozen=True)
class GridTask:
    """The task of a grid env: reach ``goal_states`` of the domain.

    Attributes:
        lmdp: the domain's shadow-boundary LMDP (appendix A.1); its interior states are the env's states.
        mdp: the domain's action MDP (the env's actions).
        goal_states: ``(k,)`` goal state indices.
        start_states: ``(m,)`` the states episodes start from.
    """

    lmdp: LMDP
    mdp: ActionMDP
    goal_states: np.ndarray
    start_states: np.ndarray


@dataclass(frozen=True)
class MuJoCoTask:
    """The task of a MuJoCo env, as an LMDP controller of its scene's cell graph needs it.

    Attributes:
        scene: the registered scene (:data:`hlmdp.mujoco.scenes.SCENES`) whose graph describes the physics.
        macro: one env step is one macro-step of the scene's discretisation (else one physics step).
        region: the fixed goal region; None when the target is read from each observation (its last two
            entries, the target's (x, y)).
        radius: the target radius of a target read from the observation (None with a fixed region).
        controller: the arm kind of the local controller (a key of :data:`hlmdp.mujoco.control.PD_GAINS`).
        executor: the executor the env's protocol calls for by default.
        local: the local controller takes over near the target by default.
    """

    scene: str
    macro: bool
    region: Region | None = None
    radius: float | None = None
    controller: str = "point_mass"
    executor: str = "greedy"
    local: bool = False

    def __post_init__(self) -> None:
        if (self.region is None) == (self.radius is None):
            raise ValueError(
                "a MuJoCo task has either a fixed region or a target radius, not both or neither"
            )

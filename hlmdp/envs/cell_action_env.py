"""A tabular view of hlmdp's macro-step MuJoCo envs: observations are cells of the scene's graph.

:class:`CellActionEnv` wraps a :class:`~hlmdp.envs.mujoco_env.MuJoCoEnv` for tabular learners such as
:class:`hlmdp.policies.QLearningPolicy`: the observation is the graph cell of the true ``qpos``, an action one
of a fixed set of controls held for the env's step.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hlmdp.envs.mujoco_env import MuJoCoEnv, ReacherEnv
from hlmdp.envs.registry import MUJOCO_ENV_IDS
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.graph import CellGraph

__all__ = ["CellActionEnv"]


class CellActionEnv(gym.Wrapper):
    """A tabular view of a (macro-step) MuJoCo env: observations = cells of a graph, actions = fixed controls.

    For tabular learners such as :class:`hlmdp.policies.QLearningPolicy`. The observation is the interior
    cell (:meth:`CellGraph.locate`) of the true ``qpos``; action ``i`` applies ``controls[i]``. The default
    controls are the ``3**nu`` corners and mid-points ``{lo, 0, hi}**nu`` of the actuator box (9 for the point
    mass: the 8 compass directions at full force and zero). Use it on a ``macro=True`` env, whose steps are
    the graph's macro-steps (on a physics-step env a cell rarely changes in one step). Rewards, termination
    and ``info`` are the wrapped env's.

    Args:
        env: a :class:`MuJoCoEnv` (or a wrapper of one).
        graph: the scene's :class:`~hlmdp.mujoco.graph.CellGraph`.
        controls: ``(A, nu)`` controls; default as above.

    :meth:`for_env` builds it from an id with the checks that make tabular Q meaningful (what
    ``hlmdp evaluate ID --policy qlearning`` uses on the MuJoCo ids).
    """

    @classmethod
    def for_env(
        cls,
        env: str | gym.Env,
        *,
        options: dict | None = None,
        graph: CellGraph | None = None,
        controls: np.ndarray | None = None,
    ) -> CellActionEnv:
        """The tabular view of a macro-step MuJoCo env with a fixed task (an id or an env instance).

        Refused (``ValueError``, saying what to use instead) where a table over cells cannot represent a
        policy for the task:

        * physics-step ids (``hlmdp/<Name>-v0``): one physics step rarely leaves a cell and the velocity,
          which the cell does not show, decides the next one; use ``hlmdp/<Name>Macro-v0``, whose steps are
          the graph's (near-rest) macro-steps;
        * reachers with random targets (their default): the target changes every episode and the cell
          observation does not show it; give a fixed target (``options={"goal": "target"}`` or
          ``{"target": (x, y)}``);
        * envs that are not :class:`MuJoCoEnv` (e.g. dm_control's suite tasks: no cell graph here).

        Args:
            env: an id (``"hlmdp/PointMassFourRoomsMacro-v0"``) or env; an id is made here (the caller then
                owns the returned wrapper and closes it).
            options: the task, applied with ``reset(seed=0, options=options)`` (it stays in force).
            graph: the scene's cell graph; default :func:`hlmdp.mujoco.discretise.discretise` of the scene
                (cached on disk).
            controls: the action set (see the class).
        """
        e = gym.make(env) if isinstance(env, str) else env
        base = e.unwrapped
        if not isinstance(base, MuJoCoEnv):
            raise ValueError(
                f"tabular Q over graph cells needs an hlmdp MuJoCo env (hlmdp/<Scene>Macro-v0), not "
                f"{type(base).__name__}: there is no cell graph for it"
            )
        if not base.macro:
            macro_id = next(
                (i for i, kw in MUJOCO_ENV_IDS.items() if kw == {"scene": base.scene_name, "macro": True}),
                None,
            )
            raise ValueError(
                f"tabular Q over graph cells needs the macro-step env ({macro_id}): on physics steps a cell "
                "rarely changes and the unobserved velocity decides the next cell"
            )
        if options:
            base.reset(seed=0, options=options)
        if isinstance(base, ReacherEnv) and base.random_target:
            raise ValueError(
                f"tabular Q over graph cells cannot serve {base.scene_name}'s random targets (a new target each "
                "episode, which the cell observation does not show); give a fixed target, e.g. "
                "options {'goal': 'target'} or {'target': (x, y)}"
            )
        if graph is None:
            graph = discretise(base.scene_name)
        return cls(e, graph, controls)

    def __init__(self, env: gym.Env, graph: CellGraph, controls: np.ndarray | None = None) -> None:
        super().__init__(env)
        box = env.action_space
        if controls is None:
            levels = np.stack([box.low, np.zeros_like(box.low), box.high], axis=1)  # (nu, 3)
            grids = np.meshgrid(*levels, indexing="ij")
            controls = np.stack([g.ravel() for g in grids], axis=1)
        controls = np.array(controls, dtype=np.float32, ndmin=2)
        if controls.shape[1] != box.shape[0] or not all(box.contains(c) for c in controls):
            raise ValueError(f"controls must be (A, {box.shape[0]}) inside the action box {box}")
        nq = env.unwrapped.nq
        if graph.grid.d != nq:
            raise ValueError(f"the graph has {graph.grid.d} dimensions, the env {nq} joints")
        self.graph, self.controls, self._nq = graph, controls, nq
        self.observation_space = spaces.Discrete(graph.n)
        self.action_space = spaces.Discrete(len(controls))

    def _cell(self, obs: np.ndarray) -> int:
        return int(self.graph.locate(obs[None, : self._nq])[0])

    def reset(self, **kwargs: object) -> tuple[int, dict]:
        obs, info = self.env.reset(**kwargs)
        return self._cell(obs), info

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        obs, r, term, trunc, info = self.env.step(self.controls[int(action)])
        return self._cell(obs), r, term, trunc, info

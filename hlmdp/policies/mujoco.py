"""The LMDP controller of a MuJoCo scene, acting in a gymnasium env from the observation alone.

:class:`MuJoCoLMDPPolicy` plans on the scene's cell graph (:func:`hlmdp.mujoco.discretise.discretise`) with
the executors of :mod:`hlmdp.mujoco.executors`, near the target hands over to the local controller
(:class:`hlmdp.mujoco.control.JacobianPD`), and is built from the env's task description
(:class:`hlmdp.envs.descriptions.MuJoCoTask`) by :meth:`MuJoCoLMDPPolicy.for_env`.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

from hlmdp.desirability import Desirability
from hlmdp.envs.descriptions import MuJoCoTask
from hlmdp.mujoco.control import PD_GAINS, JacobianPD
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.executors import PLANNING_EXECUTORS, ExecutorOptions, choose_controls, get_executor
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import Region, TargetRegion
from hlmdp.mujoco.simulator import Simulator
from hlmdp.policies.base import Observation, Policy
from hlmdp.utils import as_generator

__all__ = ["MuJoCoLMDPPolicy", "describe"]


class MuJoCoLMDPPolicy(Policy):
    """The LMDP controller of a MuJoCo scene, acting from the observation alone (one env step at a time).

    It holds the scene's cell graph (:func:`hlmdp.mujoco.discretise.discretise`, cached on disk), the task's
    desirability and the graph's compiled model, which it simulates for look-ahead (the env's physics is
    never read). It keeps its own macro-step schedule: at a macro-step boundary it chooses a control from
    the observation, holds it for ``hold`` physics steps, then applies zero control for ``brake`` steps, and
    chooses again (on a macro-step env, ``macro=True``, every step is a boundary and the env does the holding
    and braking). The choice follows the executors of
    :mod:`hlmdp.mujoco.executors`, from the observed ``qpos`` / ``qvel`` instead of the simulator's state:

    * ``"greedy"`` (default): simulate ``n_candidates`` uniformly random controls one macro-step ahead from
      the observed state (the graph's model; deterministic physics) and take the one landing in the
      cell of highest ``z`` among the well-sampled successors of the current cell (``counts >= min_count``;
      all samples if none is).
    * ``"resample"``: as greedy, but draw the sample with probability proportional to ``z`` of its landing cell.
    * ``"target"``: draw the next cell from ``u(.|s)`` and apply the stored graph control landing nearest
      that cell's centre.
    * ``"replay"``: replay a stored graph control drawn ``∝ z`` of its landing among the ``neighbours``
      recorded samples nearest the observed position (no look-ahead).
    * ``"receding"``: the state-adaptive schedule. Every ``hold`` env steps, without braking, simulate the
      full macro-step (hold, then brake) from the observed, moving state for the ``{lo, mid, hi}**nu``
      controls and ``n_candidates`` random ones, and apply the one landing highest in the interpolated
      ``log z`` (:meth:`hlmdp.mujoco.graph.CellGraph.interpolated_log_z`) for the next ``hold`` steps.

    With a ``local`` controller (:class:`hlmdp.mujoco.control.JacobianPD`), whenever the effector is within
    ``local.near`` of the target the policy hands over to it (a Jacobian-transpose PD law that converges onto
    the target and keeps it there; its control vanishes at the target) and resumes the executor's schedule
    with a fresh decision once the effector leaves.

    Each task's :class:`~hlmdp.desirability.Desirability` is solved once (:meth:`CellGraph.solve
    <hlmdp.mujoco.graph.CellGraph.solve>`: ``z`` exactly, or ``log z`` from the log-space solve where ``z``
    underflows on large graphs far from the goal, so the plan never degrades to the passive dynamics) and
    cached with its controlled dynamics.

    The decision itself is :func:`hlmdp.mujoco.executors.choose_controls` on the state rebuilt from the
    observation (``qpos``, ``qvel``; time and everything else at reset), so a policy and
    :func:`hlmdp.mujoco.execute.execute` make the same choice from the same state and random stream.

    Tasks: a fixed goal region (point mass), or, for reachers (``reacher=True``), the target read from the
    last two observation entries: the goal cells are the joint-space cells whose fingertip can lie within
    ``radius`` of it (:class:`hlmdp.mujoco.scenes.TargetRegion`), solved zero-shot on the graph (one
    back-substitution with the LMDP's cached factorisation per new target; ``z`` is linear in the goal
    indicator, so this is the composition of the per-cell task basis).

    Args:
        graph: the scene's :class:`~hlmdp.mujoco.graph.CellGraph`.
        region: the fixed goal region (point mass); None for reachers.
        reacher: read the target from the observation.
        radius: target radius (reachers).
        macro: the env's steps are macro-steps.
        executor: the :class:`~hlmdp.mujoco.executors.ExecutorOptions` (or a planning executor's name:
            ``"greedy"``, ``"resample"``, ``"target"``, ``"replay"`` or ``"receding"``, default settings).
        seed: the policy's own random stream (sampled controls, cell draws).
        local: the :class:`~hlmdp.mujoco.control.JacobianPD` near the target (None: the executor only);
            needs one physics step per env step and a target position (reachers, or a
            :class:`~hlmdp.mujoco.scenes.DiscRegion`).
    """

    EXECUTORS = PLANNING_EXECUTORS

    def __init__(
        self,
        graph: CellGraph,
        *,
        region: Region | None = None,
        reacher: bool = False,
        radius: float = 0.05,
        macro: bool = False,
        executor: str | ExecutorOptions = "greedy",
        seed: int | np.random.Generator | None = None,
        local: JacobianPD | None = None,
    ) -> None:
        self.options = ExecutorOptions.of(executor)
        self._executor = get_executor(self.options.executor, planning=True)
        if local is not None:
            if not isinstance(local, JacobianPD):
                raise TypeError(f"local must be a JacobianPD or None, got {type(local).__name__}")
            if macro:
                raise ValueError("the local controller needs one physics step per env step (macro=False)")
            if not reacher and not hasattr(region, "pos"):
                raise ValueError(
                    "the local controller needs a target position: a reacher, or a region with pos"
                )
        if not reacher and region is None:
            raise ValueError(
                "a goal region is needed (or reacher=True to read the target from the observation)"
            )
        if reacher and not radius > 0:
            raise ValueError(f"radius must be > 0, got {radius!r}")
        self.graph = graph
        self.model = graph.model
        self.nq = graph.grid.d
        self.n_obs = 2 * self.nq + (2 if reacher else 0)
        self.reacher, self.radius, self.macro = bool(reacher), float(radius), bool(macro)
        self.executor = self.options.executor
        self.hold, self.brake = graph.settings.hold, graph.settings.brake
        self.ctrlrange = np.array(self.model.actuator_ctrlrange, dtype=np.float64)
        self.region = region
        self.local = local
        self._tasks: dict[tuple, Desirability] = {}
        self._sim: Simulator | None = None
        self._task_key: tuple | None = None
        self.rng = as_generator(seed)
        self.decisions = 0  # executor decisions taken (compute accounting)
        self.local_steps = 0  # env steps under the local controller
        self.new_episode()

    # ------------------------------------------------------------------------------------ build
    @classmethod
    def for_env(
        cls,
        env: str | gym.Env,
        *,
        options: dict | None = None,
        seed: int | np.random.Generator | None = None,
        executor: str | ExecutorOptions | None = None,
        radius: float | None = None,
        graph_overrides: dict | None = None,
        local: bool | None = None,
    ) -> MuJoCoLMDPPolicy:
        """The policy for a :class:`~hlmdp.envs.mujoco_env.MuJoCoEnv` or a dm_control task (an id or env).

        Built from the env's task description (:func:`describe`); see :meth:`for_task` for the settings.

        Args:
            env: an id (``"hlmdp/PointMassFourRoomsMacro-v0"``, ``"hlmdp/DMC-reacher-easy-v0"``) or env.
            options: the task, as for ``env.reset(options=...)``; it is set on ``env`` (the task only: the
                env is not reset). Not allowed for dm_control (its task is its own).
            seed, executor, radius, graph_overrides, local: as for :meth:`for_task`.
        """
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            task = describe(e, options)
            return cls.for_task(
                task,
                seed=seed,
                executor=executor,
                radius=radius,
                graph_overrides=graph_overrides,
                local=local,
            )
        finally:
            if owned:
                e.close()

    @classmethod
    def for_task(
        cls,
        task: MuJoCoTask,
        *,
        seed: int | np.random.Generator | None = None,
        executor: str | ExecutorOptions | None = None,
        radius: float | None = None,
        graph_overrides: dict | None = None,
        local: bool | None = None,
    ) -> MuJoCoLMDPPolicy:
        """The policy of a task description: the scene's graph (cached on disk), the executor, the local
        controller.

        Args:
            task: the :class:`~hlmdp.envs.descriptions.MuJoCoTask`.
            seed: the policy's random stream.
            executor: the :class:`~hlmdp.mujoco.executors.ExecutorOptions` or an executor's name; default the
                task's (``"receding"`` on dm_control's tasks, ``"greedy"`` on hlmdp's).
            radius: target radius of a target read from the observation; default the task's (dm_control:
                its reward bound, the target radius plus the finger radius).
            graph_overrides: discretisation setting overrides (e.g. ``{"samples": 32}``).
            local: hand over to the :class:`~hlmdp.mujoco.control.JacobianPD` near the target (gains
                :data:`~hlmdp.mujoco.control.PD_GAINS` of the task's arm); default the task's (True on
                dm_control's tasks, False on hlmdp's).

        dm_control's tasks get graphs of their own models (scenes ``dmc_reacher``, ``dmc_point_mass``:
        the physics the benchmark runs), one graph for every target of the domain; the policy runs on
        ``obs_layout="hlmdp"`` observations, one physics step per env step.
        """
        executor = task.executor if executor is None else executor
        local = task.local if local is None else local
        if not isinstance(local, bool | np.bool_):
            raise TypeError(f"local must be a bool or None, got {local!r}")
        if local and task.macro:
            raise ValueError(
                "the local controller needs the physics-step env (one physics step per env step)"
            )
        if radius is not None:
            if task.region is not None:
                raise ValueError(f"radius applies to reachers only ({task.scene}'s goal is a fixed region)")
            task = dataclasses.replace(task, radius=radius)
        options = ExecutorOptions.of(executor)  # checked before the graph is built
        get_executor(options.executor, planning=True)
        graph = discretise(task.scene, **(graph_overrides or {}))
        pd = JacobianPD.of(graph.model, PD_GAINS[task.controller]) if local else None
        goal = (
            {"region": task.region} if task.region is not None else {"reacher": True, "radius": task.radius}
        )
        return cls(graph, **goal, macro=task.macro, executor=options, seed=seed, local=pd)

    # ------------------------------------------------------------------------------------ acting
    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)
        self.new_episode()

    def new_episode(self) -> None:
        """Restart the macro-step schedule (the next :meth:`act` chooses a new control)."""
        self._k = 0
        self._ctrl = np.zeros(len(self.ctrlrange))

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
            self._sim = None

    def desirability(self, target: np.ndarray | None = None) -> Desirability:
        """The task's :class:`~hlmdp.desirability.Desirability` (reachers: of the target ``(x, y)``), solved
        once and cached."""
        key, region = self._key(target)
        if key not in self._tasks:
            if len(self._tasks) > 256:  # many random targets: keep the cache bounded
                self._tasks.clear()
            self._tasks[key] = self.graph.solve(region)
        self._task_key = key
        return self._tasks[key]

    def set_desirability(self, task: Desirability, target: np.ndarray | None = None) -> None:
        """Plan the task of the fixed region (reachers: of the target ``(x, y)``) on ``task``, already solved
        (e.g. composed zero-shot from a task basis), instead of solving it."""
        if not isinstance(task, Desirability) or task.lmdp.n_states != self.graph.lmdp.n_states:
            raise ValueError("task must be a Desirability over the policy's graph (graph.solve(region))")
        self._tasks[self._key(target)[0]] = task

    def _key(self, target: np.ndarray | None) -> tuple[tuple, Region]:
        """The cache key of a task and its goal region (reachers: the region of the target ``(x, y)``)."""
        if not self.reacher:
            return ("fixed",), self.region
        if target is None:
            raise ValueError("a reacher policy needs the target (x, y)")
        xy = np.asarray(target, dtype=np.float64).reshape(2)
        key = (round(float(xy[0]), 9), round(float(xy[1]), 9))
        return key, TargetRegion(key, self.radius)

    def log_desirability(self, target: np.ndarray | None = None) -> np.ndarray:
        """``(n_states,)`` ``log z`` of the task (from the log-space solve where ``z`` underflows)."""
        return self.desirability(target).log_z

    def act(self, obs: Observation) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float32 (the action space's type), from the observation."""
        return self.control(obs).astype(np.float32)

    def control(self, obs: Observation) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float64 as planned, from the observation alone."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.n_obs,):
            raise ValueError(f"observation must have shape ({self.n_obs},), got {obs.shape}")
        prev = self._task_key
        task = self.desirability(obs[2 * self.nq :] if self.reacher else None)
        if self.reacher and prev is not None and self._task_key != prev:
            self.new_episode()  # a new target means a new episode: restart the schedule
        if self.macro:
            return self._choose(obs, task)
        nq = self.nq
        if self.local is not None:
            target = obs[2 * nq :] if self.reacher else np.asarray(self.region.pos, dtype=np.float64)
            if self.local.active(obs[:nq], target):
                self._k = 0  # leaving the local controller starts a fresh decision
                self.local_steps += 1
                return self.local.control(obs[:nq], obs[nq : 2 * nq], target)
        if self._executor.receding:  # decide every `hold` steps from the moving state, never brake
            if self._k % self.hold == 0:
                self._ctrl = self._choose(obs, task)
            self._k = (self._k + 1) % self.hold
            return self._ctrl.copy()
        k = self._k
        self._k = (k + 1) % (self.hold + self.brake)
        if k == 0:
            self._ctrl = self._choose(obs, task)
        return self._ctrl.copy() if k < self.hold else np.zeros_like(self._ctrl)

    def lookahead_per_decision(self) -> int:
        """Physics steps the executor simulates per decision (0 for those without look-ahead)."""
        g, ex = self.graph, self._executor
        macro = self.hold + self.brake
        K = self.options.n_candidates
        if ex.receding:
            return (3**self.model.nu + K) * macro
        if ex.lookahead:
            return K * macro
        if ex.name == "target" and self.options.verify:
            return int(np.diff(g.cell_start).max()) * macro  # at most the cell's stored controls
        return 0

    def _choose(self, obs: np.ndarray, task: Desirability) -> np.ndarray:
        self.decisions += 1
        if self._sim is None:
            self._sim = Simulator(self.model, nthread=1)
        sim, nq = self._sim, self.nq
        state = sim.states_at(obs[None, :nq], obs[None, nq : 2 * nq])
        ctrl, _ = choose_controls(self.graph, task, state, self.options, rng=self.rng, sim=sim)
        return ctrl[0]


def describe(env: gym.Env, options: dict | None = None) -> MuJoCoTask:
    """The task description of a MuJoCo env (an env or a wrapper of one), after setting the task ``options``
    on it (``set_task``: the task only, the env is not reset)."""
    task_env = env.unwrapped
    try:
        describe_task = task_env.task_description
    except AttributeError:
        raise ValueError(f"not an hlmdp MuJoCo env: {type(task_env).__name__}") from None
    if options:
        task_env.set_task(dict(options))
    task = describe_task()
    if not isinstance(task, MuJoCoTask):
        raise ValueError(f"not a MuJoCo env: {type(task_env).__name__}")
    return task

"""Policies that act in gymnasium environments: ``reset(seed=None)`` and ``act(obs) -> action``.

* :class:`RandomPolicy`: uniform over the action space.
* :class:`QLearningPolicy`: tabular Q-learning trained through the env API only (Discrete observations).
* :class:`LMDPPolicy`: the LMDP controller; ``LMDPPolicy.for_env(env_id, **options)`` builds it for a
  registered id (grid: controlled transitions mapped to action probabilities; MuJoCo and dm_control's
  reacher and point_mass: a :class:`MuJoCoLMDPPolicy`, an executor of the cell graph acting from the
  observation).

Every policy may also have ``new_episode()``, which :func:`hlmdp.evaluate.evaluate` calls before each
episode (the MuJoCo policy restarts its macro-step schedule there).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from hlmdp.desirability import Desirability
from hlmdp.embedding import action_policy, embed, max_temperature
from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.envs.grid import GridEnv
from hlmdp.envs.mujoco_env import MuJoCoEnv, ReacherEnv
from hlmdp.mujoco.control import PD_GAINS, JacobianPD
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.executors import PLANNING_EXECUTORS, ExecutorOptions, choose_controls, get_executor
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import DiscRegion, Region, TargetRegion
from hlmdp.mujoco.simulator import Simulator
from hlmdp.utils import as_generator

__all__ = ["LMDPPolicy", "MuJoCoLMDPPolicy", "QLearningPolicy", "RandomPolicy"]


def _state(obs: Any, n: int) -> int:
    s = int(obs)
    if not 0 <= s < n:
        raise ValueError(f"observation {s} is not a state of this policy (states 0..{n - 1})")
    return s


def _states(obs: Any, n: int) -> np.ndarray:
    s = np.asarray(obs).astype(np.int64).ravel()
    if s.size and (s.min() < 0 or s.max() >= n):
        bad = int(s[(s < 0) | (s >= n)][0])
        raise ValueError(f"observation {bad} is not a state of this policy (states 0..{n - 1})")
    return s


class RandomPolicy:
    """Uniformly random actions from ``action_space`` (seeded through :meth:`reset`)."""

    def __init__(self, action_space: Any) -> None:
        self.action_space = action_space
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.action_space.seed(seed)

    def act(self, obs: Any) -> Any:
        return self.action_space.sample()

    def act_batch(self, obs: Any) -> np.ndarray:
        """One action per row of ``obs`` (for vector envs)."""
        return np.array([self.action_space.sample() for _ in range(len(obs))])


class QLearningPolicy:
    """Tabular Q-learning through the gymnasium API (``Discrete`` observations and actions).

    Trained with epsilon-greedy exploration, the A.5 learning-rate schedule per episode
    (``alpha_e = alpha0 / (1 + decay * e)``) and undiscounted returns (``gamma = 1``: the domains are
    first-exit shortest-path problems). Acting is greedy with random tie-breaking.
    """

    def __init__(
        self,
        Q: np.ndarray,
        *,
        counts: np.ndarray | None = None,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        self.Q = np.array(Q, dtype=np.float64)
        if self.Q.ndim != 2:
            raise ValueError(f"Q must be (n_states, n_actions), got shape {self.Q.shape}")
        self.counts = np.ones(self.Q.shape, dtype=np.int64) if counts is None else np.asarray(counts)
        if self.counts.shape != self.Q.shape:
            raise ValueError(f"counts must have Q's shape {self.Q.shape}, got {self.counts.shape}")
        self.rng = as_generator(seed)
        self.curve: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)

    def act(self, obs: Any) -> int:
        """Greedy among the actions tried in this state during training (all actions if none was).

        An untried action keeps its optimistic initial value ``q0``; acting on that illusion after
        training would loop (e.g. bumping a wall forever), so the greedy choice only trusts tried actions.
        """
        s = _state(obs, self.Q.shape[0])
        q = np.where(self.counts[s] > 0, self.Q[s], -np.inf) if self.counts[s].any() else self.Q[s]
        best = np.flatnonzero(q == q.max())
        return int(best[self.rng.integers(best.size)])

    def act_batch(self, obs: Any) -> np.ndarray:
        """:meth:`act` for a batch of states (ties broken uniformly at random)."""
        s = _states(obs, self.Q.shape[0])
        tried = self.counts[s] > 0
        q = np.where(tried | ~tried.any(axis=1, keepdims=True), self.Q[s], -np.inf)
        key = np.where(q == q.max(axis=1, keepdims=True), self.rng.random(q.shape), -1.0)
        return np.argmax(key, axis=1)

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
        q0: float | None = None,
    ) -> QLearningPolicy:
        """Learn Q from ``episodes`` episodes in ``env``; ``curve`` holds the steps of each training episode.

        ``q0`` is the initial Q value. Default: pessimistic, the return of an episode that runs out of
        steps (``max_steps`` times the first reward seen). An optimistic ``q0 = 0`` with negative step
        rewards and the A.5 decaying rate leaves rarely tried actions looking best long after training
        (measured on FourRooms: greedy success 0.26 after 1000 episodes, against 0.98 pessimistic).
        """
        if not isinstance(env.observation_space, gym.spaces.Discrete) or not isinstance(
            env.action_space, gym.spaces.Discrete
        ):
            raise TypeError("tabular Q-learning needs Discrete observation and action spaces")
        if not 0 <= epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 0:
            raise ValueError(f"episodes must be an int >= 0 (0: the untrained table), got {episodes!r}")
        if not 0 < alpha0 <= 1:
            raise ValueError(f"alpha0 must be in (0, 1], got {alpha0}")
        if not (np.isfinite(decay) and decay >= 0):
            raise ValueError(f"decay must be >= 0, got {decay}")
        if not 0 <= gamma <= 1:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        rng = as_generator(seed)
        nS, nA = int(env.observation_space.n), int(env.action_space.n)
        Q = np.full((nS, nA), 0.0 if q0 is None else float(q0))
        pending_init = q0 is None
        horizon = (
            getattr(env.unwrapped, "max_steps", None)
            or (env.spec.max_episode_steps if env.spec else None)
            or 100
        )
        counts = np.zeros((nS, nA), dtype=np.int64)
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
                if pending_init:
                    Q[:] = horizon * min(float(r), 0.0)
                    pending_init = False
                target = r + (0.0 if terminated else gamma * Q[int(obs)].max())
                Q[s, a] += alpha * (target - Q[s, a])
                counts[s, a] += 1
                if terminated or truncated:
                    break
            curve[e] = steps
        pol = cls(Q, counts=counts, seed=rng)
        pol.curve = curve
        return pol


class LMDPPolicy:
    """The LMDP controller acting in a gymnasium env: action probabilities ``pi[s, a]`` sampled per step.

    Build it with :meth:`for_env`. For the grid envs the optimal controlled transitions ``u(.|s)`` of an
    LMDP are mapped back to action probabilities by :func:`hlmdp.embedding.action_policy` (the KL
    projection of ``u(.|s)`` onto mixtures of the actions' next-state distributions).

    Attributes:
        pi: ``(n_states, n_actions)`` action probabilities.
        chain: ``(n, n)`` CSR Markov chain the policy induces on the env's states.
        goal_states: the task's goal states (episodes end on entering one).
    """

    def __init__(
        self,
        pi: np.ndarray,
        *,
        chain: Any = None,
        goal_states: Any = None,
        starts: Any = None,
        seed: Any = None,
    ) -> None:
        pi = np.array(pi, dtype=np.float64)
        if pi.ndim != 2 or np.any(pi < 0) or np.any(np.abs(pi.sum(axis=1) - 1) > 1e-9):
            raise ValueError("pi must be (n_states, n_actions) with rows on the probability simplex")
        self.pi = pi
        self._cdf = np.cumsum(pi, axis=1)
        self.chain = chain
        self.goal_states = None if goal_states is None else np.asarray(goal_states)
        self.starts = None if starts is None else np.asarray(starts)
        self.rng = as_generator(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)

    def act(self, obs: Any) -> int:
        c = self._cdf[_state(obs, self._cdf.shape[0])]
        return int(min(np.searchsorted(c, self.rng.random() * c[-1], side="right"), c.size - 1))

    def act_batch(self, obs: Any) -> np.ndarray:
        """:meth:`act` for a batch of states: one inverse-CDF draw per row, vectorised."""
        c = self._cdf[_states(obs, self._cdf.shape[0])]
        u = self.rng.random(len(c))[:, None] * c[:, -1:]
        return np.minimum(np.sum(c <= u, axis=1), c.shape[1] - 1)

    @classmethod
    def for_env(
        cls,
        env: Any,
        *,
        model: str = "thesis",
        temperature: float | None = None,
        options: dict | None = None,
        seed: Any = None,
        **mujoco: Any,
    ) -> LMDPPolicy | MuJoCoLMDPPolicy:
        """The LMDP policy for a registered id (or env instance) and task.

        For the MuJoCo envs (``hlmdp/PointMass*``, ``hlmdp/Reacher*``) and dm_control's tasks
        (``hlmdp/DMC-reacher-easy/hard``, ``hlmdp/DMC-point_mass-easy``) this returns a :class:`MuJoCoLMDPPolicy` (see
        :meth:`MuJoCoLMDPPolicy.for_env`; its keyword options pass through ``**mujoco``).

        Args:
            env: an id such as ``"hlmdp/FourRooms-v0"`` or an env instance.
            model: ``"thesis"`` -- the domain's shadow-boundary LMDP (appendix A.1) with the env's goal
                cells as the task; ``"embedded"`` -- Todorov's embedding of the env's action MDP with the
                goal states absorbing (:func:`hlmdp.embedding.embed`).
            temperature: KL weight of the embedding (``model="embedded"``; default 0.9 of the largest
                admissible one).
            options: the task, as for ``env.reset(options=...)`` (e.g. ``{"goals": [(0, 0)]}``).
            seed: the policy's own random stream.
            **mujoco: MuJoCo envs only: ``executor``, ``radius``, ``local``, graph overrides
                ``graph_overrides`` (see :meth:`MuJoCoLMDPPolicy.for_env`).
        """
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            u = e.unwrapped
            if isinstance(u, MuJoCoEnv | DMControlEnv):
                if model != "thesis" or temperature is not None:
                    raise ValueError(
                        "the MuJoCo LMDP policy takes no model / temperature (the graph is the model)"
                    )
                return MuJoCoLMDPPolicy.for_env(u, options=options, seed=seed, **mujoco)
            if mujoco:
                raise ValueError(f"options {sorted(mujoco)} apply to the MuJoCo envs only")
            if model not in ("thesis", "embedded"):
                raise ValueError(f"model must be 'thesis' or 'embedded', got {model!r}")
            if not isinstance(u, GridEnv):
                raise ValueError(f"LMDPPolicy.for_env does not support {type(u).__name__} envs")
            if options and {"goals", "goal_states", "destination"} & set(options):
                u.set_task(dict(options))  # the task only: the caller's env keeps its RNG state
            goals, mdp = np.array(u.goal_states), u.mdp
            if model == "thesis":
                lm = u.lmdp
                U = lm.controlled(lm.solve(lm.goal(goals)))
                pi = action_policy(mdp, U)
            else:
                lam = 0.9 * max_temperature(mdp) if temperature is None else temperature
                lm = embed(mdp, goals, temperature=lam)
                U = lm.controlled(lm.solve())
                pi = action_policy(mdp, U, states=lm.meta["states"])
            chain = sum(sp.diags(pi[:, a]) @ mdp.T[a] for a in range(mdp.n_actions)).tocsr()
            return cls(pi, chain=chain, goal_states=goals, starts=u.start_states, seed=seed)
        finally:
            if owned:
                e.close()

    def predicted_success(self, max_steps: int) -> tuple[float, float]:
        """The induced chain's own prediction from a uniform start: (P(goal within max_steps), E[steps]).

        ``E[steps]`` counts a failure as ``max_steps`` (the env truncates there).
        """
        if self.chain is None or self.goal_states is None:
            raise ValueError("no induced chain: build the policy with for_env")
        n = self.chain.shape[0]
        starts = np.arange(n) if self.starts is None else self.starts
        goal = np.zeros(n, dtype=bool)
        goal[self.goal_states] = True
        x = np.zeros(n)
        x[starts] = 1.0 / len(starts)
        steps, success = 0.0, 0.0
        C = self.chain.T.tocsr()
        for _ in range(max_steps):
            steps += x.sum()  # every still-running episode takes this step
            x = C @ x
            success += x[goal].sum()
            x[goal] = 0.0
        return float(success), float(steps)


class MuJoCoLMDPPolicy:
    """The LMDP controller of a MuJoCo scene, acting from the observation alone (one env step at a time).

    It holds the scene's cell graph (:func:`hlmdp.mujoco.discretise.discretise`, cached on disk), the task's
    desirability and its own copy of the model. It keeps its own macro-step schedule: at a macro-step
    boundary it chooses a control from the observation, holds it for ``hold`` physics steps, then applies
    zero control for ``brake`` steps, and chooses again (on a macro-step env, ``macro=True``, every step is a
    boundary and the env does the holding and braking). The choice follows the executors of
    :mod:`hlmdp.mujoco.executors`, from the observed ``qpos`` / ``qvel`` instead of the simulator's state:

    * ``"greedy"`` (default): simulate ``n_candidates`` uniformly random controls one macro-step ahead from
      the observed state (the policy's own model; deterministic physics) and take the one landing in the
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

        Args:
            env: an id (``"hlmdp/PointMassFourRoomsMacro-v0"``, ``"hlmdp/DMC-reacher-easy-v0"``) or env.
            options: the task, as for ``env.reset(options=...)`` (applied to ``env`` with ``reset(seed=0)``);
                not allowed for dm_control (its task is its own).
            seed: the policy's random stream.
            executor: the :class:`~hlmdp.mujoco.executors.ExecutorOptions` or an executor's name; default
                ``"receding"`` on dm_control's tasks, ``"greedy"`` on hlmdp's.
            radius: reacher target radius; default the env's (dm_control: its reward bound, the target
                radius plus the finger radius).
            graph_overrides: discretisation setting overrides (e.g. ``{"samples": 32}``).
            local: hand over to the :class:`~hlmdp.mujoco.control.JacobianPD` near the target (gains of
                :data:`~hlmdp.mujoco.control.PD_GAINS`); default True on dm_control's tasks, False on hlmdp's.

        dm_control's tasks get graphs of their own models (scenes ``dmc_reacher``, ``dmc_point_mass``:
        the physics the benchmark runs), one graph for every target of the domain; the policy runs on
        ``obs_layout="hlmdp"`` observations, one physics step per env step.
        """
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            task_env = e.unwrapped
            scene, macro, region, r = _mujoco_task(task_env, options, radius)
            dmc = isinstance(task_env, DMControlEnv)
            executor = ("receding" if dmc else "greedy") if executor is None else executor
            local = dmc if local is None else local
            if not isinstance(local, bool | np.bool_):
                raise TypeError(f"local must be a bool or None, got {local!r}")
            graph = discretise(scene, **(graph_overrides or {}))
            task = {"region": region} if r is None else {"reacher": True, "radius": r}
            pd = None
            if local:
                kind = "reacher" if r is not None else "point_mass"
                if macro:
                    raise ValueError(
                        "the local controller needs the physics-step env (one physics step per env step)"
                    )
                pd = JacobianPD.of(graph.model, PD_GAINS[kind])
            return cls(graph, **task, macro=macro, executor=executor, seed=seed, local=pd)
        finally:
            if owned:
                e.close()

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
        if self.reacher:
            if target is None:
                raise ValueError("a reacher policy needs the target (x, y)")
            xy = np.asarray(target, dtype=np.float64).reshape(2)
            key = (round(float(xy[0]), 9), round(float(xy[1]), 9))
            region = TargetRegion(key, self.radius)
        else:
            key, region = ("fixed",), self.region
        if key not in self._tasks:
            if len(self._tasks) > 256:  # many random targets: keep the cache bounded
                self._tasks.clear()
            self._tasks[key] = self.graph.solve(region)
        self._task_key = key
        return self._tasks[key]

    def log_desirability(self, target: np.ndarray | None = None) -> np.ndarray:
        """``(n_states,)`` ``log z`` of the task (from the log-space solve where ``z`` underflows)."""
        return self.desirability(target).log_z

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float32, from the observation alone."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.n_obs,):
            raise ValueError(f"observation must have shape ({self.n_obs},), got {obs.shape}")
        prev = self._task_key
        task = self.desirability(obs[2 * self.nq :] if self.reacher else None)
        if self.reacher and prev is not None and self._task_key != prev:
            self.new_episode()  # a new target means a new episode: restart the schedule
        if self.macro:
            return self._choose(obs, task).astype(np.float32)
        nq = self.nq
        if self.local is not None:
            target = obs[2 * nq :] if self.reacher else np.asarray(self.region.pos, dtype=np.float64)
            if self.local.active(obs[:nq], target):
                self._k = 0  # leaving the local controller starts a fresh decision
                self.local_steps += 1
                return self.local.control(obs[:nq], obs[nq : 2 * nq], target).astype(np.float32)
        if self._executor.receding:  # decide every `hold` steps from the moving state, never brake
            if self._k % self.hold == 0:
                self._ctrl = self._choose(obs, task)
            self._k = (self._k + 1) % self.hold
            return self._ctrl.astype(np.float32)
        k = self._k
        self._k = (k + 1) % (self.hold + self.brake)
        if k == 0:
            self._ctrl = self._choose(obs, task)
        return (self._ctrl if k < self.hold else np.zeros_like(self._ctrl)).astype(np.float32)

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


def _mujoco_task(u: Any, options: dict | None, radius: float | None) -> tuple[str, bool, Any, float | None]:
    """``(scene, macro, region, radius)`` of a MuJoCo env's task: a fixed goal region (point mass; radius
    None) or a target read from the observation (reachers; region None), after applying ``options``."""
    if isinstance(u, MuJoCoEnv):
        if options:
            u.reset(seed=0, options=options)
        if isinstance(u, ReacherEnv):
            return u.scene_name, u.macro, None, u.radius if radius is None else radius
        return u.scene_name, u.macro, u.region, None
    if isinstance(u, DMControlEnv):
        if u.domain not in ("reacher", "point_mass") or u.obs_layout != "hlmdp":
            raise ValueError(
                "the MuJoCo LMDP policy runs on dm_control's reacher and point_mass with obs_layout='hlmdp' "
                f"only (got {u.domain}, obs_layout={u.obs_layout!r})"
            )
        if options:
            raise ValueError("dm_control tasks take no options: the suite draws the target")
        phys = u.physics
        if abs(u.control_timestep - phys.model.opt.timestep) > 1e-12:
            raise ValueError("the policy needs one physics step per env step")
        if u.domain == "reacher":  # the target is read from each observation
            return "dmc_reacher", False, None, u.reward_bound if radius is None else radius
        if radius is not None:
            raise ValueError("radius applies to reachers only (point_mass's goal is its reward's disc)")
        xy = phys.named.model.geom_pos["target", :2]  # the mass's qpos frame: a fixed target
        disc = DiscRegion((float(xy[0]), float(xy[1])), u.reward_bound, label=f"{u.domain}-{u.task} target")
        return "dmc_point_mass", False, disc, None
    raise ValueError(f"not a MuJoCo env: {type(u).__name__}")

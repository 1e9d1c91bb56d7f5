"""Tabular policies for envs with ``Discrete`` observations: Q-learning and the LMDP controller of a grid.

* :class:`QLearningPolicy`: tabular Q-learning trained through the env API only.
* :class:`LMDPPolicy`: the LMDP controller of a grid env (:class:`hlmdp.envs.grid.GridEnv`): the optimal
  controlled transitions ``u(.|s)`` (Eqn 2.13) mapped to action probabilities, built from the env's task
  description (:class:`hlmdp.envs.descriptions.GridTask`) by :meth:`LMDPPolicy.for_env`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from hlmdp.embedding import action_policy, embed, max_temperature
from hlmdp.envs.descriptions import GridTask
from hlmdp.policies.base import BatchPolicy, Observation
from hlmdp.utils import as_generator

__all__ = ["LMDPPolicy", "QLearningPolicy"]

GRID_TASK_OPTIONS = frozenset({"goals", "goal_states", "destination"})  # reset options that set the task


def _state(obs: Observation, n: int) -> int:
    s = int(obs)
    if not 0 <= s < n:
        raise ValueError(f"observation {s} is not a state of this policy (states 0..{n - 1})")
    return s


def _states(obs: np.ndarray, n: int) -> np.ndarray:
    s = np.asarray(obs).astype(np.int64).ravel()
    if s.size and (s.min() < 0 or s.max() >= n):
        bad = int(s[(s < 0) | (s >= n)][0])
        raise ValueError(f"observation {bad} is not a state of this policy (states 0..{n - 1})")
    return s


class QLearningPolicy(BatchPolicy):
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

    def act(self, obs: Observation) -> int:
        """Greedy among the actions tried in this state during training (all actions if none was).

        An untried action keeps its optimistic initial value ``q0``; acting on that illusion after
        training would loop (e.g. bumping a wall forever), so the greedy choice only trusts tried actions.
        """
        s = _state(obs, self.Q.shape[0])
        q = np.where(self.counts[s] > 0, self.Q[s], -np.inf) if self.counts[s].any() else self.Q[s]
        best = np.flatnonzero(q == q.max())
        return int(best[self.rng.integers(best.size)])

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`act` for a batch of states (ties broken uniformly at random)."""
        s = _states(obs, self.Q.shape[0])
        tried = self.counts[s] > 0
        q = np.where(tried | ~tried.any(axis=1, keepdims=True), self.Q[s], -np.inf)
        key = np.where(q == q.max(axis=1, keepdims=True), self.rng.random(q.shape), -1.0)
        return np.argmax(key, axis=1)

    @classmethod
    def train(
        cls,
        env: gym.Env,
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
        _check_training(env, episodes, epsilon, alpha0, decay, gamma)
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


def _check_training(
    env: gym.Env, episodes: int, epsilon: float, alpha0: float, decay: float, gamma: float
) -> None:
    """``TypeError`` / ``ValueError`` naming a setting of :meth:`QLearningPolicy.train` that cannot work."""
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


class LMDPPolicy(BatchPolicy):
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
        chain: sp.csr_matrix | None = None,
        goal_states: np.ndarray | None = None,
        starts: np.ndarray | None = None,
        seed: int | np.random.Generator | None = None,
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

    def act(self, obs: Observation) -> int:
        c = self._cdf[_state(obs, self._cdf.shape[0])]
        return int(min(np.searchsorted(c, self.rng.random() * c[-1], side="right"), c.size - 1))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`act` for a batch of states: one inverse-CDF draw per row, vectorised."""
        c = self._cdf[_states(obs, self._cdf.shape[0])]
        u = self.rng.random(len(c))[:, None] * c[:, -1:]
        return np.minimum(np.sum(c <= u, axis=1), c.shape[1] - 1)

    @classmethod
    def for_env(
        cls,
        env: str | gym.Env,
        *,
        model: str = "thesis",
        temperature: float | None = None,
        options: dict | None = None,
        seed: int | np.random.Generator | None = None,
    ) -> LMDPPolicy:
        """The LMDP policy of a grid env (an id such as ``"hlmdp/FourRooms-v0"`` or an env instance) and task.

        Built from the env's task description (:class:`~hlmdp.envs.descriptions.GridTask`). For any
        registered id, :func:`hlmdp.policies.lmdp_policy` picks this or the MuJoCo LMDP policy.

        Args:
            env: an id or a :class:`~hlmdp.envs.grid.GridEnv` (or a wrapper of one).
            model: ``"thesis"`` -- the domain's shadow-boundary LMDP (appendix A.1) with the env's goal
                cells as the task; ``"embedded"`` -- Todorov's embedding of the env's action MDP with the
                goal states absorbing (:func:`hlmdp.embedding.embed`).
            temperature: KL weight of the embedding (``model="embedded"``; default 0.9 of the largest
                admissible one).
            options: the task, as for ``env.reset(options=...)`` (e.g. ``{"goals": [(0, 0)]}``); it is set
                on ``env`` (the task only: the env keeps its random stream and state).
            seed: the policy's own random stream.
        """
        if model not in ("thesis", "embedded"):
            raise ValueError(f"model must be 'thesis' or 'embedded', got {model!r}")
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            grid = e.unwrapped
            if options and GRID_TASK_OPTIONS & set(options):
                grid.set_task(dict(options))
            task = grid.task_description()
            if not isinstance(task, GridTask):
                raise ValueError(
                    f"LMDPPolicy.for_env needs a grid env, not {type(grid).__name__}; "
                    "use hlmdp.policies.lmdp_policy(env) for any registered env"
                )
            return cls._of_task(task, model, temperature, seed)
        finally:
            if owned:
                e.close()

    @classmethod
    def _of_task(
        cls, task: GridTask, model: str, temperature: float | None, seed: int | np.random.Generator | None
    ) -> LMDPPolicy:
        """The policy of a grid task: ``u(.|s)`` of the chosen LMDP mapped to action probabilities."""
        goals, mdp = np.array(task.goal_states), task.mdp
        if model == "thesis":
            lm = task.lmdp
            U = lm.controlled(lm.solve(lm.goal(goals)))
            pi = action_policy(mdp, U)
        else:
            lam = 0.9 * max_temperature(mdp) if temperature is None else temperature
            lm = embed(mdp, goals, temperature=lam)
            U = lm.controlled(lm.solve())
            pi = action_policy(mdp, U, states=lm.meta["states"])
        chain = sum(sp.diags(pi[:, a]) @ mdp.T[a] for a in range(mdp.n_actions)).tocsr()
        return cls(pi, chain=chain, goal_states=goals, starts=task.start_states, seed=seed)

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

"""Policies that act in gymnasium environments: ``reset(seed=None)`` and ``act(obs) -> action``.

* :class:`RandomPolicy`: uniform over the action space.
* :class:`QLearningPolicy`: tabular Q-learning trained through the env API only (Discrete observations).
* :class:`LMDPPolicy`: the LMDP controller; ``LMDPPolicy.for_env(env_id, **options)`` builds it for a
  registered id (grid: controlled transitions mapped to action probabilities; MuJoCo: an executor).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from hlmdp.utils import as_generator

__all__ = ["LMDPPolicy", "QLearningPolicy", "RandomPolicy"]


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

    def __init__(
        self,
        Q: np.ndarray,
        *,
        counts: np.ndarray | None = None,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        self.Q = np.array(Q, dtype=np.float64)
        self.counts = np.ones(self.Q.shape, dtype=np.int64) if counts is None else np.asarray(counts)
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
        s = int(obs)
        q = np.where(self.counts[s] > 0, self.Q[s], -np.inf) if self.counts[s].any() else self.Q[s]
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
        q0: float | None = None,
    ) -> QLearningPolicy:
        """Learn Q from ``episodes`` episodes in ``env``; ``curve`` holds the steps of each training episode.

        ``q0`` is the initial Q value. Default: pessimistic, the return of an episode that runs out of
        steps (``max_steps`` times the first reward seen). An optimistic ``q0 = 0`` with negative step
        rewards and the A.5 decaying rate leaves rarely tried actions looking best long after training
        (measured on FourRooms: greedy success 0.26 after 1000 episodes, against 0.98 pessimistic).
        """
        import gymnasium as gym

        if not isinstance(env.observation_space, gym.spaces.Discrete) or not isinstance(
            env.action_space, gym.spaces.Discrete
        ):
            raise TypeError("tabular Q-learning needs Discrete observation and action spaces")
        if not 0 <= epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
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
        c = self._cdf[int(obs)]
        return int(min(np.searchsorted(c, self.rng.random() * c[-1], side="right"), c.size - 1))

    @classmethod
    def for_env(
        cls,
        env: Any,
        *,
        model: str = "thesis",
        temperature: float | None = None,
        options: dict | None = None,
        seed: Any = None,
    ) -> LMDPPolicy:
        """The LMDP policy for a registered id (or env instance) and task.

        Args:
            env: an id such as ``"hlmdp/FourRooms-v0"`` or a grid env instance.
            model: ``"thesis"`` -- the domain's shadow-boundary LMDP (appendix A.1) with the env's goal
                cells as the task; ``"embedded"`` -- Todorov's embedding of the env's action MDP with the
                goal states absorbing (:func:`hlmdp.embedding.embed`).
            temperature: KL weight of the embedding (``model="embedded"``; default 0.9 of the largest
                admissible one).
            options: the task, as for ``env.reset(options=...)`` (e.g. ``{"goals": [(0, 0)]}``).
            seed: the policy's own random stream.
        """
        import gymnasium as gym

        from hlmdp.embedding import action_policy, embed, max_temperature
        from hlmdp.envs.grid import GridEnv

        if model not in ("thesis", "embedded"):
            raise ValueError(f"model must be 'thesis' or 'embedded', got {model!r}")
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            u = e.unwrapped
            if not isinstance(u, GridEnv):
                raise ValueError(f"LMDPPolicy.for_env supports the grid envs so far, not {type(u).__name__}")
            if options:
                u.reset(seed=0, options=options)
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
            return cls(pi, chain=chain, goal_states=goals, starts=np.array(u._starts), seed=seed)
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

"""The LMDP in control of momentum: dm_control tasks on phase-space graphs, no local controller.

:class:`PhaseLMDPPolicy` acts on a phase-space cell graph (:class:`hlmdp.mujoco.grid.GridSettings` with
``phase=True``: cells over ``(qpos, qvel)``, macro-steps that hold a sampled control without braking)
with the task of a *per-state cost*, the suite's own reward (the thesis is first-exit throughout; these
formulations are Todorov's 2009 ones, :mod:`hlmdp.solvers.average_cost`):

* the cell cost is ``1 - r``, ``r`` the suite's ``get_reward`` on a physics copy set to the cell's centre
  at zero control (the env's task description, :class:`hlmdp.envs.descriptions.PhaseTask`, hands the
  policy its reward, :class:`hlmdp.envs.dm_control_env.SuiteReward`), so no reward is re-written; where the
  reward does not depend on the velocity (checked on random states) it is evaluated once per position;
* ``z`` is the principal eigenvector of ``diag(exp(-cost / lam)) P`` over the cells (the average-cost
  LMDP), or with ``horizon=H`` the finite-horizon desirability ``(diag(q) P)**H 1``; ``P = counts /
  samples``. A fixed task (the swing-ups, point_mass) is solved once; a task whose target moves (reacher,
  the target read from each observation) is solved again whenever the target changes;
* every ``hold`` env steps, from the true moving state, the candidate controls (the ``{lo, mid, hi}**nu``
  grid and ``n_candidates`` random ones, :func:`hlmdp.mujoco.executors.receding_candidates`) are simulated
  one macro-step ahead, and the one whose landing ``x'`` scores best is applied. The score is
  ``log z(x') = -cost(x') / lam + log (P z)(x')`` (the average-cost Bellman equation at ``x'``) with the
  continuation ``log (P z)`` interpolated over the cell centres and the landing's own cost exact:
  ``cost(x') = 1 - r(x', u)``, the suite's reward at the landing state and the control (``exact_cost``).
  Interpolating the cell costs instead rates a landing by the centres about it: a target smaller than a
  cell (reacher-hard) left the arm at rest at a centre inside the reward, its fingertip 1 mm outside.
  ``exact_cost=False`` interpolates ``log z`` itself, plus the control term ``(r(x', u) - r(x', 0)) /
  lam`` where the reward depends on the control. Reaching, swinging up and staying all come from ``z``.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import gymnasium as gym
import numpy as np

from hlmdp.desirability import Desirability
from hlmdp.envs.descriptions import PhaseTask, StateReward
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.executors import receding_candidates
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.simulator import Simulator
from hlmdp.policies.base import Observation, Policy
from hlmdp.utils import as_generator, check_count

__all__ = ["PhaseLMDPPolicy", "describe_phase"]

PROBES = 16  # random states on which the reward's dependence on the velocity and the control is checked


class PhaseLMDPPolicy(Policy):
    """The LMDP of a per-state cost on a phase-space graph, acting from ``[qpos, qvel(, target)]``.

    Args:
        graph: a phase-space :class:`~hlmdp.mujoco.graph.CellGraph` (``settings.phase``).
        task: the env's :class:`~hlmdp.envs.descriptions.PhaseTask`: its reward gives the cell costs
            (taken at the first step of a task and again whenever the target in the observation moves),
            its ``lam`` and ``horizon`` the solve.
        control_term: score the landing with the reward's control dependence (None: when it has one).
        exact_cost: score a landing with its own cost, the suite's reward there, and interpolate only
            ``log (P z)`` (see the module); False: interpolate ``log z`` (the cell costs).
        n_candidates: random candidate controls per decision beside the ``3**nu`` grid.
        seed: the policy's random stream (the random candidates).
    """

    def __init__(
        self,
        graph: CellGraph,
        task: PhaseTask,
        *,
        control_term: bool | None = None,
        exact_cost: bool = True,
        n_candidates: int = 16,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if not isinstance(graph, CellGraph) or not graph.settings.phase:
            raise ValueError("PhaseLMDPPolicy needs a phase-space CellGraph (GridSettings(phase=True))")
        if not isinstance(task, PhaseTask):
            raise TypeError(f"task must be a PhaseTask, got {type(task).__name__}")
        if control_term is not None and not isinstance(control_term, bool | np.bool_):
            raise TypeError(f"control_term must be None or a bool, got {control_term!r}")
        if not isinstance(exact_cost, bool | np.bool_):
            raise TypeError(f"exact_cost must be a bool, got {exact_cost!r}")
        self.exact_cost = bool(exact_cost)
        self.graph, self.description = graph, task
        self.lam, self.horizon, self.target_in_obs = float(task.lam), task.horizon, task.target_in_obs
        self.model, self.nq, self.hold = graph.model, graph.settings.nq, graph.settings.hold
        self.n_obs = 2 * self.nq + (2 if self.target_in_obs else 0)
        self.n_candidates = check_count("n_candidates", n_candidates, 1)
        self.passive = (graph.counts / graph.settings.samples).tocsr()
        self._control_term = None if control_term is None else bool(control_term)
        self.rng = as_generator(seed)
        self._sim: Simulator | None = None
        self._reward: StateReward | None = None
        self._target: np.ndarray | None = None
        self.task: Desirability | None = None
        self._owned: gym.Env | None = None
        self.decisions = self.solves = 0
        if not self.target_in_obs:  # a fixed task: solved once, here
            self.solve()
        self.new_episode()

    @classmethod
    def for_env(
        cls,
        env: str | gym.Env,
        *,
        lam: float | None = None,
        horizon: int | Literal["default"] | None = "default",
        seed: int | np.random.Generator | None = None,
        graph_overrides: dict | None = None,
        control_term: bool | None = None,
        exact_cost: bool = True,
        n_candidates: int = 16,
    ) -> PhaseLMDPPolicy:
        """The policy of a dm_control task (``hlmdp/DMC-<domain>-<task>-v0`` or its env) from the env's
        :meth:`~hlmdp.envs.dm_control_env.DMControlEnv.phase_task_description`: the graph of the suite's
        own model, ``lam`` and ``horizon`` the task's unless given (``horizon=None``: the average-cost
        solution). An env made from an id is kept (its reward) and closed by :meth:`close`; a task whose
        target moves (reacher) needs the env you step."""
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            task = describe_phase(e)
            if owned and task.target_in_obs:
                raise ValueError("the task's target moves every episode: pass the env you step, not its id")
            changes = {} if lam is None else {"lam": lam}
            if horizon != "default":
                changes["horizon"] = horizon
            task = dataclasses.replace(task, **changes)
            graph = discretise(task.scene, **(graph_overrides or {}))
            policy = cls(
                graph,
                task,
                control_term=control_term,
                exact_cost=exact_cost,
                n_candidates=n_candidates,
                seed=seed,
            )
        except BaseException:
            if owned:
                e.close()
            raise
        policy._owned = e if owned else None
        return policy

    # ------------------------------------------------------------------------------------ the task
    def solve(self) -> Desirability:
        """The task of the env's current reward: cell costs from the suite, then ``z`` (see the module)."""
        if self._reward is not None:
            self._reward.close()
        self._reward = self.description.reward()
        c, nq = self.graph.centres, self.nq
        if self._velocity_free():  # one evaluation per position, broadcast over the velocity cells
            pos, inv = np.unique(c[:, :nq], axis=0, return_inverse=True)
            r = self._reward(pos)[inv.ravel()]
        else:
            r = self._reward(c[:, :nq], c[:, nq:])
        if self._control_term is None:
            self._control_term = self._control_dependent()
        self.task = Desirability.from_average_cost(
            self.graph.lmdp, 1.0 - r, lam=self.lam, passive=self.passive, horizon=self.horizon
        )
        self._field = self.graph.log_z_field(self.task.interior_log_z)
        if self.exact_cost:  # the continuation log (P z) = log z + cost / lam (blocked cells keep the floor)
            self._field[self.graph.flat] += (1.0 - r) / self.lam
        self.solves += 1
        return self.task

    def _probe_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = np.random.default_rng(0)  # fixed probes: the check is part of the policy, not of its stream
        lo, hi = self.graph.grid.lo, self.graph.grid.hi
        x = g.uniform(lo, hi, size=(PROBES, len(lo)))
        cr = self.model.actuator_ctrlrange
        return x[:, : self.nq], x[:, self.nq :], g.uniform(cr[:, 0], cr[:, 1], size=(PROBES, len(cr)))

    def _velocity_free(self) -> bool:
        """Whether the suite's reward ignores the velocity (at rest and moving alike on random states)."""
        q, v, _ = self._probe_states()
        return bool(np.array_equal(self._reward(q), self._reward(q, v)))

    def _control_dependent(self) -> bool:
        """Whether the suite's reward depends on the control (cartpole's and point_mass's do)."""
        q, v, u = self._probe_states()
        return not np.array_equal(self._reward(q, v), self._reward(q, v, u))

    @property
    def control_term(self) -> bool | None:
        """Whether the landings are scored with the reward's control dependence (None before a solve)."""
        return self._control_term

    # ------------------------------------------------------------------------------------ acting
    def reset(self, seed: int | None = None) -> None:
        """Re-seed the random candidates (None: keep the stream) and restart the decision schedule."""
        if seed is not None:
            self.rng = as_generator(seed)
        self.new_episode()

    def new_episode(self) -> None:
        """Restart the decision schedule (the next :meth:`act` chooses a new control)."""
        self._k = 0
        self._ctrl = np.zeros(self.model.nu)

    def close(self) -> None:
        for part in (self._sim, self._reward, self._owned):
            if part is not None:
                part.close()
        self._sim = self._reward = self._owned = None

    def lookahead_per_decision(self) -> int:
        """Physics steps simulated per decision: ``3**nu + n_candidates`` candidates, one macro-step each."""
        return (3**self.model.nu + self.n_candidates) * self.hold

    def act(self, obs: Observation) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float32, from ``[qpos, qvel]`` (and the target)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.n_obs,):
            raise ValueError(f"observation must have shape ({self.n_obs},), got {obs.shape}")
        target = obs[2 * self.nq :]
        if self.task is None or (self.target_in_obs and not np.array_equal(target, self._target)):
            self._target = target.copy()
            self.solve()
        if self._k % self.hold == 0:
            self._ctrl = self._decide(obs[: self.nq], obs[self.nq : 2 * self.nq])
            self.decisions += 1
        self._k = (self._k + 1) % self.hold
        return self._ctrl.astype(np.float32)

    def _decide(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The candidate with the best landing score (see the module)."""
        ck, score = self.landing_scores(qpos, qvel)
        return ck[int(np.argmax(score))]

    def landing_scores(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This decision's candidate controls ``(C, nu)`` (drawn from the policy's stream) and the score of
        each one's landing ``(C,)`` from the state ``(qpos, qvel)`` (see the module)."""
        if self.task is None:
            raise RuntimeError("no task yet: act on an observation first (the target comes with it)")
        if self._sim is None:
            self._sim = Simulator(self.model, nthread=1)
        ck = receding_candidates(self.model.actuator_ctrlrange, self.n_candidates, self.rng, 1)[0]
        C, nq = len(ck), self.nq
        state = self._sim.states_at(
            np.asarray(qpos, dtype=np.float64)[None], np.asarray(qvel, dtype=np.float64)[None]
        )
        fin = self._sim.macro(np.repeat(state, C, axis=0), ck, self.hold, 0)
        q, v = fin[:, 1 : 1 + nq], fin[:, 1 + nq : 1 + 2 * nq]  # [time, qpos, qvel, ...]
        score = self.graph.interpolate(self._field, fin[:, 1 : 1 + 2 * nq])
        if self.exact_cost:
            return ck, score - (1.0 - self._reward(q, v, ck if self._control_term else None)) / self.lam
        if self._control_term:
            score = score + (self._reward(q, v, ck) - self._reward(q, v)) / self.lam
        return ck, score


def describe_phase(env: gym.Env) -> PhaseTask:
    """The phase-space task description of a dm_control env (an env or a wrapper of one)."""
    u = env.unwrapped
    try:
        describe_task = u.phase_task_description
    except AttributeError:
        raise ValueError(
            f"PhaseLMDPPolicy runs on dm_control's envs (obs_layout='hlmdp'), not {type(u).__name__}"
        ) from None
    return describe_task()

"""The LMDP in control of momentum: dm_control's swing-ups on phase-space graphs, no local controller.

:class:`PhaseLMDPPolicy` acts on a phase-space cell graph (:class:`hlmdp.mujoco.grid.GridSettings` with
``phase=True``: cells over ``(qpos, qvel)``, macro-steps that hold a sampled control without braking) with
the *average-cost* task of the suite's own reward (Todorov 2009, :mod:`hlmdp.solvers.average_cost`; the thesis is
first-exit throughout, this formulation is not in it):

* the cell cost is ``1 - r``, ``r`` the suite's ``get_reward`` on the physics set to the cell's centre at
  zero control (:meth:`hlmdp.envs.dm_control_env.DMControlEnv.rewards_at`), so no reward is re-written;
* ``z`` is the principal eigenvector of ``diag(exp(-cost / lam)) P`` over the cells, ``P = counts /
  samples`` (:meth:`hlmdp.desirability.Desirability.from_average_cost`), solved once per task;
* every ``hold`` env steps, from the true moving state, the ``receding`` executor simulates the candidate
  controls for one macro-step and applies the one whose landing has the highest ``log z`` interpolated
  over the cell centres in phase space (:func:`hlmdp.mujoco.executors.choose_controls`). Swinging up and
  balancing both come from ``z``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hlmdp.desirability import Desirability
from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.executors import ExecutorOptions, choose_controls
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.simulator import Simulator
from hlmdp.utils import as_generator

__all__ = ["SWING_UPS", "PhaseLMDPPolicy"]

# domain -> (scene, lam): lam, the KL weight, measured on dev episodes (pendulum: 0.1 swings up late or
# never in some episodes, 0.3-1.0 alike; cartpole: 1.0 above 0.3)
SWING_UPS: dict[str, tuple[str, float]] = {
    "pendulum": ("dmc_pendulum", 0.3),
    "cartpole": ("dmc_cartpole", 1.0),
    "acrobot": ("dmc_acrobot", 1.0),
}


class PhaseLMDPPolicy:
    """The average-cost LMDP on a phase-space graph, acting from ``[qpos, qvel]`` observations.

    Args:
        graph: a phase-space :class:`~hlmdp.mujoco.graph.CellGraph` (``settings.phase``).
        task: the average-cost :class:`~hlmdp.desirability.Desirability` on ``graph.lmdp``.
        executor: the :class:`~hlmdp.mujoco.executors.ExecutorOptions` or an executor's name
            (``"receding"`` by default; it decides every ``hold`` env steps and never brakes).
        seed: the policy's random stream (the executor's random candidates).
    """

    def __init__(
        self,
        graph: CellGraph,
        task: Desirability,
        *,
        executor: str | ExecutorOptions = "receding",
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if not isinstance(graph, CellGraph) or not graph.settings.phase:
            raise ValueError("PhaseLMDPPolicy needs a phase-space CellGraph (GridSettings(phase=True))")
        if not isinstance(task, Desirability) or task.lmdp is not graph.lmdp:
            raise ValueError("task must be a Desirability on graph.lmdp")
        self.options = ExecutorOptions.of(executor)
        if not self.options.rule.receding:
            raise ValueError(
                f"a phase-space graph is planned on from the moving state: use 'receding', got {self.options.executor!r}"
            )
        self.graph, self.task = graph, task
        self.model = graph.model
        self.nq = graph.settings.nq
        self.hold = graph.settings.hold
        self.rng = as_generator(seed)
        self._sim: Simulator | None = None
        self.decisions = 0
        self.new_episode()

    @classmethod
    def for_env(
        cls,
        env: str | gym.Env,
        *,
        lam: float | None = None,
        seed: int | np.random.Generator | None = None,
        graph_overrides: dict | None = None,
        executor: str | ExecutorOptions = "receding",
    ) -> PhaseLMDPPolicy:
        """The policy of a dm_control swing-up (``hlmdp/DMC-<domain>-swingup-v0`` or its env): the graph of
        the suite's own model (scene :data:`SWING_UPS`), the average-cost task of its reward (``lam``:
        default the domain's)."""
        owned = isinstance(env, str)
        e = gym.make(env) if owned else env
        try:
            u = e.unwrapped
            if not isinstance(u, DMControlEnv) or u.domain not in SWING_UPS or u.obs_layout != "hlmdp":
                raise ValueError(
                    f"PhaseLMDPPolicy runs on dm_control's {', '.join(SWING_UPS)} with obs_layout='hlmdp'"
                )
            if abs(u.control_timestep - u.physics.model.opt.timestep) > 1e-12:
                raise ValueError("the policy needs one physics step per env step")
            scene, default_lam = SWING_UPS[u.domain]
            graph = discretise(scene, **(graph_overrides or {}))
            nq = graph.settings.nq
            c = graph.centres
            cost = 1.0 - u.rewards_at(c[:, :nq], c[:, nq:])
            passive = (graph.counts / graph.settings.samples).tocsr()
            lam = default_lam if lam is None else lam
            task = Desirability.from_average_cost(graph.lmdp, cost, lam=lam, passive=passive)
            return cls(graph, task, executor=executor, seed=seed)
        finally:
            if owned:
                e.close()

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)
        self.new_episode()

    def new_episode(self) -> None:
        """Restart the decision schedule (the next :meth:`act` chooses a new control)."""
        self._k = 0
        self._ctrl = np.zeros(self.model.nu)

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
            self._sim = None

    def lookahead_per_decision(self) -> int:
        """Physics steps simulated per decision: ``3**nu + n_candidates`` candidates, one macro-step each."""
        return (3**self.model.nu + self.options.n_candidates) * self.hold

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float32, from ``[qpos, qvel]``."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (2 * self.nq,):
            raise ValueError(f"observation must have shape ({2 * self.nq},) ([qpos, qvel]), got {obs.shape}")
        if self._k % self.hold == 0:
            if self._sim is None:
                self._sim = Simulator(self.model, nthread=1)
            state = self._sim.states_at(obs[None, : self.nq], obs[None, self.nq :])
            ctrl, _ = choose_controls(self.graph, self.task, state, self.options, rng=self.rng, sim=self._sim)
            self._ctrl = ctrl[0]
            self.decisions += 1
        self._k = (self._k + 1) % self.hold
        return self._ctrl.astype(np.float32)

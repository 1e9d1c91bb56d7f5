"""A baseline a user would pick instead of the LMDP: sampling model-predictive control on the true simulator.

:class:`MPPIPolicy` is model-predictive path integral control (Williams et al., "Information theoretic MPC
for model-based reinforcement learning", ICRA 2017) with the same model access as the LMDP's greedy
executor (:func:`hlmdp.mujoco.executors.choose_controls`): its own copy of the ``MjModel``, the state rebuilt
from the observation (``qpos``, ``qvel``), and candidate control sequences rolled out from it. At every env
step it

1. draws ``samples`` control sequences of ``horizon`` steps around its current plan (Gaussian noise of
   scale ``noise`` times the actuator half-range, clipped to ``ctrlrange``; the first sequence is the plan
   itself, noise-free);
2. rolls them all out in **one** ``mujoco.rollout`` call from the observed state;
3. scores each with the task's own reward computed from the rolled-out states (:class:`TaskReward`: the
   dm_control suite's reacher / point_mass reward, plus an optional dense ``shaping`` term, minus the
   fingertip or mass distance, which breaks the ties of the sparse reacher reward far from the target);
4. averages the sequences with weights ``exp((S - max S) / (temperature * (max S - min S)))`` into the
   new plan, applies its first control and shifts the plan one step (the warm start of the next step).

``temperature -> 0`` gives random shooting (the best sequence); ``iterations > 1`` refines the plan
several times per step. All randomness comes from the policy's own ``numpy.random.Generator``
(``seed=``), so a seeded run is reproducible.

:func:`episode_returns` runs full episodes on a gymnasium env and :func:`seconds_per_step` times a
policy's ``act`` per env step (wall clock), for the benchmark tables.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout

from hlmdp.envs.descriptions import MuJoCoTask
from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.mujoco.scenes import fingertip
from hlmdp.policies import Observation, Policy, as_policy
from hlmdp.utils import as_generator, check_count

__all__ = ["MPPIPolicy", "TaskReward", "episode_returns", "seconds_per_step"]

_DOMAINS = ("reacher", "point_mass")


def _tolerance_gaussian(d: np.ndarray, bound: float, margin: float) -> np.ndarray:
    """dm_control's ``rewards.tolerance(d, bounds=(0, bound), margin=margin)`` (Gaussian sigmoid, 0.1 at
    the margin) for distances ``d >= 0``."""
    if margin == 0:
        return (d <= bound).astype(np.float64)
    x = np.maximum(d - bound, 0.0) / margin
    scale = np.sqrt(-2 * np.log(0.1))
    return np.where(d <= bound, 1.0, np.exp(-0.5 * (x * scale) ** 2))


@dataclass(frozen=True)
class TaskReward:
    """The reward of a dm_control suite task, computed from rolled-out states.

    Attributes:
        domain: ``"reacher"`` (``1`` when the fingertip is within ``bound`` of the target: dm_control's
            ``tolerance(dist, (0, target + finger radius))``) or ``"point_mass"`` (``near * (4 + small) / 5``
            with ``near = tolerance(dist, (0, bound), margin=bound)`` and ``small`` the mean over actuators
            of ``1 - u^2``, dm_control's quadratic tolerance of the control with margin 1).
        bound: the distance bound of the reward (reacher: target + finger radius; point_mass: target radius).
        target: ``(x, y)`` target position; None: read from each observation (reacher's last two entries).
        shaping: weight of the dense ``-distance`` term added per step (metres; 0 for the bare task reward).
    """

    domain: str
    bound: float
    target: tuple[float, float] | None = None
    shaping: float = 0.0

    def __post_init__(self) -> None:
        if self.domain not in _DOMAINS:
            raise ValueError(f"domain must be one of {_DOMAINS}, got {self.domain!r}")
        if not self.bound > 0:
            raise ValueError(f"bound must be > 0, got {self.bound!r}")
        if not self.shaping >= 0:
            raise ValueError(f"shaping must be >= 0, got {self.shaping!r}")

    def position(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        """``(E, 2)`` world (x, y) of the effector (reacher fingertip, point mass) for ``(E, nq)`` ``qpos``."""
        if self.domain == "reacher":
            return fingertip(model, qpos)
        return np.asarray(qpos, dtype=np.float64)[:, :2]

    def distance(self, model: mujoco.MjModel, qpos: np.ndarray, target: np.ndarray) -> np.ndarray:
        """``(E,)`` effector-to-target distance."""
        return np.linalg.norm(self.position(model, qpos) - np.asarray(target, dtype=np.float64), axis=1)

    def task(
        self, model: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        """``(E,)`` the suite's own reward of states ``qpos`` ``(E, nq)`` reached under ``ctrl`` ``(E, nu)``."""
        d = self.distance(model, qpos, target)
        if self.domain == "reacher":
            return (d <= self.bound).astype(np.float64)
        near = _tolerance_gaussian(d, self.bound, self.bound)
        small = np.clip(1.0 - np.asarray(ctrl, dtype=np.float64) ** 2, 0.0, 1.0).mean(axis=1)
        return near * (4.0 + small) / 5.0

    def score(
        self, model: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        """``(E,)`` the planning score: task reward minus ``shaping * distance``."""
        r = self.task(model, qpos, ctrl, target)
        if self.shaping:
            r = r - self.shaping * self.distance(model, qpos, target)
        return r

    @classmethod
    def of_env(cls, env: gym.Env, *, shaping: float = 0.0) -> TaskReward:
        """The reward of a :class:`hlmdp.envs.dm_control_env.DMControlEnv` task (its target sizes), from the
        env's task description (:class:`hlmdp.envs.descriptions.MuJoCoTask`)."""
        task = _dm_control_task(env)
        if task.region is None:  # reacher: the target is read from each observation
            return cls("reacher", task.radius, None, shaping)
        return cls("point_mass", task.region.radius, task.region.pos, shaping)


def _dm_control_task(env: gym.Env) -> MuJoCoTask:
    """The task description of a dm_control reacher or point_mass env; ``ValueError`` for another env."""
    base = env.unwrapped
    if not isinstance(base, DMControlEnv) or base.domain not in _DOMAINS:
        raise ValueError(f"TaskReward supports dm_control's {_DOMAINS} envs, got {type(base).__name__}")
    return base.task_description()


class MPPIPolicy(Policy):
    """Sampling MPC (MPPI, random shooting at ``temperature=0``) on the task's own simulator model.

    Args:
        model: the task's ``mujoco.MjModel`` (copied; the policy never touches the env's physics).
        reward: the :class:`TaskReward` the rollouts are scored with.
        horizon: planning horizon in physics steps.
        samples: candidate control sequences per decision (all in one ``mujoco.rollout`` call).
        noise: sampling noise, a fraction of each actuator's half-range.
        temperature: MPPI temperature relative to the score spread (0: keep the best sequence).
        iterations: plan refinements per env step.
        seed: the policy's random stream (``int | Generator | None``).
        nthread: rollout threads (0 or 1: the calling thread).

    Observations are hlmdp's layout (``obs_layout="hlmdp"`` of :class:`~hlmdp.envs.dm_control_env.DMControlEnv`):
    ``[qpos(nq), qvel(nv)]``, followed by the target ``(x, y)`` for reachers.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        reward: TaskReward,
        *,
        horizon: int = 20,
        samples: int = 64,
        noise: float = 0.5,
        temperature: float = 0.1,
        iterations: int = 1,
        seed: int | np.random.Generator | None = None,
        nthread: int = 0,
    ) -> None:
        if not isinstance(reward, TaskReward):
            raise TypeError(f"reward must be a TaskReward, got {type(reward).__name__}")
        self.horizon = check_count("horizon", horizon, 1)
        self.samples = check_count("samples", samples, 1)
        self.iterations = check_count("iterations", iterations, 1)
        nthread = check_count("nthread", nthread, 0)
        if not noise > 0:
            raise ValueError(f"noise must be > 0, got {noise!r}")
        if not temperature >= 0:
            raise ValueError(f"temperature must be >= 0 (0: random shooting), got {temperature!r}")
        self.noise, self.temperature = float(noise), float(temperature)
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self.model = copy.deepcopy(model)  # a private copy: the env's physics is never touched
        self.reward = reward
        self.nq, self.nv, self.nu = self.model.nq, self.model.nv, self.model.nu
        self.n_obs = self.nq + self.nv + (2 if reward.target is None else 0)
        self.ctrlrange = np.array(self.model.actuator_ctrlrange, dtype=np.float64)
        self._mid = self.ctrlrange.mean(axis=1)
        self._half = (self.ctrlrange[:, 1] - self.ctrlrange[:, 0]) / 2
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        d = mujoco.MjData(self.model)
        mujoco.mj_resetData(self.model, d)
        self._base = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, d, self._base, spec)
        self._data = [mujoco.MjData(self.model) for _ in range(max(1, nthread))]
        self._pool = rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        self.rng = as_generator(seed)
        self.physics_steps = 0  # simulated look-ahead steps (compute per env step)
        self.new_episode()

    @classmethod
    def for_env(
        cls,
        env: gym.Env,
        *,
        shaping: float = 0.1,
        seed: int | np.random.Generator | None = None,
        **kw: int | float,
    ) -> MPPIPolicy:
        """The policy of a :class:`~hlmdp.envs.dm_control_env.DMControlEnv` (``obs_layout="hlmdp"``).

        Args:
            env: the env (or a wrapper of it); its model is copied once, its physics is never read again.
            shaping: weight of the ``-distance`` planning term (see :class:`TaskReward`).
            seed: the policy's random stream.
            **kw: :class:`MPPIPolicy` settings (``horizon``, ``samples``, ``noise``, ...).
        """
        try:
            reward = TaskReward.of_env(env, shaping=shaping)
        except ValueError as err:
            raise ValueError(
                f"MPPIPolicy.for_env needs a DMControlEnv with obs_layout='hlmdp', one physics step per env "
                f"step ({err})"
            ) from None
        return cls(env.unwrapped.model, reward, seed=seed, **kw)

    # ------------------------------------------------------------------------------------ acting
    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        if seed is not None:
            self.rng = as_generator(seed)
        self.new_episode()

    def new_episode(self) -> None:
        """Forget the plan (the next :meth:`act` starts from the actuator mid-range)."""
        self.plan = np.tile(self._mid, (self.horizon, 1))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> MPPIPolicy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def act(self, obs: Observation) -> np.ndarray:
        """The control for this env step, ``(nu,)`` float32, from the observation alone."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.n_obs,):
            raise ValueError(f"observation must have shape ({self.n_obs},), got {obs.shape}")
        if self._pool is None:
            raise RuntimeError("MPPIPolicy is closed")
        target = obs[self.nq + self.nv :] if self.reward.target is None else np.asarray(self.reward.target)
        state = self._base.copy()
        state[1 : 1 + self.nq] = obs[: self.nq]
        state[1 + self.nq : 1 + self.nq + self.nv] = obs[self.nq : self.nq + self.nv]
        N, H = self.samples, self.horizon
        lo, hi = self.ctrlrange[:, 0], self.ctrlrange[:, 1]
        for _ in range(self.iterations):
            eps = self.rng.standard_normal((N, H, self.nu)) * (self.noise * self._half)
            eps[0] = 0.0  # the current plan itself is always a candidate
            ctrl = np.clip(self.plan[None] + eps, lo, hi)
            out, _ = self._pool.rollout(self.model, self._data, np.tile(state, (N, 1)), ctrl)
            self.physics_steps += N * H
            qpos = out[:, :, 1 : 1 + self.nq].reshape(N * H, self.nq)
            S = self.reward.score(self.model, qpos, ctrl.reshape(N * H, self.nu), target).reshape(N, H).sum(1)
            spread = S.max() - S.min()
            if self.temperature == 0 or spread <= 0:
                w = (S == S.max()).astype(np.float64)
            else:
                w = np.exp((S - S.max()) / (self.temperature * spread))
            self.plan = np.tensordot(w / w.sum(), ctrl, axes=1)
        u = self.plan[0].copy()
        self.plan = np.concatenate([self.plan[1:], self.plan[-1:]])  # warm start of the next step
        return u.astype(np.float32)


def episode_returns(
    env: gym.Env,
    policy: Policy,
    seeds: Sequence[int],
    *,
    max_steps: int | None = None,
    on_step: Callable[[int, int, float], None] | None = None,
) -> dict:
    """Run one full episode per seed and return the undiscounted returns and the policy's compute.

    Args:
        env: a gymnasium env (reset with ``seed=`` each episode).
        policy: a :class:`hlmdp.policies.Policy` (reset with the episode's seed before it).
        seeds: one env seed per episode (the policy is reset with the same seed).
        max_steps: cut episodes after this many steps (None: run to the env's own end).
        on_step: ``on_step(episode, step, reward)`` after every step (e.g. time-in-target counters).

    Returns:
        ``returns`` ``(E,)``, ``steps`` ``(E,)``, ``seconds_per_step`` (wall clock spent in ``act`` per
        env step, over all episodes) and ``seeds``.
    """
    if max_steps is not None:
        check_count("max_steps", max_steps, 1)
    policy = as_policy(policy)
    seeds = [int(s) for s in seeds]
    returns, lengths, spent = np.zeros(len(seeds)), np.zeros(len(seeds), dtype=np.int64), 0.0
    for e, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        t = 0
        while True:
            t0 = time.perf_counter()
            a = policy.act(obs)
            spent += time.perf_counter() - t0
            obs, r, term, trunc, _ = env.step(a)
            returns[e] += r
            if on_step is not None:
                on_step(e, t, float(r))
            t += 1
            if term or trunc or (max_steps is not None and t >= max_steps):
                break
        lengths[e] = t
    return {
        "returns": returns,
        "steps": lengths,
        "seconds_per_step": spent / max(1, int(lengths.sum())),
        "seeds": seeds,
    }


def seconds_per_step(env: gym.Env, policy: Policy, *, steps: int = 200, seed: int = 0) -> float:
    """Wall-clock seconds of ``policy.act`` per env step, over ``steps`` steps of one seeded episode."""
    check_count("steps", steps, 1)
    return float(episode_returns(env, policy, [seed], max_steps=steps)["seconds_per_step"])

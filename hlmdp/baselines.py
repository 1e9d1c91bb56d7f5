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
   dm_control suite's reacher / point_mass / swing-up reward, plus an optional dense ``shaping`` term, minus the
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
from hlmdp.utils import as_generator, check_count, progress

__all__ = ["MPPIPolicy", "TaskReward", "episode_returns", "seconds_per_step"]

_DOMAINS = ("reacher", "point_mass", "pendulum", "cartpole", "acrobot")
_SWING_UPS = ("pendulum", "cartpole", "acrobot")


def _tolerance_gaussian(d: np.ndarray, bound: float, margin: float) -> np.ndarray:
    """dm_control's ``rewards.tolerance(d, bounds=(0, bound), margin=margin)`` (Gaussian sigmoid, 0.1 at
    the margin) for distances ``d >= 0``."""
    if margin == 0:
        return (d <= bound).astype(np.float64)
    x = np.maximum(d - bound, 0.0) / margin
    scale = np.sqrt(-2 * np.log(0.1))
    return np.where(d <= bound, 1.0, np.exp(-0.5 * (x * scale) ** 2))


def _site_xz(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> np.ndarray:
    """``(E, 2)`` world (x, z) of ``site`` on a chain of hinges about y (acrobot), vectorised over states."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if i < 0:
        raise ValueError(f"model has no site {site!r}")
    q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    xz = np.tile(model.site_pos[i, [0, 2]], (len(q), 1))
    b = model.site_bodyid[i]
    while b > 0:  # rotate into the parent frame by this body's hinge about y, then offset
        if model.body_jntnum[b] == 1:
            th = q[:, model.jnt_qposadr[model.body_jntadr[b]]]
            c, s = np.cos(th), np.sin(th)
            xz = np.stack([c * xz[:, 0] + s * xz[:, 1], -s * xz[:, 0] + c * xz[:, 1]], axis=1)
        xz = xz + model.body_pos[b, [0, 2]]
        b = model.body_parentid[b]
    return xz


@dataclass(frozen=True)
class TaskReward:
    """The reward of a dm_control suite task, computed from rolled-out states (vectorised: the suite's own
    ``get_reward`` is one Python call per state, far too slow for MPC's thousands of states per step; the
    tests check these against it, :meth:`hlmdp.envs.dm_control_env.DMControlEnv.rewards_at`).

    Attributes:
        domain: ``"reacher"`` (``1`` when the fingertip is within ``bound`` of the target: dm_control's
            ``tolerance(dist, (0, target + finger radius))``), ``"point_mass"`` (``near * (4 + small) / 5``
            with ``near = tolerance(dist, (0, bound), margin=bound)`` and ``small`` the mean over actuators
            of ``1 - u^2``, dm_control's quadratic tolerance of the control with margin 1), ``"pendulum"``
            (``1`` when ``1 - cos(theta) <= bound``, the pole within 8 degrees of upright), ``"cartpole"``
            (swing-up's smooth reward: ``(1 + cos theta) / 2`` times the centred, small-control and
            small-velocity factors) or ``"acrobot"`` (``tolerance(tip-to-target, (0, bound), margin=1)``).
        bound: the distance bound of the reward (reacher: target + finger radius; point_mass and acrobot:
            target radius; pendulum: ``1 - cos 8deg``; cartpole: its centring margin, 2).
        target: ``(x, y)`` target position (acrobot: world ``(x, z)``); None: read from each observation
            (reacher's last two entries) or none (pendulum, cartpole).
        shaping: weight of the dense ``-distance`` term added per step (0 for the bare task reward). The
            distance is the effector's to the target (reacher, point_mass, acrobot) or ``1 - cos(theta)``
            of the pole (pendulum, cartpole).
    """

    domain: str
    bound: float
    target: tuple[float, float] | None = None
    shaping: float = 0.0

    def __post_init__(self) -> None:
        if self.domain not in _DOMAINS:
            raise ValueError(f"domain must be one of {_DOMAINS}, got {self.domain!r}")
        if not 0 < self.bound < np.inf:
            raise ValueError(f"bound must be a finite number > 0, got {self.bound!r}")
        if not 0 <= self.shaping < np.inf:
            raise ValueError(f"shaping must be a finite number >= 0, got {self.shaping!r}")
        if self.target is not None and not np.isfinite(np.asarray(self.target, dtype=np.float64)).all():
            raise ValueError(f"target must be a finite (x, y) or None, got {self.target!r}")

    @property
    def reads_target(self) -> bool:
        """The target is the observation's last two entries (reacher)."""
        return self.target is None and self.domain not in ("pendulum", "cartpole")

    def position(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        """``(E, 2)`` world position of the effector (reacher fingertip, point mass, acrobot tip (x, z))."""
        if self.domain == "reacher":
            return fingertip(model, qpos)
        if self.domain == "acrobot":
            return _site_xz(model, qpos, "tip")
        return np.asarray(qpos, dtype=np.float64)[:, :2]

    def distance(self, model: mujoco.MjModel, qpos: np.ndarray, target: np.ndarray | None) -> np.ndarray:
        """``(E,)`` effector-to-target distance (pendulum, cartpole: ``1 - cos`` of the pole angle)."""
        if self.domain in ("pendulum", "cartpole"):
            return 1.0 - np.cos(np.asarray(qpos, dtype=np.float64)[:, -1])
        return np.linalg.norm(self.position(model, qpos) - np.asarray(target, dtype=np.float64), axis=1)

    def task(
        self,
        model: mujoco.MjModel,
        qpos: np.ndarray,
        ctrl: np.ndarray,
        target: np.ndarray | None,
        qvel: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(E,)`` the suite's own reward of states ``qpos`` ``(E, nq)`` (``qvel`` ``(E, nv)``, needed by
        cartpole) reached under ``ctrl`` ``(E, nu)``."""
        d = self.distance(model, qpos, target)
        if self.domain in ("reacher", "pendulum"):
            return (d <= self.bound).astype(np.float64)
        if self.domain == "acrobot":
            return _tolerance_gaussian(d, self.bound, 1.0)
        u = np.asarray(ctrl, dtype=np.float64)
        small = np.clip(1.0 - u**2, 0.0, 1.0)
        if self.domain == "point_mass":
            return _tolerance_gaussian(d, self.bound, self.bound) * (4.0 + small.mean(axis=1)) / 5.0
        if qvel is None:
            raise ValueError("cartpole's reward needs qvel (its small-velocity factor)")
        q, v = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
        upright = (np.cos(q[:, 1:]).mean(axis=1) + 1.0) / 2.0
        centred = (1.0 + _tolerance_gaussian(np.abs(q[:, 0]), 0.0, self.bound)) / 2.0
        slow = (1.0 + _tolerance_gaussian(np.abs(v[:, 1:]), 0.0, 5.0).min(axis=1)) / 2.0
        return upright * (4.0 + small[:, 0]) / 5.0 * slow * centred

    def score(
        self,
        model: mujoco.MjModel,
        qpos: np.ndarray,
        ctrl: np.ndarray,
        target: np.ndarray | None,
        qvel: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(E,)`` the planning score: task reward minus ``shaping * distance``."""
        r = self.task(model, qpos, ctrl, target, qvel)
        if self.shaping:
            r = r - self.shaping * self.distance(model, qpos, target)
        return r

    @classmethod
    def of_env(cls, env: gym.Env, *, shaping: float = 0.0) -> TaskReward:
        """The reward of a :class:`hlmdp.envs.dm_control_env.DMControlEnv` task (its target sizes), from the
        env's task description (:class:`hlmdp.envs.descriptions.MuJoCoTask`; the swing-ups: their model)."""
        base = env.unwrapped
        if isinstance(base, DMControlEnv) and base.domain in _SWING_UPS:
            return cls._swing_up(base, shaping)
        task = _dm_control_task(env)
        if task.region is None:  # reacher: the target is read from each observation
            return cls("reacher", task.radius, None, shaping)
        return cls("point_mass", task.region.radius, task.region.pos, shaping)

    @classmethod
    def _swing_up(cls, env: DMControlEnv, shaping: float) -> TaskReward:
        if env.obs_layout != "hlmdp" or abs(env.control_timestep - env.model.opt.timestep) > 1e-12:
            raise ValueError("a swing-up needs obs_layout='hlmdp' and one physics step per env step")
        if env.domain == "pendulum":
            return cls("pendulum", 1.0 - float(np.cos(np.deg2rad(8.0))), None, shaping)  # suite's 8 degrees
        if env.domain == "cartpole":
            return cls("cartpole", 2.0, None, shaping)
        m = env.model
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "target")
        xz = _site_xz(m, np.zeros((1, m.nq)), "target")[0]
        return cls("acrobot", float(m.site_size[i, 0]), (float(xz[0]), float(xz[1])), shaping)


def _dm_control_task(env: gym.Env) -> MuJoCoTask:
    """The task description of a dm_control reacher or point_mass env; ``ValueError`` for another env."""
    base = env.unwrapped
    if not isinstance(base, DMControlEnv) or base.domain not in ("reacher", "point_mass"):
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
        if not 0 < noise < np.inf:
            raise ValueError(f"noise must be a finite number > 0, got {noise!r}")
        if not 0 <= temperature < np.inf:
            raise ValueError(
                f"temperature must be a finite number >= 0 (0: random shooting), got {temperature!r}"
            )
        self.noise, self.temperature = float(noise), float(temperature)
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self.model = copy.deepcopy(model)  # a private copy: the env's physics is never touched
        self.reward = reward
        self.nq, self.nv, self.nu = self.model.nq, self.model.nv, self.model.nu
        self.n_obs = self.nq + self.nv + (2 if reward.reads_target else 0)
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
        if not np.isfinite(obs).all():
            raise ValueError(f"observation must be finite, got {obs.tolist()}")
        if self._pool is None:
            raise RuntimeError("MPPIPolicy is closed")
        target = obs[self.nq + self.nv :] if self.reward.reads_target else self.reward.target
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
            qvel = out[:, :, 1 + self.nq : 1 + self.nq + self.nv].reshape(N * H, self.nv)
            u = ctrl.reshape(N * H, self.nu)
            S = self.reward.score(self.model, qpos, u, target, qvel).reshape(N, H).sum(1)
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
    policy = as_policy(policy, action_space=env.action_space)  # a stable-baselines3 model or a function too
    bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0]
    if bad:
        raise ValueError(f"seeds must be integers >= 0, got {bad[0]!r}")
    seeds = [int(s) for s in seeds]
    returns, lengths, spent = np.zeros(len(seeds)), np.zeros(len(seeds), dtype=np.int64), 0.0
    for e, seed in enumerate(
        progress(seeds, desc=f"episodes ({type(policy).__name__})")
    ):  # full episodes: long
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

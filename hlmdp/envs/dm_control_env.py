"""A thin gymnasium adapter for dm_control suite tasks, so hlmdp controllers face tasks nobody here wrote.

``DMControlEnv("reacher", "easy")`` wraps ``dm_control.suite.load``. dm_control's own reward decides
success: an episode *terminates with success* on the first step whose reward reaches
``success_reward`` (default 1.0 - 1e-6; reacher's reward is 1 exactly when the fingertip is inside the
target, point_mass's when the mass is within the target radius), and is truncated at the suite's time limit.

The suite's benchmark protocol scores the return of the *whole* episode (1000 steps), which pays for
reaching fast and for staying: ``terminate_on_success=False`` never terminates, so every episode runs to
dm_control's own time limit (``ts.last()``, reported as truncation); ``info["success"]`` still flags the
steps whose reward reaches ``success_reward``.

Observation layouts:

* ``obs_layout="flat"``: dm_control's observation dict flattened in its key order.
* ``obs_layout="hlmdp"``: the layout of hlmdp's own MuJoCo envs, so one policy runs on both:
  ``[qpos(n), qvel(n)]`` for point_mass and the swing-ups (pendulum, cartpole, acrobot),
  ``[qpos(n), qvel(n), target_xy(2)]`` for reacher (``target_xy`` the target centre in world metres,
  read from ``geom_xpos``). Unlimited hinges are reported as the physics holds them (not wrapped).

:meth:`DMControlEnv.rewards_at` evaluates the suite's own reward at given states on a copy of the
physics (a cell graph's per-cell cost comes from it, so no reward is re-written by hand).

An environment the caller already holds is taken as it is: ``DMControlEnv(environment=suite.load(...))``
(or a shimmy ``DmControlCompatibilityV0`` around one) steps that ``Environment``, reads the domain from its
task, re-seeds the task's own random stream on ``reset(seed=...)`` (as ``suite.load(...,
task_kwargs={"random": seed})`` would seed it) and leaves the physics to its owner on :meth:`close`.
:func:`hlmdp_observation` builds the ``"hlmdp"`` layout from any such environment, for a raw dm_control
loop (``policy.act(hlmdp_observation(env))``); :func:`dm_environment` finds the ``Environment`` in an object.

Rendering goes through ``mujoco.Renderer`` on the task's model (dm_control's own OSMesa contexts print
exceptions at interpreter exit), and :meth:`close` frees the renderer and the physics.

:meth:`DMControlEnv.task_description` describes the task for a controller
(:class:`hlmdp.envs.descriptions.MuJoCoTask`) from the suite's own model: reacher's target is read from each
observation (radius: the reward's bound), point_mass's is the fixed disc of its reward around the target
geom; dm_control's full-episode protocol calls for the ``receding`` executor and the local controller.

Validation is that of hlmdp's own MuJoCo envs: an action of the wrong shape (a scalar for two actuators)
or with non-finite entries raises ``ValueError`` naming the expected shape; ``reset`` takes no options
(dm_control's task defines the goal) and rejects any; stepping before ``reset``, after the episode ended
(dm_control would silently start a new one) or after :meth:`close` raises ``RuntimeError``, as does
rendering after :meth:`close` (``reset`` reopens a closed env).
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Protocol

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from hlmdp.envs.descriptions import MuJoCoTask, PhaseTask
from hlmdp.envs.registry import check_box_action
from hlmdp.mujoco.scenes import DiscRegion

if TYPE_CHECKING:  # dm_control (and dm_env) load only when a dm_control env is made
    import dm_env
    from dm_control.mujoco import Physics
    from dm_control.suite.base import Task

__all__ = ["DMControlEnv", "DMEnvironment", "SuiteReward", "dm_environment", "hlmdp_observation"]

_LAYOUTS = ("flat", "hlmdp")
HLMDP_LAYOUT_DOMAINS = ("reacher", "point_mass", "pendulum", "cartpole", "acrobot")
_DESCRIBED = {"reacher": "dmc_reacher", "point_mass": "dmc_point_mass"}  # domain -> scene of its graph
# domain -> (phase-space scene, lam, horizon). lam measured on dev episodes (pendulum: 0.1 swings up late or
# never in some episodes, 0.3-1.0 alike; cartpole on its warped graph, 5-10 dev episodes each: 0.3 518,
# 1 563, 3 673, 10 691 / 632, 30 712 / 713: a large lam keeps u* near the passive dynamics, whose smoother
# cost-to-go ranks the landings near the balance better on these cells); reacher's target moves every
# episode: a 50-macro-step horizon (250 env steps, several times the longest reach) gives the average-cost
# policy's returns at a fiftieth of its iterations.
_PHASE = {
    "pendulum": ("dmc_pendulum", 0.3, None),
    "cartpole": ("dmc_cartpole", 30.0, None),
    "acrobot": ("dmc_acrobot", 1.0, None),
    "reacher": ("dmc_reacher_phase", 0.5, 50),
    "point_mass": ("dmc_point_mass_phase", 0.5, None),
}


class DMEnvironment(Protocol):
    """dm_control's ``rl.control.Environment`` (what ``dm_control.suite.load`` returns), as used here."""

    @property
    def physics(self) -> object: ...

    @property
    def task(self) -> object: ...

    def reset(self) -> dm_env.TimeStep: ...

    def step(self, action: np.ndarray) -> dm_env.TimeStep: ...

    def action_spec(self) -> object: ...

    def observation_spec(self) -> dict: ...

    def control_timestep(self) -> float: ...


def dm_environment(obj: object) -> DMEnvironment | None:
    """The dm_control ``Environment`` that ``obj`` is or wraps (a shimmy ``DmControlCompatibilityV0``, also
    under gymnasium wrappers), else None."""
    control = sys.modules.get("dm_control.rl.control")  # not imported: obj cannot be one of its envs
    if control is None:
        return None
    if isinstance(obj, control.Environment):
        return obj
    shimmy = sys.modules.get("shimmy.dm_control_compatibility")
    base = getattr(obj, "unwrapped", None)
    if shimmy is not None and isinstance(base, shimmy.DmControlCompatibilityV0):
        inner = getattr(base, "_env", None)  # where shimmy keeps the environment it wraps
        return inner if isinstance(inner, control.Environment) else None
    return None


def _domain(environment: DMEnvironment) -> str:
    """The suite domain of a loaded environment: the module of its task (``dm_control.suite.reacher``)."""
    return type(environment.task).__module__.rsplit(".", 1)[-1]


def hlmdp_observation(environment: DMEnvironment, domain: str | None = None) -> np.ndarray:
    """The ``"hlmdp"`` observation of a dm_control environment's current state, float64.

    ``[qpos(n), qvel(n)]`` for point_mass and the swing-ups (pendulum, cartpole, acrobot);
    ``[qpos(n), qvel(n), target_xy(2)]`` for reacher, ``target_xy``
    the target centre in world metres (``geom_xpos`` of the ``target`` geom): the layout of hlmdp's own
    MuJoCo envs, on which :class:`hlmdp.policies.MuJoCoLMDPPolicy` acts.

    Args:
        environment: a ``dm_control.suite.load`` environment (or a shimmy wrapper of one).
        domain: the suite domain; default read from the environment's task.
    """
    env = dm_environment(environment)
    if env is None:
        raise TypeError(f"environment must be a dm_control Environment, got {type(environment).__name__}")
    domain = _domain(env) if domain is None else domain
    if domain not in HLMDP_LAYOUT_DOMAINS:
        raise ValueError(
            f"the 'hlmdp' observation layout is defined for {', '.join(HLMDP_LAYOUT_DOMAINS)}, not {domain}"
        )
    physics = env.physics
    parts = [np.array(physics.data.qpos, dtype=np.float64), np.array(physics.data.qvel, dtype=np.float64)]
    if domain == "reacher":
        parts.append(np.array(physics.named.data.geom_xpos["target", :2], dtype=np.float64))
    return np.concatenate(parts)


class DMControlEnv(gym.Env):
    """gymnasium view of a dm_control suite task (Box actions in the actuator range)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        domain: str = "reacher",
        task: str = "easy",
        *,
        environment: DMEnvironment | None = None,
        obs_layout: str = "hlmdp",
        success_reward: float = 1.0 - 1e-6,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        from dm_control import suite  # heavy (loads every suite domain): only when a dm_control env is made

        given = None if environment is None else dm_environment(environment)
        if environment is not None and given is None:
            raise TypeError(
                "environment must be a dm_control Environment (dm_control.suite.load) or a shimmy "
                f"DmControlCompatibilityV0, got {type(environment).__name__}"
            )
        if given is not None:  # its own domain; the task name is unknown (a label only)
            domain, task = _domain(given), "loaded"
        elif (domain, task) not in suite.ALL_TASKS:
            raise ValueError(f"unknown dm_control task {domain}-{task}; e.g. reacher-easy, point_mass-easy")
        if obs_layout not in _LAYOUTS:
            raise ValueError(f"obs_layout must be one of {_LAYOUTS}, got {obs_layout!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if obs_layout == "hlmdp" and domain not in HLMDP_LAYOUT_DOMAINS:
            raise ValueError(
                f"obs_layout='hlmdp' is defined for {', '.join(HLMDP_LAYOUT_DOMAINS)} only; use 'flat'"
            )
        self.domain, self.task, self.obs_layout = domain, task, obs_layout
        self.success_reward = float(success_reward)
        if not isinstance(terminate_on_success, bool | np.bool_):
            raise TypeError(f"terminate_on_success must be a bool, got {terminate_on_success!r}")
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode, self.width, self.height = render_mode, width, height
        self._suite, self._given = suite, given
        self._env = given if given is not None else suite.load(domain, task, task_kwargs={"random": 0})
        self._renderer = None
        spec = self._env.action_spec()
        self.action_space = spaces.Box(
            spec.minimum.astype(np.float32), spec.maximum.astype(np.float32), dtype=np.float32
        )
        if given is None:
            n = self._obs(self._env.reset()).shape[0]
        else:  # from the specs: the caller's environment is not reset before its first episode
            n = self._obs_size(given)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._env.control_timestep())}
        self._started = self._ended = self._closed = False

    @property
    def physics(self):
        if self._env is None:
            raise RuntimeError(f"DMControlEnv {self.domain}-{self.task} is closed; call reset() to reopen it")
        return self._env.physics

    @property
    def model(self) -> mujoco.MjModel:
        """The task's ``mujoco.MjModel`` (dm_control's physics' own; copy it before changing it)."""
        return self.physics.model.ptr

    @property
    def control_timestep(self) -> float:
        """Simulated seconds per env step (dm_control's ``control_timestep``)."""
        return float(self._env.control_timestep())

    @property
    def reward_bound(self) -> float:
        """The distance within which dm_control's reward is (near) 1: reacher's ``tolerance`` bound is the
        target radius *plus* the finger radius; point_mass's the target radius (read from the model, so it
        follows the task: reacher-hard's target is smaller)."""
        size = self.physics.named.model.geom_size
        bound = float(size["target", 0])
        if self.domain == "reacher":
            bound += float(size["finger", 0])
        return bound

    @property
    def target_xy(self) -> np.ndarray:
        """``(2,)`` world (x, y) of the target centre this episode (``geom_xpos`` of the target geom)."""
        return np.array(self.physics.named.data.geom_xpos["target", :2], dtype=np.float64)

    def rewards_at(
        self, qpos: np.ndarray, qvel: np.ndarray | None = None, ctrl: np.ndarray | None = None
    ) -> np.ndarray:
        """``(E,)`` the suite's own ``get_reward`` at the states ``(qpos, qvel)`` ``(E, nq)``, ``(E, nv)`` with
        controls ``ctrl`` ``(E, nu)`` (default: at rest, zero control), this episode's task (its target).

        Evaluated on a copy of the physics (``mj_forward`` at each state), so the episode is untouched;
        :meth:`suite_reward` keeps one copy for many calls.
        """
        reward = self.suite_reward()
        try:
            return reward(qpos, qvel, ctrl)
        finally:
            reward.close()

    def suite_reward(self) -> SuiteReward:
        """The suite's reward of this episode's task as a :class:`SuiteReward` (one physics copy, reused)."""
        return SuiteReward(self.physics, self._env.task)

    def task_description(self) -> MuJoCoTask | PhaseTask:
        """The task for an LMDP controller of the suite's model: reacher and point_mass on their rest-state
        scenes (``dmc_reacher``, ``dmc_point_mass``), the swing-ups as :meth:`phase_task_description`.

        Raises:
            ValueError: a domain other than reacher or point_mass, the ``"flat"`` layout, or several physics
                steps per env step (the controller acts from each physics step's observation).
        """
        if self.domain in _PHASE and self.domain not in _DESCRIBED:
            return self.phase_task_description()
        if self.domain not in _DESCRIBED or self.obs_layout != "hlmdp":
            raise ValueError(
                "the MuJoCo LMDP policy runs on dm_control's reacher and point_mass with obs_layout='hlmdp' "
                f"only (got {self.domain}, obs_layout={self.obs_layout!r})"
            )
        if abs(self.control_timestep - self.model.opt.timestep) > 1e-12:
            raise ValueError("the policy needs one physics step per env step")
        kw = {"macro": False, "controller": self.domain, "executor": "receding", "local": True}
        if self.domain == "reacher":  # the target is read from each observation
            return MuJoCoTask(_DESCRIBED["reacher"], radius=self.reward_bound, **kw)
        xy = self.physics.named.model.geom_pos["target", :2]  # the mass's qpos frame: a fixed target
        disc = DiscRegion(
            (float(xy[0]), float(xy[1])), self.reward_bound, label=f"{self.domain}-{self.task} target"
        )
        return MuJoCoTask(_DESCRIBED["point_mass"], region=disc, **kw)

    def phase_task_description(self) -> PhaseTask:
        """The task of the suite's own reward on the domain's phase-space scene (any of :data:`_PHASE`'s
        domains): the average-cost LMDP of cell cost ``1 - r`` (reacher: a finite horizon, its target read
        from each observation).

        Raises:
            ValueError: another domain, the ``"flat"`` layout, or several physics steps per env step.
        """
        if self.domain not in _PHASE or self.obs_layout != "hlmdp":
            raise ValueError(
                f"the phase-space LMDP policy runs on dm_control's {', '.join(_PHASE)} with "
                f"obs_layout='hlmdp' only (got {self.domain}, obs_layout={self.obs_layout!r})"
            )
        if abs(self.control_timestep - self.model.opt.timestep) > 1e-12:
            raise ValueError("the policy needs one physics step per env step")
        scene, lam, horizon = _PHASE[self.domain]
        target = self.domain == "reacher"
        return PhaseTask(scene, self.suite_reward, lam, horizon=horizon, target_in_obs=target)

    def set_task(self, options: dict) -> None:
        """dm_control's task is its own: ``ValueError`` for any task option."""
        if options:
            raise ValueError(
                f"dm_control tasks take no options: the suite draws the target (got {sorted(options)})"
            )

    def _obs_size(self, environment: DMEnvironment) -> int:
        if self.obs_layout == "flat":
            return sum(int(np.prod(v.shape, dtype=np.int64)) for v in environment.observation_spec().values())
        m = self.model
        return m.nq + m.nv + (2 if self.domain == "reacher" else 0)

    def _obs(self, ts: dm_env.TimeStep) -> np.ndarray:
        if self.obs_layout == "flat":
            return np.concatenate([np.ravel(v) for v in ts.observation.values()]).astype(np.float64)
        return hlmdp_observation(self._env, self.domain)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options:
            raise ValueError(
                f"DMControlEnv takes no reset options (dm_control's {self.domain}-{self.task} task sets the "
                f"goal), got {sorted(options)}"
            )
        super().reset(seed=seed)
        if self._given is not None:
            self._env = self._given
            if seed is not None:  # in place: the stream suite.load(..., task_kwargs={"random": seed}) starts
                self._env.task.random.seed(int(seed))
        elif seed is not None or self._env is None:
            # a fresh task RNG: dm_control draws the initial state and the target from it
            self.close()
            random = None if seed is None else int(seed)
            self._env = self._suite.load(self.domain, self.task, task_kwargs={"random": random})
        ts = self._env.reset()
        self._started, self._ended, self._closed = True, False, False
        return self._obs(ts), {"success": False, "is_success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        out = self._step(self._checked_action(action))
        self._ended = bool(out[2] or out[3])
        return out

    def _checked_action(self, action: np.ndarray) -> np.ndarray:
        """``action`` as float64 in the actuator range; ``RuntimeError`` when no episode is running."""
        if self._closed:
            raise RuntimeError(f"DMControlEnv {self.domain}-{self.task} is closed; call reset() to reopen it")
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated); call reset() before step()")
        a = check_box_action(action, self.action_space)
        return a

    def _step(self, action: np.ndarray):
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        ts = self._env.step(action)
        reward = float(ts.reward or 0.0)
        success = reward >= self.success_reward
        terminated = success and self.terminate_on_success
        truncated = bool(ts.last()) and not terminated
        return self._obs(ts), reward, terminated, truncated, {"success": success, "is_success": success}

    def render(self):
        if self._closed:
            raise RuntimeError(f"DMControlEnv {self.domain}-{self.task} is closed; call reset() to reopen it")
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.physics.model.ptr, self.height, self.width)
        self._renderer.update_scene(self.physics.data.ptr, camera=0)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if getattr(self, "_env", None) is not None:
            if self._given is None:  # an environment the caller gave stays theirs
                self._env.physics.free()
            self._env = None
        self._closed = True


class SuiteReward:
    """A dm_control task's own ``get_reward`` at given states, on a private copy of the physics.

    The copy is taken once (so it holds the task's target of that moment) and reused by every call; the
    env's physics is never touched. Call :meth:`close` to free the copy.
    """

    def __init__(self, physics: Physics, task: Task) -> None:
        self._physics = physics.copy(share_model=True)
        self._task = task
        m = self._physics.model
        self.nq, self.nv, self.nu = int(m.nq), int(m.nv), int(m.nu)

    def __call__(
        self, qpos: np.ndarray, qvel: np.ndarray | None = None, ctrl: np.ndarray | None = None
    ) -> np.ndarray:
        """``(E,)`` rewards at ``qpos`` ``(E, nq)`` with ``qvel`` ``(E, nv)`` and ``ctrl`` ``(E, nu)`` (default 0)."""
        if self._physics is None:
            raise RuntimeError("SuiteReward is closed")
        qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        E = len(qpos)
        qvel = np.zeros((E, self.nv)) if qvel is None else np.atleast_2d(np.asarray(qvel, dtype=np.float64))
        ctrl = np.zeros((E, self.nu)) if ctrl is None else np.atleast_2d(np.asarray(ctrl, dtype=np.float64))
        for name, a, k in (("qpos", qpos, self.nq), ("qvel", qvel, self.nv), ("ctrl", ctrl, self.nu)):
            if a.shape != (E, k) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite with shape ({E}, {k}), got {a.shape}")
        phys = self._physics
        m, d = phys.model.ptr, phys.data.ptr
        out = np.empty(E)
        for i in range(E):  # the suite's reward is a per-physics Python function: one state at a time
            d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl[i]
            mujoco.mj_forward(m, d)
            out[i] = float(self._task.get_reward(phys))
        return out

    def close(self) -> None:
        if self._physics is not None:
            self._physics.free()
            self._physics = None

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
  ``[qpos(n), qvel(n)]`` for point_mass, ``[qpos(n), qvel(n), target_xy(2)]`` for reacher
  (``target_xy`` the target centre in world metres, read from ``geom_xpos``).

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

from typing import TYPE_CHECKING

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from hlmdp.envs.descriptions import MuJoCoTask
from hlmdp.envs.registry import check_box_action
from hlmdp.mujoco.scenes import DiscRegion

if TYPE_CHECKING:  # dm_control (and dm_env) load only when a dm_control env is made
    import dm_env

__all__ = ["DMControlEnv"]

_LAYOUTS = ("flat", "hlmdp")
_DESCRIBED = {"reacher": "dmc_reacher", "point_mass": "dmc_point_mass"}  # domain -> scene of its graph


class DMControlEnv(gym.Env):
    """gymnasium view of a dm_control suite task (Box actions in the actuator range)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        domain: str = "reacher",
        task: str = "easy",
        *,
        obs_layout: str = "hlmdp",
        success_reward: float = 1.0 - 1e-6,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        from dm_control import suite  # heavy (loads every suite domain): only when a dm_control env is made

        if (domain, task) not in suite.ALL_TASKS:
            raise ValueError(f"unknown dm_control task {domain}-{task}; e.g. reacher-easy, point_mass-easy")
        if obs_layout not in _LAYOUTS:
            raise ValueError(f"obs_layout must be one of {_LAYOUTS}, got {obs_layout!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if obs_layout == "hlmdp" and domain not in ("reacher", "point_mass"):
            raise ValueError("obs_layout='hlmdp' is defined for reacher and point_mass only; use 'flat'")
        self.domain, self.task, self.obs_layout = domain, task, obs_layout
        self.success_reward = float(success_reward)
        if not isinstance(terminate_on_success, bool | np.bool_):
            raise TypeError(f"terminate_on_success must be a bool, got {terminate_on_success!r}")
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode, self.width, self.height = render_mode, width, height
        self._suite = suite
        self._env = suite.load(domain, task, task_kwargs={"random": 0})
        self._renderer = None
        spec = self._env.action_spec()
        self.action_space = spaces.Box(
            spec.minimum.astype(np.float32), spec.maximum.astype(np.float32), dtype=np.float32
        )
        ts = self._env.reset()
        n = self._obs(ts).shape[0]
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

    def task_description(self) -> MuJoCoTask:
        """The task for an LMDP controller of the suite's model (scenes ``dmc_reacher``, ``dmc_point_mass``).

        Raises:
            ValueError: a domain other than reacher or point_mass, the ``"flat"`` layout, or several physics
                steps per env step (the controller acts from each physics step's observation).
        """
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

    def set_task(self, options: dict) -> None:
        """dm_control's task is its own: ``ValueError`` for any task option."""
        if options:
            raise ValueError(
                f"dm_control tasks take no options: the suite draws the target (got {sorted(options)})"
            )

    def _obs(self, ts: dm_env.TimeStep) -> np.ndarray:
        if self.obs_layout == "flat":
            return np.concatenate([np.ravel(v) for v in ts.observation.values()]).astype(np.float64)
        d = self.physics.data
        parts = [np.array(d.qpos, dtype=np.float64), np.array(d.qvel, dtype=np.float64)]
        if self.domain == "reacher":
            parts.append(np.array(self.physics.named.data.geom_xpos["target", :2], dtype=np.float64))
        return np.concatenate(parts)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options:
            raise ValueError(
                f"DMControlEnv takes no reset options (dm_control's {self.domain}-{self.task} task sets the "
                f"goal), got {sorted(options)}"
            )
        super().reset(seed=seed)
        if seed is not None or self._env is None:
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
            self._env.physics.free()
            self._env = None
        self._closed = True

"""Gymnasium environments on hlmdp's MuJoCo scenes (``mjcf/``, :data:`hlmdp.mujoco.scenes.SCENES`).

:class:`MuJoCoEnv` owns the physics (the model, stepping, spaces, rendering, the episode's start); its
subclasses own the task, the observation and the start distribution: :class:`PointMassEnv` for the
point-mass scenes (``point_mass_four_rooms``, ``point_mass_open``) and :class:`ReacherEnv` for the
reachers (``reacher2``, ``reacher3``; ``reacher4`` has the env but no registered id). ``MuJoCoEnv(scene)`` builds the subclass of the scene, so every id
is registered with the one entry point. Each scene comes in two flavours:

* ``macro=False`` (ids ``hlmdp/<Name>-v0``): one env step = one physics step (``model.opt.timestep``
  = 0.02 s) with ``ctrl = action``.
* ``macro=True`` (ids ``hlmdp/<Name>Macro-v0``): one env step = one macro-step of the scene's
  discretisation: the action held for ``hold`` physics steps, then ``brake`` steps of zero control
  (point mass 10 + 15, reachers 5 + 30; :class:`hlmdp.mujoco.scenes.Scene`). This is exactly the
  transition the cell graph of :func:`hlmdp.mujoco.discretise.discretise` was sampled from.

Spaces: actions ``Box(ctrlrange)`` (float32, one entry per actuator; clipped to the range). Observations
(float64, unbounded Box):

* point mass: ``[qpos(2), qvel(2)]`` (x, y in metres and their velocities);
* reachers: ``[qpos(n), qvel(n), target_xy(2)]``, ``target_xy`` the target centre in world metres.
  ``reacher2`` is the same arm as dm_control's reacher (same links, gears, damping, timestep; the physics
  agrees to the last bit), so a policy for one runs on ``DMControlEnv("reacher", ..., obs_layout="hlmdp")``.
  The shoulder angle is not wrapped (as in dm_control).

Rewards: ``-dt`` per step (minus the simulated seconds the step took: ``-0.02`` per physics step,
``-(hold + brake) * 0.02`` per macro-step), so both flavours give the same return for the same motion.
An episode *terminates with success* (``info["success"] = info["is_success"] = True``) at the first step
after which the true state lies in the goal region (``region.contains``: the point-mass position in a box,
the fingertip body ``finger`` within ``radius`` of the target centre); it is truncated after ``max_steps``
steps (default 25 s simulated for the point mass, 20 s for the reachers -- dm_control's reacher time limit
-- i.e. 1250 / 1000 physics steps or 50 / 28 macro-steps). The ids register that limit as gymnasium's
``max_episode_steps`` (``gym.make(id, max_episode_steps=N)`` changes it).

Tasks (:class:`PointMassEnv`: a goal region; :class:`ReacherEnv`: a target disc, by default a new random
one every episode) are set at construction, through ``reset(options=...)`` or with
:meth:`MuJoCoEnv.set_task` (the task alone: the env's random stream and state stay as they are); they stay
in force until changed. Both take ``"start"``, the start ``qpos`` of one episode (at rest); default starts are
drawn from the env's seeded ``np_random``, never inside the goal. :meth:`MuJoCoEnv.task_description` gives
the task to a controller (:class:`hlmdp.envs.descriptions.MuJoCoTask`).

A state whose physics diverges (velocities so large that MuJoCo resets the data to the model's
reset pose, e.g. after writing ``qvel = 1e300`` into ``data``) ends the episode as truncated, with
``info["diverged"] = True`` and a ``UserWarning``: the observation after it is the reset pose, not the
motion. MuJoCo's own warning is captured (no ``MUJOCO_LOG.TXT`` in the working folder).

A bad option (unknown key or task name, a goal box outside the arena or entirely inside a wall, a target
the fingertip cannot reach, a start in a wall or in the goal) raises ``ValueError``.

Construction compiles each scene once per process (the compiled ``MjModel`` is cached and copied per env).
"""

from __future__ import annotations

import copy
import functools
import warnings
from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from hlmdp.envs.descriptions import MuJoCoTask
from hlmdp.envs.registry import MUJOCO_SCENES, check_box_action, check_max_steps
from hlmdp.mujoco.cells import wall_boxes
from hlmdp.mujoco.scenes import BoxRegion, Region, TargetRegion, UnionRegion, fingertip, load_model
from hlmdp.mujoco.scenes import scene as get_scene
from hlmdp.mujoco.simulator import capture_mujoco_warnings, is_instability

__all__ = ["MuJoCoEnv", "PointMassEnv", "ReacherEnv"]


_REACHER_RADIUS = 0.05
_TARGET_DIST = (0.05, 0.20)  # dm_control reacher: target distance from the origin, uniform


@functools.cache
def _compiled(scene_name: str) -> mujoco.MjModel:
    """The compiled render model of a scene (compiled once per process; callers copy it)."""
    return load_model(scene_name, render=True)


@functools.cache
def _reach_samples(scene_name: str) -> np.ndarray:
    """``(20000, 2)`` fingertip positions of uniformly random joint angles (to tell reachable targets)."""
    s = get_scene(scene_name)
    rng = np.random.default_rng(0)
    q = rng.uniform(s.lo, s.hi, size=(20000, len(s.lo)))
    return fingertip(_compiled(scene_name), q)


class MuJoCoEnv(gym.Env):
    """Gymnasium env over a MuJoCo scene (module docstring): the physics, shared by every scene.

    ``MuJoCoEnv(scene, ...)`` returns the scene's subclass (:class:`PointMassEnv`, :class:`ReacherEnv`),
    which owns the task (:meth:`set_task`), the observation and the start distribution.

    Args:
        scene: a key of :data:`hlmdp.envs.registry.MUJOCO_SCENES`.
        macro: one env step = one macro-step (``hold`` + ``brake`` physics steps) instead of one physics step.
        goal, goal_box, target, radius: the initial task, as the ``reset`` options of the same names.
        max_steps: step limit (truncation). ``"default"``: the scene's time limit in env steps (the one its
            id registers); an int: that many steps; ``None``: no limit of the env's own -- the registered
            ids use this, so the ``TimeLimit`` wrapper of ``gymnasium.make`` truncates at ``max_episode_steps``.
        render_mode: ``None`` or ``"rgb_array"`` (``mujoco.Renderer`` from the scene's ``fixed`` camera).
        width, height: frame size.
        shadows, reflections: the costly render flags, off by default as in :func:`hlmdp.mujoco.render.
            render_frames` (under OSMesa at 320x240: ~125 frames/s off, ~45 on).
        terminate_on_success: end the episode on success; False: run on (``info["success"]`` still flags
            the steps in the goal), as dm_control's full-episode protocol does.

    Attributes:
        model, data: the env's own ``mujoco.MjModel`` / ``MjData``.
        scene: the :class:`~hlmdp.mujoco.scenes.Scene`.
        kind: ``"point_mass"`` or ``"reacher"``.
        region: the current goal region (``contains(model, qpos)`` judges success).
        hold, brake: the macro-step; dt: simulated seconds per env step.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 50}
    kind: ClassVar[str] = ""
    OPTIONS: ClassVar[frozenset[str]] = frozenset({"start"})  # reset options (the subclass adds its task's)
    EXTRA_OBS: ClassVar[int] = 0  # observation entries after [qpos, qvel]

    def __new__(cls, scene: str = "point_mass_four_rooms", *args: object, **kwargs: object) -> MuJoCoEnv:
        if cls is MuJoCoEnv:  # dispatch to the scene's subclass (one entry point serves every id)
            if scene not in MUJOCO_SCENES:
                raise ValueError(f"unknown scene {scene!r}; choose one of {sorted(MUJOCO_SCENES)}")
            cls = _ENV_KINDS[MUJOCO_SCENES[scene].kind]
        return super().__new__(cls)

    def __init__(
        self,
        scene: str = "point_mass_four_rooms",
        *,
        macro: bool = False,
        goal: str | list[str] | None = None,
        goal_box: tuple | None = None,
        target: str | tuple[float, float] | None = None,
        radius: float | None = None,
        max_steps: int | str | None = "default",
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        shadows: bool = False,
        reflections: bool = False,
        terminate_on_success: bool = True,
    ) -> None:
        if scene not in MUJOCO_SCENES or MUJOCO_SCENES[scene].kind != self.kind:
            raise ValueError(f"unknown {self.kind} scene {scene!r}; choose one of {sorted(MUJOCO_SCENES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.scene_name = scene
        self.scene = get_scene(scene)
        self.macro = bool(macro)
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self.shadows, self.reflections = bool(shadows), bool(reflections)
        if not isinstance(terminate_on_success, bool | np.bool_):
            raise TypeError(f"terminate_on_success must be a bool, got {terminate_on_success!r}")
        self.terminate_on_success = bool(terminate_on_success)
        self.model = copy.deepcopy(_compiled(scene))  # own copy: the reacher target geom is moved per task
        self.data = mujoco.MjData(self.model)
        self.hold, self.brake = self.scene.hold, self.scene.brake
        ts = float(self.model.opt.timestep)
        self.dt = ts * (self.hold + self.brake) if self.macro else ts
        limit = MUJOCO_SCENES[scene].seconds
        self.max_steps: int | None = check_max_steps(max_steps, int(np.floor(limit / self.dt + 1e-9)))
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        cr = self.model.actuator_ctrlrange
        self.action_space = spaces.Box(
            cr[:, 0].astype(np.float32), cr[:, 1].astype(np.float32), dtype=np.float32
        )
        self.nq = self.model.nq
        n_obs = 2 * self.nq + self.EXTRA_OBS
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self._lo, self._hi = np.array(self.scene.lo), np.array(self.scene.hi)
        self._renderer = None
        self._steps = 0
        self._started = False
        self.region: Region | None = None
        init = {
            k: v for k, v in (("goal", goal), ("goal_box", goal_box), ("target", target)) if v is not None
        }
        if radius is not None:
            init["radius"] = radius
        self._init_task(init)

    # ---------------------------------------------------------------------- the subclass's part
    def _init_task(self, init: dict) -> None:
        """Set up the task state and apply the constructor's task options ``init`` (or the default task)."""
        raise NotImplementedError

    def set_task(self, options: dict) -> None:
        """Apply the task options of :meth:`reset` (the subclass's keys) without resetting the episode: the
        env's random stream and state stay as they are. ``ValueError`` for an unknown option."""
        self._check_options(options)
        self._set_task(options)

    def _set_task(self, options: dict) -> None:
        raise NotImplementedError

    def task_description(self) -> MuJoCoTask:
        """The current task, as an LMDP controller of the scene's cell graph needs it."""
        raise NotImplementedError

    def _check_options(self, options: dict) -> None:
        unknown = set(options) - self.OPTIONS
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)} for {self.scene_name}; known: {sorted(self.OPTIONS)}"
            )

    def _new_episode(self) -> None:
        """Per-episode task changes at :meth:`reset`, drawn from ``np_random`` (default: none)."""

    def _start_margin(self) -> float:
        """Distance default starts keep from the grid bounds."""
        return 0.0

    def _allowed(self, q: np.ndarray) -> np.ndarray:
        """``(E,)`` bool: which ``(E, nq)`` positions are possible starts (besides being outside the goal)."""
        return np.ones(len(q), dtype=bool)

    def _obs(self) -> np.ndarray:
        return np.concatenate(
            [np.array(self.data.qpos, dtype=np.float64), np.array(self.data.qvel, dtype=np.float64)]
        )

    # -------------------------------------------------------------------------------- starts
    def _named(self, name: object) -> Region:
        tasks = self.scene.tasks
        if not isinstance(name, str) or name not in tasks:
            raise ValueError(f"unknown goal {name!r} for {self.scene_name}; known goals: {sorted(tasks)}")
        return tasks[name]

    def _random_start(self) -> np.ndarray:
        rng, m = self.np_random, self._start_margin()
        for _ in range(100):  # rejection sampling, 64 candidates a round
            q = rng.uniform(self._lo + m, self._hi - m, size=(64, self.nq))
            ok = ~self.region.contains(self.model, q) & self._allowed(q)
            if ok.any():
                return q[np.argmax(ok)]
        raise ValueError(f"no start outside the goal {self.region.label!r} was found")

    def _given_start(self, start: object) -> np.ndarray:
        try:
            q = np.asarray(start, dtype=np.float64).reshape(self.nq)
        except (TypeError, ValueError):
            raise ValueError(f"start must be a qpos of length {self.nq}, got {start!r}") from None
        if not self._allowed(q[None])[0]:
            raise ValueError(f"start {q.tolist()} is in a wall or outside the arena")
        limited = ~np.array(self.scene.wrap)
        if np.any(limited & ((q < self._lo) | (q > self._hi))):
            raise ValueError(
                f"start {q.tolist()} is outside the joint range {self._lo.tolist()}..{self._hi.tolist()}"
            )
        if self.region.contains(self.model, q)[0]:
            raise ValueError(f"start {q.tolist()} is already in the goal")
        return q

    # -------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        self._check_options(options)
        self._set_task(options)
        self._new_episode()
        q = self._given_start(options["start"]) if "start" in options else self._random_start()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self._started = True
        return self._obs(), {"success": False, "is_success": False, "steps": 0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = check_box_action(action, self.action_space)
        diverged = self._diverged(np.clip(a, self.action_space.low, self.action_space.high))
        self._steps += 1
        success = bool(self.region.contains(self.model, self.data.qpos)[0]) and not diverged
        over = self.max_steps is not None and self._steps >= self.max_steps
        terminated = success and self.terminate_on_success
        truncated = (not terminated) and (over or diverged)
        info = {"success": success, "is_success": success, "steps": self._steps}
        if diverged:
            info["diverged"] = True
        return self._obs(), -self.dt, terminated, truncated, info

    def _diverged(self, ctrl: np.ndarray) -> bool:
        """:meth:`_advance`; True (with a ``UserWarning``) if the physics diverged and MuJoCo reset it
        (MuJoCo's bad-qpos/qvel/qacc warning counters rose, or a state is not finite), so the observation is
        the reset pose."""
        d = self.data
        bad = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                mujoco.mjtWarning.mjWARN_BADQACC)]  # fmt: skip
        before = [d.warning[w].number for w in bad]
        with capture_mujoco_warnings() as said:
            self._advance(ctrl)
        reset = any(d.warning[w].number > n for w, n in zip(bad, before, strict=True))
        finite = np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
        if not reset and finite and not any(is_instability(m) for m in said):
            return False
        why = f" (MuJoCo: {said[0].strip()})" if said else ""
        warnings.warn(
            f"{self.scene_name}: the physics diverged and MuJoCo reset the state{why}; the episode is "
            "truncated with info['diverged'] = True",
            UserWarning,
            stacklevel=3,
        )
        return True

    def _advance(self, ctrl: np.ndarray) -> None:
        """One env step of the physics: a macro-step (hold, then brake) or one physics step."""
        m, d = self.model, self.data
        d.ctrl[:] = ctrl
        if self.macro:
            mujoco.mj_step(m, d, nstep=self.hold)
            d.ctrl[:] = 0.0
            if self.brake:
                mujoco.mj_step(m, d, nstep=self.brake)
        else:
            mujoco.mj_step(m, d)

    def render(self):
        if self.render_mode != "rgb_array":
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            # the scene (and its flags) persists across update_scene calls: set the flags once
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.reflections
        self._renderer.update_scene(self.data, camera="fixed")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class PointMassEnv(MuJoCoEnv):
    """A point mass in a walled arena; observation ``[qpos(2), qvel(2)]``; the goal is a region of the floor.

    Task options: ``goal`` -- a task name of the scene (``"corner"``, ``"corner_bl"``, four rooms also
    ``"room_tl"``) or a list of names, their union (OR) -- or ``goal_box`` (``((x_lo, y_lo), (x_hi, y_hi))``
    in metres); default ``"corner"`` (top-right 3 x 3 cells). Default starts: uniform at rest in the free part
    of the arena, a mass radius off every wall.
    """

    kind: ClassVar[str] = "point_mass"
    OPTIONS: ClassVar[frozenset[str]] = frozenset({"goal", "goal_box", "start"})

    def _init_task(self, init: dict) -> None:
        self._walls = wall_boxes(self.model) if self.scene.walls else np.zeros((0, 4))
        self.set_task(init or {"goal": "corner"})

    def task_description(self) -> MuJoCoTask:
        """A fixed goal region (:attr:`region`); the point mass's local controller."""
        return MuJoCoTask(self.scene_name, self.macro, region=self.region, controller="point_mass")

    def _set_task(self, options: dict) -> None:
        given = [k for k in ("goal", "goal_box") if k in options]
        if len(given) > 1:
            raise ValueError("give 'goal' or 'goal_box', not both")
        if given == ["goal"]:
            self.region = self._goal_region(options["goal"])
        elif given == ["goal_box"]:
            self.region = self._box_region(options["goal_box"])

    def _goal_region(self, g: str | list[str] | tuple[str, ...]) -> Region:
        names = [g] if isinstance(g, str) else list(g) if isinstance(g, list | tuple) else [g]
        if not names:
            raise ValueError("goal: an empty list of goal names")
        parts = [self._named(n) for n in names]
        return parts[0] if len(parts) == 1 else UnionRegion(tuple(parts), " OR ".join(names))

    def _box_region(self, box: tuple) -> BoxRegion:
        try:
            lo, hi = (np.asarray(v, dtype=np.float64).reshape(2) for v in box)
        except (TypeError, ValueError):
            raise ValueError(f"goal_box must be ((x_lo, y_lo), (x_hi, y_hi)), got {box!r}") from None
        if not np.all(lo < hi) or np.any(lo < self._lo) or np.any(hi > self._hi):
            raise ValueError(
                f"goal_box {lo.tolist()}..{hi.tolist()} must have lo < hi inside the arena "
                f"{self._lo.tolist()}..{self._hi.tolist()}"
            )
        g = np.stack(np.meshgrid(*[np.linspace(lo[k], hi[k], 9) for k in range(2)]), -1).reshape(-1, 2)
        if not self._allowed(g).any():
            raise ValueError(f"goal_box {lo.tolist()}..{hi.tolist()} lies inside a wall")
        return BoxRegion(tuple(lo), tuple(hi), "goal box")

    def _allowed(self, q: np.ndarray) -> np.ndarray:
        """``(E,)`` bool: the mass centre can be at ``q`` (inside the arena, a mass radius off every wall)."""
        xy = np.atleast_2d(q)
        m = self.scene.margin
        ok = np.all((xy >= self._lo + m) & (xy <= self._hi - m), axis=1)
        if len(self._walls):
            c, h = self._walls[None, :, :2], self._walls[None, :, 2:] + m
            ok &= ~np.any(np.all(np.abs(xy[:, None, :] - c) < h, axis=2), axis=1)
        return ok

    def _start_margin(self) -> float:
        return self.scene.margin


class ReacherEnv(MuJoCoEnv):
    """A planar reacher; observation ``[qpos(n), qvel(n), target_xy(2)]``; the goal is a disc of the target.

    Task options: ``target`` -- the target centre ``(x, y)``, or ``"random"`` (the default: a new target
    every episode from dm_control's distribution, uniform angle and distance uniform in [0.05, 0.20]);
    ``goal`` -- a task name of the scene (``"target"``, ``"target_b"``: fixed targets); ``radius`` -- the
    success radius (default 0.05, dm_control's easy target size). Default starts: uniform joint angles
    within the grid bounds.

    Attributes:
        random_target: a new target is drawn at every :meth:`reset`.
        radius: the success radius.
    """

    kind: ClassVar[str] = "reacher"
    OPTIONS: ClassVar[frozenset[str]] = frozenset({"goal", "target", "radius", "start"})
    EXTRA_OBS: ClassVar[int] = 2

    def _init_task(self, init: dict) -> None:
        self._target_gid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "target")
        self.random_target = False
        self.radius = _REACHER_RADIUS
        self.set_task(init if ({"goal", "target"} & set(init)) else {**init, "target": "random"})

    def task_description(self) -> MuJoCoTask:
        """A target read from each observation, of :attr:`radius`; the reacher's local controller."""
        return MuJoCoTask(self.scene_name, self.macro, radius=self.radius, controller="reacher")

    def _set_task(self, options: dict) -> None:
        if "radius" in options:
            r = options["radius"]
            if isinstance(r, bool) or not isinstance(r, int | float | np.floating) or not r > 0:
                raise ValueError(f"radius must be a positive number, got {r!r}")
            self.radius = float(r)
        if "goal" in options and "target" in options:
            raise ValueError("give 'goal' or 'target', not both")
        if "goal" in options:
            t = self._named(options["goal"])
            self.random_target, self.radius = False, float(t.radius)
            self._place_target(np.array(t.pos))
        elif "target" in options:
            self._set_target(options["target"])
        elif "radius" in options and self.region is not None:  # a new radius for the current target
            self._place_target(np.array(self.region.pos))

    def _set_target(self, t: str | tuple[float, float]) -> None:
        if isinstance(t, str):
            if t != "random":
                raise ValueError(f"target must be (x, y) or 'random', got {t!r}")
            self.random_target = True
            return
        try:
            xy = np.asarray(t, dtype=np.float64).reshape(2)
        except (TypeError, ValueError):
            raise ValueError(f"target must be (x, y) or 'random', got {t!r}") from None
        self.random_target = False
        self._place_target(xy)

    def _place_target(self, xy: np.ndarray) -> None:
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"target must be finite, got {xy.tolist()}")
        tips = _reach_samples(self.scene_name)
        if not np.any(np.hypot(*(tips - xy).T) <= self.radius):
            raise ValueError(
                f"target {xy.tolist()} (radius {self.radius}) is out of the fingertip's reach in {self.scene_name}"
            )
        self.region = TargetRegion((float(xy[0]), float(xy[1])), self.radius)
        if self._target_gid >= 0:
            self.model.geom_pos[self._target_gid, :2] = xy
            self.model.geom_size[self._target_gid, 0] = self.radius

    def _new_episode(self) -> None:
        if not self.random_target:
            return
        for _ in range(100):
            angle = self.np_random.uniform(0, 2 * np.pi)
            dist = self.np_random.uniform(*_TARGET_DIST)
            try:
                self._place_target(dist * np.array([np.cos(angle), np.sin(angle)]))
                return
            except ValueError:  # an unreachable draw (reacher3's annulus): draw again
                continue

    def _obs(self) -> np.ndarray:
        return np.concatenate([super()._obs(), np.array(self.region.pos, dtype=np.float64)])


_ENV_KINDS: dict[str, type[MuJoCoEnv]] = {"point_mass": PointMassEnv, "reacher": ReacherEnv}

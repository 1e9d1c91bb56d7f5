"""The gymnasium ids of hlmdp and their registration.

The grid ids build :class:`hlmdp.envs.grid.GridEnv`, the dm_control ids
:class:`hlmdp.envs.dm_control_env.DMControlEnv` and the MuJoCo ids :class:`hlmdp.envs.mujoco_env.MuJoCoEnv`
(named by entry-point strings: registering builds no domain and compiles no model).

The time limit lives in the registry, as for gymnasium's own envs: each grid and MuJoCo id is registered
with ``max_episode_steps`` (:data:`MAX_EPISODE_STEPS`) and built with ``max_steps=None``, so
``gymnasium.make`` adds the ``TimeLimit`` wrapper, ``gym.make(id, max_episode_steps=N)`` shortens or
lengthens episodes, and ``TimeAwareObservation`` reads the limit from the spec.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np

__all__ = [
    "DMC_ENV_IDS",
    "GRID_ENV_IDS",
    "MAX_EPISODE_STEPS",
    "MUJOCO_ENV_IDS",
    "MUJOCO_SCENES",
    "SceneEnv",
    "check_box_action",
    "check_max_steps",
    "register_envs",
]

# id -> kwargs of hlmdp.envs.grid:GridEnv
GRID_ENV_IDS: dict[str, dict[str, Any]] = {
    "hlmdp/FourRooms-v0": {"domain": "four_rooms"},
    "hlmdp/Ring-v0": {"domain": "ring"},
    "hlmdp/Taxi-v0": {"domain": "taxi"},
    "hlmdp/NestedRooms-v0": {"domain": "nested_rooms"},
    "hlmdp/Hairpin-v0": {"domain": "hairpin"},
    "hlmdp/City-v0": {"domain": "city"},
}


# id -> kwargs of hlmdp.envs.dm_control_env:DMControlEnv (dm_control's own suite tasks, its reward decides success)
DMC_ENV_IDS: dict[str, dict[str, Any]] = {
    "hlmdp/DMC-reacher-easy-v0": {"domain": "reacher", "task": "easy"},
    "hlmdp/DMC-reacher-hard-v0": {"domain": "reacher", "task": "hard"},
    "hlmdp/DMC-point_mass-easy-v0": {"domain": "point_mass", "task": "easy"},
}

# id -> kwargs of hlmdp.envs.mujoco_env:MuJoCoEnv. "...-v0": one env step = one physics step (0.02 s);
# "...Macro-v0": one env step = one macro-step of the scene's discretisation (hold + brake physics steps).
MUJOCO_ENV_IDS: dict[str, dict[str, Any]] = {
    f"hlmdp/{name}{flavour}-v0": {"scene": scene, "macro": flavour == "Macro"}
    for name, scene in (
        ("PointMassFourRooms", "point_mass_four_rooms"),
        ("PointMassOpen", "point_mass_open"),
        ("Reacher2", "reacher2"),
        ("Reacher3", "reacher3"),
    )
    for flavour in ("", "Macro")
}


@dataclass(frozen=True)
class SceneEnv:
    """How a MuJoCo scene is an env: its :class:`~hlmdp.envs.mujoco_env.MuJoCoEnv` subclass and time limit.

    Attributes:
        kind: ``"point_mass"`` or ``"reacher"``: the subclass of the scene.
        seconds: episode time limit in simulated seconds.
    """

    kind: str
    seconds: float


# scene -> its env (hlmdp.envs.mujoco_env.MuJoCoEnv); reacher4 has the env but no registered id
MUJOCO_SCENES: dict[str, SceneEnv] = {
    "point_mass_four_rooms": SceneEnv("point_mass", 25.0),
    "point_mass_open": SceneEnv("point_mass", 25.0),
    "reacher2": SceneEnv("reacher", 20.0),
    "reacher3": SceneEnv("reacher", 20.0),
    "reacher4": SceneEnv("reacher", 20.0),
}

# id -> default episode length in env steps, registered as gymnasium's ``max_episode_steps`` (the TimeLimit
# wrapper of gymnasium.make truncates; gym.make(id, max_episode_steps=N) changes it). These ids are built with
# max_steps=None (no cap of their own). Grid: the domain's length (hlmdp.envs.grid.ENV_DOMAINS); MuJoCo:
# floor(the scene's seconds / env-step dt) (MUJOCO_SCENES). The dm_control ids keep the
# suite's own time limit.
MAX_EPISODE_STEPS: dict[str, int] = {
    "hlmdp/FourRooms-v0": 100,
    "hlmdp/Ring-v0": 500,
    "hlmdp/Taxi-v0": 200,
    "hlmdp/NestedRooms-v0": 500,
    "hlmdp/Hairpin-v0": 1000,
    "hlmdp/City-v0": 1000,
    "hlmdp/PointMassFourRooms-v0": 1250,
    "hlmdp/PointMassFourRoomsMacro-v0": 50,
    "hlmdp/PointMassOpen-v0": 1250,
    "hlmdp/PointMassOpenMacro-v0": 50,
    "hlmdp/Reacher2-v0": 1000,
    "hlmdp/Reacher2Macro-v0": 28,
    "hlmdp/Reacher3-v0": 1000,
    "hlmdp/Reacher3Macro-v0": 71,
}

_ENTRY_POINTS = (
    (GRID_ENV_IDS, "hlmdp.envs.grid:GridEnv"),
    (DMC_ENV_IDS, "hlmdp.envs.dm_control_env:DMControlEnv"),
    (MUJOCO_ENV_IDS, "hlmdp.envs.mujoco_env:MuJoCoEnv"),
)


def check_box_action(action: object, space: gymnasium.spaces.Box) -> np.ndarray:
    """``action`` as a float64 array of ``space``'s shape, finite; ``ValueError`` naming what came otherwise
    (no broadcasting of a scalar or a shape-(1,) action). Clipping to the bounds is the caller's."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != space.shape:
        raise ValueError(f"action must have shape {space.shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    return a


def check_max_steps(max_steps: object, default: int) -> int | None:
    """An env's own step limit: ``"default"`` -> ``default``, ``None`` -> no limit, else an int >= 1."""
    if max_steps is None:
        return None
    if isinstance(max_steps, str):
        if max_steps != "default":
            raise ValueError(f"max_steps must be an int >= 1, None or 'default', got {max_steps!r}")
        return int(default)
    if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer):
        raise TypeError(f"max_steps must be an int >= 1, None or 'default', got {type(max_steps).__name__}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    return int(max_steps)


def register_envs() -> list[str]:
    """Register the hlmdp environment ids with gymnasium (idempotent); return the ids."""
    ids = []
    for table, entry_point in _ENTRY_POINTS:
        for env_id, kwargs in table.items():
            if env_id not in gymnasium.registry:
                limit = MAX_EPISODE_STEPS.get(env_id)
                kw = dict(kwargs) if limit is None else {**kwargs, "max_steps": None}
                gymnasium.register(id=env_id, entry_point=entry_point, kwargs=kw, max_episode_steps=limit)
            ids.append(env_id)
    return ids

"""Gymnasium environments for the hlmdp domains (SPEC section 9).

:func:`register_envs` registers every id below with gymnasium (gymnasium 1.x has no plugin loading, so
``hlmdp/__init__.py`` calls it on import); calling it again is harmless. The grid ids build
:class:`hlmdp.envs.grid.GridEnv` (imported lazily: registering does not build any domain).
"""

from __future__ import annotations

from typing import Any

__all__ = ["GRID_ENV_IDS", "GridEnv", "register_envs"]

# id -> kwargs of hlmdp.envs.grid:GridEnv
GRID_ENV_IDS: dict[str, dict[str, Any]] = {
    "hlmdp/FourRooms-v0": {"domain": "four_rooms"},
    "hlmdp/Ring-v0": {"domain": "ring"},
    "hlmdp/Taxi-v0": {"domain": "taxi"},
    "hlmdp/NestedRooms-v0": {"domain": "nested_rooms"},
    "hlmdp/Hairpin-v0": {"domain": "hairpin"},
    "hlmdp/City-v0": {"domain": "city"},
}


def register_envs() -> list[str]:
    """Register the hlmdp environment ids with gymnasium (idempotent); return the ids."""
    import gymnasium

    for env_id, kwargs in GRID_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="hlmdp.envs.grid:GridEnv", kwargs=dict(kwargs))
    return list(GRID_ENV_IDS)


def __getattr__(name: str) -> Any:
    if name == "GridEnv":
        from hlmdp.envs.grid import GridEnv

        return GridEnv
    raise AttributeError(f"module 'hlmdp.envs' has no attribute {name!r}")

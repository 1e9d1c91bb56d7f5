"""Action-based counterparts of the thesis domains: one :class:`~hlmdp.mdp.ActionMDP` per domain.

Each MDP has the same state indices as its LMDP's interior, deterministic actions, reward ``-cost`` per
step, and its uniform-policy chain ``mdp.passive()`` equals the LMDP's ``P_II`` before the shadow exits
(so the LMDP is the thesis' random-action relaxation of the MDP; :mod:`hlmdp.embedding` gives Todorov's
exact embedding instead). Registered in :data:`MDPS`; :func:`make_mdp` builds one by name.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hlmdp.domains._moves import successor_mdp
from hlmdp.domains.city import city_mdp
from hlmdp.domains.grids import four_rooms_layout
from hlmdp.domains.rooms import hairpin_layout, nested_rooms_layout
from hlmdp.domains.taxi import taxi_mdp
from hlmdp.lmdp import COST
from hlmdp.mdp import grid_mdp

__all__ = ["MDPS", "four_rooms_mdp", "hairpin_mdp", "make_mdp", "nested_rooms_mdp", "ring_mdp"]


def _grid(free: np.ndarray, cost: float, name: str):
    return grid_mdp(free, cost=cost, name=name)


def four_rooms_mdp(*, cost: float = COST):
    """Four rooms with the 5 grid moves (up, down, left, right, stay)."""
    return _grid(four_rooms_layout(), cost, "four_rooms")


def nested_rooms_mdp(room_size: int = 5, *, cost: float = COST):
    """Nested rooms with the 5 grid moves."""
    return _grid(nested_rooms_layout(room_size), cost, "nested_rooms")


def hairpin_mdp(n_corridors: int = 6, width: int = 3, length: int = 18, *, cost: float = COST):
    """Hairpin maze with the 5 grid moves."""
    return _grid(hairpin_layout(n_corridors, width, length), cost, "hairpin")


def ring_mdp(n: int = 200, *, cost: float = COST):
    """Ring with actions left, stay, right (deterministic, wrap-around); uniform policy = ``ring(n)``."""
    if n < 2:
        raise ValueError(f"a ring needs n >= 2 states, got {n}")
    i = np.arange(n)
    targets = np.stack([(i - 1) % n, i, (i + 1) % n], axis=1)
    return successor_mdp(targets, ("left", "stay", "right"), cost=cost, name="ring")


MDPS: dict[str, Callable] = {
    "four_rooms": four_rooms_mdp,
    "ring": ring_mdp,
    "nested_rooms": nested_rooms_mdp,
    "hairpin": hairpin_mdp,
    "taxi": taxi_mdp,
    "city": city_mdp,
}


def make_mdp(name: str, **kwargs):
    """Build a registered action-based domain by name (same keyword arguments as its LMDP builder)."""
    try:
        return MDPS[name](**kwargs)
    except KeyError:
        raise ValueError(f"unknown MDP domain {name!r}; registered: {', '.join(sorted(MDPS))}") from None

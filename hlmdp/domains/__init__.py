"""The thesis domains (appendix A.1, Fig 5.1 and 6.2), exact. Each builder returns a shadow-boundary :class:`~hlmdp.LMDP`.

Domains are registered in :data:`DOMAINS` (name -> builder); :func:`make` builds one by name.
"""

from __future__ import annotations

from collections.abc import Callable

from hlmdp.domains._build import grid_lmdp, grid_passive, parse_layout
from hlmdp.domains.chains import THESIS_DRIFT, corridor, ring
from hlmdp.domains.city import city, city_mdp
from hlmdp.domains.grids import FOUR_ROOMS_CORNERS, FOUR_ROOMS_DOORWAYS, four_rooms, four_rooms_layout, grid
from hlmdp.domains.mdps import MDPS, four_rooms_mdp, hairpin_mdp, make_mdp, nested_rooms_mdp, ring_mdp
from hlmdp.domains.rooms import hairpin, hairpin_layout, nested_rooms, nested_rooms_layout
from hlmdp.domains.taxi import TAXI_ACTIONS, TAXI_STATIONS, taxi, taxi_mdp, taxi_state
from hlmdp.lmdp import LMDP

DOMAINS: dict[str, Callable[..., LMDP]] = {
    "four_rooms": four_rooms,
    "ring": ring,
    "corridor": corridor,
    "nested_rooms": nested_rooms,
    "hairpin": hairpin,
    "taxi": taxi,
    "city": city,
}


def register(name: str, builder: Callable[..., LMDP]) -> None:
    """Add a domain builder to :data:`DOMAINS`."""
    if name in DOMAINS and DOMAINS[name] is not builder:
        raise ValueError(f"domain {name!r} is already registered")
    DOMAINS[name] = builder


def make(name: str, **kwargs) -> LMDP:
    """Build a registered domain by name."""
    try:
        return DOMAINS[name](**kwargs)
    except KeyError:
        raise ValueError(f"unknown domain {name!r}; registered: {', '.join(sorted(DOMAINS))}") from None


__all__ = [
    "DOMAINS",
    "FOUR_ROOMS_CORNERS",
    "FOUR_ROOMS_DOORWAYS",
    "MDPS",
    "TAXI_ACTIONS",
    "TAXI_STATIONS",
    "THESIS_DRIFT",
    "city",
    "city_mdp",
    "corridor",
    "four_rooms",
    "four_rooms_layout",
    "four_rooms_mdp",
    "grid",
    "grid_lmdp",
    "grid_passive",
    "hairpin",
    "hairpin_layout",
    "hairpin_mdp",
    "make",
    "make_mdp",
    "nested_rooms",
    "nested_rooms_layout",
    "nested_rooms_mdp",
    "parse_layout",
    "register",
    "ring",
    "ring_mdp",
    "taxi",
    "taxi_mdp",
    "taxi_state",
]

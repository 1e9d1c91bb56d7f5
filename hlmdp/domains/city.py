"""The multiscale city of Fig 6.2: 3 communities x 5 houses x 4 rooms x 4x4 cells = 960 interior states.

The thesis gives the counts, not the plan; the layout chosen here (default sizes):

* a **room** is a 4x4 block of cells; a **house** is 2x2 rooms (8x8 cells: TL, TR, BL, BR); a
  **community** is 5 houses in a row (8x40 cells); the **city** stacks the 3 communities (24x40 cells).
  Every cell is a state, so rooms are separated by *thin* walls (between cells) and the only way from
  one room into a neighbouring one is a single opening: one pair of facing cells allowed to step across.
* Inside a house the four rooms form a ring (four openings, as in the four rooms): TL-TR and BL-BR
  across the vertical wall at local rows 1 and 6; TL-BL and TR-BR across the horizontal wall at local
  columns 1 and 6.
* Neighbouring houses of a community are joined by one opening from the right-hand top room (TR) of
  house ``h`` to the left-hand top room (TL) of house ``h + 1``, at local row 2.
* Neighbouring communities are joined by one opening in their middle house (``h = 2``): from its
  bottom-left room (BL) down into the top-left room (TL) of the house below, at local column 2.

So each level is one bottleneck wider than the one below: rooms, houses and communities are each
reached through single openings -- the multiscale structure the deep hierarchy [960, 60, 15, 3] of
Fig 6.3 should find. Passive dynamics: uniform over up, down, left, right, stay (blocked moves stay);
shadow boundaries as everywhere (``alpha = 0.1``, rows normalised, ``r_I = -0.1``).
"""

from __future__ import annotations

import numpy as np

from hlmdp.domains._moves import successor_mdp, successor_passive, thin_wall_targets
from hlmdp.lmdp import ALPHA, COST, LMDP, with_shadow_boundaries
from hlmdp.mdp import GRID_ACTIONS as MOVE_NAMES

__all__ = ["city", "city_mdp"]

ROOM = 4  # cells per room side
HOUSE = 2 * ROOM  # 2x2 rooms per house
N_HOUSES = 5
N_COMMUNITIES = 3
# Openings as (cell, direction): "R" joins (r, c) and (r, c + 1); "D" joins (r, c) and (r + 1, c).
_HOUSE_OPENINGS = (((1, ROOM - 1), "R"), ((6, ROOM - 1), "R"), ((ROOM - 1, 1), "D"), ((ROOM - 1, 6), "D"))
_HOUSE_LINK_ROW = 2  # local row of the opening between houses h and h + 1
_COMMUNITY_LINK = (2, 2)  # (house, local column) of the opening between communities c and c + 1


def _layout() -> tuple[np.ndarray, np.ndarray, dict]:
    H, W = N_COMMUNITIES * HOUSE, N_HOUSES * HOUSE
    r, c = np.mgrid[0:H, 0:W]
    room = ((r // HOUSE) * N_HOUSES + c // HOUSE) * 4 + 2 * ((r % HOUSE) // ROOM) + (c % HOUSE) // ROOM
    # Within a room every step is allowed; across a room boundary only at an opening.
    open_right = np.zeros((H, W), dtype=bool)
    open_down = np.zeros((H, W), dtype=bool)
    open_right[:, :-1] = room[:, :-1] == room[:, 1:]
    open_down[:-1, :] = room[:-1, :] == room[1:, :]
    openings: dict[str, list] = {"room": [], "house": [], "community": []}

    def add(level: str, cell: tuple[int, int], direction: str) -> None:
        (open_right if direction == "R" else open_down)[cell] = True
        other = (cell[0], cell[1] + 1) if direction == "R" else (cell[0] + 1, cell[1])
        openings[level].append((cell, other))

    for com in range(N_COMMUNITIES):
        for h in range(N_HOUSES):
            r0, c0 = com * HOUSE, h * HOUSE
            for (lr, lc), d in _HOUSE_OPENINGS:
                add("room", (r0 + lr, c0 + lc), d)
            if h < N_HOUSES - 1:
                add("house", (r0 + _HOUSE_LINK_ROW, c0 + HOUSE - 1), "R")
        if com < N_COMMUNITIES - 1:
            h, lc = _COMMUNITY_LINK
            add("community", (com * HOUSE + HOUSE - 1, h * HOUSE + lc), "D")
    return open_right, open_down, {"openings": openings, "room_grid": room}


def _parts() -> tuple[np.ndarray, np.ndarray, dict]:
    open_right, open_down, extra = _layout()
    targets = thin_wall_targets(open_right, open_down)
    H, W = open_right.shape
    coords = np.stack(np.divmod(np.arange(H * W), W), axis=1)
    room = extra["room_grid"].ravel()
    meta = {
        "room": room,
        "house": room // 4,
        "community": room // (4 * N_HOUSES),
        "openings": extra["openings"],
        "open_right": open_right,
        "open_down": open_down,
        "free": np.ones((H, W), dtype=bool),
        "shape": (H, W),
        "layout": (
            f"{H}x{W} cells, thin walls: {N_COMMUNITIES} communities (stacked) x {N_HOUSES} houses (in a "
            f"row) x 2x2 rooms x {ROOM}x{ROOM}; single openings between rooms, houses and communities"
        ),
    }
    return targets, coords, meta


def city(*, alpha: float = ALPHA, cost: float = COST) -> LMDP:
    """The multiscale city (Fig 6.2): 960 interior + 960 shadow boundary states (module docstring).

    ``meta``: ``room`` (0..59), ``house`` (0..14), ``community`` (0..2) labels per interior state
    (``room // 4 == house``, ``house // 5 == community``), ``openings`` (level -> list of joined cell
    pairs: 60 between rooms, 12 between houses, 2 between communities), ``open_right`` / ``open_down``
    (``(24, 40)`` thin-wall masks for plotting), ``free`` (all True), ``shape``, ``layout``.
    """
    targets, coords, meta = _parts()
    return with_shadow_boundaries(
        successor_passive(targets), alpha=alpha, cost=cost, coords=coords, name="city", meta=meta
    )


def city_mdp(*, cost: float = COST):
    """Action-based city :class:`~hlmdp.mdp.ActionMDP` (5 deterministic moves, same state indices)."""
    targets, coords, meta = _parts()
    return successor_mdp(targets, MOVE_NAMES, cost=cost, coords=coords, name="city", meta=meta)

"""Grid domains of the thesis: ASCII grids and the canonical four rooms (appendix A.1.1)."""

from __future__ import annotations

import numpy as np

from hlmdp.domains._build import grid_lmdp, parse_layout
from hlmdp.lmdp import ALPHA, COST, LMDP

# Four rooms (appendix A.1.1): 11x11, walls on row 5 and column 5, four doorways.
FOUR_ROOMS_DOORWAYS = ((5, 2), (5, 8), (2, 5), (8, 5))
FOUR_ROOMS_CORNERS = {"TL": (0, 0), "BR": (10, 10), "BL": (10, 0), "TR": (0, 10)}


def grid(rows: list[str] | str, *, alpha: float = ALPHA, cost: float = COST, name: str = "grid") -> LMDP:
    """Grid LMDP from an ASCII layout (``#`` wall, ``.`` free), uniform 5-action passive dynamics.

    Every character other than ``#`` is a free cell, a space included, wherever it stands (leading spaces
    are cells: no row is shifted); see :func:`~hlmdp.domains.parse_layout`. Interior states are the free cells in row-major order; ``lm.coords[i]`` is cell ``i``'s (row, col).
    """
    return grid_lmdp(parse_layout(rows), alpha=alpha, cost=cost, name=name)


def four_rooms_layout() -> np.ndarray:
    """``(11, 11)`` free mask of the four-rooms domain."""
    free = np.ones((11, 11), dtype=bool)
    free[5, :] = False
    free[:, 5] = False
    for r, c in FOUR_ROOMS_DOORWAYS:
        free[r, c] = True
    return free


def four_rooms(*, alpha: float = ALPHA, cost: float = COST) -> LMDP:
    """The canonical four-rooms domain: 104 interior + 104 shadow boundary states.

    ``meta`` holds ``doorways`` (interior indices), ``corners`` (task name -> interior index) and
    ``rooms`` (``(n_interior,)`` room label 0..3 for TL, TR, BL, BR; -1 for doorways).
    """
    free = four_rooms_layout()
    lm = grid_lmdp(free, alpha=alpha, cost=cost, name="four_rooms")
    coords = lm.coords
    rooms = np.where(coords[:, 0] < 5, 0, 2) + np.where(coords[:, 1] < 5, 0, 1)
    doorways = lm.cell_index(FOUR_ROOMS_DOORWAYS)
    rooms[doorways] = -1
    lm.meta.update(
        doorways=doorways,
        corners={k: int(lm.cell_index([v])[0]) for k, v in FOUR_ROOMS_CORNERS.items()},
        rooms=rooms,
    )
    return lm

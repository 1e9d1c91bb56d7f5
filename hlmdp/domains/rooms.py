"""Navigation domains of Fig 5.1: nested rooms and the hairpin maze.

The thesis shows both only as pictures and gives no sizes, so the layouts are chosen here to make the
figure's point and are recorded in each LMDP's ``meta``:

* **Nested rooms** -- rooms within rooms: the four-rooms domain (appendix A.1.1) at two scales. Each of
  the four outer rooms ("blocks") is itself a four-rooms domain of ``room_size x room_size`` rooms with
  single-cell doorways; the blocks are joined by four single-cell outer doorways placed, as in the four
  rooms, at the centre of the rooms facing each other across the central cross wall. With the default
  ``room_size = 5`` each block is exactly the canonical 11x11 four rooms, the grid is 23x23 and there are
  16 rooms x 25 cells + 16 inner + 4 outer doorways = 420 interior states. ``k = 4`` subtasks can find
  the blocks, ``k = 16`` the rooms ("go-to-room-X", Sec. 5.2).
* **Hairpin maze** -- ``n_corridors`` parallel vertical corridors, each ``width`` cells wide and
  ``length`` cells long, separated by one-cell walls. Wall ``j`` (between corridors ``j`` and ``j + 1``)
  is open over ``width`` cells at the bottom for even ``j`` and at the top for odd ``j``, so the free
  space is one serpentine path with hairpin turns. Default 6 x 3 x 18: a 18x23 grid, 339 states.

Both use the grid conventions of appendix A.1 (uniform random policy over up, down, left, right,
stay; blocked moves stay put) and shadow boundaries (``alpha = 0.1``, rows normalised, ``r_I = -0.1``).
Interior states are the free cells in row-major order.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import shortest_path

from hlmdp.domains._build import check_int, grid_lmdp
from hlmdp.lmdp import ALPHA, COST, LMDP

__all__ = ["hairpin", "hairpin_layout", "nested_rooms", "nested_rooms_layout"]


def _nested_parts(room_size: int) -> tuple[np.ndarray, list, list]:
    s = check_int("room_size", room_size, 2)
    block = 2 * s + 1  # a four-rooms block: two rooms and a wall
    size = 2 * block + 1
    free = np.ones((size, size), dtype=bool)
    walls = [s, block + 1 + s]  # inner cross walls of the two block rows/columns
    centre = block
    for w in [*walls, centre]:
        free[w, :] = False
        free[:, w] = False
    mid = s // 2  # doorway at the middle of a room's side (as (5, 2) in the 11x11 four rooms)
    inner = []
    for b0 in (0, block + 1):  # block origins along rows
        for b1 in (0, block + 1):  # block origins along columns
            for off in (mid, s + 1 + mid):
                inner.append((b0 + s, b1 + off))  # horizontal inner wall of the block
                inner.append((b0 + off, b1 + s))  # vertical inner wall of the block
    # Outer doorways through the central cross, at the middle of the facing rooms (offsets as in four rooms).
    near, far = s + 1 + mid, block + 1 + mid
    outer = [(near, centre), (far, centre), (centre, near), (centre, far)]
    for r, c in inner + outer:
        free[r, c] = True
    return free, sorted(inner), sorted(outer)


def nested_rooms_layout(room_size: int = 5) -> np.ndarray:
    """``(4 s + 3, 4 s + 3)`` free mask of the nested-rooms domain (``s = room_size``; 23x23 by default)."""
    return _nested_parts(room_size)[0]


def nested_rooms(room_size: int = 5, *, alpha: float = ALPHA, cost: float = COST) -> LMDP:
    """Nested rooms (Fig 5.1): four four-rooms blocks joined by four outer doorways (module docstring).

    Args:
        room_size: side of each of the 16 square rooms (default 5: 420 interior states).
        alpha: shadow-boundary weight.
        cost: interior state cost (``r_I = -cost``).

    Returns:
        Shadow-boundary LMDP. ``meta`` holds ``free`` (mask), ``room_size``, ``rooms`` (``(n_interior,)``
        room label 0..15, row-major over the 4x4 arrangement of rooms; -1 on doorways), ``blocks``
        (outer room 0..3 = TL, TR, BL, BR; inner doorways belong to their block, outer doorways -1),
        ``doorways`` and ``outer_doorways`` (interior indices), and ``layout`` (a description).
    """
    free, inner, outer = _nested_parts(room_size)
    s = int(room_size)
    block = 2 * s + 1
    lm = grid_lmdp(free, alpha=alpha, cost=cost, name="nested_rooms")
    r, c = lm.coords[:, 0], lm.coords[:, 1]
    # Room index along each axis: cells 0..s-1 -> 0, s+1..2s -> 1, 2s+2..3s+1 -> 2, 3s+2..4s+2 -> 3.
    starts = np.array([0, s + 1, block + 1, block + s + 2])
    room_r = np.searchsorted(starts, r, side="right") - 1
    room_c = np.searchsorted(starts, c, side="right") - 1
    rooms = room_r * 4 + room_c
    blocks = np.where(r < block, 0, 2) + np.where(c < block, 0, 1)
    doorways = lm.cell_index(inner)
    outer_doorways = lm.cell_index(outer)
    rooms[doorways] = -1
    rooms[outer_doorways] = -1
    blocks[outer_doorways] = -1
    lm.meta.update(
        room_size=s,
        rooms=rooms,
        blocks=blocks,
        doorways=doorways,
        outer_doorways=outer_doorways,
        layout=(
            f"{free.shape[0]}x{free.shape[1]} grid: 2x2 blocks, each a four-rooms of {s}x{s} rooms "
            f"with 4 single-cell doorways; blocks joined by 4 outer doorways at {outer}"
        ),
    )
    return lm


def _hairpin_parts(n_corridors: int, width: int, length: int) -> tuple[np.ndarray, np.ndarray]:
    n_corridors = check_int("n_corridors", n_corridors, 2)
    width = check_int("width", width, 1)
    length = check_int("length", length, 2 * width + 1)  # the turns at both ends must not touch
    W = n_corridors * width + n_corridors - 1
    free = np.ones((length, W), dtype=bool)
    corridor = np.repeat(np.arange(n_corridors), width + 1)[:W]
    for j in range(n_corridors - 1):
        col = (j + 1) * (width + 1) - 1
        free[:, col] = False
        gap = slice(length - width, length) if j % 2 == 0 else slice(0, width)
        free[gap, col] = True
        corridor[col] = -1
    return free, corridor


def hairpin_layout(n_corridors: int = 6, width: int = 3, length: int = 18) -> np.ndarray:
    """``(length, n_corridors * (width + 1) - 1)`` free mask of the hairpin maze (18x23 by default)."""
    return _hairpin_parts(n_corridors, width, length)[0]


def hairpin(
    n_corridors: int = 6,
    width: int = 3,
    length: int = 18,
    *,
    alpha: float = ALPHA,
    cost: float = COST,
) -> LMDP:
    """Hairpin maze (Fig 5.1): parallel corridors joined at alternating ends (module docstring).

    Args:
        n_corridors: number of parallel corridors (>= 2).
        width: corridor width in cells (>= 1); also the width of each turn's opening.
        length: corridor length in cells (>= 2 * width + 1).
        alpha: shadow-boundary weight.
        cost: interior state cost (``r_I = -cost``).

    Returns:
        Shadow-boundary LMDP (339 interior states by default). ``meta`` holds ``free``, ``corridors``
        (``(n_interior,)`` corridor label 0..n_corridors-1, -1 in the openings of the walls),
        ``path_distance`` (shortest-path steps from the top-left cell, the position along the maze),
        ``n_corridors``, ``width``, ``length`` and ``layout``.
    """
    free, corridor_of_col = _hairpin_parts(n_corridors, width, length)
    lm = grid_lmdp(free, alpha=alpha, cost=cost, name="hairpin")
    dist = shortest_path(lm.P_II, unweighted=True, indices=0)
    lm.meta.update(
        n_corridors=int(n_corridors),
        width=int(width),
        length=int(length),
        corridors=corridor_of_col[lm.coords[:, 1]],
        path_distance=dist.astype(np.int64),
        layout=(
            f"{free.shape[0]}x{free.shape[1]} grid: {n_corridors} vertical corridors {width} wide, "
            f"walls open over {width} cells alternately at the bottom and the top"
        ),
    )
    return lm

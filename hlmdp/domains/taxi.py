"""The taxi domain of Fig 5.1 (Dietterich's 5x5 grid, one passenger, four stations): 125 states.

Grid (Dietterich 2000; as gymnasium's ``Taxi-v3``), ``|`` a wall between two cells::

    +---------+
    |R: | : :G|
    | : | : : |
    | : : : : |
    | | : | : |
    |Y| : |B: |
    +---------+

Stations ``R (0, 0)``, ``G (0, 4)``, ``Y (4, 0)``, ``B (4, 3)``. Passenger location ``loc`` is a station
index 0..3 (R, G, Y, B) or 4 (in the taxi), as in gymnasium. There is no destination in the state: a
destination is a task (a goal set), so the thesis' 25 x 5 = 125 product states.

State index ``s = loc * 25 + row * 5 + col``: five contiguous segments of 25 (one per passenger
location), each a 5x5 grid in row-major order -- the segmentation of Fig 5.1's middle panel. ``coords``
are ``(loc * 5 + row, col)``: the five segments stacked into a 25x5 picture, row-major.

Actions: up, down, left, right, stay, pick-up, drop-off, all deterministic. A move into a wall or off
the grid stays put. Pick-up works only with the taxi on the passenger's station (``loc -> 4``); drop-off
only with the passenger in the taxi and the taxi on a station (``loc -> that station``, which may be the
pick-up station). Any other pick-up or drop-off leaves the state unchanged (no Dietterich -10 penalty:
every action costs the same, ``r = -0.1``). Passive dynamics: uniform random over the 7 actions.
"""

from __future__ import annotations

import numpy as np

from hlmdp.domains._moves import successor_mdp, successor_passive, thin_wall_targets
from hlmdp.lmdp import ALPHA, COST, LMDP, with_shadow_boundaries
from hlmdp.mdp import GRID_ACTIONS as MOVE_NAMES

__all__ = ["TAXI_ACTIONS", "TAXI_STATIONS", "taxi", "taxi_mdp", "taxi_state"]

TAXI_STATIONS = {"R": (0, 0), "G": (0, 4), "Y": (4, 0), "B": (4, 3)}
TAXI_ACTIONS = (*MOVE_NAMES, "pickup", "dropoff")
IN_TAXI = 4
_SIZE = 5
# Thin walls of the Dietterich grid: a blocked move right from (row, col) (and back left).
_WALLS_RIGHT = ((0, 1), (1, 1), (3, 0), (4, 0), (3, 2), (4, 2))


def taxi_state(cell: tuple[int, int], passenger: int | str) -> int:
    """State index of the taxi at ``cell`` with the passenger at station ``passenger`` or 4 / "taxi".

    Raises:
        ValueError: for a cell off the 5x5 grid or an unknown passenger location.
    """
    r, c = (int(v) for v in cell)
    if not (0 <= r < _SIZE and 0 <= c < _SIZE):
        raise ValueError(f"taxi cell {cell!r} is off the 5x5 grid")
    names = list(TAXI_STATIONS)
    if isinstance(passenger, str):
        if passenger == "taxi":
            loc = IN_TAXI
        elif passenger in TAXI_STATIONS:
            loc = names.index(passenger)
        else:
            raise ValueError(f"passenger must be one of {names} or 'taxi', got {passenger!r}")
    else:
        loc = int(passenger)
        if not 0 <= loc <= IN_TAXI:
            raise ValueError(f"passenger location must be 0..4 (R, G, Y, B, in taxi), got {passenger!r}")
    return loc * _SIZE * _SIZE + r * _SIZE + c


def _targets() -> np.ndarray:
    open_right = np.ones((_SIZE, _SIZE), dtype=bool)
    for r, c in _WALLS_RIGHT:
        open_right[r, c] = False
    open_right[:, -1] = False
    open_down = np.ones((_SIZE, _SIZE), dtype=bool)
    open_down[-1, :] = False
    moves = thin_wall_targets(open_right, open_down)  # (25, 5) over taxi cells
    cells = _SIZE * _SIZE
    station_cell = np.array([r * _SIZE + c for r, c in TAXI_STATIONS.values()])
    s = np.arange(5 * cells)
    loc, cell = np.divmod(s, cells)
    targets = np.empty((len(s), len(TAXI_ACTIONS)), dtype=np.int64)
    targets[:, :5] = loc[:, None] * cells + moves[cell]
    at_passenger = (loc < IN_TAXI) & (cell == station_cell[np.minimum(loc, 3)])
    targets[:, 5] = np.where(at_passenger, IN_TAXI * cells + cell, s)
    station_here = np.full(cells, -1)
    station_here[station_cell] = np.arange(4)
    can_drop = (loc == IN_TAXI) & (station_here[cell] >= 0)
    targets[:, 6] = np.where(can_drop, station_here[cell] * cells + cell, s)
    return targets


def _meta() -> dict:
    cells = _SIZE * _SIZE
    loc, cell = np.divmod(np.arange(5 * cells), cells)
    taxi_cell = np.stack(np.divmod(cell, _SIZE), axis=1)
    names = list(TAXI_STATIONS)
    subtasks = {"pickup": np.flatnonzero(loc == IN_TAXI)}
    subtasks.update({f"dropoff_{k}": np.flatnonzero(loc == i) for i, k in enumerate(names)})
    return {
        "taxi_cell": taxi_cell,
        "passenger": loc,
        "passenger_names": (*names, "taxi"),
        "stations": dict(TAXI_STATIONS),
        "subtasks": subtasks,
        "walls_right": _WALLS_RIGHT,
        "actions": TAXI_ACTIONS,
        "layout": "Dietterich 5x5 taxi grid; state = passenger_loc * 25 + row * 5 + col",
    }


def _coords() -> np.ndarray:
    cells = _SIZE * _SIZE
    loc, cell = np.divmod(np.arange(5 * cells), cells)
    r, c = np.divmod(cell, _SIZE)
    return np.stack([loc * _SIZE + r, c], axis=1)


def taxi(*, alpha: float = ALPHA, cost: float = COST) -> LMDP:
    """Taxi LMDP (Fig 5.1): 125 interior states + 125 shadow boundaries (module docstring).

    ``meta``: ``taxi_cell`` (``(125, 2)``), ``passenger`` (``(125,)`` 0..3 stations R, G, Y, B, 4 in
    taxi), ``stations`` (name -> cell), ``subtasks`` (``pickup`` -> the 25 passenger-in-taxi states,
    ``dropoff_R`` .. ``dropoff_B`` -> the 25 states with the passenger at that station: the five
    subtasks the thesis labels), ``walls_right``, ``actions``, ``layout``.
    """
    P_II = successor_passive(_targets())
    return with_shadow_boundaries(P_II, alpha=alpha, cost=cost, coords=_coords(), name="taxi", meta=_meta())


def taxi_mdp(*, cost: float = COST):
    """The action-based taxi :class:`~hlmdp.mdp.ActionMDP` (7 deterministic actions, same state indices).

    Its uniform-policy chain ``taxi_mdp().passive()`` is the LMDP's ``P_II`` before shadow exits.
    """
    return successor_mdp(_targets(), TAXI_ACTIONS, cost=cost, coords=_coords(), name="taxi", meta=_meta())

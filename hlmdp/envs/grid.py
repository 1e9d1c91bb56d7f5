"""Action-based gymnasium environments on the thesis' discrete domains (grids, ring, taxi, city).

One class, :class:`GridEnv`, serves every discrete domain. The agent acts in the domain's
:class:`~hlmdp.mdp.ActionMDP` (``env.unwrapped.mdp``, from :data:`hlmdp.domains.MDPS`): observations are state indices (``Discrete(n)``;
the same indices as the LMDP's interior states, ``env.unwrapped.coords[obs]`` is the cell), actions
are the MDP's (``Discrete(A)``, names in ``env.unwrapped.mdp.actions``), every step gives the MDP's
reward (``-0.1``). Entering a goal state ends the episode with ``terminated=True`` and
``info["success"] = info["is_success"] = True`` (``is_success``: the key Stable-Baselines3 and
gymnasium-robotics read); after ``max_steps`` steps without success it is ``truncated``. Starts are
uniform over the non-goal states (taxi: with the passenger waiting at a station), drawn from the env's
seeded ``np_random``.

**How the LMDP is embedded.** ``env.unwrapped.lmdp`` is the thesis domain: passive dynamics = the
uniform random policy over the MDP's actions, plus one shadow boundary per state (appendix A.1). The
env's task "reach the goal states ``G``" is the LMDP task ``q_B = lmdp.goal(G)`` (1 at the shadows of
``G``; ``env.unwrapped.task()``). The shadow exits are *not* exposed: no action reaches them, and in
the env entering a goal state already ends the episode. An LMDP controller acts by mapping its
controlled transitions ``U = lmdp.controlled(z)`` to action probabilities with
:func:`hlmdp.embedding.action_policy` (``action_policy(env.unwrapped.mdp, U)``), which drops the
shadow mass and, for these deterministic moves, reproduces ``u`` over the neighbouring cells exactly.

The task is set at construction (``goals=...``) or per episode through ``reset(options=...)``; it stays
in force for later episodes until changed. Options (all optional):

* ``"goals"``: goal cells ``[(row, col), ...]`` (or one ``(row, col)``) for grid domains; positions
  (state indices) for the ring.
* ``"goal_states"``: goal state indices (every domain).
* ``"destination"``: taxi only, a station ``"R" | "G" | "Y" | "B"``: goal = passenger delivered there.
* ``"start"`` (a cell) / ``"start_state"`` (an index): a fixed start for this episode.

A bad option (unknown key, a goal in a wall or off the grid, an index out of range, a start on a goal)
raises ``ValueError``.

Ids (see :func:`hlmdp.envs.register_envs`): ``hlmdp/FourRooms-v0`` (goal BR corner (10, 10), 100 steps),
``hlmdp/Ring-v0`` (goal Q1 = position 50, 500 steps), ``hlmdp/Taxi-v0`` (destination G, 200 steps),
``hlmdp/NestedRooms-v0`` (goal (22, 22), 500), ``hlmdp/Hairpin-v0`` (goal the far end of the maze, 1000),
``hlmdp/City-v0`` (goal (23, 39), 1000). The step limits are registered as gymnasium's
``max_episode_steps``: ``gym.make(id, max_episode_steps=N)`` changes them (a directly built ``GridEnv`` keeps
its own ``max_steps``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hlmdp.domains import DOMAINS, MDPS, TAXI_STATIONS
from hlmdp.envs.descriptions import GridTask
from hlmdp.envs.registry import check_max_steps
from hlmdp.lmdp import LMDP
from hlmdp.mdp import ActionMDP

__all__ = ["ENV_DOMAINS", "GridEnv"]


@dataclass(frozen=True)
class _Domain:
    lmdp: Callable[[], LMDP]
    mdp: Callable[[], ActionMDP]
    default: dict  # default task, as reset options
    max_steps: int
    cell_px: int


def _hairpin_end(env: GridEnv) -> dict:
    return {"goal_states": [int(np.argmax(env.lmdp.meta["path_distance"]))]}


ENV_DOMAINS: dict[str, _Domain] = {
    "four_rooms": _Domain(DOMAINS["four_rooms"], MDPS["four_rooms"], {"goals": [(10, 10)]}, 100, 16),
    "ring": _Domain(DOMAINS["ring"], MDPS["ring"], {"goals": [49]}, 500, 1),
    "taxi": _Domain(DOMAINS["taxi"], MDPS["taxi"], {"destination": "G"}, 200, 24),
    "nested_rooms": _Domain(DOMAINS["nested_rooms"], MDPS["nested_rooms"], {"goals": [(22, 22)]}, 500, 10),
    "hairpin": _Domain(DOMAINS["hairpin"], MDPS["hairpin"], {"callable": _hairpin_end}, 1000, 10),
    "city": _Domain(DOMAINS["city"], MDPS["city"], {"goals": [(23, 39)]}, 1000, 8),
}

_TASK_KEYS = ("goals", "goal_states", "destination")
_OPTION_KEYS = {*_TASK_KEYS, "start", "start_state"}
_WALL, _FREE, _GOAL, _AGENT, _LINE = (40, 40, 40), (235, 235, 235), (90, 200, 90), (220, 50, 50), (60, 60, 60)
_STATION_TINT = {"R": (250, 200, 200), "G": (200, 240, 200), "Y": (250, 245, 190), "B": (200, 210, 250)}


class GridEnv(gym.Env):
    """Gymnasium env over a discrete hlmdp domain (module docstring).

    Args:
        domain: a key of :data:`ENV_DOMAINS` (``"four_rooms"``, ``"ring"``, ``"taxi"``,
            ``"nested_rooms"``, ``"hairpin"``, ``"city"``).
        goals: the task, as a ``reset`` option dict (e.g. ``{"goals": [(0, 0)]}``,
            ``{"destination": "B"}``); default the domain's task.
        max_steps: step limit (truncation). ``"default"``: the domain's episode length (the one its id
            registers); an int: that many steps; ``None``: no limit of the env's own -- the registered ids
            use this, so the ``TimeLimit`` wrapper of ``gymnasium.make`` truncates at ``max_episode_steps``.
        render_mode: ``None`` or ``"rgb_array"`` (an ``(H, W, 3)`` uint8 picture of the grid).
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(
        self,
        domain: str = "four_rooms",
        *,
        goals: dict | None = None,
        max_steps: int | str | None = "default",
        render_mode: str | None = None,
    ) -> None:
        if domain not in ENV_DOMAINS:
            raise ValueError(f"unknown domain {domain!r}; choose one of {sorted(ENV_DOMAINS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        spec = ENV_DOMAINS[domain]
        self.domain = domain
        self.render_mode = render_mode
        self.lmdp: LMDP = spec.lmdp()
        self.mdp: ActionMDP = spec.mdp()
        n = self.mdp.n_states
        if n != self.lmdp.n_interior:
            raise RuntimeError(f"{domain}: MDP has {n} states, LMDP {self.lmdp.n_interior} interior states")
        self.max_steps: int | None = check_max_steps(max_steps, spec.max_steps)
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(self.mdp.n_actions)
        self.coords = self.lmdp.coords
        self._T = [(Ta.indptr, Ta.indices, Ta.data) for Ta in self.mdp.T]
        self._cell_px = spec.cell_px
        self._picture: np.ndarray | None = None
        default = spec.default
        if "callable" in default:
            default = default["callable"](self)
        self.set_task(default if goals is None else goals)
        self._state: int | None = None
        self._steps = 0

    # ------------------------------------------------------------------------------------ tasks
    def _cells_to_states(self, cells: object, what: str) -> np.ndarray:
        if self.domain == "taxi":
            raise ValueError(f"taxi {what} are states: use 'goal_states' / 'start_state' or 'destination'")
        if self.coords is None:  # the ring: positions are state indices
            return self._check_states(cells, what)
        arr = np.asarray(cells)
        if arr.ndim == 1:
            arr = arr[None, :]
        if (
            arr.ndim != 2
            or arr.shape[1] != 2
            or arr.shape[0] == 0
            or not np.issubdtype(arr.dtype, np.integer)
        ):
            raise ValueError(f"{what} must be (row, col) integer cells, got {cells!r}")
        return self.lmdp.cell_index(arr)  # ValueError for a wall or off-grid cell

    def _check_states(self, states: object, what: str) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(states))
        if arr.size == 0 or arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{what} must be a non-empty list of state indices, got {states!r}")
        n = self.mdp.n_states
        bad = (arr < 0) | (arr >= n)
        if bad.any():
            raise ValueError(f"{what}: state {int(arr[bad][0])} is out of range 0..{n - 1}")
        return arr.astype(np.int64)

    def set_task(self, options: dict) -> None:
        """Set the task from the goal options of :meth:`reset` (``goals``, ``goal_states`` or ``destination``)
        without resetting: the env's random stream and current state stay as they are."""
        given = [k for k in _TASK_KEYS if k in options]
        if len(given) != 1:
            raise ValueError(f"give one of 'goals', 'goal_states', 'destination', got {given}")
        key = given[0]
        if key == "goals":
            goals = self._cells_to_states(options["goals"], "goals")
        elif key == "goal_states":
            goals = self._check_states(options["goal_states"], "goal_states")
        else:
            if self.domain != "taxi":
                raise ValueError(f"'destination' is a taxi option; {self.domain} takes 'goals'")
            dest = options["destination"]
            if dest not in TAXI_STATIONS:
                raise ValueError(f"destination must be one of {list(TAXI_STATIONS)}, got {dest!r}")
            goals = self.lmdp.meta["subtasks"][f"dropoff_{dest}"]
        goal_mask = np.zeros(self.mdp.n_states, dtype=bool)
        goal_mask[goals] = True
        start = ~goal_mask
        if self.domain == "taxi":  # episodes start with the passenger waiting at a station
            start &= self.lmdp.meta["passenger"] < 4
        if not start.any():
            raise ValueError("every start state is a goal: the task leaves nowhere to start")
        self.goal_states = np.flatnonzero(goal_mask)
        self._goal_mask = goal_mask
        self._starts = np.flatnonzero(start)

    @property
    def start_states(self) -> np.ndarray:
        """The states default starts are drawn from (uniformly): the task's non-goal states."""
        return self._starts.copy()

    def task(self) -> np.ndarray:
        """The env's task as the LMDP's boundary vector ``q_B = lmdp.goal(goal_states)``."""
        return self.lmdp.goal(self.goal_states)

    def task_description(self) -> GridTask:
        """The current task for a controller: the LMDP, the action MDP, the goal and start states."""
        return GridTask(self.lmdp, self.mdp, np.array(self.goal_states), self.start_states)

    # -------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - _OPTION_KEYS
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: {sorted(_OPTION_KEYS)}")
        if set(_TASK_KEYS) & set(options):
            self.set_task(options)
        if "start" in options and "start_state" in options:
            raise ValueError("give 'start' or 'start_state', not both")
        if "start" in options or "start_state" in options:
            if "start" in options:
                s = self._cells_to_states(options["start"], "start")
            else:
                s = self._check_states(options["start_state"], "start_state")
            if s.size != 1:
                raise ValueError(f"one start state is needed, got {s.size}")
            state = int(s[0])
            if self._goal_mask[state]:
                raise ValueError(f"start state {state} is a goal")
        else:
            state = int(self._starts[self.np_random.integers(len(self._starts))])
        self._state = state
        self._steps = 0
        return state, {"success": False, "is_success": False, "steps": 0}

    def step(self, action: int | np.integer) -> tuple[int, float, bool, bool, dict]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an int in 0..{self.action_space.n - 1}, got {action!r}")
        a, s = int(action), self._state
        indptr, indices, data = self._T[a]
        lo, hi = indptr[s], indptr[s + 1]
        if hi - lo == 1:  # deterministic move: no draw, so the RNG stream is the starts' only
            nxt = int(indices[lo])
        else:  # stochastic action: inverse-CDF draw within the row
            cdf = np.cumsum(data[lo:hi])
            k = int(np.searchsorted(cdf, self.np_random.random() * cdf[-1], side="right"))
            nxt = int(indices[lo + min(k, hi - lo - 1)])
        reward = float(self.mdp.reward[s, a])
        self._state = nxt
        self._steps += 1
        terminated = bool(self._goal_mask[nxt])
        truncated = (not terminated) and self.max_steps is not None and self._steps >= self.max_steps
        info = {"success": terminated, "is_success": terminated, "steps": self._steps}
        return nxt, reward, terminated, truncated, info

    # ------------------------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self.domain == "taxi":
            return self._render_taxi()
        if self.coords is None:
            return self._render_ring()
        if self._picture is None:
            self._picture = self._grid_picture()
        img = self._picture.copy()
        cells = self._cells()
        for g in self.goal_states:
            self._paint(img, cells[g], _GOAL)
        if self._state is not None:
            self._paint(img, cells[self._state], _AGENT)
        return img

    def _cells(self) -> np.ndarray:
        if self.coords is None:
            return np.stack([np.zeros(self.mdp.n_states, dtype=int), np.arange(self.mdp.n_states)], axis=1)
        return np.asarray(self.coords)

    def _paint(
        self, img: np.ndarray, cell: tuple[int, int] | np.ndarray, colour: tuple, inset: int = 1
    ) -> None:
        p = self._cell_px
        r, c = int(cell[0]) * p, int(cell[1]) * p
        img[r + inset : r + p - inset, c + inset : c + p - inset] = colour

    def _grid_picture(self, cells: np.ndarray | None = None, targets: np.ndarray | None = None) -> np.ndarray:
        """Background: free cells, wall cells, and a line wherever a move between free cells is blocked."""
        cells = self._cells() if cells is None else cells
        n = len(cells)
        if targets is None:
            targets = np.stack([Ta.indices[Ta.indptr[:-1]] for Ta in self.mdp.T], axis=1)
        names = list(self.mdp.actions)
        H, W = cells.max(axis=0) + 1
        p = self._cell_px
        img = np.empty((H * p, W * p, 3), dtype=np.uint8)
        img[:] = _WALL
        index = -np.ones((H, W), dtype=np.int64)
        index[cells[:, 0], cells[:, 1]] = np.arange(n)
        for r, c in cells:
            img[r * p : (r + 1) * p, c * p : (c + 1) * p] = _FREE
        for name, (dr, dc) in (("right", (0, 1)), ("down", (1, 0))):
            if name not in names:
                continue
            a = names.index(name)
            for s in range(n):
                r, c = cells[s]
                r2, c2 = r + dr, c + dc
                if r2 < H and c2 < W and index[r2, c2] >= 0 and targets[s, a] != index[r2, c2]:
                    if dc:  # blocked to the right: vertical line on the shared edge
                        img[r * p : (r + 1) * p, (c + 1) * p - 1 : (c + 1) * p + 1] = _LINE
                    else:
                        img[(r + 1) * p - 1 : (r + 1) * p + 1, c * p : (c + 1) * p] = _LINE
        return img

    def _render_ring(self) -> np.ndarray:
        """The ring as a circle of dots (state 0 at the top, clockwise)."""
        size, n = 160, self.mdp.n_states
        theta = 2 * np.pi * np.arange(n) / n
        rows = np.round(size / 2 - 0.42 * size * np.cos(theta)).astype(int)
        cols = np.round(size / 2 + 0.42 * size * np.sin(theta)).astype(int)
        img = np.empty((size, size, 3), dtype=np.uint8)
        img[:] = _FREE

        def dot(s: int, colour: tuple, radius: int) -> None:
            r, c = rows[s], cols[s]
            img[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1] = colour

        for s in range(n):
            dot(s, _WALL, 1)
        for g in self.goal_states:
            dot(int(g), _GOAL, 3)
        if self._state is not None:
            dot(self._state, _AGENT, 4)
        return img

    def _render_taxi(self) -> np.ndarray:
        meta = self.lmdp.meta
        if self._picture is None:
            base = np.arange(25)  # passenger at R: moves only, no pick-up side effects on the picture
            cells = meta["taxi_cell"][base]
            targets = np.stack([Ta.indices[Ta.indptr[:-1]][base] for Ta in self.mdp.T], axis=1)
            self._picture = self._grid_picture(cells=cells, targets=targets)
            for name, cell in TAXI_STATIONS.items():
                self._paint(self._picture, cell, _STATION_TINT[name], inset=1)
        img = self._picture.copy()
        names = list(TAXI_STATIONS)
        for g in np.unique(meta["passenger"][self.goal_states]):  # destination station(s)
            if g < 4:
                self._paint(img, TAXI_STATIONS[names[g]], _GOAL, inset=3)
        if self._state is not None:
            loc = int(meta["passenger"][self._state])
            cell = meta["taxi_cell"][self._state]
            self._paint(img, cell, (240, 160, 30) if loc == 4 else _AGENT, inset=5)
            if loc < 4:  # waiting passenger: a small blue square at the station
                self._paint(img, TAXI_STATIONS[names[loc]], (40, 60, 200), inset=self._cell_px // 2 - 2)
        return img

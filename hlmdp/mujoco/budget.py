"""What a graph build or a batch of executed episodes will cost, checked before any of it starts.

A graph build samples ``samples`` macro-steps of ``hold + brake`` physics steps from every free cell of the
grid (:mod:`hlmdp.mujoco.sampling`) and keeps every sample (start, end, control) beside the counts; an
executed batch simulates ``n_candidates`` look-ahead macro-steps per episode per decision
(:mod:`hlmdp.mujoco.executors`). Both grow as a product of settings (cells x samples, episodes x
candidates), so a setting off by a few orders of magnitude would otherwise fail hours later with a
``MemoryError`` or run for days. :func:`check_graph_budget` and :func:`check_execution_budget` refuse such
a run up front with the estimate and the setting to change; the estimates are deliberately optimistic (a
lower bound of the memory, and of the time at a fast simulator), so a run they refuse cannot fit.
"""

from __future__ import annotations

import math

from hlmdp.mujoco.grid import GridSettings
from hlmdp.utils import available_memory

__all__ = [
    "MAX_BUILD_S",
    "STEPS_PER_S",
    "BudgetError",
    "check_execution_budget",
    "check_graph_budget",
    "check_simulation_time",
    "execution_bytes",
    "graph_bytes",
    "graph_steps",
]

# Physics steps per second of one rollout thread on the small scenes (an optimistic rate: measured builds
# run 3-4e5 per thread), so the time estimate is a lower bound.
STEPS_PER_S = 5e5
MAX_BUILD_S = 12 * 3600.0  # a graph whose sampling alone would take longer is refused
_CELL_BYTES = 64  # per grid cell: its centre, multi-index, blocked flag and interior index (d = 2)
_SAMPLE_BYTES = 24  # per sample beyond its coordinates: its cell, its count entry


class BudgetError(ValueError):
    """A run that would need more memory or time than the machine has; the message gives the estimate."""


def graph_bytes(settings: GridSettings, nq: int, nu: int) -> float:
    """A lower bound of the peak memory of building the graph of ``settings`` (bytes): every grid cell,
    and every sample (start and end ``qpos``, the control) twice (the chunks, then their concatenation)."""
    n_all = math.prod(settings.cells)
    per_sample = 8 * (2 * nq + nu) + _SAMPLE_BYTES
    return float(n_all) * (_CELL_BYTES + 8 * nq) + 2.0 * n_all * settings.samples * per_sample


def graph_steps(settings: GridSettings, n_cells: int | None = None) -> float:
    """Physics steps of sampling the graph: ``samples * (hold + brake)`` per free cell (``n_cells``; default
    every grid cell)."""
    n = math.prod(settings.cells) if n_cells is None else n_cells
    return float(n) * settings.samples * (settings.hold + settings.brake)


def execution_bytes(episodes: int, lookahead: int, nstate: int, nu: int) -> float:
    """A lower bound of the memory of one batched decision for ``episodes`` states with ``lookahead``
    simulated controls each: the repeated states, the controls and the landings."""
    return float(episodes) * max(lookahead, 1) * 8 * (2 * nstate + nu)


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if n < 1024 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PB"


def _duration(seconds: float) -> str:
    if seconds < 3600:
        return f"{seconds / 60:.3g} min"
    if seconds < 86400 * 3:
        return f"{seconds / 3600:.3g} h"
    return f"{seconds / 86400:.3g} days"


def _memory_fits(need: float) -> tuple[bool, str]:
    have = available_memory()
    return (have is None or need <= have), (
        "" if have is None else f", more than the {_size(have)} available"
    )


def check_graph_budget(
    settings: GridSettings,
    nq: int,
    nu: int,
    *,
    name: str,
    threads: int = 1,
    n_cells: int | None = None,
    fix: str = "fewer cells or samples",
) -> None:
    """:class:`BudgetError` when building the graph of ``settings`` needs more memory than this machine has
    available, or (``n_cells`` free cells known, i.e. it will be sampled) longer than :data:`MAX_BUILD_S` at
    :data:`STEPS_PER_S` per thread; the message gives the estimate and ``fix``."""
    shape = " x ".join(str(c) for c in settings.cells)
    what = f"{name}: a graph of {shape} = {math.prod(settings.cells):,} cells x {settings.samples:,} samples"
    need = graph_bytes(settings, nq, nu)
    ok, have = _memory_fits(need)
    if not ok:
        raise BudgetError(f"{what} needs at least {_size(need)} of memory{have}; use {fix}")
    if n_cells is None:
        return
    check_simulation_time(graph_steps(settings, n_cells), threads, what=what, verb="takes at least", fix=fix)


def check_simulation_time(
    steps: float, threads: int, *, what: str, verb: str = "may take up to", fix: str = "a smaller run"
) -> None:
    """:class:`BudgetError` when ``steps`` physics steps take longer than :data:`MAX_BUILD_S` at
    :data:`STEPS_PER_S` per thread; the message names ``what``, the estimate and ``fix``."""
    seconds = steps / (STEPS_PER_S * max(threads, 1))
    if seconds > MAX_BUILD_S:
        raise BudgetError(
            f"{what} {verb} {_duration(seconds)} to simulate ({steps:.3g} physics steps at "
            f"{STEPS_PER_S:.0e} per second per thread, {max(threads, 1)} thread(s)), more than the "
            f"{_duration(MAX_BUILD_S)} allowed; use {fix}"
        )


def check_execution_budget(
    episodes: int, lookahead: int, nstate: int, nu: int, *, fix: str = "fewer episodes or candidates"
) -> None:
    """:class:`BudgetError` when one batched decision of ``episodes`` states, ``lookahead`` simulated controls
    each, needs more memory than this machine has available; the message gives the estimate and ``fix``."""
    need = execution_bytes(episodes, lookahead, nstate, nu)
    ok, have = _memory_fits(need)
    if not ok:
        raise BudgetError(
            f"{episodes:,} episodes x {lookahead:,} look-ahead controls per decision need at least "
            f"{_size(need)} of memory{have}; use {fix}"
        )

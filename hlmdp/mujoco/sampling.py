"""Sampling the passive dynamics: rollout-sampled macro-steps from every free cell, in chunks.

Passive dynamics: ``samples`` macro-steps per cell, each started at rest from a uniformly random point of
the cell (kept ``margin`` away from blocked or outer faces) with a uniformly random control (within each
actuator's ``ctrlrange``), batched through ``mujoco.rollout``. So that position-only cells are Markov
enough, the residual drift (how far the state still moves after the brake, measured by continuing with
zero control) is checked numerically on every build and reported in cell units.

The free cells are split into chunks of ``GridSettings.chunk`` cells, each sampled by a pure work function of
plain data (:func:`sample_chunk`: the XML string, the settings, the cell range and the chunk's own
``SeedSequence``), so any backend of :func:`hlmdp.parallel.map` gives the same samples, bit for bit.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from hlmdp.mujoco.cells import CellSpace, cell_space
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.simulator import Simulator

__all__ = [
    "DRIFT_SAMPLES",
    "DRIFT_STEPS",
    "DRIFT_TOL",
    "RNG_SCHEME",
    "DivergenceError",
    "DriftWarning",
    "SampleChunk",
    "check_divergence",
    "check_drift",
    "chunk_seed",
    "chunks",
    "sample_chunk",
]

# Version of the sampling RNG scheme (part of the cache key): 1 drew everything from one
# default_rng(seed) stream; 2 draws chunk k's starts, controls and drift subsample from
# SeedSequence(seed, spawn_key=(k,)), so graphs are identical on every backend and worker count.
RNG_SCHEME = 2
DRIFT_SAMPLES = 512  # landings (at least, over all chunks) continued to measure the residual drift
DRIFT_TOL = 0.1  # residual drift after the brake, in cells, below which position-only cells count as Markov
DRIFT_STEPS = 100  # zero-control steps run after the brake to measure the residual drift


class DriftWarning(UserWarning):
    """The state still drifts more than ``DRIFT_TOL`` cells after the brake phase."""


class DivergenceError(ValueError):
    """The physics diverged while sampling (MuJoCo reset the rollouts): the graph would be meaningless."""


def check_divergence(sim: Simulator, n: int) -> None:
    """``DivergenceError`` if any of the ``n`` macro-steps ``sim`` ran diverged (:attr:`Simulator.diverged`),
    naming the likely settings: the timestep, the actuator gear and the joint damping. Other MuJoCo warnings
    (which :class:`Simulator` keeps out of ``MUJOCO_LOG.TXT``) are passed on as a ``UserWarning``."""
    if sim.diverged == 0:
        if sim.mujoco_warnings:
            warnings.warn(f"MuJoCo warned while sampling: {sim.mujoco_warnings[0].strip()}", stacklevel=2)
        return
    m = sim.model
    gear = float(np.abs(m.actuator_gear[:, 0]).max()) if m.nu else 0.0
    damping = float(m.dof_damping.min()) if m.nv else 0.0
    said = f" (MuJoCo: {sim.mujoco_warnings[0].strip()})" if sim.mujoco_warnings else ""
    raise DivergenceError(
        f"the physics diverged in {sim.diverged} of {n} sampled macro-steps and MuJoCo reset them{said}; "
        f"the simulation is unstable: lower <option timestep> (now {m.opt.timestep:g} s) or the actuator "
        f"gear (largest {gear:g}), or raise the joint damping (smallest {damping:g})"
    )


@dataclass(frozen=True)
class SampleChunk:
    """One unit of sampling work: plain data only (picklable for any backend, no ``MjModel``).

    Attributes:
        xml: the scene's self-contained MJCF XML (each worker compiles it; compiled models are cached
            per process).
        settings: the discretisation :class:`~hlmdp.mujoco.grid.GridSettings`.
        start, stop: the free-cell range ``[start, stop)`` (interior indices) this chunk samples.
        seed: the chunk's ``numpy.random.SeedSequence`` (``SeedSequence(settings.seed, spawn_key=(k,))``).
        nthread: rollout threads (None: :func:`hlmdp.utils.mujoco_threads`, 1 in parallel workers).
    """

    xml: str
    settings: GridSettings
    start: int
    stop: int
    seed: np.random.SeedSequence
    nthread: int | None = None


def chunk_seed(settings: GridSettings, k: int) -> np.random.SeedSequence:
    """The seed of sampling chunk ``k`` (RNG scheme 2): ``SeedSequence(settings.seed, spawn_key=(k,))``,
    i.e. ``SeedSequence(settings.seed).spawn(k + 1)[k]``."""
    return np.random.SeedSequence(settings.seed, spawn_key=(int(k),))


def chunks(xml: str, settings: GridSettings, n: int, *, nthread: int | None = None) -> list[SampleChunk]:
    """The sampling chunks of ``n`` free cells: ``settings.chunk`` cells each, chunk ``k`` seeded by
    :func:`chunk_seed` (fixed by the settings, never by the worker count)."""
    step = settings.chunk
    return [
        SampleChunk(xml, settings, a, min(a + step, n), chunk_seed(settings, k), nthread)
        for k, a in enumerate(range(0, n, step))
    ]


def sample_chunk(chunk: SampleChunk, space: CellSpace | None = None) -> dict[str, np.ndarray | int]:
    """Sample the macro-steps of one chunk of free cells (a pure work function for :func:`hlmdp.parallel.map`).

    ``space`` is the chunk's :class:`~hlmdp.mujoco.cells.CellSpace` when the caller holds it (a build in
    this process); by default a worker's own, compiled once per process (:func:`~hlmdp.mujoco.cells.cell_space`).

    Each cell gets ``settings.samples`` starts uniform in its start box and controls uniform in the
    actuators' ``ctrlrange``, drawn (in this order) from ``default_rng(chunk.seed)``; the result depends on
    the chunk's data only, so it is the same, bit for bit, on every backend. A deterministic share of the
    landings (at least :data:`DRIFT_SAMPLES` over all chunks) is continued with zero control for
    :data:`DRIFT_STEPS` steps to measure the residual drift.

    Returns:
        ``start``, ``end`` ``(m * samples, d)`` qpos and ``ctrl`` ``(m * samples, nu)`` (cell-major,
        ``m = stop - start``), ``drift`` ``(k,)`` in cells, ``steps`` (physics steps of the macro-steps).
    """
    s = chunk.settings
    space = cell_space(chunk.xml, s) if space is None else space
    model, grid, box_lo, box_hi = space.model, space.grid, space.box_lo, space.box_hi
    n, M = len(box_lo), s.samples
    if not 0 <= chunk.start < chunk.stop <= n:
        raise ValueError(f"chunk cell range [{chunk.start}, {chunk.stop}) is not inside [0, {n})")
    rng = np.random.default_rng(chunk.seed)
    a, b = box_lo[chunk.start : chunk.stop], box_hi[chunk.start : chunk.stop]
    m = len(a)
    u = rng.random((m, M, grid.d))
    start = (a[:, None, :] + u * (b - a)[:, None, :]).reshape(m * M, grid.d)
    cr = model.actuator_ctrlrange
    ctrl = rng.uniform(cr[:, 0], cr[:, 1], size=(m * M, model.nu))
    n_drift = min(m * M, -(-DRIFT_SAMPLES * m // n))  # ceil(DRIFT_SAMPLES * m / n): >= DRIFT_SAMPLES in all
    pick = rng.choice(m * M, size=n_drift, replace=False)
    with Simulator(model, nthread=chunk.nthread) as sim:
        final = sim.macro(sim.states_at(start), ctrl, s.hold, s.brake)
        steps = sim.steps
        end = final[:, sim.qpos]
        later = sim.macro(final[pick], np.zeros((len(pick), model.nu)), 1, DRIFT_STEPS - 1)
        check_divergence(sim, len(start) + len(pick))
        drift = np.abs(grid.delta(later[:, sim.qpos], end[pick]) / grid.width).max(axis=1)
    return {"start": start, "ctrl": ctrl, "end": end, "drift": drift, "steps": int(steps)}


def check_drift(drift: np.ndarray, name: str, settings: GridSettings) -> float:
    """The largest residual drift (cells); warns :class:`DriftWarning` above :data:`DRIFT_TOL`."""
    drift_max = float(drift.max())
    if drift_max > DRIFT_TOL:
        warnings.warn(
            f"{name}: the state still drifts {drift_max:.3g} cells after the brake (> {DRIFT_TOL}); "
            f"increase brake (now {settings.brake} steps)",
            DriftWarning,
            stacklevel=2,
        )
    return drift_max

"""Rollout-sampled LMDP graphs over a grid of cells in joint space: build or load one.

:func:`build_graph` compiles the model once into its cell space (:mod:`hlmdp.mujoco.cells`), then loads the
graph from the disk cache (:mod:`hlmdp.mujoco.cache`) or samples it: the free cells are sampled in chunks
of macro-steps (:mod:`hlmdp.mujoco.sampling`, stepped by :mod:`hlmdp.mujoco.simulator`) mapped with
:func:`hlmdp.parallel.map` on any backend, and the counts become a shadow-boundary LMDP
(:mod:`hlmdp.mujoco.graph`). :func:`discretise` does it for a registered scene (:mod:`hlmdp.mujoco.scenes`).
"""

from __future__ import annotations

import functools
import os
import time
import warnings
from pathlib import Path

from hlmdp import parallel
from hlmdp.mujoco.cache import (
    build_lock,
    cache_path,
    canonical_key,
    check_name,
    clean_temp_files,
    load_graph,
    save_graph,
)
from hlmdp.mujoco.cells import CellSpace
from hlmdp.mujoco.graph import CellGraph, assemble, sample_and_count
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.mjcf import compile_spec, read_file
from hlmdp.mujoco.sampling import DivergenceError, chunks
from hlmdp.mujoco.scenes import read_model
from hlmdp.mujoco.scenes import scene as get_scene
from hlmdp.parallel import Backend
from hlmdp.utils import mujoco_threads

__all__ = ["build_graph", "discretise"]


def build_graph(
    xml: str | os.PathLike,
    settings: GridSettings,
    *,
    name: str = "scene",
    cache: bool = True,
    nthread: int | None = None,
    backend: str | Backend = "serial",
) -> CellGraph:
    """Sample (or load from the cache) the cell graph of a model.

    The model is compiled once (:func:`hlmdp.mujoco.mjcf.compile_spec`: the model and the canonical XML of
    the cache key) into its :class:`~hlmdp.mujoco.cells.CellSpace`, which the graph keeps. The sampling is
    split into :class:`~hlmdp.mujoco.sampling.SampleChunk` s of ``settings.chunk`` free cells mapped with
    :func:`hlmdp.parallel.map`; the graph is identical, bit for bit, for every backend and worker count.

    Args:
        xml: self-contained MJCF XML (e.g. ``read_model(scene, render=False)`` or an inline string), or the
            ``pathlib.Path`` of an MJCF file (read with its includes, without rendering-only decoration).
        settings: the discretisation :class:`~hlmdp.mujoco.grid.GridSettings`.
        name: scene name (cache file name and LMDP name): a plain file name, no ``/``.
        cache: read and write the on-disk cache.
        nthread: rollout threads per chunk on the serial backend (default
            :func:`hlmdp.utils.mujoco_threads`; parallel workers use one each). The graph does not depend on it.
        backend: where the sampling chunks run: a :class:`hlmdp.parallel.Backend` or its kind
            (``"serial"``, the default, ``"process"``, ``"ray"`` or ``"dask"``).

    Returns:
        A :class:`~hlmdp.mujoco.graph.CellGraph` (``report["build_s"]`` is the sampling time).

    Raises:
        ValueError: bad XML, a model the grid does not fit, a grid without free cells, a bad backend, a
            name that is not a plain file name, or physics that diverge
            (:class:`~hlmdp.mujoco.sampling.DivergenceError`).
        TypeError: ``xml`` is neither a str nor a path.
    """
    if isinstance(xml, Path):
        xml = read_file(xml, render=False)
    elif not isinstance(xml, str):
        raise TypeError(
            f"xml must be MJCF text (str) or a pathlib.Path of an MJCF file, got {type(xml).__name__}"
        )
    check_name(name)
    if not isinstance(settings, GridSettings):
        raise TypeError(f"settings must be a hlmdp.mujoco.grid.GridSettings, got {type(settings).__name__}")
    where = Backend.of(backend)  # validated before the cache lock
    t0 = time.perf_counter()
    model, compiled = compile_spec(xml, source=f"{name} XML")
    space = CellSpace(model, settings)
    key = canonical_key(compiled, settings)
    if not cache:
        g = _sample_graph(space, xml, name=name, key=key, nthread=nthread, where=where)
        g.report["build_s"] = time.perf_counter() - t0
        return g
    return _cached_graph(space, xml, name=name, key=key, nthread=nthread, where=where, t0=t0)


def _cached_graph(
    space: CellSpace, xml: str, *, name: str, key: str, nthread: int | None, where: Backend, t0: float
) -> CellGraph:
    """The graph from the disk cache, or sampled and saved there (timings since ``t0`` in its report)."""
    path = cache_path(name, key)
    # One builder per graph on this machine: a concurrent build of the same graph (e.g. seeds of an
    # experiment on a process pool) waits for it and then loads the cached file.
    with build_lock(path):
        clean_temp_files(path)  # of saves a killed builder left behind
        if path.exists():
            try:
                g = load_graph(path, key, space, xml, name)
                g.report["load_s"] = time.perf_counter() - t0
                return g
            except Exception as err:  # corrupt or stale: rebuild, never trust it
                warnings.warn(f"graph cache {path} is unusable ({err}); rebuilding", stacklevel=3)
        g = _sample_graph(space, xml, name=name, key=key, nthread=nthread, where=where)
        g.report["build_s"] = time.perf_counter() - t0
        save_graph(path, g)
        return g


def _sample_graph(
    space: CellSpace, xml: str, *, name: str, key: str, nthread: int | None, where: Backend
) -> CellGraph:
    """Sample every free cell's macro-steps on ``where`` and assemble the graph (with timings in its report)."""
    if space.n == 0:
        raise ValueError(f"{name}: every cell of the grid is blocked by walls")
    serial = where.kind == "serial"
    work = chunks(xml, space.settings, space.n, nthread=nthread if serial else None)
    # In this process the chunks share the build's cell space; workers compile their own, once each.
    fn = functools.partial(sample_and_count, space=space) if serial else sample_and_count
    t_sample = time.perf_counter()
    try:
        parts = parallel.map(fn, work, backend=where, desc=f"sampling {name}")
    except DivergenceError as err:  # raised in a worker, which does not know the scene's name
        raise DivergenceError(f"{name}: {err}") from None
    sampling_s = time.perf_counter() - t_sample
    g = assemble(parts, space=space, xml=xml, name=name, key=key)
    g.report.update(
        sampling_s=sampling_s,
        steps_per_s=g.report["physics_steps"] / max(sampling_s, 1e-9),
        backend=where.kind,
        workers=where.workers,
        nthread=(mujoco_threads() if nthread is None else int(nthread)) if serial else 1,
    )
    return g


def discretise(
    scene: str,
    *,
    cache: bool = True,
    nthread: int | None = None,
    backend: str | Backend = "serial",
    **overrides: object,
) -> CellGraph:
    """The cell graph of a registered scene (:data:`hlmdp.mujoco.scenes.SCENES`), with setting overrides.

    ``backend`` (a :class:`hlmdp.parallel.Backend` or its kind) chooses where the sampling chunks run
    (:func:`build_graph`).

    Example:
        >>> g = discretise("point_mass_four_rooms", samples=32)  # doctest: +SKIP
        >>> g = discretise("reacher3", backend=Backend("process", workers=2))  # doctest: +SKIP
        >>> task = g.solve(scene("point_mass_four_rooms").tasks["corner"])  # doctest: +SKIP
    """
    return build_graph(
        read_model(scene, render=False),
        get_scene(scene).settings(**overrides),
        name=scene,
        cache=cache,
        nthread=nthread,
        backend=backend,
    )

"""Rendering: frames through ``mujoco.Renderer``, MP4/GIF, desirability heat-maps.

Headless rendering needs ``MUJOCO_GL=osmesa`` (libOSMesa) or ``egl``; set it before ``mujoco`` is first
imported (the CLI and the tests do). Renderers are always closed (context managers), so nothing is printed
at interpreter exit. Shadows and reflections are off by default (they cost most of the frame time under
OSMesa); the point-mass heat-map is a texture on a plane just above the floor (:func:`floor_heat_model`).
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import Region, fingertip
from hlmdp.utils import atomic_path, save_figure

if TYPE_CHECKING:  # matplotlib is heavy: imported only by code that plots
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "QUALITATIVE_CMAPS",
    "floor_heat_model",
    "gl_available",
    "heatmap_png",
    "render_frames",
    "workspace_png",
    "write_video",
]


def gl_available() -> tuple[bool, str]:
    """Whether an offscreen GL context can be made: ``(ok, reason)`` (the reason names the backend)."""
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='.1'/></worldbody></mujoco>")
        with mujoco.Renderer(m, 16, 16) as r:
            d = mujoco.MjData(m)
            r.update_scene(d)
            r.render()
    except Exception as err:  # any failure to load or create a context
        return False, f"MUJOCO_GL={backend}: {type(err).__name__}: {err}"
    return True, f"MUJOCO_GL={backend}"


def _colours(values: np.ndarray, cmap: str = "viridis", log: bool = True) -> np.ndarray:
    """``(n, 4)`` RGBA in [0, 1] of values (log10 scaled over the finite positive range)."""
    from matplotlib import colormaps  # matplotlib is heavy: loaded only by code that plots

    v = np.asarray(values, dtype=np.float64)
    if log:
        pos = v > 0
        floor = np.min(v[pos]) if pos.any() else 1.0
        v = np.log10(np.where(pos, v, floor))
    lo, hi = np.min(v), np.max(v)
    t = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    return np.asarray(colormaps[cmap](t))


def floor_heat_model(xml: str, graph: CellGraph, values: np.ndarray, *, upscale: int = 8) -> mujoco.MjModel:
    """Compile ``xml`` with a per-cell heat-map of ``values`` ``(n,)`` as a texture just above the floor.

    The heat-map is a 2-D texture (log10 colour scale, blocked cells grey) on a non-colliding plane that
    covers the grid, so it costs one textured quad per frame (per-cell geoms would cost a draw call each).
    Point-mass (x, y slide) grids only.
    """
    grid = graph.grid
    if grid.d != 2:
        raise ValueError(f"a floor heat-map needs a 2-D (x, y) grid, got {grid.d} dimensions")
    rgb = np.full((grid.n_all, 3), 0.55)
    rgb[graph.flat] = _colours(values)[:, :3]
    img = (rgb.reshape(*grid.cells, 3).transpose(1, 0, 2)[::-1] * 255).astype(
        np.uint8
    )  # rows: y from the top
    img = np.repeat(np.repeat(img, upscale, axis=0), upscale, axis=1)
    spec = mujoco.MjSpec.from_string(xml)
    tex = spec.add_texture(
        name="hlmdp_heat",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=img.shape[1],
        height=img.shape[0],
        nchannel=3,
    )
    tex.data = img.tobytes()
    mat = spec.add_material(name="hlmdp_heat")
    mat.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = "hlmdp_heat"
    centre = (grid.lo + grid.hi) / 2
    half = (grid.hi - grid.lo) / 2
    spec.worldbody.add_geom(
        name="hlmdp_heat",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[half[0], half[1], 0.01],
        pos=[centre[0], centre[1], 0.0005],
        material="hlmdp_heat",
        contype=0,
        conaffinity=0,
    )
    return spec.compile()


def render_frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    *,
    width: int = 320,
    height: int = 240,
    camera: str | int = "fixed",
    every: int = 1,
    shadows: bool = False,
    reflections: bool = False,
    target: tuple[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Render ``qpos`` ``(T, nq)`` (kinematics only) to ``(ceil(T / every), height, width, 3)`` uint8 frames.

    Args:
        model: an ``MjModel`` with an offscreen buffer at least ``width x height``.
        qpos: the trajectory.
        camera: camera name or id.
        every: render every ``every``-th state.
        shadows, reflections: the costly render flags.
        target: ``(geom name, (x, y))`` moves a decoration geom (e.g. the reacher's target) for the video.
    """
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    if qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, nq={model.nq}), got {qpos.shape}")
    if target is not None:
        model = _copy_with_target(model, *target)
    d = mujoco.MjData(model)
    picks = qpos[::every]
    out = np.empty((len(picks), height, width, 3), dtype=np.uint8)
    if isinstance(camera, str):
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam < 0:
            raise ValueError(f"model has no camera {camera!r}")
    else:
        cam = int(camera)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except ValueError as err:
        raise ValueError(f"cannot render {width}x{height}: {err}") from None
    with renderer as r:
        # Per frame only what changes: the scene and its flags persist across update_scene calls, and the
        # pixels go straight into `out` (no per-frame array). mj_forward (not just kinematics) keeps tendons
        # and tracking cameras right; on these models it costs ~3 us of the ~8 ms frame.
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
        for k, q in enumerate(picks):
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            r.update_scene(d, camera=cam)
            r.render(out=out[k])
    return out


def _copy_with_target(model: mujoco.MjModel, name: str, xy: np.ndarray) -> mujoco.MjModel:
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if g < 0:
        raise ValueError(f"model has no geom {name!r} to place the target")
    m = copy.copy(model)
    m.geom_pos[g, :2] = xy
    return m


def write_video(frames: np.ndarray, path: str | os.PathLike, *, fps: float = 25) -> Path:
    """Write ``(T, H, W, 3)`` uint8 frames as MP4 (imageio-ffmpeg, H.264) or GIF, chosen by the suffix."""
    import imageio.v2 as imageio  # the video writer (with imageio-ffmpeg): loaded only to write videos

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video path must end in .mp4 or .gif, got {path.name!r}")
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be a (T, H, W, 3) uint8 array, got {frames.shape} {frames.dtype}")
    with atomic_path(path) as tmp:
        if suffix == ".mp4":
            with imageio.get_writer(tmp, format="FFMPEG", fps=fps, macro_block_size=8, quality=7) as w:
                for f in frames:
                    w.append_data(f)
        else:
            imageio.mimsave(tmp, list(frames), format="GIF", duration=1.0 / fps, loop=0)
    return path


# Qualitative colour maps: integer values drawn with one of them are categories (subtask labels), not a scale.
QUALITATIVE_CMAPS = frozenset(
    {
        "tab10",
        "tab20",
        "tab20b",
        "tab20c",
        "Set1",
        "Set2",
        "Set3",
        "Paired",
        "Accent",
        "Dark2",
        "Pastel1",
        "Pastel2",
    }
)
_WALL_GREY = "0.55"


def _is_categorical(v: np.ndarray, cmap: str, log: bool) -> bool:
    """Integer labels ``>= 0`` under a qualitative colour map (and no log scale) are drawn as categories."""
    return (
        not log
        and cmap in QUALITATIVE_CMAPS
        and v.size > 0
        and bool(np.all(np.isfinite(v)) and np.all(v == np.round(v)) and v.min() >= 0)
    )


def _category_colours(labels: np.ndarray, cmap: str) -> dict[int, tuple]:
    """One colour per label present; the map's greys are skipped so that no label looks like a wall."""
    import matplotlib  # matplotlib is heavy: loaded only by code that plots

    colours = [c for c in matplotlib.colormaps[cmap].colors if not np.allclose(c[0], c[1:3], atol=0.02)]
    return {int(j): matplotlib.colors.to_rgba(colours[int(j) % len(colours)]) for j in np.unique(labels)}


def _legend_below(ax: Axes, handles: list, *, title: str | None = None, dark: bool = False) -> None:
    """A legend under the axes (never over the data); a grey frame so white trajectories stay visible."""
    if not handles:
        return
    ax.legend(
        handles=handles,
        title=title,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16),
        ncol=min(len(handles), 5),
        fontsize=7,
        title_fontsize=7,
        frameon=True,
        facecolor="0.45" if dark else "white",
        labelcolor="white" if dark else None,
    )


def _region_handles(regions: list[Region] | None, kind: str) -> list:
    from matplotlib.patches import Patch  # matplotlib is heavy: loaded only by code that plots

    names = [getattr(r, "label", "") for r in regions or [] if hasattr(r, kind)]
    if not names:
        return []
    named = sorted(set(names))
    if len(named) == 1 and 0 < len(named[0]) <= 30:
        text = f"goal region ({named[0]})"
    else:
        text = "goal region" if len(names) == 1 else f"goal regions ({len(names)})"
    return [Patch(facecolor="none", edgecolor="red", lw=1.5, label=text)]


def _draw_cells(
    fig: Figure, ax: Axes, graph: CellGraph, v: np.ndarray, *, log: bool, label: str, cmap: str
) -> tuple[list, str | None]:
    """Per-cell values ``v`` ``(n,)`` drawn over the 2-D grid (walls grey): categories with a legend entry
    each, else a colour scale with a colour bar. Returns the legend handles and the legend's title."""
    import matplotlib
    from matplotlib.patches import Patch

    grid = graph.grid
    extent = (grid.lo[0], grid.hi[0], grid.lo[1], grid.hi[1])
    walls = graph.flat.size < grid.n_all
    if _is_categorical(v, cmap, log):
        colours = _category_colours(v, cmap)
        rgba = np.tile(matplotlib.colors.to_rgba(_WALL_GREY), (grid.n_all, 1))
        rgba[graph.flat] = [colours[int(j)] for j in v]
        rgba = rgba.reshape((*tuple(grid.cells), 4)).transpose(1, 0, 2)  # rows = second coordinate
        ax.imshow(rgba, origin="lower", extent=extent, interpolation="nearest")
        handles = [Patch(color=c, label=str(j)) for j, c in colours.items()]
        if walls:
            handles.append(Patch(color=_WALL_GREY, label="wall / blocked"))
        return handles, label
    img = np.full(grid.n_all, np.nan)
    if log:
        pos = v > 0
        img[graph.flat] = np.log10(np.where(pos, v, np.min(v[pos]) if pos.any() else 1.0))
    else:
        img[graph.flat] = v
    img = img.reshape(tuple(grid.cells)).T  # rows = second coordinate
    cm = matplotlib.colormaps[cmap].with_extremes(bad=_WALL_GREY)
    im = ax.imshow(img, origin="lower", extent=extent, cmap=cm, interpolation="nearest")
    fig.colorbar(im, ax=ax, label=label + (" (grey: wall / blocked)" if walls else ""))
    return [], None


def heatmap_png(
    graph: CellGraph,
    values: np.ndarray,
    path: str | os.PathLike,
    *,
    title: str = "",
    regions: list[Region] | None = None,
    trajectories: list[np.ndarray] | None = None,
    log: bool = True,
    label: str = "log10 z",
    axes: tuple[str, str] = ("x (m)", "y (m)"),
    cmap: str = "viridis",
) -> Path:
    """A 2-D heat-map of per-cell ``values`` ``(n,)`` over the grid (walls grey), with regions and paths.

    For a point mass the axes are x, y in metres (the floor); for a 2-link reacher they are the joint angles.
    Integer values with a qualitative ``cmap`` (:data:`QUALITATIVE_CMAPS`, e.g. ``"tab10"``) and
    ``log=False`` are categories (subtask labels): one colour and one legend entry per label present, no
    colour bar. Goal regions are red boxes and trajectories white lines (a dot at the start); a legend under
    the plot says so.
    """
    import matplotlib  # matplotlib is heavy: loaded only by code that plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    grid = graph.grid
    if grid.d != 2:
        raise ValueError(f"heatmap_png draws 2-D grids, got {grid.d} dimensions")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (graph.n,):
        raise ValueError(f"values must have shape (n={graph.n},), got {v.shape}")
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(5.2, 4.4), dpi=110)
    handles, legend_title = _draw_cells(fig, ax, graph, v, log=log, label=label, cmap=cmap)
    for r in regions or []:
        if hasattr(r, "lo"):
            ax.add_patch(Rectangle(r.lo, r.hi[0] - r.lo[0], r.hi[1] - r.lo[1], fill=False, ec="red", lw=1.5))
    handles += _region_handles(regions, "lo")
    for tr in trajectories or []:
        tr = np.asarray(tr)
        ax.plot(tr[:, 0], tr[:, 1], "-", color="white", lw=0.9, alpha=0.9)
        ax.plot(tr[0, 0], tr[0, 1], "o", color="white", ms=3)
    if trajectories:
        handles.append(
            Line2D([], [], color="white", lw=0.9, marker="o", ms=3, label="trajectory (dot: start)")
        )
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    _legend_below(ax, handles, title=legend_title, dark=bool(trajectories))
    fig.tight_layout()
    return save_figure(fig, path, bbox_inches="tight")


def workspace_png(
    graph: CellGraph,
    values: np.ndarray,
    path: str | os.PathLike,
    *,
    regions: list[Region] | None = None,
    title: str = "",
    body: str = "finger",
    log: bool = True,
    cmap: str = "viridis",
    label: str = "log10 z",
) -> Path:
    """Reacher heat-map on the fingertip workspace: each cell's centre fingertip, coloured by ``values``.

    Where several cells put the fingertip at the same place (elbow up / down), the larger value is on top.
    Integer values with a qualitative ``cmap`` and ``log=False`` are categories, one legend entry each (as
    :func:`heatmap_png`); target regions are red circles, named in a legend under the plot.
    """
    import matplotlib  # matplotlib is heavy: loaded only by code that plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    v = np.asarray(values, dtype=np.float64)
    if v.shape != (graph.n,):
        raise ValueError(f"values must have shape (n={graph.n},), got {v.shape}")
    from matplotlib.patches import Patch

    tip = fingertip(graph.model, graph.centres, body=body)
    fig, ax = plt.subplots(figsize=(5.2, 4.4), dpi=110)
    handles: list = []
    legend_title: str | None = None
    if _is_categorical(v, cmap, log):
        colours = _category_colours(v, cmap)
        for j, c in colours.items():
            ax.scatter(tip[v == j, 0], tip[v == j, 1], color=c, s=6)
        handles += [Patch(color=c, label=str(j)) for j, c in colours.items()]
        legend_title = label
    else:
        lv = np.log10(np.maximum(v, np.min(v[v > 0]) if (v > 0).any() else 1.0)) if log else v
        order = np.argsort(lv, kind="stable")
        sc = ax.scatter(tip[order, 0], tip[order, 1], c=lv[order], s=6, cmap=cmap)
        fig.colorbar(sc, ax=ax, label=label)
    for r in regions or []:
        if hasattr(r, "pos"):
            ax.add_patch(Circle(r.pos, r.radius, fill=False, ec="red", lw=1.5))
    handles += _region_handles(regions, "pos")
    ax.set_aspect("equal")
    ax.set_xlabel("fingertip x (m)")
    ax.set_ylabel("fingertip y (m)")
    ax.set_title(title, fontsize=9)
    _legend_below(ax, handles, title=legend_title)
    fig.tight_layout()
    return save_figure(fig, path, bbox_inches="tight")

"""MuJoCo scenes shipped with hlmdp (``mjcf/``), their discretisation defaults and their tasks.

Scenes are written in the style of dm_control's suite: one XML per scene in ``mjcf/`` with shared materials,
skybox and visual settings in ``mjcf/common/`` pulled in by ``<include>``. :func:`read_model` resolves a
scene into one self-contained XML string (:mod:`hlmdp.mujoco.mjcf`) and, for sampling, drops the
rendering-only decoration (skybox texture, visual settings).

Each scene is registered in :data:`SCENES` (dm_control's ``SUITE.add`` habit) with its default
discretisation :class:`~hlmdp.mujoco.grid.GridSettings` (the grid ``cells``, ``lo``, ``hi``, ``wrap`` over
``qpos``, the macro-step: ``hold`` physics steps of a held random control, then ``brake`` steps of zero
control) and named tasks. A task is a :class:`Region`: a :class:`BoxRegion` or a :class:`DiscRegion` in
``qpos`` (point masses) or a :class:`TargetRegion` in fingertip space (reachers).

dm_control's own suite tasks are scenes too (``dmc_reacher``, ``dmc_point_mass``: file
``"dm_control:<domain>"``): their XML is read through ``dm_control.suite`` and resolved like ours, so the
graph of a suite task is sampled from exactly the physics its benchmark runs, through the same
discretiser and cache.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.mjcf import MJCF_DIR, compile_xml, read_file, resolve_xml

__all__ = [
    "DM_CONTROL_PREFIX",
    "SCENES",
    "BoxRegion",
    "DiscRegion",
    "Region",
    "Scene",
    "TargetRegion",
    "UnionRegion",
    "dm_control_xml",
    "fingertip",
    "load_model",
    "read_model",
    "register",
    "scene",
]


# --------------------------------------------------------------------------------------------- regions
class Region(Protocol):
    """A goal region: what a task is in a MuJoCo scene (success is judged on the true state).

    ``contains(model, qpos)`` ``(E,)`` bool: which of the ``(E, nq)`` true states lie in the region;
    ``cell_mask(model, corners)`` ``(n,)`` bool: which cells, given by their ``(n, 2**d, d)`` corners, the
    region can contain a point of (the graph's goal cells); ``label``: a human-readable name.
    """

    @property
    def label(self) -> str: ...

    def contains(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray: ...

    def cell_mask(self, model: mujoco.MjModel, corners: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class BoxRegion:
    """An axis-aligned box ``lo <= qpos[dims] <= hi`` in joint coordinates (point-mass goal regions).

    Args:
        lo: ``(d,)`` lower corner.
        hi: ``(d,)`` upper corner.
        label: human-readable name.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    label: str = "box"

    def contains(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        """``(E,)`` bool: which of the ``(E, nq)`` true states lie in the region."""
        x = np.atleast_2d(np.asarray(qpos, dtype=np.float64))[:, : len(self.lo)]
        return np.all((x >= np.asarray(self.lo)) & (x <= np.asarray(self.hi)), axis=1)

    def cell_mask(self, model: mujoco.MjModel, corners: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: cells (given by their ``(n, 2**d, d)`` corners) that intersect the region.

        A cell counts when the region can contain a point of it: its box overlaps the region with positive
        volume (cells that only touch the region's faces do not count).
        """
        lo_c, hi_c = corners.min(axis=1), corners.max(axis=1)
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        eps = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
        return np.all((hi_c > lo + eps) & (lo_c < hi - eps), axis=1)


@dataclass(frozen=True)
class TargetRegion:
    """A disc of ``radius`` around ``pos`` (x, y) that the fingertip body must reach (reacher tasks).

    Goal cells are the joint-space cells whose fingertip *can* lie inside the disc, decided on the cell's
    corners (a cell counts when any corner's fingertip is inside), not its centre; success is always judged
    on the true fingertip position.
    """

    pos: tuple[float, float]
    radius: float
    body: str = "finger"
    label: str = "target"

    def contains(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        tip = fingertip(model, qpos, body=self.body)
        return np.hypot(*(tip - np.asarray(self.pos)).T) <= self.radius

    def cell_mask(self, model: mujoco.MjModel, corners: np.ndarray) -> np.ndarray:
        n, k, d = corners.shape
        inside = self.contains(model, corners.reshape(n * k, d)).reshape(n, k)
        return inside.any(axis=1)


@dataclass(frozen=True)
class DiscRegion:
    """A disc ``|qpos[:2] - pos| <= radius`` in joint coordinates (dm_control's point_mass target).

    Goal cells are the cells whose box comes within ``radius`` of the centre (the distance from ``pos`` to
    the cell box), so a disc smaller than one cell still has its cell; success is judged on the true state.
    """

    pos: tuple[float, float]
    radius: float
    label: str = "disc"

    def contains(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))[:, :2]
        return np.hypot(*(q - np.asarray(self.pos)).T) <= self.radius

    def cell_mask(self, model: mujoco.MjModel, corners: np.ndarray) -> np.ndarray:
        lo, hi = corners[..., :2].min(axis=1), corners[..., :2].max(axis=1)
        p = np.asarray(self.pos, dtype=np.float64)
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)  # distance from the centre to the cell box
        return np.linalg.norm(gap, axis=1) <= self.radius


@dataclass(frozen=True)
class UnionRegion:
    """The union (OR) of regions: ``contains`` and ``cell_mask`` are the element-wise OR of the parts."""

    parts: tuple[Region, ...]
    label: str = "union"

    def contains(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        return np.any([p.contains(model, qpos) for p in self.parts], axis=0)

    def cell_mask(self, model: mujoco.MjModel, corners: np.ndarray) -> np.ndarray:
        return np.any([p.cell_mask(model, corners) for p in self.parts], axis=0)


def fingertip(model: mujoco.MjModel, qpos: np.ndarray, *, body: str = "finger") -> np.ndarray:
    """Planar forward kinematics: ``(E, 2)`` world (x, y) of ``body`` for ``(E, nq)`` hinge angles.

    Valid for the planar chains of the reacher scenes (every ancestor body has at most one hinge about z at
    its origin, no body rotation in the XML). Vectorised over states; agrees with ``mj_kinematics``.
    """
    q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if b < 0:
        raise ValueError(f"model has no body {body!r} (needed for the fingertip position)")
    xy = np.zeros((q.shape[0], 2))
    while b > 0:
        # Express the child's position in the parent frame: rotate by this body's hinge, then offset.
        if model.body_jntnum[b] > 1:
            raise ValueError(f"body {b} has {model.body_jntnum[b]} joints; fingertip() expects planar hinges")
        if model.body_jntnum[b] == 1:
            j = model.body_jntadr[b]
            th = q[:, model.jnt_qposadr[j]]
            c, s = np.cos(th), np.sin(th)
            xy = np.stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]], axis=1)
        xy = xy + model.body_pos[b, :2]
        b = model.body_parentid[b]
    return xy


# ---------------------------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class Scene:
    """A registered scene: its XML file, its default discretisation and its tasks.

    Attributes:
        name: registry name.
        file: XML file name in ``mjcf/``.
        discretisation: the default :class:`~hlmdp.mujoco.grid.GridSettings`: the grid over ``qpos``
            (``cells``, ``lo``, ``hi`` in radians for hinges and metres for slides, ``wrap`` for unlimited
            hinges), the macro-step (``hold`` steps of a held random control, then ``brake`` steps of zero
            control, which bring the velocity close to rest), ``margin`` (start points keep this distance
            from blocked or outer cell faces: the mass radius), ``walls`` (box geoms named ``wall*`` block
            the cells whose centre they cover) and ``samples`` per cell. Its fields are also readable as
            attributes of the scene (``scene.cells``, ``scene.hold``, ...).
        tasks: name -> region.
        rooms: name -> region of each room (for checking whether NMF subtasks find them).
        subtasks: NMF rank the demo distils from the full task basis (0: none).
        tags: dm_control-style tags.
    """

    name: str
    file: str
    discretisation: GridSettings
    tasks: dict[str, Region] = field(default_factory=dict)
    rooms: dict[str, Region] = field(default_factory=dict)
    subtasks: int = 0
    tags: tuple[str, ...] = ()

    def settings(self, **overrides: object) -> GridSettings:
        """The discretiser's :class:`~hlmdp.mujoco.grid.GridSettings` for this scene (with overrides)."""
        known = {f.name for f in dataclasses.fields(GridSettings)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown discretisation setting(s) {unknown}; settings are {sorted(known)}")
        return self.discretisation.replace(**overrides)

    # The grid and macro-step fields, read through to the settings.
    cells = property(lambda self: self.discretisation.cells)
    lo = property(lambda self: self.discretisation.lo)
    hi = property(lambda self: self.discretisation.hi)
    wrap = property(lambda self: self.discretisation.wrap)
    hold = property(lambda self: self.discretisation.hold)
    brake = property(lambda self: self.discretisation.brake)
    margin = property(lambda self: self.discretisation.margin)
    walls = property(lambda self: self.discretisation.walls)
    samples = property(lambda self: self.discretisation.samples)


SCENES: dict[str, Scene] = {}


def register(s: Scene) -> Scene:
    """Add a scene to :data:`SCENES` (a new name for a changed scene once results depend on it)."""
    if s.name in SCENES and SCENES[s.name] != s:
        raise ValueError(f"scene {s.name!r} is already registered")
    SCENES[s.name] = s
    return s


def scene(name: str) -> Scene:
    """The registered scene ``name``; ``ValueError`` lists the known ones."""
    try:
        return SCENES[name]
    except KeyError:
        raise ValueError(f"unknown scene {name!r}; registered scenes: {', '.join(sorted(SCENES))}") from None


_C = 0.024  # point-mass cell size: 25 cells over [-0.3, 0.3]
_PM = GridSettings(
    cells=(25, 25), lo=(-0.3, -0.3), hi=(0.3, 0.3), wrap=(False, False), hold=10, brake=15, samples=128,
    margin=0.0105, walls=True,  # margin: the mass radius 0.01 plus a little
)  # fmt: skip

register(
    Scene(
        name="point_mass_open",
        file="point_mass_open.xml",
        discretisation=_PM,
        tasks={
            "corner": BoxRegion((0.3 - 3 * _C, 0.3 - 3 * _C), (0.3, 0.3), "top-right corner (3x3 cells)"),
            "corner_bl": BoxRegion((-0.3, -0.3), (-0.3 + 3 * _C, -0.3 + 3 * _C), "bottom-left corner"),
        },
        tags=("point_mass", "2d"),
    )
)
register(
    Scene(
        name="point_mass_four_rooms",
        file="point_mass_four_rooms.xml",
        discretisation=_PM,
        tasks={
            # Regions are aligned to cell faces, so cell membership and the true state agree exactly.
            "corner": BoxRegion(
                (0.3 - 3 * _C, 0.3 - 3 * _C), (0.3, 0.3), "top-right room corner (3x3 cells)"
            ),
            "corner_bl": BoxRegion((-0.3, -0.3), (-0.3 + 3 * _C, -0.3 + 3 * _C), "bottom-left room corner"),
            "room_tl": BoxRegion((-0.3, 0.012), (-0.012, 0.3), "top-left room"),
        },
        rooms={
            "TL": BoxRegion((-0.3, 0.012), (-0.012, 0.3), "top-left room"),
            "TR": BoxRegion((0.012, 0.012), (0.3, 0.3), "top-right room"),
            "BL": BoxRegion((-0.3, -0.3), (-0.012, -0.012), "bottom-left room"),
            "BR": BoxRegion((0.012, -0.3), (0.3, -0.012), "bottom-right room"),
        },
        subtasks=4,
        tags=("point_mass", "2d", "walls"),
    )
)
_DEG = np.pi / 180
_REACHER_TASKS = {  # the same two fixed targets for both reachers
    "target": TargetRegion((0.1, 0.1), 0.05, label="target at (.1, .1), r .05"),
    "target_b": TargetRegion((-0.15, -0.05), 0.05, label="target at (-.15, -.05), r .05"),
}
# dm_control's reacher in joint space: the shoulder wraps, the wrist stops at +-160 degrees
_REACHER2_GRID = GridSettings(
    cells=(24, 24),
    lo=(-np.pi, -160 * _DEG),
    hi=(np.pi, 160 * _DEG),
    wrap=(True, False),
    hold=5,
    brake=30,
    samples=128,
)

register(
    Scene(
        name="reacher2",
        file="reacher2.xml",
        discretisation=_REACHER2_GRID,
        tasks=dict(_REACHER_TASKS),
        subtasks=4,
        tags=("reacher", "2d"),
    )
)
register(
    Scene(
        name="reacher3",
        file="reacher3.xml",
        discretisation=GridSettings(
            cells=(16, 16, 16),
            lo=(-np.pi, -150 * _DEG, -150 * _DEG),
            hi=(np.pi, 150 * _DEG, 150 * _DEG),
            wrap=(True, False, False),
            hold=6,
            brake=8,
            samples=64,
        ),
        tasks=dict(_REACHER_TASKS),
        tags=("reacher", "3d"),
    )
)

register(
    Scene(
        name="reacher4",
        file="reacher4.xml",
        discretisation=GridSettings(
            cells=(16, 16, 16, 16),
            lo=(-np.pi, -150 * _DEG, -150 * _DEG, -150 * _DEG),
            hi=(np.pi, 150 * _DEG, 150 * _DEG, 150 * _DEG),
            wrap=(True, False, False, False),
            hold=6,
            brake=8,
            samples=32,
            chunk=256,
        ),
        tasks=dict(_REACHER_TASKS),
        tags=("reacher", "4d"),
    )
)


# dm_control's suite tasks: the same physics as ``dm_control.suite.load(domain, ...)`` (the suite sets
# only the target's size and position per episode, which the graph does not depend on).
DM_CONTROL_PREFIX = "dm_control:"
register(
    Scene(
        name="dmc_reacher",
        file=DM_CONTROL_PREFIX + "reacher",
        # 64 samples: 576 cells x 64 x 35 = 1.29e6 physics steps (drift 0.05 cells, self-loops 0.07)
        discretisation=dataclasses.replace(_REACHER2_GRID, samples=64),
        tags=("reacher", "2d", "dm_control"),
    )
)
register(
    Scene(
        name="dmc_point_mass",
        file=DM_CONTROL_PREFIX + "point_mass",
        # the joint range +-0.29; brake 30 = two time constants m / b = 0.3 s of the damped mass
        discretisation=GridSettings(
            cells=(24, 24),
            lo=(-0.29, -0.29),
            hi=(0.29, 0.29),
            wrap=(False, False),
            hold=10,
            brake=30,
            samples=64,
        ),
        tasks={"target": DiscRegion((0.0, 0.0), 0.015, label="point_mass-easy target, r .015")},
        tags=("point_mass", "2d", "dm_control"),
    )
)


def dm_control_xml(domain: str, *, render: bool = True) -> str:
    """The self-contained XML of a dm_control suite domain (its ``common/`` includes inlined)."""
    from dm_control import suite  # optional heavy dependency (loads every suite domain)

    if not hasattr(suite, domain) or not hasattr(getattr(suite, domain), "get_model_and_assets"):
        raise ValueError(f"dm_control has no suite domain {domain!r}")
    text, _ = getattr(suite, domain).get_model_and_assets()
    text = text.decode() if isinstance(text, bytes) else text
    return resolve_xml(text, Path(suite.__file__).parent, render=render, source=f"dm_control {domain}")


# ------------------------------------------------------------------------------------------ XML loading
def read_model(name: str | os.PathLike, *, render: bool = True) -> str:
    """The self-contained MJCF XML of a registered scene (or of an ``.xml`` file path).

    Args:
        name: a key of :data:`SCENES`, or a path to an MJCF file.
        render: False drops rendering-only decoration (skybox, visual settings) for sampling.
    """
    if isinstance(name, os.PathLike):
        return read_file(Path(name), render=render)
    if name in SCENES:
        file = SCENES[name].file
        if file.startswith(DM_CONTROL_PREFIX):
            return dm_control_xml(file[len(DM_CONTROL_PREFIX) :], render=render)
        return read_file(MJCF_DIR / file, render=render)
    if str(name).endswith(".xml"):
        return read_file(Path(name), render=render)
    raise ValueError(f"unknown scene {name!r}; registered scenes: {', '.join(sorted(SCENES))}")


def load_model(name_or_xml: str | os.PathLike, *, render: bool = True) -> mujoco.MjModel:
    """Compile a scene (name, ``.xml`` path or XML text) to a ``mujoco.MjModel``; errors name the source."""
    if isinstance(name_or_xml, os.PathLike):
        return compile_xml(read_file(Path(name_or_xml), render=render), source=str(name_or_xml))
    if not isinstance(name_or_xml, str):
        raise TypeError(f"expected a scene name, an .xml path or MJCF text, got {type(name_or_xml).__name__}")
    text = name_or_xml if name_or_xml.lstrip().startswith("<") else read_model(name_or_xml, render=render)
    return compile_xml(text)

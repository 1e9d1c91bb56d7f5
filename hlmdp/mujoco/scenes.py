"""MuJoCo scenes shipped with hlmdp (``mjcf/``), their discretisation defaults and their tasks.

Scenes are written in the style of dm_control's suite: one XML per scene in ``mjcf/`` with shared materials,
skybox and visual settings in ``mjcf/common/`` pulled in by ``<include>``. :func:`read_model` resolves every
include into one self-contained XML string (so its hash identifies the model) and, for sampling, drops the
rendering-only decoration (skybox texture, visual settings).

Each scene is registered in :data:`SCENES` (dm_control's ``SUITE.add`` habit) with the grid the discretiser
uses (``cells``, ``lo``, ``hi``, ``wrap`` over ``qpos``), the macro-step (``hold`` physics steps of a held
random control, then ``brake`` steps of zero control) and named tasks. A task is a :class:`BoxRegion` in
``qpos`` (point mass) or a :class:`TargetRegion` in fingertip space (reachers).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "MJCF_DIR",
    "RENDER_ONLY_INCLUDES",
    "SCENES",
    "BoxRegion",
    "Scene",
    "TargetRegion",
    "fingertip",
    "load_model",
    "read_model",
    "register",
    "resolve_xml",
    "scene",
]

MJCF_DIR = Path(__file__).resolve().parent.parent / "mjcf"
# Includes that only decorate rendering; read_model(render=False) leaves them out of the sampling model.
RENDER_ONLY_INCLUDES = frozenset({"skybox.xml", "visual.xml"})


# --------------------------------------------------------------------------------------------- regions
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

    def contains(self, model: Any, qpos: np.ndarray) -> np.ndarray:
        """``(E,)`` bool: which of the ``(E, nq)`` true states lie in the region."""
        x = np.atleast_2d(np.asarray(qpos, dtype=np.float64))[:, : len(self.lo)]
        return np.all((x >= np.asarray(self.lo)) & (x <= np.asarray(self.hi)), axis=1)

    def cell_mask(self, model: Any, corners: np.ndarray) -> np.ndarray:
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

    def contains(self, model: Any, qpos: np.ndarray) -> np.ndarray:
        tip = fingertip(model, qpos, body=self.body)
        return np.hypot(*(tip - np.asarray(self.pos)).T) <= self.radius

    def cell_mask(self, model: Any, corners: np.ndarray) -> np.ndarray:
        n, k, d = corners.shape
        inside = self.contains(model, corners.reshape(n * k, d)).reshape(n, k)
        return inside.any(axis=1)


Region = BoxRegion | TargetRegion


def fingertip(model: Any, qpos: np.ndarray, *, body: str = "finger") -> np.ndarray:
    """Planar forward kinematics: ``(E, 2)`` world (x, y) of ``body`` for ``(E, nq)`` hinge angles.

    Valid for the planar chains of the reacher scenes (every ancestor body has at most one hinge about z at
    its origin, no body rotation in the XML). Vectorised over states; agrees with ``mj_kinematics``.
    """
    import mujoco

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
    """A registered scene: its XML file, the grid over ``qpos`` and the macro-step.

    Attributes:
        name: registry name (also the XML file stem unless ``file`` is given).
        file: XML file name in ``mjcf/``.
        cells: cells per ``qpos`` dimension.
        lo, hi: grid bounds per dimension (radians for hinges, metres for slides).
        wrap: per dimension, True for an unlimited hinge (``hi - lo`` is the period).
        hold: physics steps a sampled random control is held.
        brake: physics steps of zero control after it (brings the velocity close to rest).
        margin: start points keep this distance from blocked or outer cell faces (the mass radius).
        walls: True when box geoms named ``wall*`` block the cells whose centre they cover.
        samples: sampled macro-steps per cell.
        tasks: name -> region.
        rooms: name -> region of each room (for checking whether NMF subtasks find them).
        subtasks: NMF rank the demo distils from the full task basis (0: none).
        tags: dm_control-style tags.
    """

    name: str
    file: str
    cells: tuple[int, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    wrap: tuple[bool, ...]
    hold: int
    brake: int
    margin: float = 0.0
    walls: bool = False
    samples: int = 64
    tasks: dict[str, Region] = field(default_factory=dict)
    rooms: dict[str, Region] = field(default_factory=dict)
    subtasks: int = 0
    tags: tuple[str, ...] = ()

    def settings(self, **overrides: Any):
        """The discretiser's :class:`~hlmdp.mujoco.discretise.Settings` for this scene (with overrides)."""
        import dataclasses

        from hlmdp.mujoco.discretise import Settings

        known = {f.name for f in dataclasses.fields(Settings)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown discretisation setting(s) {unknown}; settings are {sorted(known)}")
        kw = dict(
            cells=self.cells,
            lo=self.lo,
            hi=self.hi,
            wrap=self.wrap,
            hold=self.hold,
            brake=self.brake,
            margin=self.margin,
            walls=self.walls,
            samples=self.samples,
        )
        kw.update(overrides)
        return Settings(**kw)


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
_PM = dict(
    cells=(25, 25), lo=(-0.3, -0.3), hi=(0.3, 0.3), wrap=(False, False), hold=10, brake=15, samples=128
)
_PM_MARGIN = 0.0105  # mass radius 0.01 plus a little

register(
    Scene(
        name="point_mass_open",
        file="point_mass_open.xml",
        margin=_PM_MARGIN,
        walls=True,
        tasks={
            "corner": BoxRegion((0.3 - 3 * _C, 0.3 - 3 * _C), (0.3, 0.3), "top-right corner (3x3 cells)"),
            "corner_bl": BoxRegion((-0.3, -0.3), (-0.3 + 3 * _C, -0.3 + 3 * _C), "bottom-left corner"),
        },
        tags=("point_mass", "2d"),
        **_PM,
    )
)
register(
    Scene(
        name="point_mass_four_rooms",
        file="point_mass_four_rooms.xml",
        margin=_PM_MARGIN,
        walls=True,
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
        **_PM,
    )
)
_DEG = np.pi / 180
register(
    Scene(
        name="reacher2",
        file="reacher2.xml",
        cells=(24, 24),
        lo=(-np.pi, -160 * _DEG),
        hi=(np.pi, 160 * _DEG),
        wrap=(True, False),
        hold=5,
        brake=30,
        samples=128,
        tasks={
            "target": TargetRegion((0.1, 0.1), 0.05, label="target at (.1, .1), r .05"),
            "target_b": TargetRegion((-0.15, -0.05), 0.05, label="target at (-.15, -.05), r .05"),
        },
        subtasks=4,
        tags=("reacher", "2d"),
    )
)
register(
    Scene(
        name="reacher3",
        file="reacher3.xml",
        cells=(16, 16, 16),
        lo=(-np.pi, -150 * _DEG, -150 * _DEG),
        hi=(np.pi, 150 * _DEG, 150 * _DEG),
        wrap=(True, False, False),
        hold=6,
        brake=8,
        samples=64,
        tasks={
            "target": TargetRegion((0.1, 0.1), 0.05, label="target at (.1, .1), r .05"),
            "target_b": TargetRegion((-0.15, -0.05), 0.05, label="target at (-.15, -.05), r .05"),
        },
        tags=("reacher", "3d"),
    )
)


# ------------------------------------------------------------------------------------------ XML loading
def resolve_xml(text: str, base_dir: str | Path, *, render: bool = True, source: str = "<string>") -> str:
    """Inline every ``<include file=...>`` of an MJCF document (recursively) relative to ``base_dir``.

    Args:
        text: MJCF XML text.
        base_dir: folder the include paths are relative to.
        render: keep rendering-only includes (:data:`RENDER_ONLY_INCLUDES`); False drops them for sampling.
        source: name used in error messages.

    Returns:
        A self-contained XML string (no includes, so no paths left to resolve).

    Raises:
        ValueError: on malformed XML or a missing include, naming the file.
    """
    base_dir = Path(base_dir)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"malformed MJCF XML in {source}: {err}") from None
    if root.tag != "mujoco":
        raise ValueError(f"{source}: the root element must be <mujoco>, got <{root.tag}>")
    _inline(root, base_dir, render, source)
    return ET.tostring(root, encoding="unicode")


def _inline(elem: ET.Element, base_dir: Path, render: bool, source: str) -> None:
    for i, child in reversed(list(enumerate(list(elem)))):
        if child.tag == "include":
            fname = child.get("file")
            if not fname:
                raise ValueError(f"{source}: <include> without a file attribute")
            path = (base_dir / fname).resolve()
            elem.remove(child)
            if not render and path.name in RENDER_ONLY_INCLUDES:
                continue
            if not path.is_file():
                raise ValueError(f"{source}: included file {fname!r} not found (looked for {path})")
            try:
                inc = ET.fromstring(path.read_text())
            except ET.ParseError as err:
                raise ValueError(f"malformed MJCF XML in {path}: {err}") from None
            _inline(inc, path.parent, render, str(path))
            for k, grand in enumerate(list(inc)):
                elem.insert(i + k, grand)
        else:
            _inline(child, base_dir, render, source)


def read_model(name: str, *, render: bool = True) -> str:
    """The self-contained MJCF XML of a registered scene (or of an ``.xml`` file path).

    Args:
        name: a key of :data:`SCENES`, or a path to an MJCF file.
        render: False drops rendering-only decoration (skybox, visual settings) for sampling.
    """
    if name in SCENES:
        path = MJCF_DIR / SCENES[name].file
    elif str(name).endswith(".xml"):
        path = Path(name)
        if not path.is_file():
            raise ValueError(f"MJCF file {name!r} not found")
    else:
        raise ValueError(f"unknown scene {name!r}; registered scenes: {', '.join(sorted(SCENES))}")
    return resolve_xml(path.read_text(), path.parent, render=render, source=str(path))


def load_model(name_or_xml: str, *, render: bool = True):
    """Compile a scene (name, ``.xml`` path or XML text) to a ``mujoco.MjModel``; errors name the source."""

    text = name_or_xml if name_or_xml.lstrip().startswith("<") else read_model(name_or_xml, render=render)
    return compile_xml(text)


def compile_xml(text: str, source: str = "MJCF string"):
    """``mujoco.MjModel.from_xml_string`` with the compiler's message turned into a ``ValueError``."""
    import mujoco

    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as err:
        raise ValueError(f"MuJoCo could not compile the {source}: {err}") from None

"""MJCF loading: ``<include>`` resolution, compilation, and the canonical compiled XML.

The scenes' XML (``mjcf/``) pulls shared materials, skybox and visual settings from ``mjcf/common/`` with
``<include>``. :func:`resolve_xml` inlines every include into one self-contained string (no paths left),
which is what the sampler's workers compile and what the graph cache hashes; for sampling it drops the
rendering-only includes (:data:`RENDER_ONLY_INCLUDES`).

The inlining keeps the source text of every element. ``mujoco.MjSpec`` resolves includes as well, but its
``to_xml`` writes compiled values to six significant digits (the reachers' joint ranges, given in
degrees, come back as radians like ``2.79253``), so a model compiled from that text differs from the
scene in its last bits, and so would the sampled graphs. :func:`compiled_xml` still uses ``MjSpec.to_xml``
where a canonical text is all that is needed: the cache key, which comments and formatting must not change.
:func:`compile_spec` compiles once through ``MjSpec`` and gives both the model and that canonical text (the
model is the one ``MjModel.from_xml_string`` compiles, bit for bit).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco

__all__ = [
    "MJCF_DIR",
    "RENDER_ONLY_INCLUDES",
    "compile_spec",
    "compile_xml",
    "compiled_xml",
    "read_file",
    "resolve_xml",
]

MJCF_DIR = Path(__file__).resolve().parent.parent / "mjcf"
# Includes that only decorate rendering; resolve_xml(render=False) leaves them out of the sampling model.
RENDER_ONLY_INCLUDES = frozenset({"skybox.xml", "visual.xml"})


def resolve_xml(text: str, base_dir: str | Path, *, render: bool = True, source: str = "<string>") -> str:
    """Inline every ``<include file=...>`` of an MJCF document (recursively) relative to ``base_dir``.

    Args:
        text: MJCF XML text.
        base_dir: folder the include paths are relative to (nested includes: relative to their own file).
        render: keep rendering-only includes (:data:`RENDER_ONLY_INCLUDES`); False drops them for sampling.
        source: name used in error messages.

    Returns:
        A self-contained XML string (no includes, so no paths left to resolve).

    Raises:
        ValueError: on malformed XML or a missing include, naming the file.
    """
    root = _parse(text, source)
    if root.tag != "mujoco":
        raise ValueError(f"{source}: the root element must be <mujoco>, got <{root.tag}>")
    _inline(root, Path(base_dir), render, source)
    return ET.tostring(root, encoding="unicode")


def _parse(text: str, source: str) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"malformed MJCF XML in {source}: {err}") from None


def _inline(elem: ET.Element, base_dir: Path, render: bool, source: str) -> None:
    """Replace each ``<include>`` below ``elem`` by the children of the file's root, in place."""
    for i, child in reversed(list(enumerate(list(elem)))):
        if child.tag != "include":
            _inline(child, base_dir, render, source)
            continue
        fname = child.get("file")
        if not fname:
            raise ValueError(f"{source}: <include> without a file attribute")
        path = (base_dir / fname).resolve()
        elem.remove(child)
        if not render and path.name in RENDER_ONLY_INCLUDES:
            continue
        if not path.is_file():
            raise ValueError(f"{source}: included file {fname!r} not found (looked for {path})")
        inc = _parse(path.read_text(), str(path))
        _inline(inc, path.parent, render, str(path))
        for k, grand in enumerate(list(inc)):
            elem.insert(i + k, grand)


def read_file(path: str | Path, *, render: bool = True) -> str:
    """The self-contained XML of an MJCF file (:func:`resolve_xml` relative to its folder)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"MJCF file {str(path)!r} not found")
    return resolve_xml(path.read_text(), path.parent, render=render, source=str(path))


def _check_text(text: object, source: str) -> str:
    if not isinstance(text, str):
        raise TypeError(
            f"the {source} must be MJCF text (str), got {type(text).__name__}; read a file with read_file(path)"
        )
    return text


def compile_xml(text: str, source: str = "MJCF string") -> mujoco.MjModel:
    """``mujoco.MjModel.from_xml_string`` with the compiler's message turned into a ``ValueError``
    (``TypeError`` unless ``text`` is a str: a file path goes through :func:`read_file`)."""
    _check_text(text, source)
    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as err:
        raise ValueError(f"MuJoCo could not compile the {source}: {err}") from None


def compile_spec(text: str, source: str = "MJCF string") -> tuple[mujoco.MjModel, str]:
    """One compile of ``text`` through ``mujoco.MjSpec``: the model and its canonical XML (:func:`compiled_xml`).

    Errors as :func:`compile_xml`.
    """
    _check_text(text, source)
    try:
        spec = mujoco.MjSpec.from_string(text)
        model = spec.compile()
    except ValueError as err:
        raise ValueError(f"MuJoCo could not compile the {source}: {err}") from None
    return model, spec.to_xml()


def compiled_xml(xml: str) -> str:
    """The compiled model's XML (``MjSpec.to_xml``): comments and formatting do not change it."""
    return compile_spec(xml, "scene XML")[1]

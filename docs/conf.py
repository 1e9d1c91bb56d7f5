"""Sphinx configuration for the hlmdp documentation (``make docs``: warnings are errors).

The API reference is generated at build time from the package itself (``_api_pages``): one page per
public module of ``hlmdp``, with a section per public submodule, so a module added, moved or split
appears without editing the docs. Nothing is fetched over the network while building.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")  # importing hlmdp.mujoco must not need a display
os.environ.setdefault("HLMDP_QUIET", "1")

import hlmdp

project = "hlmdp"
author = "hlmdp contributors"
copyright = "hlmdp contributors"
release = version = hlmdp.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"hlmdp {release}"

# Google-style docstrings (the house style); the type hints go into the parameter descriptions.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
autodoc_typehints = "description"
autodoc_member_order = "bysource"
# members are listed explicitly per page (below), so "members" is not a default here
autodoc_default_options = {"undoc-members": True, "show-inheritance": True, "no-value": True}
autoclass_content = "class"
autodoc_inherit_docstrings = False  # gymnasium's and scikit-learn's docstrings are not in Google style
napoleon_use_ivar = True  # "Attributes:" as fields, so dataclass fields are not described twice

HERE = Path(__file__).parent
API = HERE / "api"


def _public_modules(package) -> list[str]:
    """The public children of a package (no ``_private`` module, no ``__main__``)."""
    return [
        f"{package.__name__}.{name}"
        for _, name, _ in pkgutil.iter_modules(package.__path__)
        if not name.startswith("_")
    ]


def _defined_in(obj, prefix: str) -> bool:
    module = getattr(obj, "__module__", None)
    return module is None or module == prefix or module.startswith(prefix + ".")


def _members(module, exclude: set[str]) -> list[str]:
    """Public names documented under ``module``: its ``__all__`` (or its own public definitions), less
    names defined outside it (re-exports are documented where they live) and ``exclude``."""
    names = getattr(module, "__all__", None)
    if names is None:
        names = [
            n
            for n, obj in vars(module).items()
            if not n.startswith("_") and (inspect.isclass(obj) or inspect.isfunction(obj))
        ]
    return [
        n
        for n in names
        if n not in exclude and not n.startswith("__") and _defined_in(getattr(module, n), module.__name__)
    ]


def _automodule(name: str, members: list[str], underline: str) -> str:
    head = f"{name}\n{underline * len(name)}\n\n.. automodule:: {name}\n"
    head += f"   :members: {', '.join(members)}\n" if members else "   :no-members:\n"
    return head + "\n"


def _api_page(name: str) -> str:
    module = importlib.import_module(name)
    subs = _public_modules(module) if hasattr(module, "__path__") else []
    # a package attribute named like a submodule (hlmdp.domains.city, the function) is documented in
    # that submodule's section, so the two never share one name
    own = _members(module, {sub.rsplit(".", 1)[1] for sub in subs})
    text = _automodule(name, own, "=")
    for sub in subs:
        text += _automodule(sub, _members(importlib.import_module(sub), set(own)), "-")
    return text


def _api_pages(app) -> None:
    """Write ``api/<module>.rst`` for every public module of hlmdp and the ``api/index.rst`` toctree."""
    API.mkdir(exist_ok=True)
    names = _public_modules(hlmdp)
    for name in names:
        page = API / f"{name}.rst"
        text = _api_page(name)
        if not page.exists() or page.read_text() != text:  # unchanged pages keep Sphinx's cache valid
            page.write_text(text)
    index = (
        "API reference\n=============\n\n"
        "Generated from the docstrings: one page per module of :mod:`hlmdp`, in the order data flows "
        "is described in :doc:`../guide/index`. Names re-exported by a package are documented on the "
        "package's page.\n\n.. toctree::\n   :maxdepth: 1\n\n" + "".join(f"   {name}\n" for name in names)
    )
    if not (API / "index.rst").exists() or (API / "index.rst").read_text() != index:
        (API / "index.rst").write_text(index)


_FIELD = re.compile(r"^(\s*):(param|ivar|var|cvar|keyword) ([\w*]+(?:, *[\w*]+)+):(.*)$")


def _split_fields(app, what, name, obj, options, lines: list[str]) -> None:
    """Napoleon turns ``a, b: text`` into one field ``:ivar a, b:``, which Sphinx reads as the type ``a,``
    of a variable ``b``; give each name its own field with the same text."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _FIELD.match(lines[i])
        if not match:
            out.append(lines[i])
            i += 1
            continue
        indent, kind, names, text = match.groups()
        j = i + 1
        while j < len(lines) and lines[j].startswith(indent + " ") and lines[j].strip():
            j += 1
        for field_name in re.split(r", *", names):
            out += [f"{indent}:{kind} {field_name}:{text}", *lines[i + 1 : j]]
        i = j
    lines[:] = out


def _skip(app, what, name, obj, skip, options):
    # scikit-learn generates set_<method>_request for metadata routing; its docstrings cite its own docs
    return True if name.startswith("set_") and name.endswith("_request") else skip


def setup(app) -> None:
    app.connect("builder-inited", _api_pages)
    app.connect("autodoc-skip-member", _skip)
    app.connect("autodoc-process-docstring", _split_fields, priority=600)  # after napoleon (500)

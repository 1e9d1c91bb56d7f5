"""Code blocks of the README and the docs pages, and how the test suite runs them.

A fenced block is run according to its language and an optional marker, an HTML comment on the line just
before the fence (invisible when the page is rendered):

* ``python`` / ``py``: run as written, each block on its own, by the venv's python;
* a shell block (no language, ``sh``, ``bash``, ``shell``, ``console``): run as written by ``bash -e`` in a
  workspace that mirrors the checkout (so ``make demo`` and relative paths work), with the venv's ``bin``
  first on the PATH, as after ``source .venv/bin/activate``;
* ``<!-- code-test: quick -->``: as written, but every ``hlmdp experiment`` and ``hlmdp demo`` command gets
  ``--quick`` (their smoke budget; every flag as written is still checked);
* ``<!-- code-test: parse -->``: the ``hlmdp`` commands are parsed by the command line's own parser, not
  run (full-size runs, cluster addresses): a renamed or removed flag still fails;
* ``<!-- code-test: skip REASON -->``: not run (installation commands, the test suite itself). Keep these
  few: every other block is checked.

A python block that imports an optional extra's module (:data:`EXTRA_MODULES`) at its top level is skipped
where that extra is not installed, as the tests of the extras are (``make`` and CI install all but sb3, so
the block runs there).

Other languages (``text``, ``json``, MyST directives such as ``{literalinclude}``) are not code to run.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

FENCE = re.compile(r"^(`{3,}|~{3,})\s*([^\s`]*)")
MARKER = re.compile(r"^<!--\s*code-test:\s*(quick|parse|skip)\b\s*(.*?)\s*-->\s*$")
SHELL = {"", "sh", "bash", "shell", "console"}
PYTHON = {"python", "py"}
QUICK_COMMAND = re.compile(r"^\s*hlmdp\s+(experiment|demo)\b")
# top-level module -> the pyproject extra that installs it
EXTRA_MODULES = {
    "shimmy": "shimmy",
    "stable_baselines3": "sb3",
    "ray": "ray",
    "dask": "dask",
    "moviepy": "video",
}


@dataclass(frozen=True)
class Block:
    """One fenced code block: where it is, its kind (``"python"`` or ``"shell"``), text and marker."""

    path: Path
    line: int
    kind: str
    text: str
    mode: str = "run"  # run | quick | parse | skip
    reason: str = ""

    @property
    def id(self) -> str:
        return f"{self.path.name}:{self.line}"


def read_blocks(path: Path) -> list[Block]:
    """The python and shell blocks of a Markdown file, in order; a marker applies to the next fence."""
    lines = path.read_text().splitlines()
    blocks, i = [], 0
    while i < len(lines):
        fence = FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        close = fence.group(1)
        j = i + 1
        while j < len(lines) and not lines[j].startswith(close):
            j += 1
        lang = fence.group(2).lower()
        kind = "python" if lang in PYTHON else "shell" if lang in SHELL else None
        marker = MARKER.match(lines[i - 1]) if i > 0 else None
        if marker and kind is None:
            raise ValueError(f"{path}:{i}: a code-test marker before a {lang!r} block, which is never run")
        if kind is not None:
            mode, reason = (marker.group(1), marker.group(2)) if marker else ("run", "")
            if mode == "skip" and not reason:
                raise ValueError(f"{path}:{i}: 'code-test: skip' needs a reason")
            blocks.append(Block(path, i + 1, kind, "\n".join(lines[i + 1 : j]) + "\n", mode, reason))
        i = j + 1
    return blocks


def split_comment(line: str) -> tuple[str, str]:
    """``(command, comment)``: the comment starts at the first ``#`` after whitespace outside quotes."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k].rstrip(), line[k:]
    return line.rstrip(), ""


def quick_script(text: str) -> str:
    """The block with ``--quick`` added to every ``hlmdp experiment`` / ``hlmdp demo`` command."""
    out = []
    for line in text.splitlines():
        command, comment = split_comment(line)
        if QUICK_COMMAND.match(command) and "--list" not in command and "--quick" not in command:
            command += " --quick"
        out.append(f"{command}  {comment}".rstrip())
    return "\n".join(out) + "\n"


def hlmdp_commands(text: str) -> list[list[str]]:
    """The argument lists of a ``parse`` block's commands (each must be an ``hlmdp`` command)."""
    argvs = []
    for line in text.splitlines():
        command, _ = split_comment(line)
        if not command.strip():
            continue
        argv = shlex.split(command)
        if argv[0] != "hlmdp":
            raise ValueError(f"a 'parse' block holds hlmdp commands only, got {command!r}")
        argvs.append(argv[1:])
    return argvs


def missing_extra(text: str) -> str:
    """Why a python block cannot run here: ``"needs the X extra (M is not installed)"`` for the first
    optional extra's module it imports at its top level that is not importable, else ``""``."""
    for node in ast.parse(text).body:
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            if top in EXTRA_MODULES and importlib.util.find_spec(top) is None:
                return f"needs the {EXTRA_MODULES[top]} extra ({top} is not installed)"
    return ""

"""The README's and the docs pages' code blocks run as written (rules in tests/docs/markdown_blocks.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from markdown_blocks import hlmdp_commands, missing_extra, quick_script, read_blocks, split_comment

from hlmdp.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)]
BLOCKS = [b for page in PAGES for b in read_blocks(page)]
NOT_MIRRORED = {".git", "results", ".cache", "build", "dist"}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A folder mirroring the checkout (links to its top-level entries), where blocks run and write."""
    ws = tmp_path_factory.mktemp("workspace")
    for entry in ROOT.iterdir():
        if entry.name not in NOT_MIRRORED:
            (ws / entry.name).symlink_to(entry)
    return ws


def environment(ws: Path, cache: Path) -> dict[str, str]:
    venv_bin = str(Path(sys.executable).parent)  # as after `source .venv/bin/activate`
    return {
        **os.environ,
        "PATH": venv_bin + os.pathsep + os.environ.get("PATH", ""),
        "CI": "true",  # no progress bars
        "HLMDP_CACHE": str(
            cache
        ),  # the session's graph cache: a graph another test built is loaded, not resampled
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"),
    }


def test_pages_have_blocks():
    assert {b.path.name for b in BLOCKS} >= {"README.md", "getting-started.md"}


@pytest.mark.parametrize("block", BLOCKS, ids=[str(b.path.relative_to(ROOT)) + f":{b.line}" for b in BLOCKS])
def test_block(block, workspace, quick_graph_cache):
    if block.mode == "skip":
        pytest.skip(block.reason)
    if block.mode == "parse":
        for argv in hlmdp_commands(block.text):
            try:
                build_parser().parse_args(argv)
            except SystemExit as exit_:
                pytest.fail(f"{block.id}: `hlmdp {' '.join(argv)}` does not parse (exit {exit_.code})")
        return
    if block.kind == "python":
        if why := missing_extra(block.text):
            pytest.skip(why)
        argv = [sys.executable, "-c", block.text]
    else:
        script = quick_script(block.text) if block.mode == "quick" else block.text
        argv = ["bash", "-e", "-o", "pipefail", "-c", script]
    r = subprocess.run(
        argv,
        cwd=workspace,
        env=environment(workspace, quick_graph_cache),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, (
        f"{block.id} failed (exit {r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    )


# ----------------------------------------------------------------------------- the runner's own rules
def test_a_block_importing_a_missing_extra_is_skipped(monkeypatch):
    import markdown_blocks

    monkeypatch.setitem(markdown_blocks.EXTRA_MODULES, "no_such_extra_module", "nosuch")
    assert missing_extra("import no_such_extra_module\n") == (
        "needs the nosuch extra (no_such_extra_module is not installed)"
    )
    assert missing_extra("from no_such_extra_module.sub import x\n").startswith("needs the nosuch extra")
    assert missing_extra("import numpy\nfrom hlmdp import parallel\n") == ""
    assert missing_extra("def f():\n    import no_such_extra_module\n") == ""  # top level only
    assert missing_extra("import no_such_module_of_no_extra\n") == ""  # not an extra: the block fails


def test_split_comment_and_quick():
    assert split_comment("hlmdp demo x --out d   # a comment") == ("hlmdp demo x --out d", "# a comment")
    assert split_comment('hlmdp evaluate id --options \'{"a": "#b"}\'')[1] == ""
    script = quick_script("hlmdp experiment --list\nhlmdp experiment fig3_1 --out o  # c\nhlmdp evaluate e\n")
    assert script.splitlines() == [
        "hlmdp experiment --list",
        "hlmdp experiment fig3_1 --out o --quick  # c",
        "hlmdp evaluate e",
    ]


def test_markers(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "<!-- code-test: parse -->\n```\nhlmdp experiment fig3_1 --seeds 2\n```\n\n"
        "```python\nprint(1)\n```\n\n```text\nnot code\n```\n"
        "<!-- code-test: skip installs into the venv -->\n```sh\npip install x\n```\n"
    )
    blocks = read_blocks(page)
    assert [(b.kind, b.mode) for b in blocks] == [("shell", "parse"), ("python", "run"), ("shell", "skip")]
    assert hlmdp_commands(blocks[0].text) == [["experiment", "fig3_1", "--seeds", "2"]]
    page.write_text("<!-- code-test: skip -->\n```\nls\n```\n")
    with pytest.raises(ValueError, match="needs a reason"):
        read_blocks(page)

"""Every flag of every subcommand says what it does and its default; `evaluate --help` lists the ids;
`experiment --list` stays inside the terminal."""

from __future__ import annotations

import argparse
import json
import re

import gymnasium as gym
import pytest

from hlmdp.cli import build_parser, main


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("name", sorted(_subparsers()))
def test_every_flag_has_help_and_its_default(name):
    sp = _subparsers()[name]
    text = sp.format_help()
    for action in sp._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{name}: {action.option_strings or action.dest} has no help text"
        if action.option_strings and action.default not in (None, False):
            assert "default" in sp._get_formatter()._get_help_string(action), (name, action.dest)
    assert "default: %(" not in text  # every default filled in


def test_evaluate_help_lists_the_ids(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    out = capsys.readouterr().out
    ids = sorted(i for i in gym.registry if i.startswith("hlmdp/"))
    assert ids and all(i in out for i in ids)
    assert "(default: lmdp)" in out and "(default: 20)" in out


def test_experiment_list_fits_the_terminal(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["experiment", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and max(len(line) for line in lines) <= 80
    assert any(line.startswith("fig3_5 ") for line in lines) and any("thesis: Fig 3.5" in x for x in lines)


def test_a_command_imports_only_its_own_subcommand_module(tmp_path):
    """`hlmdp experiment --dir D` and `hlmdp evaluate` do not import the demo's module (which pulls in
    scikit-learn: seconds of start-up per command), and `hlmdp demo` not evaluate's; every command still
    parses as with the full parser."""
    import subprocess
    import sys

    (tmp_path / "exps").mkdir()
    probe = (
        "import json, sys\nfrom hlmdp.cli import main\n"
        "for argv in json.loads(sys.argv[1]):\n"
        "    try:\n        rc = main(argv)\n    except SystemExit as exit_:  # --help\n        rc = exit_.code\n"
        "    print(rc, 'hlmdp.experiments.mujoco_demo' in sys.modules, 'hlmdp.evaluate' in sys.modules)\n"
    )
    runs = {  # one process per run: the commands in order, what each has imported once it returns
        (("experiment", "--dir", str(tmp_path / "exps")), ("evaluate", "--help")): [
            "0 False False",
            "0 False True",
        ],
        (("demo", "--help"),): ["0 True False"],
    }
    for argvs, want in runs.items():
        r = subprocess.run(
            [sys.executable, "-c", probe, json.dumps(argvs)], capture_output=True, text=True, timeout=120
        )
        got = [line for line in r.stdout.splitlines() if re.fullmatch(r"\d+ (True|False) (True|False)", line)]
        assert got == want, (argvs, r.stdout[-500:], r.stderr[-500:])
    assert build_parser().parse_args(["demo", "reacher2", "--quick"]).quick  # the full parser: every plugin

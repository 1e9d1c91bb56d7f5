"""Every flag of every subcommand says what it does and its default; `evaluate --help` lists the ids;
`experiment --list` stays inside the terminal."""

from __future__ import annotations

import argparse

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

"""Every bad ``hlmdp demo`` flag ends in one line on stderr and exit status 2, before any work: sizes beyond
the machine are refused up front with the estimate and the flag to change."""

import re

import pytest

from hlmdp.cli import main
from hlmdp.mujoco import budget


def _refused_before_work(capsys, monkeypatch, tmp_path, argv, match):
    def no_work(*a, **k):
        raise AssertionError("work started")

    monkeypatch.setattr("hlmdp.experiments.mujoco_demo.discretise", no_work)
    assert main(["demo", *argv, "--quick", "--no-video", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert re.search(match, err), err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (
            ["reacher2", "--cells", "3000,3000"],
            r"3000 x 3000 = 9,000,000 cells .* use a smaller --cells or --samples",
        ),
        (["reacher2", "--cells", "100000,100000"], r"needs at least .* of memory.* use a smaller --cells"),
        (["point_mass_open", "--samples", "1000000000"], r"needs at least .* of memory.*--samples"),
        (
            ["point_mass_open", "--episodes", "1000000000"],
            r"1,000,000,000 episodes x .* use fewer --episodes",
        ),
        (["point_mass_open", "--n-candidates", "1000000000"], r"look-ahead controls .* --n-candidates"),
        (
            ["point_mass_open", "--max-steps", "1000000000", "--episodes", "1000"],
            r"may take up to .* to simulate .* use fewer --max-steps",
        ),
        (["point_mass_four_rooms", "--cells", "40,40"], r"--cells.*at most \(\d+, \d+\) cells per dimension"),
        (["point_mass_four_rooms", "--cells", "60,24"], r"at most \(\d+, \d+\) cells per dimension"),
        (["point_mass_open", "--cells", "2.7,3.2"], r"--cells must be comma-separated positive integers"),
        (["point_mass_open", "--cells", "24"], r"one entry per dimension"),
        (["point_mass_open", "--subtasks", "100000"], r"--subtasks must be at most the \d+ cells"),
        (["reacher2", "--cells", "80,80", "--subtasks", "2"], r"use --subtasks 0"),
        (["reacher2", "--hold-seconds", "-5"], r"hold_seconds must be > 0, got -5"),
        (["reacher2", "--hold-seconds", "nan"], r"hold_seconds must be a finite number, got nan"),
        (["reacher2", "--hold-seconds", "inf"], r"hold_seconds must be a finite number, got inf"),
        (["reacher2", "--hold-seconds", "1e9"], r"may take up to .* to simulate"),
        (["reacher2", "--hold-seconds", "0.0001"], r"--hold-seconds must be at least one physics step"),
        (["point_mass_open", "--nthread", "100000"], r"nthread must be at most"),
    ],
)
def test_demo_flags_are_checked_before_work(capsys, monkeypatch, tmp_path, argv, match):
    _refused_before_work(capsys, monkeypatch, tmp_path, argv, match)


def test_demo_time_refusal_names_the_estimate(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(budget, "MAX_BUILD_S", 1e-3)
    _refused_before_work(
        capsys, monkeypatch, tmp_path, ["point_mass_open"], r"point_mass_open: a graph of 25 x 25 = 625 cells"
    )

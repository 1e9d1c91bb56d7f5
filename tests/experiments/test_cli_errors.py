"""Every bad command line ends in one line on stderr and exit status 2 (no traceback)."""

import re

import pytest

from hlmdp import __version__
from hlmdp.cli import main


def _one_line_error(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert re.search(match, err), err


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return f


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--seeds", "0"], r"--seeds must be >= 1, got 0"),
        (["--seeds", "-1"], r"--seeds must be >= 1, got -1"),
        (["--set", "nope=1"], r"has no setting\(s\) \['nope'\]"),
        (["--set", "seeds=abc"], r"seeds must be an int, got 'abc'"),
        (["--backend", "process", "--workers", "-1"], r"workers must be a positive int"),
    ],
)
def test_experiment_bad_arguments(capsys, tmp_path, extra, match):
    _one_line_error(capsys, ["experiment", "fig3_1", "--quick", "--out", str(tmp_path), *extra], match)


def test_experiment_bad_out_and_dir(capsys, tmp_path, a_file):
    _one_line_error(
        capsys, ["experiment", "fig3_1", "--out", str(a_file)], r"is an existing file, not a folder"
    )
    _one_line_error(
        capsys, ["experiment", "fig3_1", "--out", str(a_file / "sub")], r"cannot create --out folder"
    )
    _one_line_error(
        capsys, ["experiment", "--dir", str(tmp_path / "missing"), "x"], r"experiments folder .* not found"
    )


def test_experiment_prints_every_file(capsys, tmp_path):
    assert main(["experiment", "fig3_1", "--quick", "--seeds", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "fig3_1.json") in out and str(tmp_path / "fig3_1.png") in out


DEMO = ["demo", "point_mass_open", "--quick", "--no-video"]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--seed", "-1"], r"seed must be an integer >= 0, got -1"),
        (["--episodes", "-1"], r"episodes must be an integer >= 1"),
        (["--episodes", "0"], r"episodes must be an integer >= 1 or None, got 0"),
        (["--task", "nope"], r"has no task 'nope'"),
        (["--cells", "a,b"], r"--cells must be comma-separated positive integers"),
        (["--cells", "0,0"], r"cells must all be >= 1"),
        (["--samples", "0"], r"samples must be an integer >= 1"),
        (["--n-candidates", "0"], r"n_candidates must be an integer >= 1, got 0"),
        (["--max-steps", "0"], r"max_steps must be an integer >= 1, got 0"),
        (["--composed-executor", "nope"], r"composed_executor must be one of"),
        (["--subtasks", "-1"], r"subtasks must be an integer >= 0"),
    ],
)
def test_demo_bad_arguments(capsys, tmp_path, extra, match):
    _one_line_error(capsys, [*DEMO, "--out", str(tmp_path), *extra], match)
    assert not (tmp_path / "summary.json").exists()


def test_demo_bad_out_and_environment(capsys, tmp_path, a_file, monkeypatch):
    _one_line_error(capsys, [*DEMO, "--out", str(a_file)], r"--out folder .* is an existing file")
    monkeypatch.setenv("HLMDP_THREADS", "x")
    _one_line_error(
        capsys, [*DEMO, "--out", str(tmp_path)], r"HLMDP_THREADS must be a positive integer, got 'x'"
    )
    monkeypatch.delenv("HLMDP_THREADS")
    monkeypatch.setenv("HLMDP_CACHE", str(a_file))
    _one_line_error(capsys, [*DEMO, "--out", str(tmp_path)], r"\(HLMDP_CACHE\) is a file")


def test_evaluate_unknown_id_and_bad_json(capsys, tmp_path, a_file):
    _one_line_error(
        capsys, ["evaluate", "hlmdp/Nope-v0"], r"doesn't exist .*registered hlmdp ids: .*hlmdp/FourRooms-v0"
    )
    base = ["evaluate", "hlmdp/FourRooms-v0", "--policy", "random", "--episodes", "1", "--seeds", "1"]
    _one_line_error(
        capsys, [*base, "--json", str(a_file / "r.json")], r"folder of the --json file .* is an existing file"
    )
    _one_line_error(capsys, [*base, "--json", str(tmp_path)], r"--json file .* is a folder")
    assert main([*base, "--json", str(tmp_path / "r.json")]) == 0
    assert f"wrote {tmp_path / 'r.json'}" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"hlmdp {__version__}"


def test_demo_prints_every_file_written(capsys, tmp_path):
    argv = [*DEMO, "--episodes", "2", "--max-steps", "5", "--subtasks", "0", "--out", str(tmp_path)]
    assert main(argv) == 0
    wrote = [
        line.removeprefix("wrote ")
        for line in capsys.readouterr().out.splitlines()
        if line.startswith("wrote ")
    ]
    on_disk = sorted(str(p) for p in tmp_path.iterdir())
    assert sorted(wrote) == on_disk and str(tmp_path / "summary.json") in wrote and len(wrote) > 1

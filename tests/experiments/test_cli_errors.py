"""Every bad command line ends in one line on stderr and exit status 2 (no traceback)."""

import os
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


# ----------------------------------------------------------------- every flag and setting, before any work
@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["fig4_3", "--set", "size=-1"], r"fig4_3: size must be an int >= 2, got -1"),
        (["fig4_3", "--set", "n_matrices=0"], r"fig4_3: n_matrices must be an int >= 1, got 0"),
        (["fig4_3", "--set", "delta=NaN"], r"fig4_3: delta must be a finite number in \(0, 1\), got nan"),
        (["fig4_3", "--set", "delta=Infinity"], r"delta must be a finite number in \(0, 1\), got inf"),
        (["fig4_3", "--set", "n_iter=2.7"], r"n_iter must be an int, got 2\.7"),
        (["fig3_3", "--set", "runs=0"], r"fig3_3: runs must be an int >= 1, got 0"),
        (["fig3_3", "--set", "epochs=-5"], r"fig3_3: epochs must be an int >= 1, got -5"),
        (
            ["fig3_3", "--set", "tasks=[]"],
            r"fig3_3: tasks must be a list of .* with at least 1 entry, got \[\]",
        ),
        (["fig3_3", "--set", "alpha0=0"], r"alpha0 must be a finite number in \(0, 1\], got 0"),
        (
            ["fig3_6", "--set", "cluster_rtol=[0.1, 2]"],
            r"cluster_rtol\[1\] must be a finite number in \(0, 1\)",
        ),
        (["fig4_3", "--seeds", "100000000"], r"fig4_3 with 100000000 seed\(s\) needs about .* more than the"),
        (["fig3_3", "--seeds", "100000000000000000000"], r"needs about .* use fewer --seeds"),
        (["fig4_3", "--set", "size=1000000"], r"fig4_3 with 1 seed\(s\) needs about .* PB of memory"),
        (["fig4_3", "--seeds", "2.5"], r"argument --seeds: invalid int value: '2.5'"),
        (["fig3_3", "--workers", "2"], r"workers does nothing on the serial backend"),
        (["fig3_3", "--backend", "process", "--address", "tcp://h:1"], r"address is for ray and dask"),
        (
            ["fig3_3", "--backend", "process", "--workers", "100000"],
            r"workers=100000 is more than this machine",
        ),
        (["fig3_1", "--backend", "process"], r"fig3_1 has no per-seed form"),
        (["fig3_1", "--out", ""], r"--out folder is empty"),
        (["fig3_1", "--out", "x" * 300], r"--out folder has a component of 300 bytes"),
    ],
)
def test_every_flag_and_setting_is_checked_before_work(capsys, tmp_path, argv, match):
    out = [] if "--out" in argv else ["--out", str(tmp_path / "out")]
    _one_line_error(capsys, ["experiment", *argv, "--quick", *out], match)
    assert not (tmp_path / "out").exists()  # refused before the output folder was even made


@pytest.mark.parametrize(
    ("var", "value", "match"),
    [
        ("HLMDP_THREADS", "abc", r"HLMDP_THREADS must be a positive integer, got 'abc'"),
        ("HLMDP_THREADS", "100000", r"HLMDP_THREADS=100000 is more than this machine runs"),
        ("HLMDP_LOCK_TIMEOUT", "abc", r"HLMDP_LOCK_TIMEOUT must be a number of seconds >= 0, got 'abc'"),
        ("HLMDP_LOCK_TIMEOUT", "nan", r"HLMDP_LOCK_TIMEOUT must be a number of seconds >= 0, got 'nan'"),
        ("HLMDP_CACHE", "FILE", r"\(HLMDP_CACHE\) is a file; set HLMDP_CACHE to a folder"),
        ("HLMDP_EXPERIMENTS", "MISSING", r"\(HLMDP_EXPERIMENTS\) does not exist"),
        ("HLMDP_QUIET", "yes", r"HLMDP_QUIET must be 1 \(quiet\) or 0, got 'yes'"),
        ("MUJOCO_GL", "garbage", r"MUJOCO_GL must be osmesa, egl or glfw .*got 'garbage'"),
    ],
)
@pytest.mark.parametrize(
    "command", [["experiment", "fig3_1", "--quick"], DEMO, ["evaluate", "hlmdp/FourRooms-v0"]]
)
def test_every_environment_variable_is_checked_for_every_command(
    capsys, tmp_path, a_file, monkeypatch, var, value, match, command
):
    monkeypatch.setenv(var, {"FILE": str(a_file), "MISSING": str(tmp_path / "nope")}.get(value, value))
    _one_line_error(
        capsys, [*command, "--out" if command[0] != "evaluate" else "--json", str(tmp_path / "o")], match
    )
    assert not (tmp_path / "o").exists()


def test_unknown_hlmdp_variables_are_noted(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_THREAD", "1")  # a typo of HLMDP_THREADS
    assert main(["experiment", "--list"]) == 0
    assert "hlmdp: note: ignoring unknown environment variable HLMDP_THREAD" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("source", "match"),
    [
        ("def broken(:\n", r"bad\.py does not load: SyntaxError: .*\(line 1\)"),
        ("import no_such_module_hlmdp\n", r"bad\.py does not load: ModuleNotFoundError: No module named"),
        ("raise RuntimeError('boom')\n", r"bad\.py does not load: RuntimeError: boom"),
        ("EXPERIMENT = 3\n", r"bad\.py: EXPERIMENT must be an Experiment"),
    ],
)
def test_a_broken_module_under_dir_is_one_line(capsys, tmp_path, source, match):
    d = tmp_path / "broken_exps"
    d.mkdir()
    (d / "bad.py").write_text(source)
    _one_line_error(capsys, ["experiment", "--dir", str(d), "--list"], match)


def test_a_cluster_address_that_does_not_answer_is_a_connection_error(capsys, tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed")
    from hlmdp import parallel

    monkeypatch.setattr(parallel, "DASK_CONNECT_TIMEOUT", 1.0)
    argv = ["experiment", "fig3_3", "--quick", "--out", str(tmp_path), "--backend", "dask"]
    _one_line_error(
        capsys,
        [*argv, "--address", "tcp://127.0.0.1:9"],
        r"cannot connect to the dask cluster at tcp://127.0.0.1:9",
    )


@pytest.mark.parametrize("kind", ["link", "fifo"])
def test_a_link_or_fifo_at_an_output_file_is_refused_before_the_run(capsys, tmp_path, kind):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "target.txt"
    target.write_text("keep me")
    if kind == "link":
        os.symlink(target, out / "fig3_1.json")
    else:
        os.mkfifo(out / "fig3_1.json")
    _one_line_error(
        capsys,
        ["experiment", "fig3_1", "--quick", "--out", str(out)],
        rf"^hlmdp experiment: output file '.*fig3_1\.json' is a {'symbolic link' if kind == 'link' else 'FIFO'}",
    )
    assert target.read_text() == "keep me" and not (out / "fig3_1.png").exists()

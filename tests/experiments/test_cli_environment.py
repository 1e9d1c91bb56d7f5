"""Inputs that used to end in a traceback or pass silently: a MUJOCO_GL MuJoCo refuses as it loads, an
empty --json path, a ray address that does not answer."""

import os
import re
import socket
import subprocess
import sys

import pytest

from hlmdp import parallel


def _hlmdp(*argv, **env):
    return subprocess.run(
        [sys.executable, "-m", "hlmdp", *argv],
        env={**os.environ, "CI": "true", **env},
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("argv", [["experiment", "--list"], ["evaluate", "--help"], ["demo", "--help"]])
def test_a_mujoco_gl_mujoco_refuses_is_one_line_for_every_command(argv):
    r = _hlmdp(*argv, MUJOCO_GL="garbage")  # MuJoCo raises on import; import hlmdp must still go through
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "hlmdp: MUJOCO_GL must be osmesa, egl or glfw (or off to disable rendering), got 'garbage'; unset it "
        "to let hlmdp choose"
    ]


def test_an_empty_json_path_is_refused_before_the_run(tmp_path, capsys):
    from hlmdp.cli import main  # in this process, as `hlmdp` runs it (a subprocess only added imports)

    rc = main(["evaluate", "hlmdp/FourRooms-v0", "--policy", "random", "--episodes", "1", "--json", ""])
    out, err = capsys.readouterr()
    assert rc == 2 and "--json file is empty" in err and "Traceback" not in err
    assert out == ""  # refused before the run: no episode, no table


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again when the block ends: nothing listens there


def test_an_address_that_does_not_answer_is_a_connection_error_naming_it():
    port = _closed_port()
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(
            ConnectionError, match=re.escape(f"cannot connect to the ray cluster at {address}")
        ):
            parallel._check_reachable(address, "ray")


def test_an_address_that_answers_passes():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        parallel._check_reachable(f"ray://127.0.0.1:{s.getsockname()[1]}", "ray")
    parallel._check_reachable("auto", "ray")  # no port: left to ray


def test_init_ray_refuses_an_unreachable_address_without_waiting_on_ray(ray_not_started):
    pytest.importorskip("ray")
    with pytest.raises(ConnectionError, match=r"cannot connect to the ray cluster at 127\.0\.0\.1:"):
        parallel.init_ray(parallel.Backend("ray", address=f"127.0.0.1:{_closed_port()}"))


@pytest.mark.parametrize("steps", ["-1", "0", "2.5", "true"])
def test_an_episode_limit_below_one_step_is_refused(steps, capsys):
    from hlmdp.cli import main

    # in this process (the command's main, as `hlmdp` runs it): a subprocess only added seconds of imports
    kwargs = '{"max_episode_steps": ' + steps + "}"
    argv = ["evaluate", "hlmdp/FourRooms-v0", "--policy", "random", "--episodes", "1", "--env-kwargs", kwargs]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"max_episode_steps must be an integer >= 1, got {steps.replace('true', 'True')}" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err  # one line, as from the shell

"""Ctrl-C and SIGTERM: one line, exit 130 / 143, worker processes ended, nothing half-written, and a per-seed
experiment resumes when the same command is run again."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

SLOW = textwrap.dedent(
    """
    import os, pathlib, signal, time
    from hlmdp.experiment import Experiment

    LOG = pathlib.Path(os.environ["SLOW_LOG"])

    def run_seed(config, seed):
        with open(LOG / f"start{seed}", "a") as f:  # one line per time the seed starts
            f.write(f"{os.getpid()}\\n")
        if seed >= 2 and not os.environ.get("SLOW_FAST"):
            time.sleep(120)  # the pool's two workers are busy here when the signal comes
        return {"x": seed}

    def combine(config, per_seed):
        return {"total": sum(r["x"] for r in per_seed)}

    def run(config, seeds):
        (LOG / "whole").write_text(str(os.getpid()))
        time.sleep(120)
        return {}

    class Finaliser:  # SIGTERM arrives while a finaliser runs: the handler's exception is lost there
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)

    def run_seed_swallowed(config, seed):
        (LOG / f"swallow{seed}").write_text("")
        if seed == 0:
            obj = Finaliser()
            del obj
        return {"x": seed}

    EXPERIMENTS = [
        Experiment(id="slow", title="t", run_seed=run_seed, combine=combine, config={"seeds": 4}),
        Experiment(id="whole", title="t", run=run, config={"seeds": 1}),
        Experiment(id="swallow", title="t", run_seed=run_seed_swallowed, combine=combine, config={"seeds": 3}),
    ]
    """
)


@pytest.fixture
def slow(tmp_path):
    d = tmp_path / "slow_exps"
    d.mkdir()
    (d / "slow.py").write_text(SLOW)
    log = tmp_path / "log"
    log.mkdir()
    env = {**os.environ, "SLOW_LOG": str(log), "CI": "true"}
    env.pop("SLOW_FAST", None)
    return d, log, env


def _foreground() -> None:
    """In the child before it starts: Ctrl-C's default action, as in a terminal's foreground job (a job a
    shell put in the background inherits SIGINT ignored, and Python then keeps ignoring it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(argv, env):
    return subprocess.Popen(
        [sys.executable, "-m", "hlmdp", *argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True, preexec_fn=_foreground,  # its own process group, as a terminal's job
    )  # fmt: skip


def _wait_for_handler(p, timeout=120.0):
    """Wait until process ``p`` catches SIGTERM (its ``SigCgt`` mask in ``/proc``): the CLI's handlers are in
    (it sets SIGINT's with SIGTERM's; Python's own SIGINT handler is there from start-up, so it tells nothing)."""
    sig = signal.SIGTERM
    t0 = time.monotonic()
    while True:
        status = Path(f"/proc/{p.pid}/status").read_text() if p.poll() is None else ""
        caught = [int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:")]
        if caught and caught[0] >> (sig - 1) & 1:
            return
        if p.poll() is not None or time.monotonic() - t0 > timeout:
            p.kill()
            pytest.fail(f"the command ended or stalled before it caught signal {sig}: {p.communicate()}")
        time.sleep(0.1)


def _wait_for(paths, p, timeout=120.0):
    t0 = time.monotonic()
    while not all(x.exists() for x in paths):
        if p.poll() is not None or time.monotonic() - t0 > timeout:
            p.kill()
            pytest.fail(f"the run ended or stalled before the signal: {p.communicate()}")
        time.sleep(0.1)
    time.sleep(0.5)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:  # a zombie is not running
        return fh.read().split()[2] != "Z"


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_per_seed_experiment_stops_cleanly_and_resumes(slow, tmp_path, sig, status):
    d, log, env = slow
    out = tmp_path / "out"
    argv = [
        "experiment",
        "slow",
        "--dir",
        str(d),
        "--out",
        str(out),
        "--backend",
        "process",
        "--workers",
        "2",
    ]
    p = _start(argv, env)
    cells = out / ".cells" / "slow"
    _wait_for([log / "start2", log / "start3"], p)
    while len(list(cells.rglob("seed[01].json"))) < 2:  # both quick seeds finished and written
        time.sleep(0.1)
    if sig == signal.SIGINT:
        os.killpg(p.pid, sig)  # Ctrl-C: the terminal signals the whole foreground group
    else:
        os.kill(p.pid, sig)  # SIGTERM to the command alone (kill PID): it must end its workers itself
    _, err = p.communicate(timeout=60)
    assert p.returncode == status, err
    assert err.strip() == "hlmdp experiment: slow: interrupted; rerun the same command to resume"
    workers = [int((log / f"start{s}").read_text().split()[0]) for s in (2, 3)]
    t0 = time.monotonic()
    while any(_alive(w) for w in workers) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "pool processes outlived the command"
    assert not (out / "slow.json").exists()
    assert sorted(f.name for f in cells.rglob("*.json")) == ["seed0.json", "seed1.json"]  # no half file
    assert not [f for f in out.rglob(".*") if f.is_file()]  # no temporary file left behind

    r = subprocess.run(
        [sys.executable, "-m", "hlmdp", *argv], env={**env, "SLOW_FAST": "1"}, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert (out / "slow.json").exists()
    starts = {s: len((log / f"start{s}").read_text().split()) for s in range(4)}
    assert starts == {0: 1, 1: 1, 2: 2, 3: 2}  # the finished seeds were not run again


def test_an_interrupted_whole_run_experiment_says_a_rerun_starts_again(slow, tmp_path):
    d, log, env = slow
    p = _start(["experiment", "whole", "--dir", str(d), "--out", str(tmp_path / "out")], env)
    _wait_for([log / "whole"], p)
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert err.strip().splitlines() == [
        "hlmdp experiment: whole: interrupted; nothing was written for it (it has no per-seed form, so a "
        "rerun starts it again)"
    ]
    assert not (tmp_path / "out" / "whole.json").exists()


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_other_commands_get_the_same_handler(tmp_path, sig, status):
    env = {**os.environ, "CI": "true"}
    argv = ["evaluate", "hlmdp/FourRooms-v0", "--policy", "random", "--episodes", "100000", "--seeds", "1"]
    p = _start([*argv, "--json", str(tmp_path / "r.json")], env)
    _wait_for_handler(p)  # a fixed sleep raced the imports under load: the default action killed it
    time.sleep(1)  # well into the episodes
    assert p.poll() is None, p.communicate()
    os.killpg(p.pid, sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == status, err
    assert err.strip() == "hlmdp evaluate: interrupted"
    assert not (tmp_path / "r.json").exists()


def test_a_signal_whose_exception_a_finaliser_swallowed_still_stops_the_run(slow, tmp_path):
    d, log, env = slow
    r = subprocess.run(
        [sys.executable, "-m", "hlmdp", "experiment", "swallow", "--dir", str(d), "--out", str(tmp_path / "o")],
        env=env, capture_output=True, text=True, preexec_fn=_foreground, timeout=120,
    )  # fmt: skip
    assert r.returncode == 143, r.stderr
    assert r.stderr.strip() == "hlmdp experiment: swallow: interrupted; rerun the same command to resume"
    assert (log / "swallow0").exists() and not (log / "swallow1").exists()  # stopped after the first seed

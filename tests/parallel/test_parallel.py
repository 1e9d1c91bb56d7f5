import argparse
import inspect
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from hlmdp import parallel
from hlmdp.domains import four_rooms
from hlmdp.parallel import Backend
from hlmdp.utils import quiet_default, quiet_progress


def work(config):
    """A pure cell: seeded noise plus an exact solve."""
    rng = np.random.default_rng(config["seed"])
    lm = four_rooms()
    z = lm.solve(lm.goal(rng.choice(lm.n_interior, size=2, replace=False)))
    return {"noise": rng.standard_normal(3).tolist(), "z_sum": float(z[: lm.n_interior].sum())}


def test_serial_and_process_identical():
    cells = [{"seed": s} for s in range(6)]
    a = parallel.map(work, cells, backend="serial")
    b = parallel.map(work, cells, backend=Backend("process", workers=2))
    assert a == b  # bit for bit: floats compare exactly
    assert a[0] != a[1]


@pytest.mark.parametrize("cluster", ["ray", "dask"], indirect=True)
def test_optional_backends_identical(cluster):
    # on the session's local cluster (tests/conftest.py): 2 CPUs, started once
    cells = [{"seed": s} for s in range(4)]
    assert parallel.map(work, cells, backend=cluster) == parallel.map(work, cells)


def test_a_dask_map_without_an_address_runs_on_a_cluster_of_its_own(monkeypatch):
    # `--backend dask` without --address: the map starts a LocalCluster of `workers` processes and closes it
    distributed = pytest.importorskip("dask.distributed", reason="dask extra not installed")
    made = []

    class Recorded(distributed.LocalCluster):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(distributed, "LocalCluster", Recorded)
    cells = [{"seed": s} for s in range(2)]
    assert parallel.map(work, cells, backend=Backend("dask", workers=1)) == parallel.map(work, cells)
    assert len(made) == 1 and len(made[0].workers) == 0 and made[0].status.name == "closed"


def _worker_quiet(_: int) -> bool:
    return quiet_default()


@pytest.mark.parametrize("quiet", [True, False])
@pytest.mark.parametrize("cluster", ["dask"], indirect=True)
def test_workers_get_the_parents_progress_setting(cluster, quiet):
    # The cluster's workers were started before the context was set, so they only see it if it is sent;
    # one of the two settings differs from the workers' own environment default.
    with quiet_progress(quiet):
        assert parallel.map(_worker_quiet, [0, 1], backend=cluster) == [quiet, quiet]
        assert parallel.map(_worker_quiet, [0, 1], backend=Backend("process", workers=2)) == [quiet] * 2


def test_bad_backend_and_workers():
    with pytest.raises(ValueError, match="unknown backend 'spark'"):
        parallel.map(work, [], backend="spark")
    with pytest.raises(ValueError, match="workers must be a positive int"):
        parallel.map(work, [], backend=Backend("process", workers=0))
    with pytest.raises(ValueError, match="plain file name"):
        parallel.sweep(work, {"a/b": {}}, "unused")


SCRIPT = textwrap.dedent(
    """
    import sys, time, pathlib
    from hlmdp import parallel

    calls = pathlib.Path(sys.argv[2])

    def slow(config):
        (calls / f"{config['i']}-{time.time_ns()}").touch()
        time.sleep(config["sleep"])
        return config["i"] * 10

    if __name__ == "__main__":
        cells = {f"c{i}": {"i": i, "sleep": 0.3} for i in range(8)}
        res = parallel.sweep(slow, cells, sys.argv[1])
        print(sorted(res.values()))
    """
)


def test_sweep_resumes_after_kill(tmp_path):
    script = tmp_path / "sweep_script.py"
    script.write_text(SCRIPT)
    out, calls = tmp_path / "out", tmp_path / "calls"
    calls.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen([sys.executable, str(script), str(out), str(calls)], env=env)
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.glob("[!.]*.json"))) < 3:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait()
    # cell files only: a kill during a write can leave the hidden temporary file (.c2.<random>.json) of the
    # cell being written, which was never renamed into place and does not count as finished
    finished = {f.stem for f in out.glob("[!.]*.json")}
    assert 3 <= len(finished) < 8
    for f in out.glob("[!.]*.json"):  # every result file is whole (temp files are renamed into place)
        json.loads(f.read_text())
    before = len(list(calls.iterdir()))
    r = subprocess.run(
        [sys.executable, str(script), str(out), str(calls)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert r.stdout.strip() == str([i * 10 for i in range(8)])
    new_calls = len(list(calls.iterdir())) - before
    assert new_calls == 8 - len(finished)  # finished cells were skipped
    rec = json.loads((out / "c0.json").read_text())
    assert rec["result"] == 0 and rec["config"]["i"] == 0


def _double(config):
    return {"v": np.array([np.inf, config["x"] * 2.0])}


def test_sweep_reruns_changed_cells_and_returns_json_types(tmp_path):
    a = parallel.sweep(_double, {"a": {"x": 1}}, tmp_path)
    b = parallel.sweep(_double, {"a": {"x": 1}}, tmp_path)  # resumed
    assert a == b == {"a": {"v": ["inf", 2.0]}}
    c = parallel.sweep(_double, {"a": {"x": 5}}, tmp_path)  # config changed: run again
    assert c == {"a": {"v": ["inf", 10.0]}}


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return sorted({d["num_threads"] for d in threadpool_info()})


def test_process_workers_pin_blas_to_one_thread():
    assert parallel.map(_blas_threads, [0, 1], backend=Backend("process", workers=2)) == [[1], [1]]


def test_backend_flags_parse_into_one_backend():
    import argparse

    p = argparse.ArgumentParser()
    parallel.add_backend_arguments(p, what="the work")
    assert parallel.Backend.from_args(p.parse_args([])) == parallel.Backend()
    args = p.parse_args(["--backend", "dask", "--address", "tcp://h:1"])
    assert parallel.Backend.from_args(args) == parallel.Backend("dask", None, "tcp://h:1")
    args = p.parse_args(["--backend", "process", "--workers", "3"])
    assert parallel.Backend.from_args(args) == parallel.Backend("process", 3)
    assert parallel.Backend.from_args(argparse.Namespace()) == parallel.Backend()


def test_backend_is_one_argument_everywhere():
    from hlmdp.experiment import run_experiment

    b = Backend("process", workers=2)
    assert Backend.of(b) is b and Backend.of("process") == Backend("process")
    with pytest.raises(TypeError, match="backend must be a Backend or one of serial"):
        Backend.of(2)
    with pytest.raises(TypeError):
        Backend.of("process", 2)  # no (kind, workers, address) triple
    for fn in (parallel.map, parallel.sweep, parallel.init_ray, run_experiment):
        params = inspect.signature(fn).parameters
        assert not {"workers", "address"} & set(params), fn.__name__
        assert "Backend | str" in str(params["backend"].annotation), fn.__name__


def test_the_experiment_command_declares_the_shared_backend_flags():
    from hlmdp.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices["experiment"]
    flags = {a.dest: a for a in sub._actions}
    ref = argparse.ArgumentParser()
    parallel.add_backend_arguments(ref, what="each seed")
    for dest in ("backend", "workers", "address"):
        mine = {a.dest: a for a in ref._actions}[dest]
        assert (flags[dest].choices, flags[dest].type, flags[dest].help) == (
            mine.choices,
            mine.type,
            mine.help,
        )


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"kind": "serial", "workers": 2}, "workers does nothing on the serial backend"),
        ({"kind": "serial", "address": "tcp://h:1"}, "address does nothing on the serial backend"),
        ({"kind": "process", "address": "tcp://h:1"}, "address is for ray and dask clusters"),
        (
            {"kind": "dask", "workers": 3, "address": "tcp://h:1"},
            "the cluster at tcp://h:1 brings its own workers",
        ),
        ({"kind": "process", "workers": 100_000}, "workers=100000 is more than this machine runs"),
        ({"kind": "ray", "address": ""}, "address must be a non-empty str"),
    ],
)
def test_backend_settings_that_do_nothing_are_refused(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        Backend(**kw)


def test_a_lambda_on_the_process_backend_is_a_clear_error():
    with pytest.raises(TypeError, match=r"cannot be sent to a worker process.*module-level function"):
        parallel.map(lambda x: x, [1, 2], backend=Backend("process", workers=2))
    assert parallel.map(lambda x: -x, [1, 2]) == [-1, -2]  # fine in this process

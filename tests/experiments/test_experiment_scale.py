"""Per-seed experiments on a process pool: identical results, and a killed run resumes without redoing seeds."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hlmdp.experiment import find_experiments, run_experiment
from hlmdp.parallel import Backend

# fig3_4 --quick with ~0.3 s per seed on an idle core: a kill after the first 2 seed files lands with 4 seeds to
# go, and even a poller stalled for several seeds' time under load kills before the 6th
SET = {"runs": 500, "epochs": 20}
SEEDS = 6


@pytest.fixture(scope="module")
def experiments():
    return find_experiments()


def test_sweep_shaped_experiments_have_the_per_seed_form(experiments):
    for exp_id in ("fig3_3", "fig3_4", "fig4_3", "gym_comparison"):
        e = experiments[exp_id]
        assert e.run is None and e.run_seed is not None and e.combine is not None, exp_id


def test_killed_process_run_resumes_and_matches_a_serial_run(experiments, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hlmdp", "experiment", "fig3_4", "--quick", "--seeds", str(SEEDS),
           "--backend", "process", "--workers", "2", "--out", str(out), "--quiet"]  # fmt: skip
    for k, v in SET.items():
        cmd += ["--set", f"{k}={v}"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL)
    cells = out / ".cells" / "fig3_4"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(cells.glob("*/seed*.json"))) < 2:
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)  # the driver and its workers, as a crash or a lost node would
    p.wait()
    done = {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in cells.glob("*/seed*.json")}
    assert 2 <= len(done) < SEEDS, f"killed after {len(done)} of {SEEDS} seeds"
    assert not (out / "fig3_4.json").exists()

    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, timeout=300)
    for f, stamp in done.items():  # finished seeds were loaded, not run (and rewritten) again
        assert (f.stat().st_ino, f.stat().st_mtime_ns) == stamp, f.name
    assert len(list(cells.glob("*/seed*.json"))) == SEEDS
    resumed = json.loads((out / "fig3_4.json").read_text())

    ref = run_experiment(experiments["fig3_4"], tmp_path / "serial", quick=True, seeds=SEEDS, overrides=SET)
    ref = json.loads((tmp_path / "serial" / "fig3_4.json").read_text())
    assert resumed["results"] == ref["results"]  # bit for bit (floats compare exactly)
    assert resumed["config"] == ref["config"] and resumed["seeds"] == ref["seeds"] == list(range(SEEDS))
    assert len(set(resumed["results"]["pearson_r_per_seed"])) == SEEDS


def test_fig3_3_process_pool_equals_serial(experiments, tmp_path):
    e = experiments["fig3_3"]
    short = {"epochs": 10}  # the wiring only: every task of the sequence, a quarter of the quick episodes
    a = run_experiment(e, tmp_path / "a", quick=True, seeds=2, overrides=short)
    b = run_experiment(
        e, tmp_path / "b", quick=True, seeds=2, overrides=short, backend=Backend("process", workers=2)
    )
    ja = json.loads((tmp_path / "a" / "fig3_3.json").read_text())
    jb = json.loads((tmp_path / "b" / "fig3_3.json").read_text())
    assert ja["results"] == jb["results"]
    assert a["results"]["runs_total"] == b["results"]["runs_total"] == 2 * e.quick.runs


def test_fig3_3_pooled_statistics_equal_those_of_all_runs(experiments):
    import numpy as np

    from hlmdp.experiments import fig3_3

    rng = np.random.default_rng(0)
    seeds = [rng.integers(1, 100, size=(n, 7)).astype(float) for n in (5, 3, 8)]

    def stats(x):
        m = x.mean(axis=0)
        return {"n": len(x), "sum": x.sum(0), "m2": ((x - m) ** 2).sum(0), "success": (x > 50).sum(0),
                "init_error": x[:, :4].sum(0)}  # fmt: skip

    mean, sd, succ, err = fig3_3._pool([stats(x) for x in seeds])
    allx = np.concatenate(seeds)
    np.testing.assert_allclose(mean, allx.mean(0), rtol=1e-14)
    np.testing.assert_allclose(sd, allx.std(0), rtol=1e-12)
    np.testing.assert_allclose(succ, (allx > 50).mean(0), rtol=1e-14)
    np.testing.assert_allclose(err, allx[:, :4].mean(0), rtol=1e-14)
    one = fig3_3._pool([stats(seeds[0])])  # one seed: exactly numpy's mean and std
    assert np.array_equal(one[0], seeds[0].mean(0)) and np.array_equal(one[1], seeds[0].std(0))


@pytest.fixture(scope="module")
def fig3_4_serial(experiments, tmp_path_factory):
    """fig3_4 --quick at 2 seeds, serially: the reference of both cluster runs (one run, not one each)."""
    out = tmp_path_factory.mktemp("fig3_4_serial")
    run_experiment(experiments["fig3_4"], out, quick=True, seeds=2)
    return json.loads((out / "fig3_4.json").read_text())


@pytest.mark.parametrize("cluster", ["ray", "dask"], indirect=True)
def test_per_seed_experiment_on_a_local_cluster_equals_serial(experiments, fig3_4_serial, tmp_path, cluster):
    # on the session's local cluster (tests/conftest.py), as `--backend ray|dask --address ...` runs it; a
    # map that starts its own cluster: tests/parallel (test_a_ray_map_shuts_down_only_a_cluster_it_started,
    # test_a_dask_map_without_an_address_runs_on_a_cluster_of_its_own)
    run_experiment(experiments["fig3_4"], tmp_path / "b", quick=True, seeds=2, backend=cluster)
    jb = json.loads((tmp_path / "b" / "fig3_4.json").read_text())
    assert fig3_4_serial["results"] == jb["results"]
    assert jb["seeds"] == fig3_4_serial["seeds"] == [0, 1]

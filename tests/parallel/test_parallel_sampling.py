"""Chunked graph sampling: the same graph, bit for bit, on every backend and worker count."""

import importlib

import numpy as np
import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp import parallel
from hlmdp.mujoco.cache import cache_key
from hlmdp.mujoco.cells import cell_space
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.sampling import RNG_SCHEME, SampleChunk, chunk_seed, sample_chunk
from hlmdp.mujoco.simulator import Simulator
from hlmdp.parallel import Backend


def assert_same_graph(a, b):
    assert a.n == b.n
    assert (a.counts != b.counts).nnz == 0
    for k in ("cell", "next", "start", "end", "ctrl"):
        np.testing.assert_array_equal(a.samples[k], b.samples[k])  # exact, not allclose
    for k in ("drift_max_cells", "drift_p99_cells", "drift_samples", "physics_steps", "chunks"):
        assert a.report[k] == b.report[k], k


def build(**kw):
    s = tiny_settings(samples=8, chunk=kw.pop("chunk", 4))
    return build_graph(TINY, s, name="tiny", cache=False, **kw)


@pytest.fixture(scope="module")
def serial():
    return build(backend="serial", nthread=1)


def test_serial_and_process_graphs_identical(serial):
    assert serial.report["chunks"] == 6  # 22 free cells in chunks of 4
    two = build(backend=Backend("process", workers=2))
    assert_same_graph(serial, two)
    assert two.report["backend"] == "process" and two.report["nthread"] == 1
    # the worker count does not enter either
    assert_same_graph(serial, build(backend=Backend("process", workers=1)))
    # nor the serial rollout threads
    assert_same_graph(serial, build(backend="serial", nthread=2))


@pytest.mark.parametrize("cluster", ["ray", "dask"], indirect=True)
def test_optional_backends_build_the_same_graph(serial, cluster):
    # the graph sampled on a local Ray / Dask cluster equals the serial one bit for bit
    g = build(backend=cluster)
    assert_same_graph(serial, g)
    assert g.report["backend"] == cluster.kind
    for k in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(g.counts, k), getattr(serial.counts, k))
    assert g.lmdp.P.nnz == serial.lmdp.P.nnz and (g.lmdp.P != serial.lmdp.P).nnz == 0


def negate(x):
    return -x


def test_a_started_ray_cluster_is_reused(ray_cluster):
    import ray  # optional extra (the fixture skips without it)

    assert ray.is_initialized() and not parallel.init_ray(
        parallel.Backend("ray", workers=2)
    )  # already running: not started again
    assert parallel.map(negate, [1, 2], backend=ray_cluster) == [-1, -2]
    assert ray.is_initialized()  # a map on a running cluster leaves it running


def test_a_ray_map_shuts_down_only_a_cluster_it_started(ray_cluster, monkeypatch):
    # `--backend ray` without an address starts a local cluster for the run and must not leave it running;
    # a map on a running cluster (init_ray returns False, above) must leave it. Shown on the session's
    # cluster with init_ray's answer and ray.shutdown stood in for (a real second start costs 10-15 s).
    import ray  # optional extra (the fixture skips without it)

    shutdowns = []
    monkeypatch.setattr(ray, "shutdown", lambda: shutdowns.append(1))
    for started in (True, False):
        monkeypatch.setattr(parallel, "init_ray", lambda backend, started=started: started)
        assert parallel.map(negate, [3], backend=ray_cluster) == [-3]
        assert shutdowns == [1], started  # shut down after the map that started it, only then


def test_chunks_are_seeded_by_index_not_by_position(serial):
    # chunk k draws from SeedSequence(seed).spawn(k + 1)[k]; chunk 1 samples cells 4..7
    s = tiny_settings(samples=8, chunk=4)
    part = sample_chunk(SampleChunk(TINY, s, 4, 8, chunk_seed(s, 1), 1))
    assert part["start"].shape == (4 * 8, 2) and part["ctrl"].shape == (4 * 8, 2)
    rng = np.random.default_rng(np.random.SeedSequence(0).spawn(2)[1])
    lay = cell_space(TINY, s)
    box_lo, box_hi = lay.box_lo, lay.box_hi
    a, b = box_lo[4:8, None, :], box_hi[4:8, None, :]
    start = (a + rng.random((4, 8, 2)) * (b - a)).reshape(32, 2)
    ctrl = rng.uniform(-1, 1, size=(32, 2))
    np.testing.assert_array_equal(part["start"], start)
    np.testing.assert_array_equal(part["ctrl"], ctrl)
    # the serial graph holds exactly these samples for cells 4..7 (stored sorted by (cell, next))
    mine = np.isin(serial.samples["cell"], [4, 5, 6, 7])
    got = serial.samples["ctrl"][mine]
    np.testing.assert_array_equal(np.sort(got, axis=0), np.sort(ctrl, axis=0))
    # the same chunk twice: the same numbers (a pure function)
    again = sample_chunk(SampleChunk(TINY, s, 4, 8, chunk_seed(s, 1), 2))
    for k in part:
        np.testing.assert_array_equal(part[k], again[k])


def test_chunk_size_is_a_setting_and_enters_the_key(serial):
    other = build(chunk=5)
    assert other.report["chunks"] == 5
    assert not np.array_equal(np.sort(other.samples["ctrl"], axis=0), np.sort(serial.samples["ctrl"], axis=0))
    assert other.key != serial.key


def test_rng_scheme_enters_the_cache_key(monkeypatch):
    s = tiny_settings(samples=8)
    assert RNG_SCHEME == 2
    k2 = cache_key(TINY, s)
    monkeypatch.setattr(
        importlib.import_module("hlmdp.mujoco.cache"), "RNG_SCHEME", 1
    )  # where the key reads it
    assert cache_key(TINY, s) != k2


def test_bad_chunks_and_backends():
    s = tiny_settings(samples=8, chunk=4)
    with pytest.raises(ValueError, match=r"chunk cell range \[20, 30\) is not inside \[0, 22\)"):
        sample_chunk(SampleChunk(TINY, s, 20, 30, chunk_seed(s, 5)))
    with pytest.raises(ValueError, match="chunk must be an integer >= 1"):
        tiny_settings(chunk=0)
    with pytest.raises(ValueError, match="unknown backend 'mpi'"):
        build_graph(TINY, s, cache=False, backend="mpi")
    with pytest.raises(ValueError, match="workers must be a positive int"):
        build_graph(TINY, s, cache=False, backend=Backend("process", workers=0))


def _threads(_):
    from hlmdp.mujoco.mjcf import compile_xml

    with Simulator(compile_xml(TINY)) as sim:
        return sim.nthread


def test_simulator_threads_follow_hlmdp_threads(monkeypatch):
    monkeypatch.setenv("HLMDP_THREADS", "3")
    assert _threads(None) == 3
    monkeypatch.delenv("HLMDP_THREADS")
    # parallel workers pin MuJoCo to one thread
    assert parallel.map(_threads, [0, 1], backend=Backend("process", workers=2)) == [1, 1]


def test_demo_cli_samples_on_a_process_pool(tmp_path, monkeypatch):
    """``hlmdp demo --backend process --workers 2`` builds the graph a serial build gives (same samples)."""
    import json

    from hlmdp.cli import main as cli_main
    from hlmdp.mujoco.discretise import discretise

    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    rc = cli_main(
        ["demo", "point_mass_open", "--out", str(out), "--quick", "--samples", "8", "--episodes", "2",
         "--n-candidates", "4", "--max-steps", "5", "--no-video", "--quiet", "--backend", "process", "--workers", "2"]
    )  # fmt: skip
    assert rc == 0
    g = json.loads((out / "summary.json").read_text())["graph"]
    assert g["backend"] == "process" and g["workers"] == 2 and g["chunks"] == 10  # 625 cells / 64
    ref = discretise("point_mass_open", samples=8, cache=False)
    assert g["key"] == ref.key[:16]
    cached = discretise("point_mass_open", samples=8)  # the demo's graph, from the cache
    assert cached.from_cache
    assert (cached.counts != ref.counts).nnz == 0
    for k in ref.samples:
        np.testing.assert_array_equal(cached.samples[k], ref.samples[k])


def test_evaluate_cli_builds_the_policy_graph_on_a_process_pool(tmp_path, monkeypatch):
    from hlmdp.cli import main as cli_main
    from hlmdp.mujoco.discretise import discretise

    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path / "cache"))
    args = ["evaluate", "hlmdp/PointMassOpenMacro-v0", "--policy", "lmdp", "--episodes", "1", "--seeds", "2",
            "--quiet", "--backend", "process", "--workers", "2"]  # fmt: skip
    assert cli_main(args) == 0
    g = discretise("point_mass_open")  # the policy's graph, from the cache the CLI wrote
    assert g.from_cache and g.report["backend"] == "process" and g.report["workers"] == 2
    # a grid env has no graph to sample: the flags are accepted and change nothing
    assert cli_main(["evaluate", "hlmdp/FourRooms-v0", "--episodes", "1", "--seeds", "1", "--quiet",
                     "--backend", "process"]) == 0  # fmt: skip


def _build_cached(cache_root):
    import os

    os.environ["HLMDP_CACHE"] = cache_root
    g = build_graph(TINY, tiny_settings(samples=8), name="tiny")
    return g.from_cache, g.key


def test_concurrent_builds_of_one_graph_sample_it_once(tmp_path):
    """Two processes asking for the same uncached graph: one samples it, the other waits and loads it."""
    got = parallel.map(_build_cached, [str(tmp_path)] * 2, backend=Backend("process", workers=2))
    assert sorted(f for f, _ in got) == [False, True] and got[0][1] == got[1][1]
    assert len(list((tmp_path / "mujoco").glob("tiny-*.npz"))) == 1

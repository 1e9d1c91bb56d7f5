import os

import pytest

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("HLMDP_QUIET", "1")

# The end-to-end runs that take the longest (each >= 40 s of one worker under load in a `--durations` run:
# whole experiments, demos, README blocks, killed-and-resumed runs, local clusters). They stay in the suite
# and `make test` runs them; they are marked `slow` (`pytest -m "not slow"` is the quick loop while
# editing) and start first (after the few tests on the session's Ray / Dask clusters), so that with `-n 2 --dist worksteal` the short tests fill in around them
# instead of one long test running alone at the end.
SLOW = (
    "tests/agents/test_agents.py::test_controlled_learning_improves_steps",
    "tests/agents/test_agents.py::test_converges_towards_exact_z",
    "tests/agents/test_agents.py::test_qlearning_learns_corner_task",
    "tests/docs/test_code_blocks.py::test_block",
    "tests/envs/test_policy_build_once.py::",
    "tests/examples/test_examples.py::test_mujoco_scene_video",
    "tests/examples/test_examples.py::test_parallel_sweep_resumes_and_matches_serial",
    "tests/experiments/test_cli_interrupt.py::",
    "tests/experiments/test_experiment_dmc_benchmark.py::",
    "tests/experiments/test_experiment_gym_comparison.py::",
    "tests/experiments/test_experiment_mujoco_demo.py::",
    "tests/experiments/test_experiment_mujoco_hierarchy.py::",
    "tests/experiments/test_experiment_scale.py::",
    "tests/experiments/test_experiments_continue.py::test_mujoco_hierarchy_continue_quick",
    "tests/experiments/test_experiments_hierarchy.py::test_fig6_3_quick",
    "tests/mujoco/test_mujoco_render.py::test_no_exception_printed_at_interpreter_exit",
    "tests/multitask/test_hierarchy.py::test_ring_depth_three",
    "tests/multitask/test_hierarchy.py::test_spectrum_sizes_follow_each_layers_threshold",
    "tests/parallel/test_parallel_sampling.py::",
)


CLUSTERS = ("ray", "dask")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a long end-to-end run (kept in make test; started first)")


def _cluster_of(item) -> int:
    """-1 for a test that needs Ray not started in its process, 0 for a test on the session's Ray cluster,
    1 on its Dask cluster, 2 for any other test."""
    names = set(getattr(item, "fixturenames", ()))
    if "ray_not_started" in names:
        return -1
    params = item.callspec.params if hasattr(item, "callspec") else {}
    for k, kind in enumerate(CLUSTERS):
        if f"{kind}_cluster" in names or kind in (params.get("cluster"), params.get("backend")):
            return k
    return len(CLUSTERS)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(SLOW):
            item.add_marker(pytest.mark.slow)
    # stable: the cluster tests first (Ray, then Dask), then the slow ones, else as collected. With
    # `-n 2 --dist worksteal` the first worker is handed the front of this list and work is only stolen
    # from the back of a queue, so every cluster test runs in one worker, on one cluster of each kind,
    # started once (a local Ray cluster takes 10-15 s to start and its workers seconds to import hlmdp).
    items.sort(key=lambda item: (_cluster_of(item), item.get_closest_marker("slow") is None))


@pytest.fixture
def ray_not_started():
    """For a test of what ``init_ray`` does before Ray runs in this process: the session's Ray cluster,
    once started, stays up, so such a test is ordered before every cluster test (above)."""
    import sys

    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        pytest.fail("Ray already runs in this process: run this test before the cluster tests")


# One local Ray cluster and one local Dask cluster per test session (2 CPUs each), started on first use;
# the tests of the optional backends share them instead of starting their own per map.
@pytest.fixture(scope="session")
def ray_cluster():
    """``Backend("ray")`` on a running local 2-CPU Ray cluster (maps reuse it and leave it running)."""
    from hlmdp import parallel  # after MUJOCO_GL is set above (hlmdp's import reads it)

    ray = pytest.importorskip("ray", reason="ray extra not installed")
    started = parallel.init_ray(parallel.Backend("ray", workers=2))
    yield parallel.Backend("ray")
    if started:
        ray.shutdown()


@pytest.fixture(scope="session")
def dask_cluster():
    """``Backend("dask", address=...)`` of a running local Dask cluster of 2 single-thread processes."""
    from hlmdp import parallel

    distributed = pytest.importorskip("dask.distributed", reason="dask extra not installed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    yield parallel.Backend("dask", address=cluster.scheduler_address)
    cluster.close()


@pytest.fixture
def cluster(request):
    """The session cluster of the backend named by the test's ``cluster`` parameter (``indirect=True``)."""
    return request.getfixturevalue(f"{request.param}_cluster")


@pytest.fixture(scope="session")
def quick_graph_cache(tmp_path_factory):
    """A graph cache folder shared by this session's tests (and its pytest-xdist workers) that build the
    same quick MuJoCo graphs: the first test to ask builds a graph cold, the others load it (concurrent
    builds of one graph sample it once). Removed with pytest's old temporary folders."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's folder, above each worker's own
    path = root / "quick-graph-cache"
    path.mkdir(exist_ok=True)
    return path

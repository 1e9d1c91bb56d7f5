"""One local Ray cluster and one local Dask cluster per test session (2 CPUs each), started on first use.

Starting a local Ray cluster takes ~10 s and a Dask one a few seconds; the tests of the optional
backends share these instead of starting their own per map.
"""

import pytest

from hlmdp import parallel


@pytest.fixture(scope="session")
def ray_cluster():
    """``Backend("ray")`` on a running local 2-CPU Ray cluster (maps reuse it and leave it running)."""
    ray = pytest.importorskip("ray", reason="ray extra not installed")
    started = parallel.init_ray(parallel.Backend("ray", workers=2))
    yield parallel.Backend("ray")
    if started:
        ray.shutdown()


@pytest.fixture(scope="session")
def dask_cluster():
    """``Backend("dask", address=...)`` of a running local Dask cluster of 2 single-thread processes."""
    distributed = pytest.importorskip("dask.distributed", reason="dask extra not installed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    yield parallel.Backend("dask", address=cluster.scheduler_address)
    cluster.close()


@pytest.fixture
def cluster(request):
    """The session cluster of the backend named by the test's ``backend`` parameter."""
    return request.getfixturevalue(f"{request.param}_cluster")

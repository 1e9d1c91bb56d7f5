"""Hierarchies from region tasks (``Hierarchy.build(..., library="regions")``, ``Library.from_regions``)."""

import numpy as np
import pytest

from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy, Library


@pytest.fixture(scope="module")
def ring90():
    lm = ring(90)
    return lm, Hierarchy.build(lm, [30, 10], library="regions")


def test_library_columns_are_the_desirabilities_of_its_tasks(ring90):
    # Eqn 3.2 needs Z w to be the desirability of Q w: each column of Z solves its column of Q, at every layer
    _, h = ring90
    assert [lib.k for lib in h.libraries] == [30, 10]
    for layer, lib in zip(h.layers[:-1], h.libraries, strict=True):
        m = lib.Q.max(axis=0)  # the columns are scaled so that max Z = 1; q_B must stay in [0, 1] to solve
        z = layer.solve(lib.Q / m)[: layer.n_interior] * m
        np.testing.assert_allclose(z, lib.Z, rtol=1e-10, atol=1e-300)
        np.testing.assert_allclose(lib.Z.max(axis=0), 1.0)
        w = np.random.default_rng(0).random(lib.k)
        qw = lib.Q @ w
        np.testing.assert_allclose(
            layer.solve(qw / qw.max())[: layer.n_interior] * qw.max(), lib.Z @ w, rtol=1e-10
        )


def test_regions_partition_the_boundary(ring90):
    # every base exit belongs to exactly one region task, and each task is one connected arc of the ring
    lm, h = ring90
    support = h.libraries[0].Q > 0
    assert np.all(support.sum(axis=1) == 1)
    for j in range(support.shape[1]):
        idx = np.flatnonzero(support[:, j])
        gaps = np.diff(np.r_[idx, idx[0] + lm.n_boundary]) > 1
        assert gaps.sum() <= 1  # one arc (wrapping around at most once)


def test_agent_runs_on_a_region_hierarchy(ring90):
    lm, h = ring90
    agent = OnlineMLMDP(lm, 2, h, seed=0, nongoal="continue")
    agent.set_task(lm.goal(lm.meta["tasks"]["Q1"]))
    curves = agent.train(3, 5 * lm.n_interior)
    assert curves.steps.shape == (2, 3) and np.all(np.isfinite(agent.w))


def test_bad_region_options():
    lm = ring(30)
    with pytest.raises(ValueError, match="library"):
        Hierarchy.build(lm, [10], library="pca")
    with pytest.raises(ValueError, match="spectrum"):
        Hierarchy.build(lm, "spectrum", library="regions")
    with pytest.raises(ValueError, match="Q must have shape"):
        Library.from_regions(lm, np.ones((lm.n_boundary + 1, 2)))
    with pytest.raises(ValueError, match="non-negative"):
        Library.from_regions(lm, -np.ones((lm.n_boundary, 2)))

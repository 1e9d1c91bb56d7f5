"""Regression tests for planted bugs the older tests let through: the graph report's self-loop share, the
passive predicted steps, and the resample executor's inverse CDF (on a setting a random executor fails)."""

import numpy as np
import pytest

from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import ExecutorOptions
from hlmdp.mujoco.scenes import BoxRegion

GOAL = BoxRegion((0.036, 0.036), (0.06, 0.06), "top-right cell")


@pytest.fixture(scope="module")
def setup(tiny_graph):
    g = tiny_graph
    cells = g.region_cells(GOAL)
    task = g.solve(GOAL)
    return g, cells, task


def test_self_loop_share_is_the_mean_per_cell_fraction(setup):
    g, _, _ = setup
    counts = g.counts.toarray()
    share = np.mean(np.diag(counts) / counts.sum(axis=1))  # each cell's samples that stay in it
    assert counts.sum(axis=1).tolist() == [32] * g.n  # every sample lands in a cell
    assert 0.02 < share < 0.98  # a share that a wrong count (cells, not samples) would move
    assert g.report["self_loop_share"] == pytest.approx(share, rel=1e-12)


def test_passive_predicted_steps_dense_reference(setup):
    g, cells, _ = setup
    P = g.counts.toarray() / g.settings.samples  # P[s, s'] row-stochastic
    assert not np.allclose(P, P.T)  # the walls make it asymmetric: a transposed P would differ
    other = np.setdiff1d(np.arange(g.n), cells)
    t = np.linalg.solve(np.eye(other.size) - P[np.ix_(other, other)], np.ones(other.size))
    np.testing.assert_allclose(g.predicted_steps(None, cells, other), t, rtol=1e-9)
    np.testing.assert_array_equal(g.predicted_steps(None, cells, cells), 0.0)


def test_resample_beats_a_threshold_random_cannot_reach(setup):
    """Within 20 macro-steps from 24 random starts, random reaches the goal cell in 0.29-0.46 of the
    episodes (seeds 0-2) and resample in 0.88-0.96; a resample choosing against z (inverted CDF) 0.25-0.46."""
    g, _, z = setup
    starts = random_starts(g, 24, exclude=GOAL, seed=3)
    kw = dict(max_steps=20, seed=0, nthread=1)
    rand = execute(g, None, GOAL, starts, "random", **kw).metrics()["success"]
    res = execute(g, z, GOAL, starts, ExecutorOptions("resample", n_candidates=8), **kw).metrics()["success"]
    assert rand < 0.55
    assert res >= 0.75, (res, rand)

"""Depth that carries information down: the weight of Eqn 4.7's subtask rows (``subtask_weight``)."""

import numpy as np
import pytest

from hlmdp.agents._stack import fit_dense
from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy


@pytest.fixture(scope="module")
def ring90():
    lm = ring(90)
    return lm, Hierarchy.build(lm, [30, 10, 3])  # factor ratio 3, as the thesis' [66, 22, 7] on 200


def _jacobian(lib, q_hat, q_T, eps=1e-6):
    """``dw / dq_T`` of the fit (Eqn 4.7) by central differences, one column per subtask."""
    cols = []
    for j in range(q_T.shape[1]):
        e = np.zeros_like(q_T)
        e[0, j] = eps
        cols.append((fit_dense(lib, q_hat, q_T + e) - fit_dense(lib, q_hat, q_T - e))[0] / (2 * eps))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("weight", [1.0, "balanced", 4.0])
def test_dw_dq_T_is_the_closed_form(ring90, weight):
    lm, h = ring90
    agent = OnlineMLMDP(lm, 1, h, seed=0, subtask_weight=weight)
    q = lm.goal(lm.meta["tasks"]["Q2"])
    agent.set_task(q)
    agent.q_hat[:] = q
    agent.consult(np.arange(1), np.array([7]))  # fills the cached boundary parts of the fits
    rng = np.random.default_rng(1)
    for l, lib in enumerate(agent._libs):
        A_B, k = lib.A[: -lib.lib.k], lib.lib.k
        beta = lib.beta
        want = beta**2 * np.linalg.inv(A_B.T @ A_B + beta**2 * np.eye(k))
        np.testing.assert_allclose(_jacobian(lib, q[None, :], rng.random((1, k))), want, atol=1e-7)
        # the training path (cached boundary part + dw/dq_T map) fits the same weights
        q_T = rng.random((1, k))
        fast = agent._fit_w(l, np.arange(1), q_T, np.zeros((1, k)))
        np.testing.assert_allclose(fast, fit_dense(lib, q[None, :], q_T), rtol=1e-9, atol=1e-12)


def test_balanced_rows_let_a_higher_plan_move_the_layer_below(ring90):
    lm, h = ring90
    q = lm.goal(lm.meta["tasks"]["Q2"])
    median = {}
    for weight in (1.0, "balanced"):
        agent = OnlineMLMDP(lm, 1, h, seed=0, subtask_weight=weight)
        median[weight] = [
            float(np.median(np.diag(_jacobian(lib, q[None, :], np.full((1, lib.lib.k), 0.1)))))
            for lib in agent._libs
        ]
    # Eqn 4.7 as printed: the n_b boundary rows swamp the k subtask rows, more so higher up
    assert max(median[1.0]) < 0.1 and median[1.0][0] > median[1.0][-1]
    # balanced: every layer passes about half of a change in q_T on to its weights
    assert all(0.3 < m < 0.8 for m in median["balanced"])


def test_plan_reaches_the_base_weights(ring90):
    # the base library's weights respond to where the top layer's plan points, measurably more when balanced
    lm, h = ring90
    q = lm.goal(lm.meta["tasks"]["Q2"])
    spread = {}
    for weight in (1.0, "balanced"):
        agent = OnlineMLMDP(lm, 8, h, seed=0, read="argmax", subtask_weight=weight)
        agent.set_task(q)
        agent.q_hat[:] = q
        s = np.linspace(0, lm.n_interior - 1, 8).astype(int)  # states in different top-layer regions
        agent.consult(np.arange(8), s)
        w = agent.w / np.linalg.norm(agent.w, axis=1, keepdims=True)
        spread[weight] = float(np.linalg.norm(w - w.mean(axis=0), axis=1).mean())
    assert spread["balanced"] > 2 * spread[1.0]


def test_bad_subtask_weight(ring90):
    lm, h = ring90
    for bad in (0.0, -1.0, np.nan, "heavy", True):
        with pytest.raises(ValueError, match="subtask_weight"):
            OnlineMLMDP(lm, 1, h, subtask_weight=bad)

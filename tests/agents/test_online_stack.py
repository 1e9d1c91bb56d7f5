"""The online agent's consultation against direct dense references (Eqn 4.6, 4.7, 4.8), its cached sums
against a recomputation, and in-painting at rounding level (u = p)."""

import numpy as np
import pytest

import hlmdp.agents._stack as stack
from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy
from hlmdp.tasks import task_basis


@pytest.fixture(scope="module")
def ring60():
    lm = ring(60)
    return lm, Hierarchy.build(lm, [20, 6])


def _one_layer(h):
    return Hierarchy(h.layers[:2], h.libraries[:1])


def _trained(lm, h, **kw):
    agent = OnlineMLMDP(lm, 3, h, seed=4, nongoal="continue", **kw)
    agent.set_task(lm.goal(lm.meta["tasks"]["Q2"]))
    agent.train(3, 150)
    return agent


def _direct_q_T(layer, z, t):
    """Eqn 4.6 from the dense definition: u = p z / sum(p z), d = u - p, q_T = max(d_T, 0) / ||d||."""
    P = layer.P[: layer.n_interior].toarray()[t]
    u = P * z / (P @ z)
    d = u - P
    return np.maximum(d[: layer.n_interior], 0.0) / np.linalg.norm(d)


def test_consult_matches_dense_eqn_4_6_and_4_7(ring60):
    lm, h = ring60
    h1 = _one_layer(h)
    agent = _trained(lm, h1, read="argmax")
    idx, s = np.arange(3), np.array([5, 31, 52])
    agent.consult(idx, s)
    lib, top = h1.libraries[0], h1.layers[1]
    G = task_basis(top)
    for r in idx:
        q_hat = agent.q_hat[r]
        t = int(np.argmax(lib.P_IT[s[r]]))
        q_T = _direct_q_T(top, np.concatenate([G @ q_hat, q_hat]), t)
        np.testing.assert_allclose(agent.q_T[r], q_T, rtol=1e-10, atol=1e-13)
        A = np.vstack([lib.Q, np.eye(lib.k)])
        w = np.linalg.lstsq(A, np.concatenate([q_hat, q_T]), rcond=None)[0]
        np.testing.assert_allclose(agent.w[r], w, rtol=1e-9, atol=1e-11)
        z_hl = np.concatenate([np.maximum(lib.Z @ w, 0.0), q_hat])
        np.testing.assert_allclose(agent.z_hl[r], z_hl, rtol=1e-9, atol=1e-11)


def test_learned_layer_at_z_one_in_paints_nothing(ring60):
    # z^1 = 1 at task start: u = p exactly, so u - p is rounding and no subtask state is preferred
    lm, h = ring60
    s = np.array([3, 17, 29, 44, 58])
    learned = OnlineMLMDP(lm, 5, _one_layer(h), seed=0, higher="learned", nongoal="continue")
    learned.set_task(lm.goal(lm.meta["tasks"]["Q1"]))
    learned.consult(np.arange(5), s)
    np.testing.assert_array_equal(learned.q_T, 0.0)
    # once the non-goal exits are known the same states do prefer subtask states (u != p)
    learned.q_hat[:] = lm.goal(lm.meta["tasks"]["Q1"])
    learned.consult(np.arange(5), s)
    assert np.all(learned.q_T.sum(axis=1) > 0)


@pytest.mark.parametrize("weighting", ["narrative", "literal", "geometric"])
def test_successor_scores_are_effective_z(ring60, weighting):
    lm, h = ring60
    agent = _trained(lm, h, weighting=weighting)
    rng = np.random.default_rng(0)
    idx = np.array([0, 2, 1, 2])
    nb = rng.integers(lm.n_states, size=(4, idx.size))
    nb[0] = lm.n_interior + rng.integers(lm.n_boundary, size=idx.size)  # boundary successors too
    got = agent._score(idx, nb, idx * lm.n_states)
    want = np.take_along_axis(agent.effective_z(idx), nb.T, axis=1).T
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("fit", ["plain", "weighted"])
def test_cached_sums_match_a_recomputation(fit):
    # every exit but the goal revealed one at a time, as training does: the kept sums equal a fresh computation
    # entry by entry, also where G q̂_B is tiny (a sum kept by adding and subtracting columns would carry the
    # rounding of its first value, G 1, there)
    lm = ring(60, cost=0.5)  # z decays fast: far from the goal the top layer's z is tiny
    q = lm.goal(lm.meta["tasks"]["Q2"])
    agent = OnlineMLMDP(lm, 2, Hierarchy.build(lm, [20]), seed=4, fit=fit)
    agent.set_task(q)
    cache = agent._cache
    order = np.random.default_rng(0).permutation(np.flatnonzero(q == 0))
    for b in order:
        agent.q_hat[:, b] = 0.0
        cache.update(np.arange(2), np.array([b, b]), agent.q_hat)
    assert cache.top.min() < 1e-8
    fresh = stack.StackCache(agent._ups, agent._libs, agent.runs, cache.values, tables=True)
    fresh.refresh(np.arange(agent.runs), agent.q_hat)
    assert cache.tables and fresh.tables
    for name in ("nb", "S", "wB"):
        for a, b in zip(getattr(cache, name), getattr(fresh, name), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)
    for name in ("top", "tab_qT", "tab_w"):
        np.testing.assert_allclose(getattr(cache, name), getattr(fresh, name), rtol=1e-12, atol=0)


@pytest.mark.parametrize("depth", [1, 2])
def test_tables_match_the_layer_by_layer_descent(ring60, monkeypatch, depth):
    lm, h = ring60
    h = h if depth == 2 else _one_layer(h)
    q = lm.goal(lm.meta["tasks"]["Q3"])
    agents = []
    for limit in (stack.MAX_TABLE, 0):
        monkeypatch.setattr(stack, "MAX_TABLE", limit)
        a = OnlineMLMDP(lm, 3, h, seed=1, read="argmax")
        a.set_task(q)
        a.q_hat[:] = q  # every exit revealed
        agents.append(a)
    assert agents[0]._cache.tables and not agents[1]._cache.tables
    idx, s = np.arange(3), np.array([2, 30, 47])
    for a in agents:
        a.consult(idx, s)
    np.testing.assert_allclose(agents[0].q_T, agents[1].q_T, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(agents[0].w, agents[1].w, rtol=1e-10, atol=1e-13)
    assert np.all(agents[0].q_T.sum(axis=1) > 0)


def test_boundary_values_written_from_outside_are_used(ring60):
    lm, h = ring60
    q = lm.goal(lm.meta["tasks"]["Q4"])
    agent = OnlineMLMDP(lm, 2, _one_layer(h), seed=2, prior=0.5)
    agent.set_task(q)
    agent.q_hat[:] = q  # every exit known, a value (1) besides the prior and 0
    agent.consult(np.arange(2), np.array([10, 40]))
    lib = h.libraries[0]
    for r in range(2):
        A = np.vstack([lib.Q, np.eye(lib.k)])
        w = np.linalg.lstsq(A, np.concatenate([q, agent.q_T[r]]), rcond=None)[0]
        np.testing.assert_allclose(agent.w[r], w, rtol=1e-9, atol=1e-11)

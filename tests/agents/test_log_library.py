"""Libraries whose ``Z`` underflows: ``log Z`` from the log-space solve, composed and scored without zeros."""

import warnings

import numpy as np
import pytest

from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy, _region_tasks
from hlmdp.solvers.log_space import log_bellman_residual
from hlmdp.tasks import log_compose, signed_log_compose


@pytest.fixture(scope="module")
def steep():
    """A ring of 60 at cost 40 per step: 38% of the region library's ``Z`` entries underflow to 0."""
    lm = ring(60, cost=40.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = Hierarchy.build(lm, [20], library="regions")
    return lm, h


def test_region_library_keeps_log_Z_where_Z_underflows(steep):
    lm, h = steep
    lib = h.libraries[0]
    assert np.mean(lib.Z == 0) > 0.3  # the plain form has the zeros this guards against
    assert lib.log_Z is not None and np.all(np.isfinite(lib.log_Z))
    normal = lib.Z > 1e-250
    np.testing.assert_allclose(lib.log_Z[normal], np.log(lib.Z[normal]), rtol=1e-9, atol=1e-9)
    Q = _region_tasks(lm, 20, 0)  # the unscaled 0/1 tasks: log Z + log(scale) solves each of them
    for j in range(0, 20, 4):
        shift = -np.log(lib.Q[Q[:, j] > 0, j].max())  # lib.Q = Q / scale
        x = np.concatenate([lib.log_Z[:, j] + shift, np.log(np.where(Q[:, j] > 0, 1.0, 1e-300))])
        x[lm.n_interior :][Q[:, j] == 0] = -np.inf
        assert log_bellman_residual(lm, x, Q[:, j]) < 1e-6


def test_library_without_underflow_has_no_log_Z():
    lm = ring(60)
    assert Hierarchy.build(lm, [20], library="regions").libraries[0].log_Z is None


def test_signed_log_compose_matches_the_linear_composition():
    rng = np.random.default_rng(0)
    Z = rng.random((30, 6))
    w = rng.normal(size=(4, 6))
    want = w @ Z.T
    got = signed_log_compose(np.log(Z), w)
    pos = want > 1e-12
    np.testing.assert_allclose(np.exp(got[pos]), want[pos], rtol=1e-10)
    assert np.all(got[want <= 0] == -np.inf)
    wp = np.abs(w[0])  # non-negative weights: the same as log_compose
    np.testing.assert_allclose(signed_log_compose(np.log(Z), wp)[0], log_compose(np.log(Z), wp), rtol=1e-12)


def test_log_composition_has_no_zeros_where_the_plain_one_underflows(steep):
    _lm, h = steep
    lib = h.libraries[0]
    w = np.zeros((1, 20))
    w[0, 7] = 1.0  # one far subtask: the plain composition is 0 over most of the ring
    plain = np.maximum(w @ lib.Z.T, 0.0)
    got = lib.log_compose(w)
    assert np.mean(plain == 0) > 0.3
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got[0], lib.log_Z[:, 7], rtol=1e-12)


def test_evidence_agent_scores_successors_from_log_Z(steep):
    lm, h = steep
    q = lm.goal(lm.meta["tasks"]["Q1"])
    agent = OnlineMLMDP(lm, 3, h, seed=1, nongoal="continue", weighting="evidence")
    agent.set_task(q)
    agent.train(1, 100)
    agent.q_hat[:] = q  # every exit revealed: only the goal's is desirable
    idx, s = np.arange(3), np.array([40, 45, 50])
    nb = np.take(agent._tables_T[0], s, axis=1)
    inner = nb[nb < lm.n_interior]
    far = int(np.flatnonzero(np.all(h.libraries[0].Z[inner] == 0, axis=0))[0])
    agent.w[:] = 0.0
    agent.w[:, far] = [1.0, 0.5, 2.0]  # a plan that points at one far subtask
    plain = (
        np.maximum(np.einsum("kmj,mj->km", agent._Zext[nb], agent.w), 0.0)
        + agent._q_ext.reshape(-1)[idx * lm.n_states + nb]
    )
    assert np.all(plain == 0)  # the plain library has nothing to prefer at these states
    got = agent._log_scores(idx, nb, idx * lm.n_states + nb)
    with np.errstate(divide="ignore"):
        lz = np.hstack([h.libraries[0].log_compose(agent.w), np.log(np.asarray(agent.q_hat))])
    for col, r in enumerate(idx):
        ref = lz[r, nb[:, col]]
        ref = np.exp(ref - ref.max())  # the policy u_hl ∝ p z_hl is unchanged by the per-state scale
        np.testing.assert_allclose(got[:, col], ref, rtol=1e-9, atol=1e-300)
        assert got[:, col].max() == 1.0  # every state keeps a successor to prefer, however small Z w is
    agent.visits[:] = 0  # no evidence at s: the sampling scores are the library's policy alone
    mixed = agent._score_evidence(s, idx, nb, idx * lm.n_states)
    np.testing.assert_allclose(mixed / mixed.max(axis=0), got, rtol=1e-9, atol=1e-300)

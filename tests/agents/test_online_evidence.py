"""The library in control (``weighting="evidence"``): normalised policies mixed at ``a_s = 1 / (1 + c n_s)``."""

import numpy as np
import pytest

from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy


@pytest.fixture(scope="module")
def ring60():
    lm = ring(60)
    return lm, Hierarchy.build(lm, [20])


def _agent(lm, h, **kw):
    agent = OnlineMLMDP(lm, 3, h, seed=2, nongoal="continue", weighting="evidence", **kw)
    agent.set_task(lm.goal(lm.meta["tasks"]["Q2"]))
    return agent


def _policy(lm, z, s):
    """Row ``s`` of ``u ∝ p z`` over all states."""
    p = lm.P[s].toarray().ravel()
    return p * z / (p @ z)


def test_policy_is_the_mixture_of_the_normalised_policies(ring60):
    lm, h = ring60
    agent = _agent(lm, h)
    agent.train(2, 200)
    assert agent.visits.sum() > 0
    idx, s = np.arange(3), np.array([3, 17, 44])
    agent.consult(idx, s)
    got = agent.sampling_z(s, idx)  # consult="passive" may consult again: read z_hl after it
    for r in idx:
        a = 1.0 / (1.0 + 1e-3 * agent.visits[r, s[r]])
        want = (1 - a) * _policy(lm, agent.z[r], s[r]) + a * _policy(lm, agent.z_hl[r], s[r])
        p = lm.P[s[r]].toarray().ravel()
        np.testing.assert_allclose(p * got[r], want, rtol=1e-12, atol=1e-15)
    # training scores only the successors: the same numbers as the full rows
    nb = np.take(agent._tables_T[0], s, axis=1)
    fast = agent._score_evidence(s, idx, nb, idx * lm.n_states)
    np.testing.assert_allclose(fast, np.take_along_axis(got, nb.T, axis=1).T, rtol=1e-12)


def test_library_decides_where_the_base_has_no_evidence(ring60):
    # unexplored (n_s = 0, z_base = 1) with every exit known: the move is the library's policy exactly, however
    # small z_hl is; the narrative blend at epoch 4 (weight 0.83 on z_hl) is near passive there, because z_base = 1
    # outweighs z_hl ~ q_I^distance in its arithmetic normaliser
    lm, h = ring60
    q = lm.goal(lm.meta["tasks"]["Q2"])
    agent = _agent(lm, h)
    narr = OnlineMLMDP(lm, 3, h, seed=2, nongoal="continue")
    narr.set_task(q)
    idx, s = np.arange(3), np.array([3, 17, 44])
    for a in (agent, narr):
        a.q_hat[:] = q
        a.epoch[:] = 4
        a.consult(idx, s)
    np.testing.assert_allclose(narr.w, agent.w)
    ev = agent.sampling_z(s, idx)
    for r in idx:
        p = lm.P[s[r]].toarray().ravel()
        u_hl = _policy(lm, agent.z_hl[r], s[r])
        np.testing.assert_allclose(p * ev[r], u_hl, rtol=1e-12, atol=1e-15)
        u_narr = _policy(lm, narr.effective_z([r])[0], s[r])
        assert np.abs(u_narr - p).sum() < 0.25 * np.abs(u_hl - p).sum()


def test_weight_anneals_on_visits_not_epochs(ring60):
    lm, h = ring60
    agent = _agent(lm, h, evidence_decay=0.5)
    agent.train(3, 300)
    n = agent.visits.copy()
    assert n.sum() == agent.agent_steps  # one count per base update
    s = np.array([int(np.argmax(n[0])), int(np.argmin(n[0]))])
    w = agent._evidence_weight(s, np.array([0, 0]))
    np.testing.assert_allclose(w, 1.0 / (1.0 + 0.5 * n[0, s]))
    agent.set_task(lm.goal(lm.meta["tasks"]["Q1"]))
    assert not agent.visits.any()  # a new task starts with no evidence


def test_evidence_options_refused(ring60):
    lm, h = ring60
    with pytest.raises(ValueError, match="consult='controlled'"):
        OnlineMLMDP(lm, 1, h, weighting="evidence", consult="controlled")
    for bad in (-1.0, np.inf, "x", True):
        with pytest.raises(ValueError, match="evidence_decay"):
            OnlineMLMDP(lm, 1, h, weighting="evidence", evidence_decay=bad)
    with pytest.raises(ValueError, match="sampling_z"):
        _agent(lm, h).effective_z()

"""Tests for the online MLMDP and the deep agent (Alg. 2, Sec. 4.3, Sec. 6.5)."""

import numpy as np
import pytest

from hlmdp.agents.base import learning_rate
from hlmdp.agents.online import OnlineMLMDP, library_estimate
from hlmdp.agents.zlearning import ZLearning
from hlmdp.domains import corridor, four_rooms, ring
from hlmdp.hierarchy import Hierarchy, Library


@pytest.fixture(scope="module")
def rooms():
    return four_rooms()


@pytest.fixture(scope="module")
def rooms_k4(rooms):
    return Hierarchy.build(rooms, [4])


def test_full_library_estimate_is_exact(rooms):
    lib = Library.from_task_basis(rooms)
    q = rooms.goal([rooms.meta["corners"]["BR"], 40])
    exact = rooms.solve(q)
    for fit in ("plain", "weighted", "nnls"):
        np.testing.assert_allclose(library_estimate(rooms, lib, q, fit=fit), exact, atol=1e-9)


def test_full_basis_nmf_estimate_close(rooms):
    # k = N NMF library: not the identity factorisation, but it spans the tasks well
    h = Hierarchy.build(corridor(12), [12])
    lm = h.layers[0]
    q = lm.goal(11)
    est = library_estimate(lm, h.libraries[0], q)
    exact = lm.solve(q)
    assert np.abs(est - exact)[:12].max() < 0.05 * exact.max()


def test_agent_fit_with_known_q_B_and_zero_subtask_rewards(rooms):
    # With the full library, the agent's z_hl after it has seen every boundary (q̂_B = q_B) is the exact z
    # up to the subtask rows of Eqn 4.7, which are zero at task start (ridge towards w = 0).
    lib = Library.from_task_basis(rooms)
    agent = OnlineMLMDP(rooms, 2, lib, seed=0, consult="controlled")
    q = rooms.goal(rooms.meta["corners"]["TL"])
    agent.set_task(q)
    agent.q_hat[:] = q
    agent.on_transition(np.arange(2), np.array([0, 0]), np.array([104, 104]), np.ones(2))
    # plain fit of [I; I] w = [q; 0] gives w = q / 2: half the exact z, the literal Alg. 2 reading
    z = rooms.solve(q)
    np.testing.assert_allclose(agent.z_hl[0, :104], 0.5 * z[:104], atol=1e-9)
    np.testing.assert_array_equal(agent.z_hl[0, 104:], q)


def test_zero_library_weight_is_flat_exactly(rooms, rooms_k4):
    tasks = [rooms.goal(rooms.meta["corners"][c]) for c in ("TL", "BR")]
    flat = ZLearning(rooms, 4, seed=123)
    online = OnlineMLMDP(rooms, 4, rooms_k4, seed=123, library_weight=0.0)
    for q in tasks:
        flat.set_task(q)
        online.set_task(q)
        a, b = flat.train(20, 100), online.train(20, 100)
        np.testing.assert_array_equal(a.steps, b.steps)
        np.testing.assert_array_equal(a.success, b.success)
        np.testing.assert_array_equal(flat.z, online.z)
    assert online.consults.sum() > 0  # the higher layer was consulted, it just had no say


def test_same_seed_same_curves(rooms, rooms_k4):
    q = rooms.goal(rooms.meta["corners"]["BL"])
    runs = []
    for _ in range(2):
        a = OnlineMLMDP(rooms, 3, rooms_k4, seed=7, read="entered")
        a.set_task(q)
        runs.append(a.train(10, 100).steps)
    np.testing.assert_array_equal(*runs)


def test_shared_seed_sequence_is_not_consumed(rooms, rooms_k4):
    # agents built one after another from one SeedSequence give the same numbers (no hidden spawn counter)
    ss = np.random.SeedSequence([0, 1, 2])
    q = rooms.goal(rooms.meta["corners"]["TR"])
    curves = []
    for _ in range(2):
        a = OnlineMLMDP(rooms, 3, rooms_k4, seed=ss)
        a.set_task(q)
        curves.append(a.train(8, 100).steps)
    np.testing.assert_array_equal(*curves)


def test_narrative_weighting_anneals_to_base(rooms, rooms_k4):
    q = rooms.goal(rooms.meta["corners"]["TR"])
    agent = OnlineMLMDP(rooms, 3, rooms_k4, seed=1, decay=0.5)
    agent.set_task(q)
    np.testing.assert_allclose(agent.effective_z(), agent.z_hl)  # a = 1 at task start: library leads
    gaps = []
    for _ in range(4):
        agent.train(10, 50)
        a = learning_rate(agent.epoch, 1.0, 0.5)[:, None]
        gap = np.abs(agent.effective_z() - agent.z).max(axis=1)
        np.testing.assert_allclose(gap, a[:, 0] * np.abs(agent.z_hl - agent.z).max(axis=1))
        gaps.append(a.max())
    assert gaps[-1] < 0.06 and all(np.diff(gaps) < 0)
    literal = OnlineMLMDP(rooms, 3, rooms_k4, seed=1, decay=0.5, weighting="literal")
    literal.set_task(q)
    np.testing.assert_allclose(literal.effective_z(), literal.z)  # Eqn 4.8 literal: base leads at a = 1


def test_geometric_weighting_is_scale_free(rooms, rooms_k4):
    q = rooms.goal(rooms.meta["corners"]["TR"])
    agent = OnlineMLMDP(rooms, 2, rooms_k4, seed=4, weighting="geometric")
    agent.set_task(q)
    agent.train(6, 60)
    a = learning_rate(agent.epoch, 1.0, 0.05)[:, None]
    z_eff = agent.effective_z()
    np.testing.assert_allclose(z_eff, agent.z ** (1 - a) * np.maximum(agent.z_hl, 1e-300) ** a, rtol=1e-12)
    # scaling the library estimate scales z_eff by c^a per run: the controlled policy is unchanged
    agent.z_hl *= 7.0
    np.testing.assert_allclose(agent.effective_z(), z_eff * 7.0**a, rtol=1e-12)
    U1 = rooms.controlled(z_eff[0]).toarray()
    U2 = rooms.controlled(agent.effective_z()[0]).toarray()
    np.testing.assert_allclose(U1, U2, atol=1e-12)


def test_boundary_observation_updates_estimate(rooms, rooms_k4):
    q = rooms.goal(rooms.meta["corners"]["TL"])
    agent = OnlineMLMDP(rooms, 5, rooms_k4, seed=2, prior=1.0)
    agent.set_task(q)
    agent.train(5, 100)
    seen = agent.q_hat < 1.0
    assert seen.any()
    assert np.all(agent.q_hat[seen] == 0.0)  # only non-goals can be revealed below the prior
    before = agent.z_hl.copy()
    agent.set_task(q)
    assert np.all(agent.q_hat == 1.0) and not np.allclose(agent.z_hl, before)


def test_in_painting_points_towards_goal():
    # On a corridor with a goal at the right end, the higher layer's preferred subtask is the right one.
    lm = corridor(20)
    h = Hierarchy.build(lm, [4])
    agent = OnlineMLMDP(lm, 1, h, seed=0, read="argmax", consult="every", prior=0.0)
    q = lm.goal(19)
    agent.set_task(q)
    agent.q_hat[0] = q
    agent.consult(np.array([0]), np.array([10]))
    centres = [np.argmax(h.project(0, j)) for j in range(4)]
    best = int(np.argmax(agent.q_T[0]))
    assert centres[best] == max(centres[j] for j in range(4) if agent.q_T[0, j] > 0)
    assert centres[best] > 10
    assert np.linalg.norm(agent.q_T[0]) <= 1.0 + 1e-12


@pytest.mark.parametrize("fit", ["plain", "weighted", "nnls"])
@pytest.mark.parametrize("read", ["entered", "argmax", "soft"])
def test_options_run(rooms, rooms_k4, fit, read):
    agent = OnlineMLMDP(rooms, 2, rooms_k4, seed=0, fit=fit, read=read)
    agent.set_task(rooms.goal(0))
    c = agent.train(3, 30)
    assert c.steps.shape == (2, 3) and np.all(c.steps[~c.success] == 30)
    if fit == "nnls":
        assert np.all(agent.w >= 0)


def test_deep_agent_on_ring():
    lm = ring()
    h = Hierarchy.build(lm, [66, 22, 7])
    agent = OnlineMLMDP(lm, 2, h, seed=0)
    agent.set_task(lm.goal(lm.meta["tasks"]["Q1"]))
    c = agent.train(3, 50)
    assert c.steps.shape == (2, 3)
    assert agent.consults.min() > 0
    assert np.all(np.isfinite(agent.z_hl))


def test_bad_options(rooms, rooms_k4):
    with pytest.raises(ValueError, match="weighting must be one of"):
        OnlineMLMDP(rooms, 1, rooms_k4, weighting="gamma")
    with pytest.raises(ValueError, match="fit must be one of"):
        OnlineMLMDP(rooms, 1, rooms_k4, fit="ridge")
    with pytest.raises(ValueError, match="read must be one of"):
        OnlineMLMDP(rooms, 1, rooms_k4, read="max")
    with pytest.raises(ValueError, match="consult must be one of"):
        OnlineMLMDP(rooms, 1, rooms_k4, consult="never")
    with pytest.raises(ValueError, match="prior"):
        OnlineMLMDP(rooms, 1, rooms_k4, prior=2.0)
    with pytest.raises(ValueError, match="library_weight"):
        OnlineMLMDP(rooms, 1, rooms_k4, library_weight=-1)
    with pytest.raises(TypeError, match="Hierarchy or a Library"):
        OnlineMLMDP(rooms, 1, "k4")
    with pytest.raises(ValueError, match="build the hierarchy on lm"):
        OnlineMLMDP(corridor(5), 1, rooms_k4)
    with pytest.raises(ValueError, match="q_T must have shape"):
        library_estimate(rooms, rooms_k4.libraries[0], rooms.goal(0), q_T=np.zeros(3))


def test_expected_episode_steps_matches_simulation(rooms):
    from hlmdp.agents.online import expected_episode_steps

    q = rooms.goal(rooms.meta["corners"]["TL"])
    z = rooms.solve(q)
    exact = expected_episode_steps(rooms, z, q, 100)
    # reference path: Monte Carlo walkers under u = controlled(z*), non-goal exits count the cap
    U = rooms.controlled(z).toarray()
    cum = np.cumsum(U, axis=1)
    rng = np.random.default_rng(3)
    n = 4000
    s = rng.integers(104, size=n)
    steps = np.full(n, 100)
    alive = np.ones(n, dtype=bool)
    for t in range(1, 101):
        nxt = (rng.random(n)[:, None] > cum[s]).sum(axis=1)
        ended = alive & (nxt >= 104)
        goal = ended & (q[np.minimum(nxt, 207) - 104] > 0)
        steps[goal] = t
        alive &= ~ended
        s = np.where(alive, nxt, 0)
    assert steps.mean() == pytest.approx(exact["mean_steps"], rel=0.05)
    assert np.mean(steps < 100) == pytest.approx(exact["p_goal"], abs=0.01)

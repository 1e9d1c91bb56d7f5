"""Batched learners: determinism, convergence to the exact z, the importance-weighted fixed point, validation."""

import numpy as np
import pytest
import scipy.sparse.csgraph as csgraph

from hlmdp import LMDP
from hlmdp.agents import (
    Curves,
    QLearning,
    ZLearning,
    learning_rate,
    offline_mlmdp,
    run_sequence,
)
from hlmdp.agents.base import padded_rows
from hlmdp.agents.zlearning import update_target
from hlmdp.domains import corridor, four_rooms, four_rooms_layout
from hlmdp.mdp import grid_mdp
from hlmdp.solvers import hitting_times


@pytest.fixture(scope="module")
def rooms():
    lm = four_rooms()
    q_B = lm.goal([lm.meta["corners"]["TL"]])
    return lm, q_B, lm.solve(q_B)


def rel_error(agent, z_star):
    nI = agent.n_interior
    return float(np.mean(np.linalg.norm(agent.z[:, :nI] - z_star[:nI], axis=1)) / np.linalg.norm(z_star[:nI]))


# ------------------------------------------------------------------------------------ schedule
def test_learning_rate_schedule():
    assert learning_rate(0) == 1.0
    assert learning_rate(20) == pytest.approx(1.0 / 2.0)
    np.testing.assert_allclose(learning_rate(np.array([0, 10]), alpha0=0.5, decay=0.1), [0.5, 0.25])
    with pytest.raises(ValueError, match="epoch must be >= 0"):
        learning_rate(-1)


def test_padded_rows_match_csr():
    lm = four_rooms()
    nbr, prob = padded_rows(lm.P, np.arange(lm.n_interior))
    dense = lm.P.toarray()[: lm.n_interior]
    rebuilt = np.zeros_like(dense)
    np.add.at(rebuilt, (np.repeat(np.arange(lm.n_interior), nbr.shape[1]), nbr.ravel()), prob.ravel())
    np.testing.assert_allclose(rebuilt, dense, atol=1e-15)


# ------------------------------------------------------------------------------ z-learning
def test_same_seed_same_curves_different_seed_differs(rooms):
    lm, q_B, _ = rooms
    out = []
    for seed in (3, 3, 4):
        ag = ZLearning(lm, 16, seed=seed)
        ag.set_task(q_B)
        out.append((ag.train(5, 200), ag.z.copy()))
    np.testing.assert_array_equal(out[0][0].steps, out[1][0].steps)
    np.testing.assert_array_equal(out[0][0].success, out[1][0].success)
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert not np.array_equal(out[0][0].steps, out[2][0].steps)


@pytest.mark.parametrize("overlap", [False, True])
def test_curve_invariants(rooms, overlap):
    lm, q_B, _ = rooms
    ag = ZLearning(lm, 32, seed=0)
    ag.set_task(q_B)
    c = ag.train(10, 50, overlap=overlap)
    assert c.steps.shape == c.success.shape == (32, 10)
    # a failed episode (non-goal boundary or out of steps) counts max_steps; a success at least one step
    assert np.all(c.steps[~c.success] == 50) and np.all(c.steps >= 1)
    assert np.all(c.steps[~c.success] == 50)  # failures (non-goal boundary or time-out) count max_steps
    np.testing.assert_array_equal(ag.epoch, 10)
    # total transitions: successes take steps[...] each; failures at most max_steps
    assert c.steps[c.success].sum() <= ag.agent_steps <= c.steps.sum()
    # a non-goal boundary, once entered, is revealed as 0 in that run's estimate
    visited = ag.z[:, lm.n_interior :] != 1.0
    np.testing.assert_array_equal(
        ag.z[:, lm.n_interior :][visited], np.broadcast_to(q_B, visited.shape)[visited]
    )


@pytest.mark.parametrize(
    ("sampling", "epochs", "factor", "overlap"),
    [("passive", 400, 0.5, False), ("controlled", 150, 0.05, False), ("controlled", 150, 0.05, True)],
)
def test_converges_towards_exact_z(rooms, sampling, epochs, factor, overlap):
    lm, q_B, z_star = rooms
    ag = ZLearning(lm, 20, seed=1, sampling=sampling)
    ag.set_task(q_B)
    e0 = rel_error(ag, z_star)
    errors = []
    for _ in range(4):
        ag.train(epochs // 4, 1000, overlap=overlap)
        errors.append(rel_error(ag, z_star))
    assert errors[-1] < factor * e0, (e0, errors)
    assert errors[-1] < errors[0]


def test_controlled_learning_improves_steps(rooms):
    lm, q_B, _ = rooms
    ag = ZLearning(lm, 20, seed=2)
    ag.set_task(q_B)
    c = ag.train(150, 1000)
    assert c.steps[:, :10].mean() > 900  # mostly failures at the start (unknown boundaries look desirable)
    assert c.steps[:, -10:].mean() < 0.3 * c.steps[:, :10].mean()
    assert c.success[:, -10:].mean() > 0.9


def test_importance_weighted_fixed_point_is_true_z_by_enumeration():
    """E_u[target] = z* exactly with the weight; the literal Alg. 1 update is biased."""
    lm = corridor(6)
    q_B = lm.goal([0])
    z = lm.solve(q_B)
    nbr, prob = padded_rows(lm.P, np.arange(lm.n_interior))
    bias_unweighted = []
    for s in range(lm.n_interior):
        pr, zs = prob[s : s + 1], z[nbr[s : s + 1]]
        u = (pr * zs)[0] / np.sum(pr * zs)
        exp = {True: 0.0, False: 0.0}
        for k in range(nbr.shape[1]):
            kk = np.array([k])
            for weighted in (True, False):
                t = update_target(pr, zs, z[nbr[s, k : k + 1]], lm.q_I[s : s + 1], kk, weighted=weighted)
                exp[weighted] += u[k] * t[0]
        assert exp[True] == pytest.approx(z[s], rel=1e-12)
        bias_unweighted.append(exp[False] / z[s] - 1)
    assert max(np.abs(bias_unweighted)) > 1e-3


@pytest.mark.parametrize("overlap", [False, True])
def test_agent_started_at_true_z_stays_there_only_when_weighted(rooms, overlap):
    lm, q_B, z_star = rooms
    drift = {}
    for weighted in (True, False):
        ag = ZLearning(lm, 8, seed=0, weighted=weighted)
        ag.set_task(q_B, z0=z_star)
        ag.train(5, 100, overlap=overlap)
        drift[weighted] = np.max(np.abs(ag.z - z_star) / z_star.max())
    assert drift[True] < 1e-12
    assert drift[False] > 1e-3


def test_sampler_draws_controlled_distribution():
    lm = corridor(3)
    rng = np.random.default_rng(0)
    z0 = rng.uniform(0.2, 1.0, lm.n_states)
    seen = []

    class Recorder(ZLearning):
        def on_transition(self, runs_idx, s, s_next, alpha):
            seen.append((s.copy(), s_next.copy()))

    ag = Recorder(lm, 60_000, seed=5)
    ag.set_task(lm.goal([0]), z0=z0)
    ag.train(1, 1)
    s, s_next = seen[0]
    U = lm.controlled(z0).toarray()
    for state in range(lm.n_interior):
        here = s == state
        n = here.sum()
        freq = np.bincount(s_next[here], minlength=lm.n_states) / n
        sd = np.sqrt(U[state] * (1 - U[state]) / n)
        assert np.all(np.abs(freq - U[state]) <= 5 * sd + 1e-12), (state, freq, U[state])


def test_overlapped_epochs_match_lockstep_in_distribution(rooms):
    lm, q_B, z_star = rooms
    means = {}
    for overlap in (False, True):
        ag = ZLearning(lm, 400, seed=11)
        ag.set_task(q_B, z0=z_star)
        c = ag.train(3, 1000, overlap=overlap)
        np.testing.assert_array_equal(ag.epoch, 3)
        assert c.success.all()  # z* never enters a non-goal boundary
        means[overlap] = (c.steps.mean(), c.steps.std() / np.sqrt(c.steps.size))
    (m0, se0), (m1, se1) = means[False], means[True]
    assert abs(m0 - m1) < 5 * np.hypot(se0, se1)


def test_single_successor_rows():
    # a chain where each interior state has exactly one successor (K = 1): the draw must stay in range
    lm = LMDP(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), [0.9, 0.9, 1.0], 2)
    ag = ZLearning(lm, 5, seed=0)
    c = ag.train(3, 10)
    assert c.success.all() and np.all((c.steps == 1) | (c.steps == 2))


def test_sampling_hook_equivalent_to_fast_path(rooms):
    lm, q_B, _ = rooms

    class Hooked(ZLearning):
        def sampling_z(self, states, runs_idx):
            return self.z[runs_idx]

    curves = []
    for cls in (ZLearning, Hooked):
        ag = cls(lm, 12, seed=9)
        ag.set_task(q_B)
        curves.append(ag.train(6, 100))
    np.testing.assert_array_equal(curves[0].steps, curves[1].steps)


def test_set_task_resets_epoch_and_copies_z0(rooms):
    lm, q_B, z_star = rooms
    ag = ZLearning(lm, 4, seed=0)
    ag.set_task(q_B)
    ag.train(3, 20)
    z0 = z_star.copy()
    ag.set_task(q_B, z0=z0)
    np.testing.assert_array_equal(ag.epoch, 0)
    ag.train(1, 20)
    np.testing.assert_array_equal(z0, z_star)  # the caller's array is untouched


def test_zlearning_validation(rooms):
    lm, q_B, _ = rooms
    with pytest.raises(TypeError, match=r"hlmdp\.LMDP"):
        ZLearning(lm.P, 3)
    with pytest.raises(ValueError, match="runs must be a positive int"):
        ZLearning(lm, 0)
    with pytest.raises(ValueError, match="sampling must be one of"):
        ZLearning(lm, 2, sampling="greedy")
    with pytest.raises(TypeError, match="weighted must be a bool"):
        ZLearning(lm, 2, weighted="yes")
    with pytest.raises(ValueError, match="alpha0 must be in"):
        ZLearning(lm, 2, alpha0=0.0)
    with pytest.raises(ValueError, match="decay must be >= 0"):
        ZLearning(lm, 2, decay=-0.1)
    ag = ZLearning(lm, 2)
    with pytest.raises(ValueError, match="no task"):
        ag.train(1, 10)
    with pytest.raises(ValueError, match="q_B must have shape"):
        ag.set_task(q_B[:-1])
    with pytest.raises(ValueError, match="no goal"):
        ag.set_task(np.zeros_like(q_B))
    with pytest.raises(ValueError, match="z0 must have shape"):
        ag.set_task(q_B, z0=np.ones(5))
    with pytest.raises(ValueError, match="finite and non-negative"):
        ag.set_task(q_B, z0=-np.ones(lm.n_states))
    ag.set_task(q_B)
    with pytest.raises(ValueError, match="epochs must be a positive int"):
        ag.train(0, 10)
    with pytest.raises(ValueError, match="max_steps must be a positive int"):
        ag.train(1, 2.5)


def test_stored_task_is_default():
    lm0 = corridor(4)
    q = np.concatenate([lm0.q_I, lm0.goal([0])])
    lm = LMDP(lm0.P, q, lm0.n_interior)
    ag = ZLearning(lm, 3, seed=0)
    np.testing.assert_array_equal(ag.q_B, lm.q_B)
    assert ag.train(2, 10).steps.shape == (3, 2)


# ------------------------------------------------------------------------------ Q-learning
@pytest.fixture(scope="module")
def grid():
    lm = four_rooms()
    mdp = grid_mdp(four_rooms_layout())
    goal = lm.meta["corners"]["TL"]
    dist = csgraph.shortest_path(sum(mdp.T), indices=goal, unweighted=True)
    return mdp, goal, float(np.mean(np.delete(dist, goal)))


def test_qlearning_learns_corner_task(grid):
    mdp, goal, shortest = grid
    ag = QLearning(mdp, 20, seed=0)
    ag.set_task([goal])
    c = ag.train(300, 1000)
    assert c.steps[:, :5].mean() > 10 * shortest
    assert c.steps[:, -20:].mean() < 3.5 * shortest  # epsilon-greedy, epsilon = 0.1
    assert c.success[:, -20:].all()


def test_qlearning_deterministic_under_seed(grid):
    mdp, goal, _ = grid
    out = []
    for seed in (1, 1, 2):
        ag = QLearning(mdp, 8, seed=seed)
        ag.set_task([goal])
        out.append(ag.train(10, 300).steps)
    np.testing.assert_array_equal(out[0], out[1])
    assert not np.array_equal(out[0], out[2])


def test_qlearning_validation(grid):
    mdp, goal, _ = grid
    with pytest.raises(TypeError, match="ActionMDP"):
        QLearning(four_rooms(), 2)
    with pytest.raises(ValueError, match="runs must be a positive int"):
        QLearning(mdp, -1)
    with pytest.raises(ValueError, match="epsilon must be in"):
        QLearning(mdp, 2, epsilon=1.5)
    with pytest.raises(ValueError, match="gamma must be in"):
        QLearning(mdp, 2, gamma=0.0)
    ag = QLearning(mdp, 2)
    with pytest.raises(ValueError, match="no task"):
        ag.train(1, 10)
    with pytest.raises(ValueError, match="goals is empty"):
        ag.set_task([])
    with pytest.raises(ValueError, match="goal state 999 is out of range"):
        ag.set_task([999])
    with pytest.raises(ValueError, match="Q0 must have shape"):
        ag.set_task([goal], Q0=np.zeros(3))


# ----------------------------------------------------------------------------------- shared base
def test_learners_share_the_batched_base(rooms, grid):
    lm, q_B, _ = rooms
    grid, _, _ = grid
    for agent in (
        ZLearning(lm, 3, seed=0, alpha0=0.5, decay=0.1),
        QLearning(grid, 3, seed=0, alpha0=0.5, decay=0.1),
    ):
        assert (agent.runs, agent.alpha0, agent.decay) == (3, 0.5, 0.1)
        np.testing.assert_array_equal(agent.rates(), [0.5, 0.5, 0.5])
    q = ZLearning(lm, 2)
    with pytest.raises(ValueError, match=r"no task: call set_task\(goals\)"):
        QLearning(grid, 2).train(1, 10)
    with pytest.raises(ValueError, match=r"z0 must have shape \(208,\) or \(runs=2, 208\)"):
        q.set_task(q_B, np.ones(5))


def test_run_sequence_presents_tasks_in_order(rooms):
    lm, _, _ = rooms
    tasks = [lm.goal(3), lm.goal(90)]
    a, b = ZLearning(lm, 3, seed=4), ZLearning(lm, 3, seed=4)
    c = run_sequence(a, tasks, 5, 50)
    parts = []
    for q in tasks:
        b.set_task(q)
        parts.append(b.train(5, 50))
    np.testing.assert_array_equal(c.steps, Curves.concatenate(parts).steps)
    seen = []
    run_sequence(a, tasks, 1, 10, start=lambda j, q: seen.append(j) or np.full(lm.n_states, 0.5))
    assert seen == [0, 1]


# ---------------------------------------------------------------------------------- offline MLMDP
def test_offline_mlmdp_exact_is_optimal_from_epoch_zero():
    rooms = four_rooms()
    c = rooms.meta["corners"]
    tasks = [rooms.goal(c["TL"]), rooms.goal(c["BR"])]
    res = {
        init: offline_mlmdp(rooms, tasks, init=init, epochs=15, max_steps=100, runs=40, seed=0)
        for init in ("exact", "rollover", "reset")
    }
    opt = hitting_times(rooms.controlled(rooms.solve(tasks[1])), 104).mean()
    ex = res["exact"]
    assert ex.steps.shape == (40, 30) and ex.success.shape == (40, 30)
    np.testing.assert_allclose(ex.init_error, 0.0, atol=1e-12)
    assert np.all(ex.task_error < 1e-12)
    assert abs(ex.steps[:, 15:].mean() - opt) < 5  # optimal from the first epoch of the new task
    assert res["reset"].steps[:, 15:20].mean() > 90  # the blank slate is a random walk at first
    # rollover starts task 2 from task 1's estimate: its initial error differs from reset's
    assert res["rollover"].init_error[0, 1] != pytest.approx(res["reset"].init_error[0, 1])
    again = offline_mlmdp(rooms, tasks, init="rollover", epochs=15, max_steps=100, runs=40, seed=0)
    np.testing.assert_array_equal(again.steps, res["rollover"].steps)


def test_offline_mlmdp_validation():
    rooms = four_rooms()
    with pytest.raises(ValueError, match="init must be"):
        offline_mlmdp(rooms, [rooms.goal(0)], init="warm")
    with pytest.raises(ValueError, match="epochs"):
        offline_mlmdp(rooms, [rooms.goal(0)], epochs=0)
    with pytest.raises(ValueError, match="q_B must have shape"):
        offline_mlmdp(rooms, [np.ones(3)])

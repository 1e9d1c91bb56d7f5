import numpy as np
import pytest

from hlmdp.domains import corridor, four_rooms
from hlmdp.tasks import TaskBasis, and_chain, implied_boundary_reward, log_compose, task_basis


@pytest.fixture(scope="module")
def rooms():
    return four_rooms()


@pytest.fixture(scope="module")
def basis(rooms):
    return TaskBasis.from_lmdp(rooms)


def test_basis_shapes_and_columns_solve_their_tasks(rooms, basis):
    assert basis.Z.shape == (104, 104) and basis.Q_B.shape == (104, 104)
    j = rooms.meta["corners"]["BR"]
    z = rooms.solve(rooms.goal(j))
    np.testing.assert_allclose(basis.Z[:, j], z[:104], rtol=1e-12, atol=1e-15)
    assert rooms.residual(np.concatenate([basis.Z[:, j], basis.Q_B[:, j]]), basis.Q_B[:, j]) < 1e-12


def test_exact_composition_machine_precision(rooms, basis):
    rng = np.random.default_rng(1)
    for _ in range(5):
        w = rng.random(104) * (rng.random(104) < 0.3)
        w[rng.integers(104)] += 0.5  # at least one goal
        w /= w.max()  # a task: q_B = exp(r_B) <= 1
        q_B = basis.Q_B @ w
        for method in ("lstsq", "lambda", "nnls"):
            c = basis.compose(q_B, method=method)
            z_true = rooms.solve(q_B)
            assert np.max(np.abs(c.z - z_true)) < 1e-10, method
            assert c.error < 1e-10
            np.testing.assert_allclose(c.w, w, atol=1e-9)


def test_lstsq_recovers_planted_weights_on_a_subset_library(rooms, basis):
    lib = basis.subset([3, 17, 40, 77, 99])
    w = np.array([0.2, 0.0, 0.9, 0.7, 0.05])
    c = lib.compose(lib.Q_B @ w)
    np.testing.assert_allclose(c.w, w, atol=1e-12)
    assert c.error < 1e-12


def test_inexact_composition_error_and_lambda_fits_interior_better(rooms, basis):
    lib = basis.subset(np.arange(0, 104, 2))  # even states only
    q_B = rooms.goal([1])  # odd state: not in the span
    ls = lib.compose(q_B, method="lstsq")
    lam = lib.compose(q_B, method="lambda")
    z_true = rooms.solve(q_B)[:104]
    assert ls.error == pytest.approx(1.0)  # Q_B columns are orthogonal to e_1
    assert np.linalg.norm(lam.z[:104] - z_true) < np.linalg.norm(ls.z[:104] - z_true)
    # Lambda Q_B of exact columns is Z itself
    np.testing.assert_allclose(lib.lambda_Q, lib.Z, atol=1e-14)


def test_tasks_argument_forms(rooms):
    c = rooms.meta["corners"]
    b1 = TaskBasis.from_lmdp(rooms, [c["TL"], c["BR"]])
    b2 = TaskBasis.from_lmdp(rooms, np.column_stack([rooms.goal(c["TL"]), rooms.goal(c["BR"])]))
    np.testing.assert_array_equal(b1.Z, b2.Z)
    with pytest.raises(ValueError, match="out of range"):
        TaskBasis.from_lmdp(rooms, [104])
    with pytest.raises(ValueError, match="q_B must have shape"):
        TaskBasis.from_lmdp(rooms, np.ones((5, 2)))
    with pytest.raises(ValueError, match="negative"):
        TaskBasis.from_lmdp(rooms, -np.ones((104, 1)))


def test_bad_inputs_raise(rooms, basis):
    with pytest.raises(ValueError, match="method must be"):
        basis.compose(rooms.goal(0), method="svd")
    with pytest.raises(ValueError, match="compose takes one task"):
        basis.compose(np.ones((104, 2)))
    with pytest.raises(ValueError, match="negative"):
        basis.compose(-rooms.goal(0))
    with pytest.raises(ValueError, match="tasks"):
        TaskBasis(rooms, np.ones((104, 3)), np.ones((104, 2)))
    with pytest.raises(ValueError, match="Z must have shape"):
        TaskBasis(rooms, np.ones((10, 3)), np.ones((104, 3)))
    with pytest.raises(ValueError, match="weights must have shape"):
        basis.reweighted(np.ones(3))
    with pytest.raises(ValueError, match="z_I must have shape"):
        implied_boundary_reward(rooms, np.ones(5))


def test_caller_arrays_not_modified(rooms, basis):
    q = rooms.goal([3, 4])
    q0 = q.copy()
    basis.compose(q, method="lambda")
    np.testing.assert_array_equal(q, q0)
    Z = np.ones((104, 2))
    TaskBasis(rooms, Z, np.ones((104, 2)))
    assert Z.flags.writeable


def test_implied_boundary_reward_of_true_columns_is_goal(rooms, basis):
    zb = implied_boundary_reward(rooms, basis.Z[:, [5, 60]])
    np.testing.assert_allclose(zb, basis.Q_B[:, [5, 60]], atol=1e-12)
    for method in ("lstsq", "nnls"):
        np.testing.assert_allclose(
            implied_boundary_reward(rooms, basis.Z[:, 5], method=method), rooms.goal(5), atol=1e-10
        )


def test_implied_boundary_reward_exact_needs_diagonal_N():
    from hlmdp.lmdp import LMDP

    # two interior states both exiting to one boundary state: N is 2 x 1
    P = np.array([[0.5, 0.25, 0.25], [0.25, 0.5, 0.25], [0, 0, 1.0]])
    lm = LMDP(P, [0.9, 0.9, 1.0], 2)
    z = lm.solve(np.ones(1))[:2]
    with pytest.raises(ValueError, match="square diagonal"):
        implied_boundary_reward(lm, z, method="exact")
    np.testing.assert_allclose(implied_boundary_reward(lm, z), [1.0], atol=1e-12)


def test_reweighted_is_distribution_scaling(basis):
    w = np.linspace(1, 2, 104)
    rb = basis.reweighted(w)
    np.testing.assert_allclose(rb.Z, basis.Z * w)
    q = basis.Q_B[:, 7] * 0.5
    np.testing.assert_allclose(rb.compose(q).z, basis.compose(q).z, atol=1e-12)


def test_and_chain_visits_every_goal_nearest_first():
    lm = corridor(15)
    basis = TaskBasis.from_lmdp(lm)
    res = and_chain(basis, [1, 13], start=4, runs=200, max_steps=3000, seed=0)
    assert res.completed.mean() > 0.9
    done = res.completed
    # from state 4 the goal at 1 is nearer than the goal at 13: it is reached first far more often
    first = res.order[done, 0]
    assert np.mean(first == 1) > 0.8
    assert np.all(np.sort(res.order[done], axis=1) == [1, 13])
    assert np.all(res.times[done, 1] > res.times[done, 0])
    # continuation: after the first goal the path resumes at the goal's own interior state
    r = np.flatnonzero(done)[0]
    t1 = res.times[r, 0]
    assert res.paths[r, t1] == res.order[r, 0]


def test_and_chain_same_seed_same_result_and_validation():
    lm = corridor(9)
    basis = TaskBasis.from_lmdp(lm)
    a = and_chain(basis, [0, 8], start=4, runs=20, seed=3)
    b = and_chain(basis, [0, 8], start=4, runs=20, seed=3)
    np.testing.assert_array_equal(a.paths, b.paths)
    with pytest.raises(ValueError, match="distinct library columns"):
        and_chain(basis, [0, 0], start=4)
    with pytest.raises(ValueError, match="start states"):
        and_chain(basis, [0], start=9)


def test_task_basis_is_the_singleton_basis(rooms):
    Z = task_basis(rooms)
    np.testing.assert_array_equal(TaskBasis.from_lmdp(rooms).Z, Z)
    q = rooms.goal([3, 50])
    np.testing.assert_allclose(Z @ q, rooms.solve(q)[: rooms.n_interior], rtol=1e-10, atol=1e-14)


def test_offline_mlmdp_lives_with_the_agents_only():
    # tasks is linear algebra below the agents: no lazy re-export of the agent that learns on it
    import hlmdp.agents
    import hlmdp.tasks

    assert hlmdp.agents.offline_mlmdp.__module__ == "hlmdp.agents.offline"
    for name in ("offline_mlmdp", "MLMDPResult", "INITS"):
        assert not hasattr(hlmdp.tasks, name)


def test_log_space_composition_gives_the_policy_where_z_underflows():
    lm = corridor(3000)
    ends = [0, lm.n_interior - 1]
    basis = TaskBasis.from_lmdp(lm, ends, log=True)
    assert np.sum(basis.Z == 0) > 1000  # the linear columns underflow ...
    q_B = lm.goal(ends)  # OR of both ends (Sec. 3.2): q_B = Q_B w with w = (1, 1)
    comp = basis.compose(q_B, method="nnls", log=True)
    np.testing.assert_allclose(comp.w, [1.0, 1.0], atol=1e-12)
    ref = lm.log_solve(q_B)
    interior = slice(0, lm.n_interior)
    assert comp.z is None  # composed in log space: only log z is given
    np.testing.assert_allclose(
        comp.log_z[interior], ref[interior], rtol=1e-10, atol=1e-8
    )  # ... log z does not
    D = abs(lm.controlled(comp.log_z, log=True) - lm.controlled(ref, log=True))
    assert D.max() < 1e-8
    sub = basis.subset([1]).reweighted([2.0])
    np.testing.assert_allclose(sub.log_Z[:, 0], basis.log_Z[:, 1] + np.log(2.0))
    with pytest.raises(ValueError, match="w must be finite and non-negative"):
        log_compose(basis.log_Z, np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="needs explicit tasks"):
        TaskBasis.from_lmdp(lm, log=True)

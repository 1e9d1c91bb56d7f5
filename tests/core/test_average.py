"""The average-cost LMDP solvers against a dense eigensolve, and the properties the solution must have."""

import numpy as np
import pytest
import scipy.sparse as sp

from hlmdp.solvers import (
    AVERAGE_METHODS,
    ConvergenceWarning,
    average_cost,
    average_cost_residual,
    finite_horizon,
    log_matvec,
)


def random_chain(n: int, k: int, seed: int, *, leak: float = 0.0) -> sp.csr_matrix:
    """A random sparse chain with ``k`` successors per state (rows sum to ``1 - leak * U(0, 1)``)."""
    rng = np.random.default_rng(seed)
    P = np.zeros((n, n))
    for i in range(n):
        P[i, rng.choice(n, size=k, replace=False)] = rng.random(k)
    P /= P.sum(axis=1, keepdims=True)
    P *= 1 - leak * rng.random((n, 1))
    return sp.csr_matrix(P)


def dense_reference(P: sp.csr_matrix, cost: np.ndarray, lam: float) -> tuple[np.ndarray, float]:
    """``log z`` (max 0) and ``log eta`` of the Perron pair of ``diag(q) P`` by a dense eigensolve."""
    w, V = np.linalg.eig(np.diag(np.exp(-cost / lam)) @ P.toarray())
    k = int(np.argmax(w.real))
    z = np.abs(V[:, k].real)
    return np.log(z / z.max()), float(np.log(w[k].real))


@pytest.mark.parametrize("method", AVERAGE_METHODS)
@pytest.mark.parametrize("leak", [0.0, 0.3])
@pytest.mark.parametrize("lam", [0.2, 1.0, 5.0])
def test_matches_dense_eigensolve_with_tiny_residual(method, leak, lam):
    for seed in range(3):
        P = random_chain(40, 5, seed, leak=leak)
        cost = np.random.default_rng(seed + 10).random(40)
        sol = average_cost(P, cost, lam=lam, method=method, tol=1e-12)
        log_z, log_eta = dense_reference(P, cost, lam)
        assert average_cost_residual(P, cost, sol) < 1e-9
        np.testing.assert_allclose(sol.log_z, log_z, atol=1e-7)
        assert sol.log_eta == pytest.approx(log_eta, abs=1e-10)
        assert sol.log_z.max() == 0.0
        assert sol.average_cost == pytest.approx(-lam * log_eta)


def test_average_cost_is_the_stationary_cost_plus_kl_of_the_controlled_chain():
    P, lam = random_chain(30, 4, 7), 0.5
    cost = np.random.default_rng(3).random(30)
    sol = average_cost(P, cost, lam=lam, tol=1e-13)
    Pd = P.toarray()
    U = Pd * np.exp(sol.log_z)[None]
    U /= U.sum(axis=1, keepdims=True)  # u*(s'|s) ∝ p(s'|s) z(s')
    w, V = np.linalg.eig(U.T)
    pi = np.abs(V[:, np.argmin(np.abs(w - 1))].real)
    pi /= pi.sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        kl = np.where(U > 0, U * np.log(U / Pd), 0.0).sum(axis=1)
    assert pi @ (cost + lam * kl) == pytest.approx(sol.average_cost, abs=1e-9)
    # and any other policy costs more: the passive chain itself
    w, V = np.linalg.eig(Pd.T)
    pi0 = np.abs(V[:, np.argmin(np.abs(w - 1))].real)
    assert pi0 / pi0.sum() @ cost > sol.average_cost


def test_periodic_ring_converges_with_the_shift():
    n = 6
    P = sp.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), shape=(n, n))  # period 6
    cost = np.arange(n) / n
    for method in ("power", "log_power"):
        sol = average_cost(P, cost, method=method)
        assert average_cost_residual(P, cost, sol) < 1e-8
        assert sol.average_cost == pytest.approx(cost.mean())  # a deterministic cycle: no KL to pay
    with pytest.warns(ConvergenceWarning):  # unshifted, the iterates cycle forever
        average_cost(P, cost, shift=0.0, max_iter=500)


def test_log_space_where_z_underflows():
    # a lazy chain to a free absorbing state: log z falls by about 1/lam per state, far below float64
    n, lam = 300, 0.25
    P = sp.diags([np.full(n - 1, 0.5)], [1], shape=(n, n)).tolil()
    P.setdiag(0.5)
    P[n - 1, n - 1] = 1.0
    cost = np.ones(n)
    cost[-1] = 0.0
    sol = average_cost(P.tocsr(), cost, lam=lam)
    assert sol.z is None and sol.log_z.min() < -900  # z would be 0 in float64
    assert average_cost_residual(P, cost, sol) < 1e-8
    ref = average_cost(P.tocsr(), cost, lam=lam, method="log_power")
    np.testing.assert_allclose(sol.log_z, ref.log_z, atol=1e-7)
    assert np.all(np.diff(sol.log_z) > 0)  # nearer the free state is better
    assert sol.average_cost == pytest.approx(0.0, abs=1e-12)  # it stays there for free


def test_exits_are_zero_desirability():
    # state 2 leaves the graph (its row is empty): z = 0 there, and u* never goes there
    P = sp.csr_matrix(np.array([[0.5, 0.25, 0.25], [0.5, 0.5, 0.0], [0.0, 0.0, 0.0]]))
    cost = np.zeros(3)
    for method in AVERAGE_METHODS:
        sol = average_cost(P, cost, method=method)
        assert sol.log_z[2] == -np.inf and np.isfinite(sol.log_z[:2]).all()
        assert average_cost_residual(P, cost, sol) < 1e-9


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lam": 0.0}, "lam"),
        ({"lam": float("nan")}, "lam"),
        ({"method": "lu"}, "method"),
        ({"shift": -1.0}, "shift"),
        ({"tol": 0.0}, "tol"),
        ({"max_iter": 0}, "max_iter"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, match):
    P = random_chain(5, 2, 0)
    with pytest.raises(ValueError, match=match):
        average_cost(P, np.zeros(5), **kwargs)


def test_bad_inputs():
    P = random_chain(5, 2, 0)
    with pytest.raises(ValueError, match="cost must have shape"):
        average_cost(P, np.zeros(4))
    with pytest.raises(ValueError, match="sum to at most 1"):
        average_cost(2 * P, np.zeros(5))
    with pytest.raises(ValueError, match="square"):
        average_cost(sp.csr_matrix(np.ones((2, 3)) / 3), np.zeros(2))
    with pytest.raises(ValueError, match="every state exits"):
        average_cost(sp.csr_matrix((3, 3)), np.zeros(3))
    with pytest.raises(TypeError, match="lam"):
        average_cost(P, np.zeros(5), lam="1")


def test_inputs_are_not_written():
    P = random_chain(20, 3, 1)
    cost = np.random.default_rng(0).random(20)
    P0, c0 = P.copy(), cost.copy()
    average_cost(P, cost)
    assert (P != P0).nnz == 0 and np.array_equal(cost, c0)


def test_log_matvec_is_exact_at_any_scale():
    P = random_chain(10, 3, 2)
    x = np.random.default_rng(1).normal(size=10)
    np.testing.assert_allclose(log_matvec(P, x), np.log(P @ np.exp(x)), atol=1e-12)
    np.testing.assert_allclose(log_matvec(P, x - 5000.0), np.log(P @ np.exp(x)) - 5000.0, atol=1e-9)


def test_desirability_of_an_average_cost_task_on_a_shadow_boundary_lmdp():
    from hlmdp.desirability import Desirability
    from hlmdp.domains import four_rooms

    lm = four_rooms()
    n = lm.n_interior
    cost = np.ones(n)
    cost[[3, 4]] = 0.0  # two free states: the task is to get there and stay
    d = Desirability.from_average_cost(lm, cost, lam=0.5)
    P = lm.P_II.toarray()
    P /= P.sum(axis=1, keepdims=True)  # the sampled dynamics without the shadow exits
    ref = average_cost(sp.csr_matrix(P), cost, lam=0.5)
    np.testing.assert_allclose(d.interior_log_z, ref.log_z, atol=1e-9)
    assert d.average_cost == pytest.approx(ref.average_cost)
    assert np.all(d.log_z[n:] == -np.inf)
    U = d.controlled
    assert U[:n, n:].sum() == 0  # never exits
    np.testing.assert_allclose(np.asarray(U[:n].sum(axis=1)).ravel(), 1.0)
    # from the free states the controlled chain stays among them most of the time
    assert U[3, [3, 4]].sum() + U[4, [3, 4]].sum() > 1.0
    assert Desirability.solve(lm, lm.goal([3])).average_cost is None
    short = Desirability.from_average_cost(lm, cost, lam=0.5, horizon=3)
    fh = finite_horizon(sp.csr_matrix(P), cost, lam=0.5, steps=3)
    np.testing.assert_allclose(short.interior_log_z, fh.log_z, atol=1e-12)
    with pytest.raises(ValueError, match="passive"):
        Desirability.from_average_cost(lm, cost, passive=sp.identity(3))


@pytest.mark.parametrize("steps", [1, 4, 25])
def test_finite_horizon_is_the_matrix_power_of_ones(steps):
    P = random_chain(30, 4, 5, leak=0.2)
    cost, lam = np.random.default_rng(4).random(30), 0.3
    sol = finite_horizon(P, cost, lam=lam, steps=steps)
    G = np.diag(np.exp(-cost / lam)) @ P.toarray()
    z = np.linalg.matrix_power(G, steps) @ np.ones(30)
    np.testing.assert_allclose(sol.log_z, np.log(z / z.max()), atol=1e-10)
    prev = np.linalg.matrix_power(G, steps - 1) @ np.ones(30)
    assert sol.log_eta == pytest.approx(np.log(z.max() / prev.max()))  # the growth of the last step
    assert sol.iterations == steps and sol.method == "finite_horizon"


def test_finite_horizon_tends_to_the_average_cost_solution():
    P, cost, lam = random_chain(40, 5, 8), np.random.default_rng(9).random(40), 0.5
    ref = average_cost(P, cost, lam=lam, tol=1e-13)
    far = finite_horizon(P, cost, lam=lam, steps=400)
    np.testing.assert_allclose(far.log_z, ref.log_z, atol=1e-8)
    assert far.average_cost == pytest.approx(ref.average_cost, abs=1e-9)
    near = finite_horizon(P, cost, lam=lam, steps=2)
    assert np.abs(near.log_z - ref.log_z).max() > 1e-3  # a short horizon is another problem


def test_finite_horizon_in_log_space_where_z_underflows():
    n, lam = 300, 0.25  # the lazy chain of test_log_space_where_z_underflows
    P = sp.diags([np.full(n - 1, 0.5)], [1], shape=(n, n)).tolil()
    P.setdiag(0.5)
    P[n - 1, n - 1] = 1.0
    cost = np.ones(n)
    cost[-1] = 0.0
    sol = finite_horizon(P.tocsr(), cost, lam=lam, steps=250)  # switches to log space near step 178
    assert sol.z is None and np.isfinite(sol.log_z).all() and sol.log_z.min() < -900
    x = np.zeros(n)  # the same recursion wholly in log space
    for _ in range(250):
        x = -cost / lam + log_matvec(P.tocsr(), x)
        x -= x.max()
    np.testing.assert_allclose(sol.log_z, x, atol=1e-8)


def test_finite_horizon_bad_steps():
    P = random_chain(5, 2, 0)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="steps must be a positive int"):
            finite_horizon(P, np.zeros(5), steps=bad)

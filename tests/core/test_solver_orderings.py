"""The sparse LU's ordering and pivoting (``sparse_lu``) and the power loop's convergence test interval."""

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hlmdp import LMDP, solvers
from hlmdp.domains import corridor, four_rooms, grid, ring
from hlmdp.solvers import iterative, linear, log_space

DOMAINS = {
    "four_rooms": four_rooms,
    "ring": ring,
    "grid": lambda: grid(["." * 40] * 40),
    "drift": lambda: corridor(60, drift=(6 / 9, 2 / 9, 1 / 9)),
}


def _backward(A: sp.spmatrix, x: np.ndarray, b: np.ndarray) -> float:
    norm_A = np.max(np.asarray(abs(A).sum(axis=1)))
    return float(np.max(np.abs(A @ x - b)) / (norm_A * np.max(np.abs(x)) + np.max(np.abs(b))))


def _tiny_diagonal(n: int = 50, d: float = 1e-14) -> sp.csc_matrix:
    """Tridiagonal with ones off the diagonal and ``d`` on it: every symmetric ordering puts a tiny pivot
    first, so elimination without row interchanges multiplies the entries by ``1 / d``."""
    return sp.diags([np.ones(n - 1), np.full(n, d), np.ones(n - 1)], [-1, 0, 1], format="csc")


LARGE = {  # at least DIAGONAL_PIVOT_MIN_N interior states
    "grid": lambda: grid(["." * 100] * 100),
    "ring": lambda: ring(10_000),
    "drift": lambda: corridor(10_000, drift=(6 / 9, 2 / 9, 1 / 9)),
}


def _large_grid_system() -> sp.csc_matrix:
    return (sp.identity(10_000, format="csc") - LARGE["grid"]().M).tocsc()


@pytest.mark.parametrize("name", sorted(LARGE))
def test_lmdp_factorisation_uses_diagonal_pivots_and_matches_partial_pivoting(name):
    lm = LARGE[name]()
    assert lm.n_interior >= linear.DIAGONAL_PIVOT_MIN_N
    lu = lm.factorisation
    A = (sp.identity(lm.n_interior, format="csc") - lm.M).tocsc()
    sym = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    np.testing.assert_array_equal(lu.perm_c, sym.perm_c)  # the minimum-degree ordering of A + A^T ...
    np.testing.assert_array_equal(lu.perm_r, lu.perm_c)  # ... with diagonal pivots, no row interchanges
    rng = np.random.default_rng(0)
    B = np.column_stack([lm.N @ np.ones(lm.n_boundary), rng.random(lm.n_interior)])
    X, X_old = lu.solve(B), spla.splu(A).solve(B)
    for k in range(B.shape[1]):
        assert _backward(A, X[:, k], B[:, k]) < 1e-15
        assert _backward(A, X[:, k], B[:, k]) <= 4 * max(_backward(A, X_old[:, k], B[:, k]), 1e-17)
    np.testing.assert_allclose(X, X_old, rtol=1e-12)


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_small_lmdps_keep_superlus_defaults_and_their_floats(name):
    lm = DOMAINS[name]()
    assert lm.n_interior < linear.DIAGONAL_PIVOT_MIN_N
    A = (sp.identity(lm.n_interior, format="csc") - lm.M).tocsc()
    b = lm.N @ np.ones(lm.n_boundary)
    np.testing.assert_array_equal(lm.factorisation.solve(b), spla.splu(A).solve(b))
    np.testing.assert_array_equal(lm.factorisation.perm_c, spla.splu(A).perm_c)


def test_sparse_lu_falls_back_to_partial_pivoting_on_tiny_pivots():
    A = _tiny_diagonal(linear.DIAGONAL_PIVOT_MIN_N)
    b = A @ np.linspace(1.0, 2.0, A.shape[0])
    sym = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    assert _backward(A, sym.solve(b), b) > 1e-6  # the matrix really needs interchanges
    lu = solvers.sparse_lu(A)
    assert not np.array_equal(lu.perm_r, lu.perm_c)
    assert _backward(A, lu.solve(b), b) < 1e-15
    np.testing.assert_allclose(lu.solve(b), spla.splu(A).solve(b), rtol=1e-12)


def test_sparse_lu_skips_the_probe_only_for_diagonally_dominant_matrices(monkeypatch):
    calls = []
    real = linear._backward_error
    monkeypatch.setattr(linear, "_backward_error", lambda A, lu: calls.append(1) or real(A, lu))
    solvers.sparse_lu(_large_grid_system())
    assert not calls
    solvers.sparse_lu(_tiny_diagonal(linear.DIAGONAL_PIVOT_MIN_N))
    assert calls


def test_factorisation_still_refuses_a_singular_system():
    P = sp.csr_matrix(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    lm = LMDP(P, np.array([1.0, 1.0, 1.0]), 2)
    with pytest.raises(ValueError, match="I - M is singular"):
        _ = lm.factorisation


def _stop_step_testing_every_step(lm: LMDP, q_B: np.ndarray, tol: float) -> tuple[int, np.ndarray]:
    """The power loop as it was, testing the relative change after every step: (steps, z_I)."""
    M, b = lm.M, lm.N @ q_B
    z = np.ones(lm.n_interior)
    for k in range(1, 100_001):
        z_new = M @ z + b
        normal = np.abs(z_new) >= np.finfo(float).tiny
        change = np.max(np.abs(z_new - z)[normal] / np.abs(z_new[normal]))
        z = z_new
        if change <= tol:
            return k, z
    raise AssertionError("did not converge")


@pytest.mark.parametrize("name", sorted(DOMAINS))
@pytest.mark.parametrize("tol", [1e-6, 1e-12])
@pytest.mark.parametrize("every", [3, iterative.POWER_CHECK_EVERY])
def test_power_stops_at_most_one_check_interval_after_a_test_every_step(name, tol, every):
    lm = DOMAINS[name]()
    q_B = lm.goal([0, lm.n_interior // 2])
    k_old, z_old = _stop_step_testing_every_step(lm, q_B, tol)
    z, hist = solvers.power_iteration(lm, q_B, tol=tol, return_history=True, check_every=every)
    k = len(hist) - 1
    assert k_old <= k < k_old + every
    assert k % every == 0
    np.testing.assert_allclose(z[: lm.n_interior], z_old, rtol=10 * tol)
    _, hist_1 = solvers.power_iteration(lm, q_B, tol=tol, return_history=True, check_every=1)
    assert len(hist_1) - 1 == k_old
    np.testing.assert_array_equal(hist_1[-1], z_old)  # the same floats step by step


def test_power_tests_at_max_iter_and_validates_check_every():
    lm = four_rooms()
    q_B = lm.goal([0])
    k_old, _ = _stop_step_testing_every_step(lm, q_B, 1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, hist = solvers.power_iteration(
            lm, q_B, tol=1e-8, max_iter=k_old, check_every=k_old + 5, return_history=True
        )
    assert len(hist) - 1 == k_old
    with pytest.warns(solvers.ConvergenceWarning, match="did not reach"):
        solvers.power_iteration(lm, q_B, tol=1e-8, max_iter=k_old - 1, check_every=1)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="check_every must be a positive int"):
            solvers.power_iteration(lm, q_B, check_every=bad)


def test_affine_step_gives_the_same_floats_as_the_full_sum():
    lm = four_rooms()
    rng = np.random.default_rng(1)
    for q_B in (lm.goal([3, 50]), np.column_stack([lm.goal([0]), lm.goal([7, 90])])):
        b = lm.N @ q_B
        z = rng.random(b.shape)
        np.testing.assert_array_equal(iterative._affine_step(lm.M, b)(z), lm.M @ z + b)


def _record_rescaled_solves(monkeypatch) -> list:
    calls = []
    real = log_space._rescaled_solve

    def spy(A, log_a, log_g, x):
        calls.append((A.shape[0], float(np.max(x) - np.min(x))))
        return real(A, log_a, log_g, x)

    monkeypatch.setattr(log_space, "_rescaled_solve", spy)
    return calls


def test_log_solve_uses_one_rescaled_solve_only_within_one_band(monkeypatch):
    lm = grid(["." * 40] * 40, cost=15.0)  # the potential spans ~1300 nats, between one and two bands
    q_B = lm.goal([0])
    ref = lm.log_solve(q_B, method="newton", tol=1e-12)
    calls = _record_rescaled_solves(monkeypatch)
    x = lm.log_solve(q_B)
    assert (
        log_space.BAND < float(np.max(x[: lm.n_interior]) - np.min(x[: lm.n_interior])) < 2 * log_space.BAND
    )
    assert len(calls) >= 2 and all(span <= log_space.BAND for _, span in calls[:-1])
    np.testing.assert_allclose(x[: lm.n_interior], ref[: lm.n_interior], rtol=1e-12, atol=1e-8)
    assert lm.residual(x, q_B, log=True) < 1e-9

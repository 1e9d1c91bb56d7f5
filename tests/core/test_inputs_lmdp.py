"""Bad tasks and goals given to an LMDP: a clear error naming the argument, never a silent wrong z."""

import numpy as np
import pytest

from hlmdp.domains import four_rooms


@pytest.fixture(scope="module")
def rooms():
    return four_rooms()


@pytest.mark.parametrize("scale", [5.0, 1.0 + 1e-9])
def test_solve_rejects_q_B_above_one(rooms, scale):
    with pytest.raises(ValueError, match=r"q_B\[0\] = .* exceeds 1; q_B = exp\(r_B\) lies in \[0, 1\]"):
        rooms.solve(scale * rooms.goal(0))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_check_task_rejects_non_finite(rooms, bad):
    q = rooms.goal(0)
    q[3] = bad
    with pytest.raises(ValueError, match="non-finite"):
        rooms.check_task(q)


def test_check_task_rejects_negative_and_keeps_valid(rooms):
    q = rooms.goal([0, 7])
    with pytest.raises(ValueError, match=r"q_B\[1\] = -0.5 is negative"):
        rooms.check_task(np.where(np.arange(rooms.n_boundary) == 1, -0.5, q))
    ok = rooms.check_task(0.5 * q)
    np.testing.assert_array_equal(ok, 0.5 * q)
    z = rooms.solve(q)
    assert np.all(z[: rooms.n_interior] <= 1.0)  # z_I <= max q_B: an upper bound a q_B > 1 breaks


def test_goal_rejects_duplicates(rooms):
    with pytest.raises(ValueError, match="interior state 0 is given more than once"):
        rooms.goal([0, 0])


def test_goal_rejects_two_dimensional(rooms):
    with pytest.raises(ValueError, match=r"flat list of ints, got an array of shape \(1, 2\)"):
        rooms.goal([[1, 2]])


def test_goal_valid_forms(rooms):
    np.testing.assert_array_equal(rooms.goal(3), rooms.goal([3]))
    q = rooms.goal(np.array([5, 2]))
    assert np.flatnonzero(q).tolist() == [2, 5]


# ------------------------------------------------------------------ no NaN or inf where a number is meant
@pytest.mark.parametrize("bad", [np.nan, np.inf, -1.0])
@pytest.mark.parametrize("method", ["power", "inverse_power"])
def test_iterations_refuse_a_non_finite_or_negative_start(rooms, method, bad):
    z0 = np.ones(rooms.n_interior)
    z0[5] = bad
    with pytest.raises(ValueError, match="z0 must be finite and non-negative"):
        rooms.solve(rooms.goal(0), method=method, z0=z0)


def test_controlled_refuses_log_z_of_plus_infinity(rooms):
    log_z = rooms.log_solve(rooms.goal(0))
    assert np.isneginf(log_z).any()  # -inf (z = 0) stays allowed
    rooms.controlled(log_z, log=True)
    log_z[3] = np.inf
    with pytest.raises(ValueError, match=r"log z has NaN or \+inf entries"):
        rooms.controlled(log_z, log=True)


def test_hitting_times_and_stationary_iterations_refuse_nan(rooms):
    from hlmdp.solvers import hitting_times, stationary_inverse_power, stationary_power

    U = rooms.controlled(rooms.solve(rooms.goal(0))).tocsr()
    U.data[0] = np.nan
    with pytest.raises(ValueError, match="U must be finite and non-negative"):
        hitting_times(U, rooms.n_interior)
    P = np.full((3, 3), 1 / 3)
    P[0, 0] = np.nan
    with pytest.raises(ValueError, match="P must be finite and row-stochastic"):
        stationary_power(P, np.ones(3), 2)
    with pytest.raises(ValueError, match=r"delta must be in \(0, 1\)"):
        stationary_inverse_power(np.full((3, 3), 1 / 3), np.ones(3), 2, delta=float("nan"))
    with pytest.raises(ValueError, match=r"n_iter must be an integer >= 0, got 2\.5"):
        stationary_power(np.full((3, 3), 1 / 3), np.ones(3), 2.5)

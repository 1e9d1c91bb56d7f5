"""Bad inputs to the task basis and the augmented LMDP: a clear error, never a silent wrong result."""

import numpy as np
import pytest

from hlmdp.domains import four_rooms
from hlmdp.hierarchy import augment
from hlmdp.tasks import TaskBasis


@pytest.fixture(scope="module")
def rooms():
    return four_rooms()


@pytest.fixture(scope="module")
def basis(rooms):
    return TaskBasis.from_lmdp(rooms)


@pytest.mark.parametrize("method", ["lstsq", "lambda", "nnls"])
def test_compose_all_zero_task_raises_as_solve(rooms, basis, method):
    zeros = np.zeros(rooms.n_boundary)
    with pytest.raises(ValueError, match="q_B is all zero") as from_solve:
        rooms.solve(zeros)
    with pytest.raises(ValueError, match="q_B is all zero") as from_compose:
        basis.compose(zeros, method=method)
    assert str(from_compose.value) == str(from_solve.value)


def test_compose_rejects_q_B_above_one(rooms, basis):
    with pytest.raises(ValueError, match="exceeds 1"):
        basis.compose(5 * rooms.goal(0))


def test_task_basis_rejects_negative_Z(rooms):
    Z = np.full((rooms.n_interior, 2), 0.1)
    Z[7, 1] = -1e-3
    with pytest.raises(ValueError, match=r"Z\[7, 1\] = -0.001 is negative"):
        TaskBasis(rooms, Z, np.ones((rooms.n_boundary, 2)))


@pytest.fixture(scope="module")
def D(rooms):
    return np.random.default_rng(0).random((rooms.n_interior, 3))


@pytest.mark.parametrize("alpha", [1e-320, 1e-310])
def test_augment_subnormal_alpha(rooms, D, alpha):
    with pytest.raises(ValueError, match=r"alpha = .* is too small: below the smallest normal float"):
        augment(rooms, D, alpha=alpha)


def test_augment_alpha_drops_links(rooms, D):
    small = D.copy()
    small[:, 0] *= 1e-200  # alpha * D underflows to 0 for this column
    with pytest.raises(
        ValueError, match=r"alpha = 1e-130 is too small: 104 subtask link\(s\) D > 0 underflow"
    ):
        augment(rooms, small, alpha=1e-130)
    aug = augment(rooms, small, alpha=1e-100)  # 1e-300: small but every link kept
    assert aug.P_IB[:, rooms.n_boundary].nnz == rooms.n_interior


def test_augment_alpha_overflow(rooms, D):
    with pytest.raises(ValueError, match=r"alpha = 1e\+308 overflows"):
        augment(rooms, D, alpha=1e308)


@pytest.mark.parametrize("alpha", [0.0, -1.0, np.nan, np.inf])
def test_augment_alpha_not_positive_finite(rooms, D, alpha):
    with pytest.raises(ValueError, match="alpha must be a positive finite number"):
        augment(rooms, D, alpha=alpha)


@pytest.mark.parametrize("alpha", [True, "1", None])
def test_augment_alpha_type(rooms, D, alpha):
    with pytest.raises(TypeError, match="alpha must be a number"):
        augment(rooms, D, alpha=alpha)


# ------------------------------------------------------------------------ no NaN, no task outside [0, 1]
@pytest.mark.parametrize(("scale", "match"), [(5.0, "exceeds 1"), (-1.0, "is negative")])
def test_task_basis_checks_Q_B_as_solve_does(rooms, basis, scale, match):
    Q_B = np.stack([rooms.goal(0), scale * rooms.goal(1)], axis=1)
    with pytest.raises(ValueError, match=match) as from_solve:
        rooms.solve(Q_B)
    with pytest.raises(ValueError, match=match) as from_basis:
        TaskBasis(rooms, basis.Z[:, :2], Q_B)
    assert str(from_basis.value) == str(from_solve.value)
    # derived bases keep what their definition allows: w q_B above 1, implied rewards of distilled columns
    assert basis.subset([0, 1]).reweighted([5.0, 1.0]).subset([0]).Q_B.max() == 5.0


@pytest.mark.parametrize(
    ("columns", "match"),
    [
        ([], "selects no task"),
        (np.zeros(104, dtype=bool), "selects no task"),
        ([0.5], "1-D list of task indices or a boolean mask"),
        ([104], r"distinct task indices in 0\.\.103"),
        ([-1], r"distinct task indices in 0\.\.103"),
        ([3, 3], "distinct task indices"),
        (np.ones(5, dtype=bool), "mask must have 104 entries"),
    ],
)
def test_subset_needs_at_least_one_valid_column(basis, columns, match):
    with pytest.raises(ValueError, match=match):
        basis.subset(columns)


def test_reweighted_rejects_non_finite_weights(basis):
    for bad in (np.nan, np.inf, -1.0):
        w = np.ones(basis.n_tasks)
        w[3] = bad
        with pytest.raises(ValueError, match="weights must be finite and non-negative"):
            basis.reweighted(w)


@pytest.mark.parametrize("start", [2.7, np.array([1.0, 2.0]), "a", []])
def test_and_chain_takes_integer_start_states_only(basis, start):
    from hlmdp.tasks import and_chain

    with pytest.raises(ValueError, match="start must be an interior state index"):
        and_chain(basis, [0, 5], start, runs=2, max_steps=10, seed=0)

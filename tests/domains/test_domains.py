import numpy as np
import pytest

from hlmdp.domains import DOMAINS, corridor, four_rooms, grid, make, ring


def test_four_rooms_sizes_and_matrix():
    lm = four_rooms()
    assert (lm.n_interior, lm.n_boundary, lm.n_states) == (104, 104, 208)
    assert lm.coords.shape == (104, 2)
    # row-major order of free cells
    order = lm.coords[:, 0] * 11 + lm.coords[:, 1]
    assert np.all(np.diff(order) > 0)
    # shadows: P_IB = alpha I normalised -> 0.1 / 1.1 on the diagonal only
    np.testing.assert_allclose(lm.P_IB.toarray(), np.eye(104) * (0.1 / 1.1))
    np.testing.assert_allclose(lm.q_I, np.exp(-0.1))
    # a corner: up and left blocked -> stay 3/5, right 1/5, down 1/5 (before normalisation)
    tl = lm.meta["corners"]["TL"]
    row = lm.P_II.getrow(tl).toarray().ravel() * 1.1
    assert row[tl] == pytest.approx(3 / 5)
    right, down = lm.cell_index([(0, 1), (1, 0)])
    assert row[right] == pytest.approx(1 / 5) and row[down] == pytest.approx(1 / 5)
    # doorway (5, 2): moves left/right hit walls
    d = lm.cell_index([(5, 2)])[0]
    row = lm.P_II.getrow(d).toarray().ravel() * 1.1
    assert row[d] == pytest.approx(3 / 5)
    assert set(lm.meta["doorways"]) == set(lm.cell_index([(5, 2), (5, 8), (2, 5), (8, 5)]))
    assert np.bincount(lm.meta["rooms"][lm.meta["rooms"] >= 0]).tolist() == [25, 25, 25, 25]


def test_ring_sizes_and_matrix():
    lm = ring()
    assert (lm.n_interior, lm.n_states) == (200, 400)
    P = lm.P_II.toarray() * 1.1
    for i in (0, 57, 199):
        nb = {(i - 1) % 200, i, (i + 1) % 200}
        for j in nb:
            assert P[i, j] == pytest.approx(1 / 3)
        assert P[i].sum() == pytest.approx(1.0)
    assert [lm.meta["tasks"][k] for k in ("Q1", "Q2", "Q3", "Q4")] == [49, 99, 149, 199]
    assert lm.meta["order"] == ("Q1", "Q3", "Q2", "Q4")


def test_corridor_drift():
    lm = corridor(9, drift=(6 / 9, 2 / 9, 1 / 9))
    P = lm.P_II.toarray() * 1.1
    assert (
        P[4, 3] == pytest.approx(6 / 9)
        and P[4, 4] == pytest.approx(2 / 9)
        and P[4, 5] == pytest.approx(1 / 9)
    )
    assert P[0, 0] == pytest.approx(8 / 9)  # left off the end stays
    with pytest.raises(ValueError, match="drift must be three probabilities"):
        corridor(9, drift=(0.5, 0.5, 0.5))


def test_grid_layout_errors():
    with pytest.raises(ValueError, match="row 1 has 2 characters"):
        grid(["...", ".."])
    with pytest.raises(ValueError, match="no free cell"):
        grid(["##"])
    with pytest.raises(ValueError, match="empty"):
        grid([])


def test_registry():
    assert {"four_rooms", "ring", "corridor"} <= set(DOMAINS)
    assert make("ring", n=10).n_interior == 10
    with pytest.raises(ValueError, match="unknown domain 'mars'"):
        make("mars")


def test_builders_refuse_non_stochastic_inputs_and_tiny_rings():
    import scipy.sparse as sp

    from hlmdp.domains import grid_passive
    from hlmdp.lmdp import with_shadow_boundaries

    with pytest.raises(ValueError, match="row 0 of P_II sums to 2"):
        with_shadow_boundaries(sp.csr_matrix(np.array([[1.0, 1.0], [0.5, 0.5]])))
    with pytest.raises(ValueError, match="probs must be 5"):
        grid_passive(np.ones((2, 2), bool), probs=[0.5] * 5)
    with pytest.raises(ValueError, match=r"a ring \(four distinct tasks Q1..Q4\) needs n >= 4"):
        ring(3)
    assert [ring(8).meta["tasks"][k] for k in ("Q1", "Q2", "Q3", "Q4")] == [1, 3, 5, 7]
    with pytest.raises(TypeError, match="n must be an int"):
        corridor(2.5)

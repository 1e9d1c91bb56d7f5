"""SubtaskNMF as a scikit-learn estimator: scikit-learn's own checks, clone/params, transform, results."""

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
from sklearn.base import clone
from sklearn.decomposition import NMF
from sklearn.pipeline import make_pipeline
from sklearn.utils.estimator_checks import parametrize_with_checks

from hlmdp.domains import four_rooms
from hlmdp.solvers import ConvergenceWarning
from hlmdp.subtasks import SubtaskNMF
from hlmdp.tasks import TaskBasis


@pytest.fixture(scope="module")
def Z():
    return TaskBasis.from_lmdp(four_rooms()).Z


def planted(rng, m=60, n=50, r=3):
    # non-negative factors with identity anchors: the identifiable case of NMF
    D = rng.random((m, r)) * (rng.random((m, r)) < 0.5)
    W = rng.random((r, n)) * (rng.random((r, n)) < 0.5)
    D[np.arange(r), np.arange(r)] = 1
    W[np.arange(r), np.arange(r)] = 1
    return D, W


# scikit-learn compares fit_transform with transform to 1e-2, so the fits must converge: the thesis'
# 100-iteration budget (the default) stops the KL updates early, and these checks use a tight budget.
@parametrize_with_checks([SubtaskNMF(2, max_iter=5000, tol=1e-9)])
def test_sklearn_estimator_checks(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        check(estimator)


def test_defaults_are_the_thesis_settings_and_the_fit_is_sklearns(Z):
    """The default fit is scikit-learn's NMF with appendix A.3's settings, to the last bit."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = NMF(4, beta_loss="kullback-leibler", solver="mu", init="nndsvdar", random_state=0, max_iter=100)
        D = ref.fit_transform(Z)
        m = SubtaskNMF(4).fit(Z)
    np.testing.assert_array_equal(m.D_, D)
    np.testing.assert_array_equal(m.W_, ref.components_)
    assert m.n_features_in_ == Z.shape[1]


def test_clone_get_params_set_params(Z):
    m = SubtaskNMF(4, max_iter=300, random_state=3)
    assert m.get_params()["max_iter"] == 300 and m.get_params()["n_components"] == 4
    c = clone(m)
    assert c is not m and c.get_params() == m.get_params()
    c.set_params(n_components=2, max_iter=5)
    assert m.get_params()["max_iter"] == 300  # the original is untouched
    assert c.nmf_options["max_iter"] == 5
    with pytest.warns(ConvergenceWarning, match="max_iter=5"):
        c.fit(Z)  # fit reads the parameters set after construction
    assert c.D_.shape == (Z.shape[0], 2) and c.n_iter_ == 5
    assert repr(SubtaskNMF(4)) == "SubtaskNMF(n_components=4)"


@pytest.mark.parametrize("seed", [0, 1])
def test_transform_holds_the_subtasks_fixed(seed):
    """New states' desirabilities over the same tasks are expressed in the fitted subtasks."""
    rng = np.random.default_rng(seed)
    D, W = planted(rng)
    m = SubtaskNMF(3, max_iter=2000, tol=1e-12).fit(D @ W)
    D_new = rng.random((20, 3))
    X_new = D_new @ W
    coords = SubtaskNMF.transform(m, X_new)
    assert coords.shape == (20, 3) and np.all(coords >= 0)
    assert np.linalg.norm(m.inverse_transform(coords) - X_new) / np.linalg.norm(X_new) < 1e-5
    np.testing.assert_array_equal(m.inverse_transform(coords), coords @ m.W_)
    with pytest.raises(ValueError, match="expecting 50 features"):
        m.transform(X_new[:, :10])
    with pytest.raises(ValueError, match=r"D must have shape \(n_states, k=3\)"):
        m.inverse_transform(coords[:, :2])


def test_fit_transform_returns_D_and_passes_fit_options(Z):
    a = SubtaskNMF(3).fit(Z)
    b = SubtaskNMF(3)
    np.testing.assert_array_equal(b.fit_transform(Z, D0=a.D_, W0=a.W_), b.D_)
    assert b.divergence_ <= a.divergence_ * (1 + 1e-12)  # restarted at a's fit: no worse


def test_sparse_and_pipeline_inputs_give_the_dense_fit(Z):
    dense = SubtaskNMF(4).fit(Z)
    np.testing.assert_array_equal(SubtaskNMF(4).fit(sp.csr_matrix(Z)).D_, dense.D_)
    pipe = make_pipeline(SubtaskNMF(4)).fit(Z)
    np.testing.assert_array_equal(pipe[-1].D_, dense.D_)


def test_unfitted_transform_raises():
    with pytest.raises(ValueError, match="not fitted"):
        SubtaskNMF(2).transform(np.ones((3, 3)))

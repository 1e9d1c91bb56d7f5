"""NMF subtask discovery: the estimator, the warm-started rank path and the divergence (Sec. 3.3, Eqn 3.9-3.11).

``Z ~ D W`` with ``Z`` the ``(n_interior, n_tasks)`` task basis, ``D >= 0`` the ``(n_interior, k)`` data
matrix whose columns are the distilled subtasks' desirabilities, and ``W >= 0`` the ``(k, n_tasks)``
weights.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.decomposition import NMF, non_negative_factorization
from sklearn.exceptions import ConvergenceWarning as SklearnConvergenceWarning
from sklearn.utils import Tags
from sklearn.utils.validation import check_is_fitted, validate_data

from hlmdp.lmdp import LMDP
from hlmdp.solvers import ConvergenceWarning
from hlmdp.tasks import TaskBasis

__all__ = ["SubtaskNMF", "kl_divergence", "reweighted_basis", "warm_nmf_path"]


def check_nonneg_matrix(X: ArrayLike | sp.spmatrix, name: str) -> np.ndarray:
    """A float64 copy of ``X`` after checking it is a real, finite, non-empty, non-negative 2-D matrix.

    The messages carry scikit-learn's phrases for these failures, so tools that read them recognise them.
    """
    X = np.asarray(X)
    if np.iscomplexobj(X):
        raise ValueError(f"Complex data not supported: {name} must be real (desirabilities are real)")
    X = np.array(X, dtype=np.float64)  # a copy: the caller's array is never touched
    if X.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D (n_interior, n_tasks) matrix, got shape {X.shape}. Reshape your data "
            "to one row per state and one column per task"
        )
    if X.size == 0:
        what = "sample(s)" if X.shape[0] == 0 else "feature(s)"
        raise ValueError(f"{name} is empty: 0 {what} (shape={X.shape}) while a minimum of 1 is required.")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has a non-finite entry (NaN or inf)")
    if np.any(X < 0):
        i, j = (int(v) for v in np.argwhere(X < 0)[0])
        raise ValueError(
            f"Negative values in data passed to {name}: {name}[{i}, {j}] = {X[i, j]:.3g} is negative; NMF needs "
            "a non-negative matrix (desirabilities z = exp(-v) are >= 0)"
        )
    return X


class SubtaskNMF(TransformerMixin, BaseEstimator):
    """NMF of a task basis into distilled subtasks, ``Z ~ D_ W_`` (Eqn 3.9-3.11), a scikit-learn estimator.

    Rows of ``Z`` are states (scikit-learn's samples), columns are tasks (its features): :meth:`transform`
    expresses new states' desirabilities under the same tasks in the fitted subtasks (``W_`` held fixed),
    :meth:`inverse_transform` maps subtask coordinates back. ``clone``, ``get_params`` and ``set_params``
    work as for any scikit-learn estimator.

    Args:
        n_components: number of subtasks ``k``.
        beta_loss, solver, init, random_state, max_iter: as :class:`sklearn.decomposition.NMF`, with the
            thesis' settings as defaults (appendix A.3): the generalised KL loss of Eqn 3.11, multiplicative
            updates (the thesis says coordinate descent, but scikit-learn's KL loss needs ``"mu"``), the
            ``nndsvdar`` start, seed 0, 100 iterations.
        tol, alpha_W, alpha_H, l1_ratio, verbose, shuffle: as :class:`sklearn.decomposition.NMF`, with its
            defaults.

    Attributes:
        D_: (learned by :meth:`fit`, as every name ending in ``_``) ``(n_interior, k)`` data matrix, the distilled subtasks' desirabilities (scikit-learn's ``W``).
        W_: ``(k, n_tasks)`` non-negative weights (scikit-learn's ``components_``).
        reconstruction_err_: scikit-learn's ``reconstruction_err_`` (for the KL loss,
            ``sqrt(2 * divergence)``).
        divergence_: the generalised KL divergence ``D_I(Z || D_ W_)`` of Eqn 3.11.
        frobenius_err_: ``||Z - D_ W_||_F``.
        n_iter_: iterations run. Hitting ``max_iter`` issues a :class:`hlmdp.solvers.ConvergenceWarning`.
        n_features_in_: the number of tasks ``Z`` had.
    """

    def __init__(
        self,
        n_components: int,
        *,
        beta_loss: str | float = "kullback-leibler",
        solver: str = "mu",
        init: str | None = "nndsvdar",
        random_state: int | np.random.RandomState | None = 0,
        max_iter: int = 100,
        tol: float = 1e-4,
        alpha_W: float = 0.0,
        alpha_H: float | str = "same",
        l1_ratio: float = 0.0,
        verbose: int = 0,
        shuffle: bool = False,
    ) -> None:
        self.n_components, self.beta_loss, self.solver, self.init = n_components, beta_loss, solver, init
        self.random_state, self.max_iter, self.tol, self.alpha_W = random_state, max_iter, tol, alpha_W
        self.alpha_H, self.l1_ratio, self.verbose, self.shuffle = alpha_H, l1_ratio, verbose, shuffle

    @property
    def nmf_options(self) -> dict[str, Any]:
        """The options given to :class:`sklearn.decomposition.NMF` that differ from its own defaults."""
        nmf_defaults = inspect.signature(NMF).parameters
        params = self.get_params()
        return {
            name: params[name]
            for name in nmf_defaults
            if name != "n_components" and params[name] != nmf_defaults[name].default
        }

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        tags.input_tags.positive_only = True  # desirabilities z = exp(-v) >= 0
        tags.input_tags.sparse = True  # densified: Z's blocks are dense after one solve anyway
        return tags

    def _validated(self, Z: ArrayLike, *, reset: bool) -> np.ndarray:
        Z = check_nonneg_matrix(Z.toarray() if sp.issparse(Z) else Z, "Z")
        return validate_data(self, Z, reset=reset)

    def _check_k(self, Z: np.ndarray) -> int:
        k = self.n_components
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= min(Z.shape):
            raise ValueError(f"n_components must be an int in 1..min(Z.shape)={min(Z.shape)}, got {k!r}")
        return int(k)

    def _start(
        self, Z: np.ndarray, k: int, D0: ArrayLike | None, W0: ArrayLike | None, D_init: ArrayLike | None
    ) -> dict[str, np.ndarray]:
        """scikit-learn's custom start ``{"W": D, "H": W}`` from ``fit``'s arguments, or ``{}``."""
        if (D0 is None) != (W0 is None):
            raise ValueError("give both D0 and W0 (a custom start) or neither")
        if D_init is not None and D0 is not None:
            raise ValueError("give D_init or D0 and W0, not both")
        if D0 is not None:
            D0, W0 = check_nonneg_matrix(D0, "D0"), check_nonneg_matrix(W0, "W0")
            if D0.shape != (Z.shape[0], k) or W0.shape != (k, Z.shape[1]):
                raise ValueError(
                    f"D0 and W0 must have shapes {(Z.shape[0], k)} and {(k, Z.shape[1])}, got {D0.shape}, {W0.shape}"
                )
            return {"W": D0, "H": W0}
        if D_init is None:
            return {}
        D0 = check_nonneg_matrix(D_init, "D_init")
        if D0.shape != (Z.shape[0], k):
            raise ValueError(f"D_init must have shape (n_interior={Z.shape[0]}, k={k}), got {D0.shape}")
        # mu updates keep exact zeros at zero, so the start is kept strictly positive
        W0 = np.maximum(np.linalg.lstsq(D0, Z, rcond=None)[0], 1e-6 * max(float(Z.max()), 1e-300))
        return {"W": np.maximum(D0, 1e-12 * max(float(D0.max()), 1e-300)), "H": W0}

    def _warn_max_iter(self, n_iter: int, what: str) -> None:
        if n_iter >= self.max_iter:
            warnings.warn(
                f"SubtaskNMF(k={self.n_components}).{what} reached max_iter={self.max_iter} before converging "
                f"(tol={self.tol}); increase max_iter for a tighter fit",
                ConvergenceWarning,
                stacklevel=3,
            )

    def fit(
        self,
        Z: ArrayLike,
        y: None = None,
        *,
        D0: ArrayLike | None = None,
        W0: ArrayLike | None = None,
        D_init: ArrayLike | None = None,
    ) -> SubtaskNMF:
        """Factorise ``Z`` (``(n_interior, n_tasks)``, non-negative). Returns ``self``.

        ``y`` is ignored (scikit-learn's signature). ``D0`` ``(n_interior, k)`` and ``W0`` ``(k, n_tasks)``,
        given together, start the updates there (scikit-learn's ``init="custom"``) instead of at the
        ``init`` option's starting point. ``D_init`` (``(n_interior, k)``, non-negative; instead of
        ``D0``/``W0``) starts them from a given data matrix with ``W`` from its clipped least-squares fit:
        coarse-to-fine discovery, e.g. the ``D_`` of a coarse region basis
        (:meth:`hlmdp.tasks.TaskBasis.from_regions`) to start a finer one, whose updates from the SVD start
        otherwise stall in a worse local optimum.
        """
        Z = self._validated(Z, reset=True)
        k = self._check_k(Z)
        start = self._start(Z, k, D0, W0, D_init)
        options = {**self.get_params(), "n_components": k} | ({"init": "custom"} if start else {})
        model = NMF(**options)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SklearnConvergenceWarning)
            D = model.fit_transform(Z, **start)
        self.D_, self.W_ = D, model.components_
        self.reconstruction_err_ = float(model.reconstruction_err_)
        self.divergence_ = kl_divergence(Z, D @ model.components_)
        self.frobenius_err_ = float(np.linalg.norm(Z - D @ model.components_))
        self.n_iter_ = int(model.n_iter_)
        self._warn_max_iter(self.n_iter_, "fit")
        return self

    def fit_transform(self, Z: ArrayLike, y: None = None, **fit_params: Any) -> np.ndarray:
        """Fit (``fit_params`` as :meth:`fit`) and return ``D_``."""
        return self.fit(Z, y, **fit_params).D_

    def transform(self, Z: ArrayLike) -> np.ndarray:
        """``(n_states, k)`` non-negative ``D`` with ``Z ~ D W_`` for rows ``Z`` over the fitted tasks.

        The same loss and updates as :meth:`fit`, with ``W_`` held fixed (scikit-learn's ``NMF.transform``).
        """
        check_is_fitted(self, "W_")
        Z = self._validated(Z, reset=False)
        options = {**self.get_params(), "n_components": self.W_.shape[0], "init": None}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SklearnConvergenceWarning)
            D, _, n_iter = non_negative_factorization(Z, H=self.W_, update_H=False, **options)
        self._warn_max_iter(n_iter, "transform")
        return D

    def inverse_transform(self, D: ArrayLike) -> np.ndarray:
        """``D W_``: desirabilities over the fitted tasks from ``(n_states, k)`` subtask coordinates."""
        check_is_fitted(self, "W_")
        D = np.asarray(D, dtype=np.float64)
        if D.ndim != 2 or D.shape[1] != self.W_.shape[0]:
            raise ValueError(f"D must have shape (n_states, k={self.W_.shape[0]}), got {D.shape}")
        return D @ self.W_

    def library(self, lm: LMDP, *, method: str = "auto") -> TaskBasis:
        """The distilled subtasks as a :class:`~hlmdp.tasks.TaskBasis` (``Z = D_``, implied ``Q_B``)."""
        check_is_fitted(self, "D_")
        return TaskBasis.from_distilled(lm, self.D_, method=method)


def warm_nmf_path(
    Z: ArrayLike,
    ks: Sequence[int],
    *,
    independent: Sequence[SubtaskNMF] | None = None,
    max_halvings: int = 40,
    **nmf_options: object,
) -> list[SubtaskNMF]:
    """NMF fits at consecutive ranks, each warm-started from the fit before: a monotone error curve.

    The first rank is fitted from the usual start (:class:`SubtaskNMF`, appendix A.3 settings). The fit at
    ``k`` starts from the fit at ``k - 1`` plus one new component: ``d`` the leading non-negative singular
    pair ``d w^T`` of the positive residual ``max(Z - D W, 0)``, scaled by ``s`` (halved from 1 until the
    starting divergence is at most the ``k - 1`` fit's; the derivative of the divergence in ``s`` at 0 is
    ``sum d w^T (1 - Z / DW) < 0`` where the residual is positive, so a small enough ``s`` exists). The KL
    multiplicative updates (Lee & Seung 2001, scikit-learn's ``solver="mu"`` with ``beta_loss=1`` and no
    regularisation) never increase the divergence, so ``D_KL(k) <= D_KL(start) <= D_KL(k - 1)`` (the
    divergence as scikit-learn evaluates it, ``D W`` clipped below at float32's eps); if no
    halving gives a start below, the ``k - 1`` fit padded with the zero component (the same divergence) is
    kept. Hence ``divergence_`` (and ``reconstruction_err_ = sqrt(2 D_KL)``) is non-increasing in ``k``.

    Args:
        Z: ``(n_interior, n_tasks)`` non-negative task basis.
        ks: consecutive increasing ranks.
        independent: optional fits of the same ``Z`` at each ``k`` of ``ks`` from the usual start; at each
            ``k`` the path keeps whichever of the warm and the independent fit has the lower
            ``reconstruction_err_`` and continues from it (still monotone: the warm fit alone already is).
        max_halvings: halvings of ``s`` tried before falling back to the padded fit.
        **nmf_options: as :class:`SubtaskNMF` (the KL loss and ``solver="mu"`` keep the guarantee).

    Returns:
        One fitted :class:`SubtaskNMF` per ``k``.
    """
    Z = check_nonneg_matrix(Z, "Z")
    ks = [int(k) for k in ks]
    if not ks or np.any(np.diff(ks) != 1):
        raise ValueError(f"ks must be consecutive increasing ranks, got {ks}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a fixed budget per rank, as in the thesis
        if independent is not None and [m.n_components for m in independent] != ks:
            raise ValueError("independent must hold one fit per k of ks, in order")
        path = [independent[0] if independent is not None else SubtaskNMF(ks[0], **nmf_options).fit(Z)]
        for i, k in enumerate(ks[1:], start=1):
            prev = path[-1]
            D, W = prev.D_, prev.W_
            start = _warm_start(Z, D, W, _clipped_kl(Z, D @ W), max_halvings)
            if start is None:
                path.append(_padded(prev, k, nmf_options))
                continue
            fit = SubtaskNMF(k, **nmf_options).fit(Z, D0=start[0], W0=start[1])
            if independent is not None and independent[i].reconstruction_err_ < fit.reconstruction_err_:
                fit = independent[i]
            path.append(fit)
    return path


def _clipped_kl(Z: np.ndarray, B: np.ndarray) -> float:
    """The divergence scikit-learn's updates decrease: ``D_KL(Z || max(B, eps))``, ``eps`` float32's (so an
    exact 0 of ``B`` under a positive ``Z`` is finite, as in ``reconstruction_err_``)."""
    return kl_divergence(Z, np.maximum(B, np.finfo(np.float32).eps))


def _warm_start(Z: np.ndarray, D: np.ndarray, W: np.ndarray, div: float, max_halvings: int):
    """``([D, s d], [W; w])`` with divergence at most ``div``, or None (see :func:`warm_nmf_path`).

    The new component is the positive residual's column ``j`` of largest mass, ``d = R[:, j]``, with
    weights ``w`` its non-negative projections on every residual column (``w_j`` the largest); a tiny
    floor on ``w`` keeps every weight free to grow (multiplicative updates never move an exact 0).
    """
    R = np.maximum(Z - D @ W, 0.0)
    j = int(R.sum(axis=0).argmax())
    d = R[:, j]
    if not np.any(d > 0):
        return None
    w = np.maximum(d @ R / (d @ d), 1e-12)
    s = 1.0
    for _ in range(max_halvings):
        D0, W0 = np.hstack([D, s * d[:, None]]), np.vstack([W, w[None, :]])
        if _clipped_kl(Z, D0 @ W0) <= div:
            return D0, W0
        s /= 2
    return None


def _padded(prev: SubtaskNMF, k: int, nmf_options: dict) -> SubtaskNMF:
    """The fit ``prev`` at rank ``k`` (one more): its factors padded with a zero component (same divergence)."""
    D, W = prev.D_, prev.W_
    pad = SubtaskNMF(k, **nmf_options)
    pad.D_, pad.W_ = np.hstack([D, np.zeros((D.shape[0], 1))]), np.vstack([W, np.zeros((1, W.shape[1]))])
    pad.divergence_, pad.frobenius_err_, pad.n_iter_ = prev.divergence_, prev.frobenius_err_, 0
    pad.reconstruction_err_ = prev.reconstruction_err_
    return pad


def kl_divergence(A: ArrayLike, B: ArrayLike) -> float:
    """Generalised KL divergence ``sum a ln(a / b) - a + b`` (Eqn 3.11), with ``0 ln 0 = 0``."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.shape != B.shape:
        raise ValueError(f"shapes differ: {A.shape} vs {B.shape}")
    pos = A > 0
    with np.errstate(divide="ignore"):
        t = np.where(pos, A * (np.log(np.where(pos, A, 1.0)) - np.log(np.where(pos, B, 1.0))), 0.0)
    return float(np.sum(t - A + B))


def reweighted_basis(Z: ArrayLike, weights: ArrayLike) -> np.ndarray:
    """``Z diag(w)``: the task basis for a distribution over tasks (Sec. 3.3).

    Args:
        Z: ``(n_interior, n_tasks)`` basis.
        weights: ``(n_tasks,)`` non-negative task frequencies (any scale).
    """
    Z = check_nonneg_matrix(Z, "Z")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (Z.shape[1],):
        raise ValueError(f"weights must have shape ({Z.shape[1]},) (one per task column), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    return Z * w

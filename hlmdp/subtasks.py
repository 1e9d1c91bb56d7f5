"""Subtask discovery by non-negative matrix factorisation of the task basis (thesis Sec. 3.3, chapter 5).

``Z ~ D W`` with ``Z`` the ``(n_interior, n_tasks)`` task basis, ``D >= 0`` the ``(n_interior, k)`` data
matrix whose columns are the distilled subtasks' desirabilities, and ``W >= 0`` the ``(k, n_tasks)``
weights (Eqn 3.9-3.11).

Contents:

* :class:`SubtaskNMF` -- scikit-learn style estimator (``fit``; learned ``D_``, ``W_``, ``reconstruction_err_``).
* :func:`warm_nmf_path` -- the fits at ``k = k_min..k_max``, each warm-started from the one before (monotone).
* :func:`reweighted_basis` -- ``Z diag(w)`` for a task distribution.
* :func:`implied_boundary_reward` -- ``z_B = N^{-1} (I - M) z_I`` (re-exported from :mod:`hlmdp.tasks`).
* rank selection: :func:`kl_divergence`, :func:`error_steps`, :func:`knee`, :func:`spectrum_groups`,
  :func:`gavish_donoho_threshold`, :func:`gavish_donoho_rank`.
* subtask comparison (Sec. 5.3): :func:`state_weights` (Eqn 5.1), :func:`instability` (Eqn 5.2),
  :func:`betweenness` (networkx).
* :func:`orthogonality` -- the diagonal-dominance measure of Fig 4.4.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import networkx as nx
import numpy as np
import scipy.sparse as sp
from sklearn.decomposition import NMF
from sklearn.exceptions import ConvergenceWarning as SklearnConvergenceWarning

from hlmdp.lmdp import LMDP
from hlmdp.solvers import ConvergenceWarning
from hlmdp.tasks import TaskBasis, implied_boundary_reward

__all__ = [
    "SubtaskNMF",
    "betweenness",
    "error_steps",
    "gavish_donoho_rank",
    "gavish_donoho_threshold",
    "implied_boundary_reward",
    "instability",
    "kl_divergence",
    "knee",
    "orthogonality",
    "reweighted_basis",
    "spectrum_groups",
    "state_weights",
    "warm_nmf_path",
]

NMF_DEFAULTS = {
    "beta_loss": "kullback-leibler",
    # The thesis says coordinate descent, but scikit-learn's KL loss needs the multiplicative-update
    # solver; the other settings are appendix A.3's.
    "solver": "mu",
    "init": "nndsvdar",
    "random_state": 0,
    "max_iter": 100,
}


def _check_nonneg_matrix(X: Any, name: str) -> np.ndarray:
    X = np.array(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (n_interior, n_tasks) matrix, got shape {X.shape}")
    if X.size == 0:
        raise ValueError(f"{name} is empty (shape {X.shape})")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has a non-finite entry")
    if np.any(X < 0):
        i, j = (int(v) for v in np.argwhere(X < 0)[0])
        raise ValueError(
            f"{name}[{i}, {j}] = {X[i, j]:.3g} is negative; NMF needs a non-negative matrix "
            f"(desirabilities z = exp(-v) are >= 0)"
        )
    return X


class SubtaskNMF:
    """NMF of a task basis into distilled subtasks, ``Z ~ D_ W_`` (Eqn 3.9-3.11), scikit-learn style.

    Args:
        n_components: number of subtasks ``k``.
        **nmf_options: passed to :class:`sklearn.decomposition.NMF`; defaults ``beta_loss="kullback-leibler"``
            (generalised KL, Eqn 3.11), ``solver="mu"``, ``init="nndsvdar"``, ``random_state=0``,
            ``max_iter=100`` (appendix A.3).

    Learned attributes (after :meth:`fit`):
        D_: ``(n_interior, k)`` data matrix, the distilled subtasks' desirabilities (scikit-learn's ``W``).
        W_: ``(k, n_tasks)`` non-negative weights (scikit-learn's ``components_``).
        reconstruction_err_: scikit-learn's ``reconstruction_err_`` (for the KL loss,
            ``sqrt(2 * divergence)``).
        divergence_: the generalised KL divergence ``D_I(Z || D_ W_)`` of Eqn 3.11.
        frobenius_err_: ``||Z - D_ W_||_F``.
        n_iter_: iterations run. Hitting ``max_iter`` issues a :class:`hlmdp.solvers.ConvergenceWarning`.
    """

    def __init__(self, n_components: int, **nmf_options: Any) -> None:
        self.n_components = n_components
        self.nmf_options = {**NMF_DEFAULTS, **nmf_options}

    def __repr__(self) -> str:
        return f"SubtaskNMF(n_components={self.n_components})"

    def fit(self, Z: Any, *, D0: Any = None, W0: Any = None, D_init: Any = None) -> SubtaskNMF:
        """Factorise ``Z`` (``(n_interior, n_tasks)``, non-negative). Returns ``self``.

        ``D0`` ``(n_interior, k)`` and ``W0`` ``(k, n_tasks)``, given together, start the updates there
        (scikit-learn's ``init="custom"``) instead of at the ``init`` option's starting point.
        ``D_init`` (``(n_interior, k)``, non-negative; instead of ``D0``/``W0``) starts them from a given
        data matrix with ``W`` from its clipped least-squares fit: coarse-to-fine discovery, e.g. the ``D_``
        of a coarse region basis (:meth:`hlmdp.tasks.TaskBasis.from_regions`) to start a finer one, whose
        updates from the SVD start otherwise stall in a worse local optimum.
        """
        Z = _check_nonneg_matrix(Z, "Z")
        k = self.n_components
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= min(Z.shape):
            raise ValueError(f"n_components must be an int in 1..min(Z.shape)={min(Z.shape)}, got {k!r}")
        options = dict(self.nmf_options)
        start = {}
        if (D0 is None) != (W0 is None):
            raise ValueError("give both D0 and W0 (a custom start) or neither")
        if D_init is not None and D0 is not None:
            raise ValueError("give D_init or D0 and W0, not both")
        if D0 is not None:
            D0, W0 = _check_nonneg_matrix(D0, "D0"), _check_nonneg_matrix(W0, "W0")
            if D0.shape != (Z.shape[0], k) or W0.shape != (k, Z.shape[1]):
                raise ValueError(
                    f"D0 and W0 must have shapes {(Z.shape[0], k)} and {(k, Z.shape[1])}, got {D0.shape}, {W0.shape}"
                )
            options["init"] = "custom"
            start = {"W": D0, "H": W0}
        elif D_init is not None:
            D0 = _check_nonneg_matrix(D_init, "D_init")
            if D0.shape != (Z.shape[0], k):
                raise ValueError(f"D_init must have shape (n_interior={Z.shape[0]}, k={k}), got {D0.shape}")
            # mu updates keep exact zeros at zero, so the start is kept strictly positive
            W0 = np.maximum(np.linalg.lstsq(D0, Z, rcond=None)[0], 1e-6 * max(float(Z.max()), 1e-300))
            options["init"] = "custom"
            start = {"W": np.maximum(D0, 1e-12 * max(float(D0.max()), 1e-300)), "H": W0}
        model = NMF(n_components=int(k), **options)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SklearnConvergenceWarning)
            D = model.fit_transform(Z, **start)
        self.D_ = D
        self.W_ = model.components_
        self.reconstruction_err_ = float(model.reconstruction_err_)
        self.divergence_ = kl_divergence(Z, D @ model.components_)
        self.frobenius_err_ = float(np.linalg.norm(Z - D @ model.components_))
        self.n_iter_ = int(model.n_iter_)
        max_iter = self.nmf_options["max_iter"]
        if self.n_iter_ >= max_iter:
            warnings.warn(
                f"SubtaskNMF(k={k}) reached max_iter={max_iter} before converging (tol="
                f"{model.tol}); increase max_iter for a tighter fit",
                ConvergenceWarning,
                stacklevel=2,
            )
        return self

    def fit_transform(self, Z: Any) -> np.ndarray:
        """Fit and return ``D_``."""
        return self.fit(Z).D_

    def library(self, lm: LMDP, *, method: str = "auto") -> TaskBasis:
        """The distilled subtasks as a :class:`~hlmdp.tasks.TaskBasis` (``Z = D_``, implied ``Q_B``)."""
        self._check_fitted()
        return TaskBasis.from_distilled(lm, self.D_, method=method)

    def _check_fitted(self) -> None:
        if not hasattr(self, "D_"):
            raise ValueError("this SubtaskNMF is not fitted yet: call fit(Z) first")


def warm_nmf_path(
    Z: Any,
    ks: Any,
    *,
    independent: Sequence[SubtaskNMF] | None = None,
    max_halvings: int = 40,
    **nmf_options: Any,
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
    Z = _check_nonneg_matrix(Z, "Z")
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
                pad = SubtaskNMF(k, **nmf_options)
                pad.D_, pad.W_ = (
                    np.hstack([D, np.zeros((D.shape[0], 1))]),
                    np.vstack([W, np.zeros((1, W.shape[1]))]),
                )
                pad.divergence_, pad.frobenius_err_, pad.n_iter_ = prev.divergence_, prev.frobenius_err_, 0
                pad.reconstruction_err_ = prev.reconstruction_err_
                path.append(pad)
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


def kl_divergence(A: Any, B: Any) -> float:
    """Generalised KL divergence ``sum a ln(a / b) - a + b`` (Eqn 3.11), with ``0 ln 0 = 0``."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.shape != B.shape:
        raise ValueError(f"shapes differ: {A.shape} vs {B.shape}")
    pos = A > 0
    with np.errstate(divide="ignore"):
        t = np.where(pos, A * (np.log(np.where(pos, A, 1.0)) - np.log(np.where(pos, B, 1.0))), 0.0)
    return float(np.sum(t - A + B))


def reweighted_basis(Z: Any, weights: Any) -> np.ndarray:
    """``Z diag(w)``: the task basis for a distribution over tasks (Sec. 3.3).

    Args:
        Z: ``(n_interior, n_tasks)`` basis.
        weights: ``(n_tasks,)`` non-negative task frequencies (any scale).
    """
    Z = _check_nonneg_matrix(Z, "Z")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (Z.shape[1],):
        raise ValueError(f"weights must have shape ({Z.shape[1]},) (one per task column), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    return Z * w


# ----------------------------------------------------------------------------------- rank selection
def error_steps(k: Any, err: Any) -> list[int]:
    """Steps of a reconstruction-error curve: the ``k`` where adding the k-th subtask helps more than both
    the (k-1)-th and the (k+1)-th did, ranked by how much more.

    With ``drop_k = err_{k-1} - err_k``, a step is a local maximum of ``drop``; its prominence is
    ``drop_k - max(drop_{k-1}, drop_{k+1})``. A smooth convex curve has decreasing drops and no step.

    Args:
        k: ``(m,)`` increasing ranks (consecutive).
        err: ``(m,)`` errors at those ranks.

    Returns:
        The step ranks, most prominent first.
    """
    k = np.asarray(k)
    err = np.asarray(err, dtype=np.float64)
    if k.shape != err.shape or k.ndim != 1 or k.size < 3:
        raise ValueError(
            f"k and err must be equal-length 1-D arrays of >= 3 points, got {k.shape}, {err.shape}"
        )
    drop = -np.diff(err)  # drop[i] is the gain of going from k[i] to k[i+1]
    prev = np.concatenate([[np.inf], drop[:-1]])  # the first drop has no predecessor: never a step
    nxt = np.concatenate([drop[1:], [-np.inf]])
    is_step = (drop > prev) & (drop > nxt)
    prom = drop - np.maximum(prev, nxt)
    idx = np.flatnonzero(is_step)
    idx = idx[np.argsort(-prom[idx], kind="stable")]
    return [int(k[i + 1]) for i in idx]


def knee(k: Any, err: Any) -> int:
    """Knee of a decreasing error curve: the point farthest below the chord from first to last point
    (Kneedle, on the curve rescaled to the unit square)."""
    k = np.asarray(k, dtype=np.float64)
    err = np.asarray(err, dtype=np.float64)
    if k.shape != err.shape or k.ndim != 1 or k.size < 3:
        raise ValueError(
            f"k and err must be equal-length 1-D arrays of >= 3 points, got {k.shape}, {err.shape}"
        )
    x = (k - k[0]) / (k[-1] - k[0])
    span = err[0] - err[-1]
    if span <= 0:
        raise ValueError("err must decrease from the first to the last point to have a knee")
    y = (err - err[-1]) / span
    return int(k[np.argmax((1 - x) - y)])


def spectrum_groups(s: Any, *, rtol: float = 1e-6) -> list[int]:
    """Sizes of groups of (numerically) equal singular values, in decreasing order of value.

    Consecutive sorted singular values belong to one group when ``s_i - s_{i+1} <= rtol * s_i``.
    Symmetric domains (four rooms has the symmetry of a square) give degenerate multiplets.
    """
    s = np.sort(np.asarray(s, dtype=np.float64).ravel())[::-1]
    if s.size == 0:
        raise ValueError("no singular values given")
    breaks = np.flatnonzero(s[:-1] - s[1:] > rtol * np.abs(s[:-1])) + 1
    return np.diff(np.concatenate([[0], breaks, [s.size]])).astype(int).tolist()


def _omega(beta: float) -> float:
    # Gavish & Donoho (2014) Eqn (5): omega(beta) ~ 0.56 b^3 - 0.95 b^2 + 1.82 b + 1.43; 2.858 for square.
    if beta == 1.0:
        return 2.858
    return 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43


def _lambda_star(beta: float) -> float:
    # Gavish & Donoho (2014) Eqn (11): known noise; 4/sqrt(3) for square matrices.
    return float(np.sqrt(2 * (beta + 1) + 8 * beta / (beta + 1 + np.sqrt(beta**2 + 14 * beta + 1))))


def gavish_donoho_threshold(X: Any, sigma: float | None = None) -> float:
    """Optimal hard threshold for the singular values of ``X = X_0 + sigma Y`` (Gavish & Donoho 2014).

    * ``sigma=None`` (unknown noise): ``omega(beta) * median(s)``, ``omega = 2.858`` for a square matrix
      (the thesis' ``2.858 y_med``); for ``m x n`` with ``beta = m/n <= 1``, the paper's cubic
      approximation of ``omega(beta)``.
    * ``sigma`` given: ``lambda*(beta) sqrt(n) sigma`` with ``lambda*(1) = 4/sqrt(3) ~ 2.309``. The thesis
      prints this as ``4/3 sqrt(n) sigma``: the paper's title is "The optimal hard
      threshold for singular values is 4/sqrt(3)", and ``4/3 sqrt(n) sigma`` lies *inside* the noise bulk
      (whose edge is ``2 sqrt(n) sigma``), so it would keep pure-noise components. We use ``4/sqrt(3)``.

    Singular values *above* the threshold are kept (the thesis says "below", but only the
    components above the noise threshold carry signal).
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.size == 0:
        raise ValueError(f"X must be a non-empty 2-D matrix, got shape {X.shape}")
    m, n = sorted(X.shape)
    beta = m / n
    if sigma is None:
        s = np.linalg.svd(X, compute_uv=False)
        return float(_omega(beta) * np.median(s))
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"sigma must be a finite noise level >= 0, got {sigma}")
    return float(_lambda_star(beta) * np.sqrt(n) * sigma)


def gavish_donoho_rank(X: Any, sigma: float | None = None) -> int:
    """Number of singular values of ``X`` strictly above :func:`gavish_donoho_threshold`."""
    tau = gavish_donoho_threshold(X, sigma)  # validates X
    s = np.linalg.svd(np.asarray(X, dtype=np.float64), compute_uv=False)
    return int(np.sum(s > tau))


# ------------------------------------------------------------------------------ subtask comparison
def state_weights(D: Any, Z: Any) -> np.ndarray:
    """Representation of each singleton task in the library ``D`` (Eqn 5.1): ``w_s = argmin ||D w - z_s||^2``.

    Args:
        D: ``(n_interior, k)`` library desirabilities.
        Z: ``(n_interior, n_tasks)`` full basis; column ``s`` is the task with its goal at ``s``.

    Returns:
        ``(n_tasks, k)``: row ``s`` is ``w_s`` (unconstrained least squares, as Eqn 5.1 writes it).
    """
    D = np.asarray(D, dtype=np.float64)
    Z = np.asarray(Z, dtype=np.float64)
    if D.ndim != 2 or Z.ndim != 2 or D.shape[0] != Z.shape[0]:
        raise ValueError(
            f"D (n_interior, k) and Z (n_interior, n_tasks) must share rows, got {D.shape}, {Z.shape}"
        )
    return np.linalg.lstsq(D, Z, rcond=None)[0].T


def instability(lm: LMDP, D: Any, *, Z: Any = None) -> np.ndarray:
    """Instability of each state's representation in the library ``D`` (Eqn 5.2).

    ``g_s = sum_i p_is ||w_i - w_s||^2`` with ``w_s`` from :func:`state_weights` and, in the row
    convention, ``p_is = P_II[i, s]`` (the probability of moving from ``i`` into ``s``: ``s``'s
    predecessors; for the grid domains ``P_II`` is symmetric so this equals the successor form).

    Args:
        lm: the LMDP (interior dynamics ``P_II``).
        D: ``(n_interior, k)`` library.
        Z: ``(n_interior, n_interior)`` basis of singleton tasks indexed by interior state; default the
            full basis of a shadow-boundary ``lm`` (goal at the shadow of each interior state).

    Returns:
        ``g`` of shape ``(n_interior,)``.
    """
    D = np.asarray(D, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] != lm.n_interior:
        raise ValueError(f"D must have shape (n_interior={lm.n_interior}, k), got {D.shape}")
    if Z is None:
        if not lm.has_shadow_boundaries:
            raise ValueError(
                f"{lm.name} has no shadow boundaries, so singleton tasks are not indexed by interior state: "
                "pass Z (n_interior, n_interior) explicitly"
            )
        Z = TaskBasis.from_lmdp(lm, np.arange(lm.n_interior)).Z
    Z = np.asarray(Z, dtype=np.float64)
    if Z.shape != (lm.n_interior, lm.n_interior):
        raise ValueError(f"Z must have shape ({lm.n_interior}, {lm.n_interior}), got {Z.shape}")
    W = state_weights(D, Z)  # (n_interior, k)
    P = sp.coo_matrix(lm.P_II)
    d2 = np.sum((W[P.row] - W[P.col]) ** 2, axis=1)
    return np.bincount(P.col, weights=P.data * d2, minlength=lm.n_interior)


def betweenness(lm: LMDP, *, normalized: bool = True) -> np.ndarray:
    """Betweenness centrality of the interior transition graph (Sec. 5.3, after Simsek & Barto).

    The directed graph has an edge ``i -> j`` for every ``P_II[i, j] > 0`` with ``i != j``; the score of
    ``s`` counts the shortest (fewest-transitions) paths between all state pairs that pass through ``s``
    (``networkx.betweenness_centrality``).

    Returns:
        ``b`` of shape ``(n_interior,)``.
    """
    P = sp.coo_matrix(lm.P_II)
    keep = (P.row != P.col) & (P.data > 0)
    G = nx.DiGraph()
    G.add_nodes_from(range(lm.n_interior))
    G.add_edges_from(zip(P.row[keep].tolist(), P.col[keep].tolist(), strict=True))
    b = nx.betweenness_centrality(G, normalized=normalized)
    return np.array([b[i] for i in range(lm.n_interior)])


def orthogonality(D: Any, *, normalise: bool = True) -> np.ndarray:
    """Diagonal dominance of ``D^T D`` (Fig 4.4): ``d_i = G_ii / sum_j G_ji`` with ``G = D^T D``.

    Args:
        D: ``(n, k)`` low-rank factor (the thesis' ``W in R^{N x N_t}``, i.e. the NMF data matrix).
        normalise: scale columns to unit L2 norm first (default), so ``G`` is the cosine-similarity
            matrix and ``d`` does not depend on NMF's arbitrary split of scale between ``D`` and ``W``.

    Returns:
        ``d`` of shape ``(k,)``, each in ``(0, 1]`` (1 for mutually orthogonal columns); Fig 4.4 reports its
        mean and median.
    """
    D = _check_nonneg_matrix(D, "D")
    if normalise:
        norms = np.linalg.norm(D, axis=0)
        if np.any(norms == 0):
            raise ValueError(f"D column {int(np.flatnonzero(norms == 0)[0])} is all zero")
        D = D / norms
    G = D.T @ D
    return np.diag(G) / G.sum(axis=0)

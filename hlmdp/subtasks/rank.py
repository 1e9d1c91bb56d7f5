"""Rank selection for the subtask library: steps and knee of the error curve, spectrum groups, Gavish-Donoho.

The number of subtasks ``k`` is read off the NMF reconstruction-error curve (Fig 3.6) or the singular
values of the task basis (Sec. 3.3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["error_steps", "gavish_donoho_rank", "gavish_donoho_threshold", "knee", "spectrum_groups"]


def error_steps(k: ArrayLike, err: ArrayLike) -> list[int]:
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


def knee(k: ArrayLike, err: ArrayLike) -> int:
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


def spectrum_groups(s: ArrayLike, *, rtol: float = 1e-6) -> list[int]:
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


def gavish_donoho_threshold(X: ArrayLike, sigma: float | None = None) -> float:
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


def gavish_donoho_rank(X: ArrayLike, sigma: float | None = None) -> int:
    """Number of singular values of ``X`` strictly above :func:`gavish_donoho_threshold`."""
    tau = gavish_donoho_threshold(X, sigma)  # validates X
    s = np.linalg.svd(np.asarray(X, dtype=np.float64), compute_uv=False)
    return int(np.sum(s > tau))

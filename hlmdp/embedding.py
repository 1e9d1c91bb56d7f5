"""Embedding an action-based MDP into an LMDP (Todorov 2009) and mapping LMDP controls back to actions.

**Embedding** (Todorov, "Efficient computation of optimal actions", PNAS 2009). For each state ``s`` the
MDP offers actions ``a`` with next-state distributions ``d_a = T[a][s, :]`` and costs ``l_a = -reward[s, a]``.
We look for a passive distribution ``p = p(.|s)`` and a state cost ``c_s`` such that choosing ``u = d_a``
in the LMDP costs exactly what action ``a`` costs in the MDP::

    c_s + lambda * KL(d_a || p) = l_a        for every action a,

with ``lambda`` the temperature (the thesis' KL weight, Sec. 2.3; Todorov uses ``lambda = 1``). Writing
``m = log p`` and ``x = m - (c_s / lambda) 1`` this is linear, ``D x = -(l / lambda + H)`` with ``D`` the
``(A, K)`` matrix of action distributions over the union ``K`` of their supports and ``H_a`` the entropy
of ``d_a``. We take the least-squares, minimum-norm solution (``numpy.linalg.pinv``; exact when the
system is consistent, e.g. deterministic actions with equal costs per successor), then normalise:
``c_s = -lambda * logsumexp(x)`` and ``p = exp(x - logsumexp(x))``. The support of ``p`` is the union of
the actions' successors. For deterministic, equal-cost actions ``p`` is uniform over the *distinct*
successors and ``c_s = l - lambda * log K_s`` -- so where moves are blocked (several actions landing on
the same cell) the embedded passive dynamics differ from the uniform random-action walk of the thesis
domains, which counts the blocked moves into the self-loop.

Because ``c_s`` can be negative (a reward) when ``lambda * log K_s > l``, and an LMDP with ``r > 0`` is not
a well-posed first-exit problem, :func:`embed` refuses such a temperature and names the largest one
that keeps every cost ``>= 0`` (:func:`max_temperature`). The LMDP stores costs in units of the
temperature: ``q_I = exp(-c / lambda)``, so its ``z = exp(-v / lambda)``.

**Back to actions.** An LMDP control is a next-state distribution ``u(.|s)``. :func:`action_policy` finds,
per state, the action distribution ``pi`` whose induced next-state distribution ``sum_a pi_a d_a`` is the
KL projection of ``u``: ``pi = argmin KL(u || sum_a pi_a d_a)`` over the simplex, by EM (multiplicative
mixture-weight updates), vectorised over all states at once. Mass that ``u`` puts on states no action
reaches (the shadow exits of the thesis domains) is dropped first. For deterministic actions the
projection is exact in one EM step: ``u``'s mass on each successor is split equally among the actions
that reach it, so going forward again reproduces ``u`` whenever its support lies within the reachable
cells.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.special import logsumexp

from hlmdp.lmdp import ALPHA, LMDP
from hlmdp.mdp import ActionMDP
from hlmdp.solvers import ConvergenceWarning

__all__ = ["action_policy", "action_probabilities", "embed", "embed_passive", "max_temperature"]


# ------------------------------------------------------------------------------------- batching
def _support(mats: Iterable[sp.spmatrix], shape: tuple[int, int]) -> sp.csr_matrix:
    """CSR pattern (sorted) of the union of the matrices' supports."""
    S = sp.csr_matrix(shape)
    for M in mats:
        S = S + (abs(sp.csr_matrix(M)) > 0).astype(np.float64)
    S = sp.csr_matrix(S)
    S.sum_duplicates()
    S.sort_indices()
    return S


def _gather(S: sp.csr_matrix, M: sp.spmatrix, K: int) -> np.ndarray:
    """Dense ``(n, K)``: ``out[s, k] = M[s, S's k-th column in row s]`` (M's support within S's)."""
    n, n_cols = S.shape
    key_S = np.repeat(np.arange(n), np.diff(S.indptr)) * n_cols + S.indices
    C = sp.coo_matrix(M)
    pos = np.searchsorted(key_S, C.row.astype(np.int64) * n_cols + C.col)
    out = np.zeros((n, K))
    np.add.at(out, (C.row, pos - S.indptr[C.row]), C.data)
    return out


def _stack(mdp: ActionMDP, extra: sp.spmatrix | None = None):
    """Per-state action distributions over the padded union support.

    Returns ``S`` (support CSR), ``D`` (``(n, A, K)``), ``mask`` (``(n, K)`` valid columns) and ``K``.
    """
    n = mdp.n_states
    mats = list(mdp.T) + ([extra] if extra is not None else [])
    S = _support(mats, (n, n))
    lengths = np.diff(S.indptr)
    K = max(int(lengths.max()), 1)
    D = np.stack([_gather(S, Ta, K) for Ta in mdp.T], axis=1)
    mask = np.arange(K)[None, :] < lengths[:, None]
    return S, D, mask, K


def _scatter(S: sp.csr_matrix, values: np.ndarray, mask: np.ndarray) -> sp.csr_matrix:
    """CSR with S's pattern and the valid entries of the padded ``(n, K)`` values."""
    out = S.copy()
    out.data = values[mask].astype(np.float64)
    out.eliminate_zeros()
    return out


# ------------------------------------------------------------------------------------ embedding
def _check_mdp(mdp: object) -> ActionMDP:
    if not isinstance(mdp, ActionMDP):
        raise TypeError(f"mdp must be an hlmdp.mdp.ActionMDP, got {type(mdp).__name__}")
    return mdp


def _linear_parts(mdp: ActionMDP):
    """``x = x1 / lambda + x0`` per state (``(n, K)``), plus the stacked problem."""
    S, D, mask, _ = _stack(mdp)
    cost = -np.asarray(mdp.reward, dtype=np.float64)  # (n, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = -np.where(D > 0, D * np.log(D), 0.0).sum(axis=2)  # (n, A) entropy of each action
    Dp = np.linalg.pinv(D)  # (n, K, A); zero rows on padded columns
    x1 = -np.einsum("nka,na->nk", Dp, cost)
    x0 = -np.einsum("nka,na->nk", Dp, H)
    return S, D, mask, cost, H, x1, x0


def _costs(x1: np.ndarray, x0: np.ndarray, mask: np.ndarray, lam: float) -> np.ndarray:
    x = np.where(mask, x1 / lam + x0, -np.inf)
    return -lam * logsumexp(x, axis=1)


def embed_passive(
    mdp: ActionMDP, *, temperature: float = 1.0
) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """Todorov's per-state embedding (module docstring), without building an LMDP.

    Args:
        mdp: the action-based MDP (``n`` states, ``A`` actions).
        temperature: KL weight ``lambda > 0``.

    Returns:
        ``P`` (``(n, n)`` CSR row-stochastic passive dynamics), ``cost`` (``(n,)`` state costs ``c_s``, may
        be negative) and ``residual`` (``(n,)`` ``max_a |c_s + lambda KL(d_a || p) - l_a|``: 0 where the
        embedding is exact).
    """
    mdp = _check_mdp(mdp)
    lam = _check_temperature(temperature)
    S, D, mask, cost, H, x1, x0 = _linear_parts(mdp)
    x = np.where(mask, x1 / lam + x0, -np.inf)
    lse = logsumexp(x, axis=1)
    m = x - lse[:, None]  # log p, -inf off the support
    c = -lam * lse
    p = np.where(mask, np.exp(m), 0.0)
    # KL(d_a || p) = -H_a - sum_k d_ak m_k over d_a's support (within p's by construction).
    dm = np.einsum("nak,nk->na", D, np.where(mask, m, 0.0))
    residual = np.abs(c[:, None] + lam * (-H - dm) - cost).max(axis=1)
    return _scatter(S, p, mask), c, residual


def _check_temperature(temperature: float) -> float:
    lam = float(temperature)
    if not np.isfinite(lam) or lam <= 0:
        raise ValueError(f"temperature must be a finite number > 0, got {temperature!r}")
    return lam


def max_temperature(mdp: ActionMDP, *, lo: float = 1e-8, hi: float = 1e8) -> float:
    """Largest temperature in ``[lo, hi]`` at which every embedded state cost is ``>= 0`` (bisection in log).

    Returns ``hi`` if even ``hi`` is admissible, 0.0 if not even ``lo`` is (an action with positive reward).
    For deterministic equal-cost actions this is ``min_s l / log K_s``.
    """
    mdp = _check_mdp(mdp)
    _, _, mask, _, _, x1, x0 = _linear_parts(mdp)

    def ok(lam: float) -> bool:
        return bool(np.all(_costs(x1, x0, mask, lam) >= -1e-12))

    if ok(hi):
        return hi
    if not ok(lo):
        return 0.0
    a, b = np.log(lo), np.log(hi)
    for _ in range(80):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if ok(np.exp(mid)) else (a, mid)
    return float(np.exp(a))


def embed(
    mdp: ActionMDP,
    goals: ArrayLike | None = None,
    *,
    temperature: float = 1.0,
    alpha: float = ALPHA,
) -> LMDP:
    """Embed an action-based MDP into an LMDP (Todorov 2009; module docstring).

    Two layouts:

    * ``goals=None``: every MDP state is an interior state (same index) and gets a shadow boundary, as
      the thesis domains (appendix A.1): ``[P, alpha I]`` rows normalised; tasks via ``lm.goal(...)``.
      The shadow exits are an LMDP-only device; the MDP has no action reaching them.
    * ``goals`` given (MDP state indices): those states become absorbing goal boundary states
      (``q_B = 1``, stored as the LMDP's task); the other states, in increasing order, are the interior.

    ``lm.meta["states"]`` maps each LMDP state to its MDP state (-1 for shadows), the argument
    :func:`action_policy` needs; ``meta`` also holds ``temperature``, ``cost`` (``(n,)`` embedded state
    costs ``c_s``, MDP indices) and ``residual``.

    Raises:
        ValueError: if an embedded cost is negative at this temperature (the message names the state and
            the largest admissible temperature), or for a bad goal index.
    """
    mdp = _check_mdp(mdp)
    lam = _check_temperature(temperature)
    P, c, residual = embed_passive(mdp, temperature=lam)
    if np.any(c < -1e-12):
        s = int(np.argmin(c))
        raise ValueError(
            f"embedded state cost c[{s}] = {c[s]:.4g} < 0 at temperature {lam:g}: the LMDP would reward "
            f"staying forever. Use temperature <= {max_temperature(mdp):.6g} (or larger action costs)"
        )
    c = np.maximum(c, 0.0)
    q = np.exp(-c / lam)
    meta = {"temperature": lam, "cost": c, "residual": residual, "mdp": mdp.name}
    if goals is None:
        return _with_shadows(mdp, P, q, alpha, meta)
    return _with_goals(mdp, P, q, goals, meta)


def _with_shadows(mdp: ActionMDP, P: sp.csr_matrix, q: np.ndarray, alpha: float, meta: dict) -> LMDP:
    """:func:`embed`'s layout without goals: every MDP state interior, each with its shadow exit (A.1)."""
    n = mdp.n_states
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 (shadow exits need positive probability), got {alpha}")
    top = sp.hstack([P, alpha * sp.identity(n)])
    top = sp.diags(1.0 / np.asarray(top.sum(axis=1)).ravel()) @ top
    full = sp.vstack([top, sp.hstack([sp.csr_matrix((n, n)), sp.identity(n)])]).tocsr()
    meta["states"] = np.concatenate([np.arange(n), -np.ones(n, dtype=np.int64)])
    q_all = np.concatenate([q, np.zeros(n)])
    return LMDP(full, q_all, n, coords=mdp.coords, name=f"embedded_{mdp.name}", meta=meta)


def _with_goals(mdp: ActionMDP, P: sp.csr_matrix, q: np.ndarray, goals: ArrayLike, meta: dict) -> LMDP:
    """:func:`embed`'s layout with ``goals``: those MDP states absorbing boundaries with ``q_B = 1``."""
    n = mdp.n_states
    g = np.unique(np.atleast_1d(np.asarray(goals)))
    if g.size == 0 or not np.issubdtype(g.dtype, np.integer):
        raise ValueError(f"goals must be a non-empty list of MDP state indices, got {goals!r}")
    if g.min() < 0 or g.max() >= n:
        bad = int(g[(g < 0) | (g >= n)][0])
        raise ValueError(f"goal state {bad} is out of range: MDP states are 0..{n - 1}")
    if g.size == n:
        raise ValueError("every state is a goal: at least one interior state is needed")
    interior = np.setdiff1d(np.arange(n), g)
    order = np.concatenate([interior, g])
    k = len(interior)
    top = P[interior][:, order]
    full = sp.vstack([top, sp.hstack([sp.csr_matrix((len(g), k)), sp.identity(len(g))])]).tocsr()
    meta["states"] = order
    meta["goals"] = g
    coords = None if mdp.coords is None else np.asarray(mdp.coords)[interior]
    q_all = np.concatenate([q[interior], np.ones(len(g))])
    return LMDP(full, q_all, k, coords=coords, name=f"embedded_{mdp.name}", meta=meta)


# --------------------------------------------------------------------------------- back to actions
def _to_mdp_space(mdp: ActionMDP, U: sp.spmatrix | ArrayLike, states: ArrayLike | None) -> sp.csr_matrix:
    n = mdp.n_states
    U = sp.coo_matrix(U) if sp.issparse(U) else sp.coo_matrix(np.asarray(U, dtype=np.float64))
    rows_U, cols_U = U.shape
    if states is None:
        states = np.where(np.arange(cols_U) < n, np.arange(cols_U), -1)
    states = np.asarray(states)
    if states.shape != (cols_U,) or not np.issubdtype(states.dtype, np.integer):
        raise ValueError(
            f"states must be ({cols_U},) ints (MDP state of each column of U, -1 for none), got "
            f"shape {states.shape}"
        )
    if rows_U > cols_U:
        raise ValueError(f"U has {rows_U} rows but {cols_U} columns: row i must be the state of column i")
    if states.max(initial=-1) >= n or states.min(initial=-1) < -1:
        raise ValueError(f"states must lie in -1..{n - 1}")
    if U.nnz and (np.any(U.data < 0) or not np.all(np.isfinite(U.data))):
        raise ValueError("U must be non-negative and finite (a controlled transition matrix)")
    r, c = states[U.row], states[U.col]
    keep = (r >= 0) & (c >= 0)
    out = sp.csr_matrix((U.data[keep], (r[keep], c[keep])), shape=(n, n))
    out.sum_duplicates()
    return out


def _project(D: np.ndarray, u: np.ndarray, *, tol: float = 1e-12, max_iter: int = 10_000) -> np.ndarray:
    """EM for ``argmin_pi KL(u || D pi)`` per row; ``D`` ``(n, A, K)``, ``u`` ``(n, K)``."""
    n, A, _ = D.shape
    reach = D.sum(axis=1) > 0  # (n, K) columns some action reaches
    u = np.where(reach, u, 0.0)
    total = u.sum(axis=1)
    has = total > 0
    u = np.where(has[:, None], u / np.where(has, total, 1.0)[:, None], 0.0)
    pi = np.full((n, A), 1.0 / A)
    for _ in range(max_iter):
        mix = np.einsum("nak,na->nk", D, pi)
        ratio = np.divide(u, mix, out=np.zeros_like(u), where=mix > 0)
        new = pi * np.einsum("nak,nk->na", D, ratio)
        sums = new.sum(axis=1, keepdims=True)
        new = np.where(has[:, None] & (sums > 0), new / np.where(sums > 0, sums, 1.0), 1.0 / A)
        delta = np.abs(new - pi).max()
        pi = new
        if delta < tol:
            break
    else:
        warnings.warn(
            f"action projection did not converge in {max_iter} EM steps (last change {delta:.2g})",
            ConvergenceWarning,
            stacklevel=3,
        )
    return pi


def action_policy(
    mdp: ActionMDP,
    U: sp.spmatrix | ArrayLike,
    *,
    states: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 10_000,
) -> np.ndarray:
    """Action probabilities that reproduce an LMDP's controlled transitions, for every MDP state.

    Args:
        mdp: the action-based MDP.
        U: ``(m, k)`` controlled transitions (dense or sparse; e.g. ``lm.controlled(z)``), row ``i`` the
            distribution from LMDP state ``i`` over the ``k`` LMDP states.
        states: ``(k,)`` MDP state of each LMDP state, ``-1`` for states with no MDP counterpart (shadow
            exits), e.g. ``lm.meta["states"]`` of :func:`embed`. Default: LMDP state ``i`` is MDP state
            ``i`` for ``i < n`` and ``-1`` beyond -- right for the thesis domains, whose interior states
            share the MDP's indices and whose boundary states are shadows.
        tol: EM stopping tolerance on the largest change of a probability.
        max_iter: EM step limit (a ``ConvergenceWarning`` when hit).

    Returns:
        ``pi`` of shape ``(n, A)``, rows on the simplex: the KL projection of ``u(.|s)`` (restricted to
        successors some action reaches, renormalised) onto the mixtures of the actions' next-state
        distributions. States with no row in ``U``, or whose ``u`` reaches nothing, get the uniform policy.
    """
    mdp = _check_mdp(mdp)
    Um = _to_mdp_space(mdp, U, states)
    S, D, _, K = _stack(mdp, extra=Um)
    return _project(D, _gather(S, Um, K), tol=tol, max_iter=max_iter)


def action_probabilities(
    mdp: ActionMDP, u_row: sp.spmatrix | ArrayLike, s: int, **options: float
) -> np.ndarray:
    """``(A,)`` action distribution at MDP state ``s`` whose next-state distribution best matches ``u_row``.

    ``u_row`` is ``(n,)`` over the MDP's states (see :func:`action_policy` for the projection used).
    """
    mdp = _check_mdp(mdp)
    n = mdp.n_states
    if isinstance(s, bool) or not isinstance(s, int | np.integer) or not 0 <= s < n:
        raise ValueError(f"s must be an MDP state index in 0..{n - 1}, got {s!r}")
    u = np.asarray(u_row.toarray() if sp.issparse(u_row) else u_row, dtype=np.float64).ravel()
    if u.shape != (n,):
        raise ValueError(f"u_row must have shape ({n},) (one entry per MDP state), got {u.shape}")
    U = sp.csr_matrix(u[None, :])
    rows = [sp.csr_matrix(Ta[s]) for Ta in mdp.T]
    S = _support([*rows, U], (1, n))
    K = max(S.nnz, 1)
    D = np.stack([_gather(S, r, K) for r in rows], axis=1)
    return _project(D, _gather(S, U, K), **options)[0]

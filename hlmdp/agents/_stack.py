"""The layer stack an online agent consults (Alg. 2, Eqn 4.6-4.7; Sec. 6.3 / 6.5): dense per-layer arrays,
per-run caches that change only with ``q̂_B``, and the in-painting descent, batched over runs.

Layers are those of a :class:`~hlmdp.hierarchy.Hierarchy`: layer ``j >= 1`` has ``k_j`` interior (subtask)
states and the base boundary ``B`` (``n_b`` states), so its passive rows split as ``[P_TT | P_TB]``;
library ``l`` (of layer ``l``) has ``k_{l+1}`` subtasks, the interior states of layer ``l + 1``.

What does not change between consultations is computed once per change of a run's ``q̂_B`` (a boundary
state revealed, Eqn 4.10) and cached per run (:class:`StackCache`):

* ``nb[j] = P_TB q̂_B`` ``(runs, k_j)``: the boundary part of every normaliser ``sum_s' p(s'|t) z(s')`` of
  layer ``j`` (every layer's boundary value is ``q̂_B``);
* ``S[j]`` ``(runs, k_j, D)``: ``sum_{b: q̂_b = v_d} P_TB[t, b]^2`` for each distinct boundary value ``v_d``,
  so the boundary part of ``||u - p||^2`` at a state with normaliser ``Pz`` is
  ``sum_d (v_d / Pz - 1)^2 S[j][t, d]`` (a sum of non-negative terms, exact to rounding);
* ``wB[l]``: the boundary rows' part of the least-squares fit of library ``l`` (Eqn 4.7 is linear in its
  right-hand side ``[q̂_B; q_T]``, so ``w = pinv_B q̂_B + pinv_T q_T``);
* ``top``: the exact top layer's desirability ``G q̂_B`` (``higher="exact"``), and with it the in-painted
  ``q_T``, the fitted ``w`` (and the composed desirability of the layer below) for every state of the top
  layer (``tab_*``; ``(runs, k_L, .)``, when small enough).

These are recomputed for a run when one of its boundary values is revealed (:meth:`StackCache.update`, a
few hundred times per task on the ring), and a consultation then costs a few operations on
``(runs, k_j)`` arrays per layer, not on ``(runs, n_states)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hlmdp.hierarchy import Hierarchy, Library, higher_layer
from hlmdp.lmdp import LMDP
from hlmdp.tasks import task_basis

#: ``||u - p||`` over the subtask states at or below ``TAU ||p||`` is rounding, not a preference: Eqn 4.6's
#: ``mu = 1 / ||u - p||`` would blow it up to unit norm, so such a state in-paints ``q_T = 0`` (Alg. 2 line 2).
TAU = 1e-9
#: Past this many distinct boundary values the boundary part of ``||u - p||`` is summed state by state.
MAX_VALUES = 8
#: The top-layer tables are kept while ``runs * k_L * (2 k_L + k_{L-1})`` stays below this many numbers.
MAX_TABLE = 4_000_000


WEIGHTINGS = ("narrative", "literal", "geometric", "evidence")
FITS = ("plain", "weighted", "nnls")
READS = ("entered", "argmax", "soft")
CONSULTS = ("passive", "every", "controlled")
HIGHER = ("exact", "learned")

#: What a ``seed`` argument takes: an int, a SeedSequence, a Generator or None (fresh entropy).
SeedLike = int | np.random.SeedSequence | np.random.Generator | None


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``, else a ``ValueError`` naming ``name`` and the choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


@dataclass(frozen=True)
class Options:
    """The online agent's options (:class:`hlmdp.agents.online.OnlineMLMDP`), validated."""

    weighting: str
    fit: str
    read: str
    consult: str
    higher: str
    prior: float
    library_weight: float | None
    nnls_iter: int
    subtask_weight: float | str = 1.0
    evidence_decay: float = 1e-3

    def __post_init__(self) -> None:
        check_choice("higher", self.higher, HIGHER)
        check_choice("weighting", self.weighting, WEIGHTINGS)
        check_choice("fit", self.fit, FITS)
        check_choice("read", self.read, READS)
        check_choice("consult", self.consult, CONSULTS)
        if not (np.isfinite(self.prior) and 0 <= self.prior <= 1):
            raise ValueError(f"prior (initial q̂_B) must lie in [0, 1], got {self.prior}")
        if self.library_weight is not None and not 0 <= self.library_weight <= 1:
            raise ValueError(f"library_weight must be None or in [0, 1], got {self.library_weight}")
        sw = self.subtask_weight
        if isinstance(sw, str):
            check_choice("subtask_weight", sw, ("balanced",))
        elif isinstance(sw, bool) or not isinstance(sw, int | float) or not (np.isfinite(sw) and sw > 0):
            raise ValueError(f"subtask_weight must be a positive number or 'balanced', got {sw!r}")
        c = self.evidence_decay
        if isinstance(c, bool) or not isinstance(c, int | float) or not (np.isfinite(c) and c >= 0):
            raise ValueError(f"evidence_decay must be a finite number >= 0, got {c!r}")
        if self.weighting == "evidence" and self.consult == "controlled":
            raise ValueError(
                "consult='controlled' needs one z_eff over the states; weighting='evidence' mixes policies per "
                "source state: use consult='passive' or 'every'"
            )


def as_hierarchy(lm: LMDP, hierarchy: Hierarchy | Library) -> Hierarchy:
    """``hierarchy`` checked against ``lm``; a single :class:`Library` of ``lm`` becomes a one-layer hierarchy."""
    if isinstance(hierarchy, Library):
        hierarchy = Hierarchy([lm, higher_layer(lm, hierarchy.P_IT)], [hierarchy])
    if not isinstance(hierarchy, Hierarchy):
        raise TypeError(f"hierarchy must be a Hierarchy or a Library, got {type(hierarchy).__name__}")
    base = hierarchy.layers[0]
    if (base.n_interior, base.n_boundary) != (lm.n_interior, lm.n_boundary):
        raise ValueError(
            f"the hierarchy's base layer has {base.n_interior} interior / {base.n_boundary} boundary states, "
            f"lm has {lm.n_interior} / {lm.n_boundary}: build the hierarchy on lm"
        )
    return hierarchy


class Up:
    """Layer ``j >= 1`` seen from below: its passive rows over ``[T_j | B]`` split into blocks.

    Attributes:
        P: ``(k_j, k_j + n_b)`` dense passive rows; ``P_TT``, ``P_TB`` its blocks (contiguous copies).
        PB2: ``P_TB ** 2``; ``thr``: ``(TAU ||P_TT[t]||)^2`` per state; ``q``: interior ``q`` of the layer.
        G: ``(k_j, n_b)`` its task basis when it is the top layer solved exactly, else None.
    """

    def __init__(self, lm: LMDP, *, top: bool) -> None:
        k = lm.n_interior
        self.k = k
        self.P = lm.P[:k].toarray()
        self.P_TT = np.ascontiguousarray(self.P[:, :k])
        self.P_TB = np.ascontiguousarray(self.P[:, k:])
        self.PB2 = self.P_TB**2
        self.thr = (TAU * np.linalg.norm(self.P_TT, axis=1)) ** 2
        self.q = np.array(lm.q_I)
        self.G = task_basis(lm) if top else None


class Lib:
    """Library ``l`` (of layer ``l``, ``n_l`` interior states, ``k`` subtasks): reading and fitting arrays.

    Attributes:
        Z: ``(n_l, k)`` library desirabilities; ``read``: rows ``P_IT[s] / sum`` (the belief over layer
        ``l + 1`` from state ``s``), ``cum`` their cumulative sums, ``amax`` their argmax; ``p_enter``: the
        passive probability of entering any subtask state (Sec. 4.2). Fit (Eqn 4.7): ``A = [Q; beta I]``
        against ``[q̂_B; beta q_T]`` (``"weighted"``: ``[Z; beta I]`` against ``[Lambda q̂_B; beta q_T]``,
        Eqn 3.6), ``beta`` the subtask rows' weight (:func:`subtask_weight`), ``pinv`` its pseudo-inverse,
        ``C`` ``(n_b, k)`` the map from ``q̂_B`` to the boundary rows' part of ``w`` and ``pinv_T`` the map
        from ``q_T`` (``beta`` included: ``dw / dq_T``); ``gram``, ``lip`` for the non-negative fit.
    """

    def __init__(self, lm: LMDP, lib: Library, fit: str, subtask_weight: float | str = 1.0) -> None:
        self.lib = lib
        self.Z = np.ascontiguousarray(lib.Z)
        self.read = lib.P_IT / lib.P_IT.sum(axis=1, keepdims=True)
        self.cum = np.cumsum(self.read, axis=1)
        self.amax = self.read.argmax(axis=1)
        tot = lib.P_IT.sum(axis=1)
        self.p_enter = tot / (1.0 + tot)
        self.Lam = task_basis(lm) if fit == "weighted" else None
        k = lib.k
        A_B = lib.Z if fit == "weighted" else lib.Q
        self.beta = subtask_weight_of(A_B, subtask_weight)
        self.A = np.vstack([A_B, self.beta * np.eye(k)])
        self.pinv = np.linalg.pinv(self.A)
        nB = self.A.shape[0] - k
        pinv_B = self.pinv[:, :nB]
        self.C = np.ascontiguousarray(pinv_B.T if self.Lam is None else self.Lam.T @ pinv_B.T)
        self.pinv_T = np.ascontiguousarray(self.pinv[:, nB:] * self.beta)
        self.gram = self.A.T @ self.A
        self.lip = float(np.linalg.eigvalsh(self.gram).max())

    def fit_nnls(self, q_hat: np.ndarray, q_T: np.ndarray, w0: np.ndarray, iters: int) -> np.ndarray:
        """``min ||A w - [top; q_T]||`` over ``w >= 0`` by projected gradient, warm-started at ``w0``."""
        top = q_hat if self.Lam is None else q_hat @ self.Lam.T
        c = np.hstack([top, q_T if self.beta == 1.0 else self.beta * q_T]) @ self.A
        w = np.maximum(w0, 0.0)
        step = 1.0 / self.lip
        for _ in range(iters):
            w = np.maximum(w - step * (w @ self.gram - c), 0.0)
        return w

    def compose(self, w: np.ndarray) -> np.ndarray:
        """Interior desirability ``max(Z w, 0)`` of the composed task ``Q w`` (Eqn 3.2), one row per run."""
        return np.maximum(w @ self.Z.T, 0.0)


def subtask_weight_of(A_B: np.ndarray, weight: float | str) -> float:
    """The weight ``beta`` of Eqn 4.7's subtask rows against the boundary rows ``A_B`` ``(n_rows, k)``.

    A number is taken as given (1: Eqn 4.7 as printed). ``"balanced"``: ``beta^2 = ||A_B||_F^2 / k``, the
    two blocks' mean curvature on ``w`` made equal (``trace(A_B^T A_B) = trace(beta^2 I)``). With ``n_b``
    boundary rows against ``k`` subtask rows, Eqn 4.7 as printed makes ``dw / dq_T = beta^2 (A_B^T A_B +
    beta^2 I)^{-1}`` small (a higher layer's plan barely moves the layer below); balancing the rows is the
    balance Sec. 4.2 asks of the rewards themselves ("mu may be set so as to balance the terminal rewards
    such that ||q_B|| = ||q_T||").
    """
    if isinstance(weight, str):
        return float(np.sqrt(np.sum(A_B**2) / A_B.shape[1]))
    return float(weight)


def draw_state(cum: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF draw from rows of cumulative weights ``cum`` ``(m, k)`` with uniforms ``u`` ``(m,)``."""
    t = (u[:, None] * cum[:, -1:] > cum).sum(axis=1)
    return np.minimum(t, cum.shape[1] - 1)


def rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two ``(m, k)`` arrays."""
    return np.einsum("ij,ij->i", a, b)


def paint(
    Ptt: np.ndarray, zT: np.ndarray, Pz: np.ndarray, S: np.ndarray, values: np.ndarray, thr: np.ndarray
) -> np.ndarray:
    """Eqn 4.6, ``q_T = max(u - p, 0)_T / ||u - p||``, at states with passive rows ``Ptt`` ``(..., k)`` over
    the subtask states, interior desirability ``zT`` ``(..., k)`` and normalisers ``Pz`` ``(...)``.

    ``u - p = p (z / Pz - 1)`` (Eqn 2.13); its boundary part enters only the norm, as
    ``sum_d (v_d / Pz - 1)^2 S[..., d]`` (:class:`StackCache`). A state whose normaliser is 0 or whose
    ``||(u - p)_T||^2`` is at most ``thr`` (rounding) in-paints nothing.
    """
    ok = Pz > 0
    a = 1.0 / np.where(ok, Pz, 1.0)
    dT = Ptt * (zT * a[..., None] - 1.0)
    VT = np.einsum("...j,...j->...", dT, dT)
    VB = np.einsum("...d,...d->...", (a[..., None] * values - 1.0) ** 2, S)
    live = ok & (VT > thr)
    scale = np.where(live, 1.0 / np.sqrt(np.where(live, VT + VB, 1.0)), 0.0)
    return np.maximum(dT, 0.0) * scale[..., None]


class StackCache:
    """Per-run quantities of a layer stack that change only with ``q̂_B`` (module docstring).

    Args:
        ups: layers ``1..L`` (:class:`Up`); libs: libraries ``0..L-1`` (:class:`Lib`); runs: rows;
        values: the boundary values ``q̂_B`` can take (the prior and the task's ``q_B``); tables: keep the
        top layer's tables (exact top layer and a linear fit).
    """

    def __init__(
        self, ups: list[Up], libs: list[Lib], runs: int, values: np.ndarray, *, tables: bool
    ) -> None:
        self.ups, self.libs, self.want_tables = ups, libs, tables
        self.resize(runs, values)

    def resize(self, runs: int, values: np.ndarray) -> None:
        """Fresh (unfilled) arrays for ``runs`` rows and boundary values ``values``."""
        self.runs = runs
        self.values = np.unique(values)
        self.direct = self.values.size > MAX_VALUES
        D = 0 if self.direct else self.values.size
        self.nb = [np.zeros((runs, u.k)) for u in self.ups]
        self.S = [np.zeros((runs, u.k, D)) for u in self.ups]
        self.wB = [np.zeros((runs, lib.lib.k)) for lib in self.libs]
        top, kL = self.ups[-1], self.ups[-1].k
        self.top = np.zeros((runs, kL)) if top.G is not None else None
        below = self.ups[-2].k if len(self.ups) > 1 else 0
        self.tables = (
            self.want_tables and self.top is not None and not self.direct
            and runs * kL * (2 * kL + below) <= MAX_TABLE
        )  # fmt: skip
        if self.tables:
            self.tab_qT, self.tab_w = np.zeros((runs, kL, kL)), np.zeros((runs, kL, kL))
            self.tab_z = np.zeros((runs, kL, below)) if below else None
        self.q_hat: np.ndarray | None = None  # the q̂_B rows the cache was filled from

    def refresh(self, idx: np.ndarray, q_hat: np.ndarray, *, check: bool = True) -> None:
        """Recompute every cached quantity of runs ``idx`` from their rows of ``q_hat`` ``(runs, n_b)``
        (``check``: first make sure the row count and the value set still fit, else start afresh)."""
        if check and (q_hat.shape[0] != self.runs or not np.isin(q_hat[idx], self.values).all()):
            self.resize(q_hat.shape[0], np.concatenate([self.values, q_hat.ravel()]))
            idx = np.arange(q_hat.shape[0])
        if self.q_hat is None or self.q_hat.shape != q_hat.shape:
            self.q_hat = np.full(q_hat.shape, np.nan)
        q = q_hat[idx]
        self.q_hat[idx] = q
        # One mask per boundary value, shared by the layers.
        masks = [] if self.direct else [(q == v).astype(np.float64) for v in self.values]
        for j, u in enumerate(self.ups):
            self.nb[j][idx] = q @ u.P_TB.T
            if masks:
                S = np.empty((idx.size, u.k, len(masks)))
                for d, m in enumerate(masks):
                    S[:, :, d] = m @ u.PB2.T
                self.S[j][idx] = S
        for l, lib in enumerate(self.libs):
            self.wB[l][idx] = q @ lib.C
        if self.top is not None:
            self.top[idx] = q @ self.ups[-1].G.T
        self.tabulate(idx)

    def update(self, r: np.ndarray, b: np.ndarray, q_hat: np.ndarray) -> None:
        """Runs ``r`` (distinct) have just written ``q̂_B[r, b]`` into ``q_hat``: recompute the runs whose value
        changed. (Adding the changed column instead would cancel: after most exits are revealed, ``G q̂_B``
        would be ``G 1 - sum_b G e_b``, with the rounding of ``G 1`` in entries that should be ~1e-20.)"""
        changed = r[q_hat[r, b] != self.q_hat[r, b]]
        if changed.size:
            self.refresh(changed, q_hat, check=False)

    def tabulate(self, idx: np.ndarray) -> None:
        """The exact top layer's in-painting, fit and composition at every one of its states (runs ``idx``)."""
        if not self.tables or idx.size == 0:
            return
        L, up = len(self.ups) - 1, self.ups[-1]
        zT = self.top[idx]
        Pz = zT @ up.P_TT.T + self.nb[L][idx]
        q_T = paint(up.P_TT, zT[:, None, :], Pz, self.S[L][idx], self.values, up.thr)
        self.tab_qT[idx] = q_T
        self.tab_w[idx] = self.wB[L][idx][:, None, :] + q_T @ self.libs[L].pinv_T.T
        if self.tab_z is not None:
            self.tab_z[idx] = self.libs[L].compose(self.tab_w[idx])

    def stale(self, idx: np.ndarray, q_hat: np.ndarray) -> np.ndarray:
        """The runs among ``idx`` whose ``q̂_B`` row differs from the one the cache was filled from."""
        if self.q_hat is None or self.q_hat.shape != q_hat.shape:
            return idx
        return idx[np.any(q_hat[idx] != self.q_hat[idx], axis=1)]


def in_paint(
    up: Up, cache: StackCache, j: int, idx: np.ndarray, t: np.ndarray, zT: np.ndarray, q_hat: np.ndarray
) -> np.ndarray:
    """Eqn 4.6 at layer ``j`` (index into ``cache.ups``) for runs ``idx`` in states ``t`` (:func:`paint`)."""
    Ptt = up.P_TT[t]
    Pz = rowdot(Ptt, zT) + cache.nb[j][idx, t]
    if not cache.direct:
        return paint(Ptt, zT, Pz, cache.S[j][idx, t], cache.values, up.thr[t])
    ok = Pz > 0
    a = 1.0 / np.where(ok, Pz, 1.0)
    dT = Ptt * (zT * a[:, None] - 1.0)
    dB = up.P_TB[t] * (q_hat[idx] * a[:, None] - 1.0)
    VT = rowdot(dT, dT)
    live = ok & (VT > up.thr[t])
    scale = np.where(live, 1.0 / np.sqrt(np.where(live, VT + rowdot(dB, dB), 1.0)), 0.0)
    return np.maximum(dT, 0.0) * scale[:, None]


def in_paint_dense(up: Up, z: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eqn 4.6 from the layer's dense rows: ``z`` ``(m, k_j + n_b)`` over ``[T_j | B]``, belief ``b`` ``(m, k_j)``
    over its states (one-hot for ``read="entered"`` / ``"argmax"``, ``"soft"`` the belief itself: ``u - p``
    averaged over it, each state's ``u`` normalised by its own ``Pz``). The first release's arithmetic, plus
    the rounding guard of :data:`TAU`; used by :meth:`~hlmdp.agents.online.OnlineMLMDP.consult`."""
    Pz = z @ up.P.T
    ok = Pz > 0
    c = np.where(ok, b / np.where(ok, Pz, 1.0), 0.0)
    bp = b @ up.P
    diff = (c @ up.P) * z - np.where(ok.any(axis=1, keepdims=True), bp, 0.0)
    norm = np.linalg.norm(diff, axis=1, keepdims=True)
    k = up.k
    live = (norm > 0) & (
        np.linalg.norm(diff[:, :k], axis=1, keepdims=True)
        > TAU * np.linalg.norm(bp[:, :k], axis=1, keepdims=True)
    )
    return np.where(live, np.maximum(diff[:, :k], 0.0) / np.where(live, norm, 1.0), 0.0)


def fit_dense(lib: Lib, q_hat: np.ndarray, q_T: np.ndarray) -> np.ndarray:
    """Eqn 4.7 by the pseudo-inverse of the stacked rows ``[A_B; beta I]`` (the first release's arithmetic)."""
    top = q_hat if lib.Lam is None else q_hat @ lib.Lam.T
    return np.hstack([top, q_T if lib.beta == 1.0 else lib.beta * q_T]) @ lib.pinv.T


def learn_layer(
    up: Up,
    z_l: np.ndarray,
    nb: np.ndarray,
    q_hat: np.ndarray,
    r: np.ndarray,
    t: np.ndarray,
    t_next: np.ndarray,
    rate: np.ndarray,
    *,
    weighted: bool,
) -> None:
    """z-learning (Eqn 2.14) of a learned layer's estimate ``z_l`` ``(runs, k)`` on transitions ``t -> t_next``
    of runs ``r`` (distinct): ``t`` interior states, ``t_next`` indices into the layer's states ``[T | B]``.

    With ``weighted`` the target carries the importance weight ``p / u = sum_s' p z_l / z_l(t_next)`` of the
    layer's own controlled dynamics ``u ∝ p z_l`` (:func:`~hlmdp.agents.zlearning.update_target`); the
    boundary part of that sum is ``nb`` (``P_TB q̂_B``, cached).
    """
    zr = z_l[r]
    inside = t_next < up.k
    z_next = np.where(
        inside, zr[np.arange(r.size), np.minimum(t_next, up.k - 1)], q_hat[r, np.maximum(t_next - up.k, 0)]
    )
    target = up.q[t] * z_next
    if weighted:
        norm = rowdot(up.P_TT[t], zr) + nb[r, t]
        ok = (norm > 0) & (z_next > 0)
        wgt = np.ones_like(norm)
        np.divide(norm, z_next, out=wgt, where=ok)
        target = target * wgt
    z_l[r, t] += rate * (target - z_l[r, t])


_HL_KEY = 0x484C  # spawn key of the subtask-decision stream ("HL")


def child_stream(seed: SeedLike) -> np.random.Generator:
    """The subtask-decision stream: a child of ``seed`` that never touches (or mutates) the parent's stream.

    int or SeedSequence: the fixed child ``spawn_key + (0x484C,)`` (the same however many agents share the
    seed); Generator: ``Generator.spawn`` (advances only its spawn counter); None: fresh entropy.
    """
    if isinstance(seed, np.random.Generator):
        return seed.spawn(1)[0]
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(
            np.random.SeedSequence(
                seed.entropy, spawn_key=(*seed.spawn_key, _HL_KEY), pool_size=seed.pool_size
            )
        )
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_HL_KEY,)))

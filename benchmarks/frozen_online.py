"""FROZEN COPY (benchmarks only) of ``hlmdp/agents/online.py`` as of main 93f0444, before the cached,
successor-only consultation: the "today" side of ``bench_hierarchy``'s per-step rows. Do not edit or import
from the package; it is kept verbatim (imports aside) so that the ratio compares against the old code
(merged with main: ``train`` without ``quiet``, which main removed).

The online multitask LMDP (Alg. 2, Sec. 4.3) and the deep-hierarchy agent (Sec. 6.5, A.6), batched over runs.

Each run keeps (shapes for ``R`` runs, base layer with ``n_i`` interior / ``n_b`` boundary states and ``k``
subtasks):

* ``z`` ``(R, n_states)`` — the base estimate ``z^base``, learned by flat z-learning (the parent class);
* ``q_hat`` ``(R, n_b)`` — the boundary-reward estimate ``q̂_B``: the prior (optimistic ``1``, Alg. 2
  line 5) until a boundary state is entered, then the observed ``q_B(s')`` (Eqn 4.10);
* ``q_T`` ``(R, k)`` — the subtask rewards in-painted by the higher layer (Eqn 4.6), ``0`` at task start;
* ``w`` ``(R, k)`` — library weights refitted whenever ``q̂_B`` or ``q_T`` changes (Eqn 4.7);
* ``z_hl`` ``(R, n_states)`` — the library estimate: interior ``max(Z w, 0)`` (``Z`` the exact
  desirabilities of the library tasks, so ``Z w`` is the desirability of the composed task ``Q w``, Eqn 3.2),
  boundary ``q̂_B`` (by definition ``z_B = q_B``: the agent values an exit by what it knows of it, not by the
  library's blurred reconstruction ``Q w``, which would pull it into exits it has seen to be non-goals).
  Decision: the subtask rows of Eqn 4.7 (``Q_T = I``, the one-hot extensions of Sec. 4.2) shape ``w`` only;
  ``z_hl`` lives on base states.

Next states are drawn from ``u ∝ p * z_eff`` with the effective controller (Eqn 4.8 and the schedule the
text of Sec. 4.3 describes: the library guides first, the flat estimate takes over as it is learned)::

    narrative (default): z_eff = (1 - a) z_base + a z_hl     # a = learning rate: library first, flat at the end
    literal (Eqn 4.8, gamma = a): z_eff = a z_base + (1 - a) z_hl
    geometric (variant, not in the thesis): z_eff = z_base^(1 - a) * z_hl^a   # blend in value space

The ``geometric`` variant follows from one first principle: the controlled policy ``u ∝ p z`` is invariant
to a global scale of ``z``, so a blend of two estimates should be too. The arithmetic blend is not: the base
estimate starts at ``z = 1`` everywhere (A.2) while ``z_hl`` is a desirability of order ``q_I^distance``, so
the larger-magnitude term decides the policy whatever the weight. Blending values ``v = -log z`` linearly
(``v_eff = (1 - a) v_base + a v_hl``) is scale-free and keeps the narrative's schedule (library first,
flat at the end). ``z_hl`` is floored at ``1e-300`` so that a state the library rates 0 is not forbidden.

**Subtask transitions** (the augmented LMDP of Eqn 4.2, ``P_IT = alpha D``, rows renormalised) take no
time (Sec. 4.2): at each step a run first decides whether it enters a subtask state; if it does, the higher
layer is consulted (``q_T`` in-painted, ``w`` refitted, ``z_hl`` recomputed) and the run then makes its
ordinary move from the same base state under the updated ``z_eff`` (:meth:`OnlineMLMDP.consult`).
``consult`` says how the subtask entry
is decided (the thesis leaves it open; under the literal reading with ``q_T = 0`` and controlled dynamics a
subtask state is never entered):

* ``"passive"`` (default): with the passive probability ``sum_t P_IT[s, t] / (1 + sum_t P_IT[s, t])``;
* ``"every"``: at every step;
* ``"controlled"``: with the controlled probability, subtask state ``t`` valued at its current ``q_T[t]``
  (so with ``q_T = 0`` at task start the higher layer is never consulted and ``z_hl`` is the fit to ``q̂_B``).

**Consultation** (``read`` = how the higher layer's current state is read from base state ``s``):
``"entered"`` (default) the subtask state drawn from ``P_IT[s] / sum``, ``"argmax"`` its most likely one,
``"soft"`` the belief ``P_IT[s] / sum`` itself. The top layer is solved exactly under ``q̂_B`` (every layer's
boundary is the base boundary, :mod:`hlmdp.hierarchy`); going down, layer ``l``'s controlled minus passive
transition at its current state, ``d = u^l - p^l`` over its states ``[T_l | B]``, gives the subtask rewards of
layer ``l - 1``: ``q_T = max(d_T, 0) / ||d||`` (Eqn 4.6, ``mu = 1/||u - p||``); layer ``l - 1`` then fits its
library to ``[q̂_B; q_T]`` and its desirability ``[Z w; q̂_B]`` is passed down in turn (the deep agent). With one
layer this is the online MLMDP of Alg. 2.

``fit``: ``"plain"`` ``min ||[Q; I] w - [q̂_B; q_T]||`` (Eqn 4.7); ``"weighted"`` the boundary rows weighted by
``Lambda = (I - M)^{-1} N`` (Eqn 3.6, fit in desirability space: ``min ||[Z; I] w - [Lambda q̂_B; q_T]||``);
``"nnls"`` the plain problem with ``w >= 0`` (projected gradient, warm-started, ``nnls_iter`` steps).

Randomness: the flat learner's stream is the one of :class:`ZLearning` for the same ``seed``; the subtask
decisions draw from a separate child stream, so with ``library_weight=0`` the base agent's trajectory (and
curve) is exactly the flat agent's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import nnls

from hlmdp.agents.base import Curves, learning_rate, run_sequence
from hlmdp.agents.zlearning import ZLearning, update_target
from hlmdp.hierarchy import Hierarchy, Library, higher_layer
from hlmdp.lmdp import LMDP
from hlmdp.solvers import controlled
from hlmdp.tasks import task_basis

# Curves, ZLearning, learning_rate and run_sequence are re-exported for callers that import them from here.
__all__ = [
    "Curves",
    "DeepMLMDP",
    "OnlineMLMDP",
    "ZLearning",
    "expected_episode_steps",
    "geometric_blend",
    "learning_rate",
    "library_estimate",
    "run_sequence",
]

WEIGHTINGS = ("narrative", "literal", "geometric")
FITS = ("plain", "weighted", "nnls")
READS = ("entered", "argmax", "soft")
CONSULTS = ("passive", "every", "controlled")
HIGHER = ("exact", "learned")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def library_estimate(
    lm: LMDP, library: Library, q_hat_B: Any, q_T: Any = None, *, fit: str = "plain"
) -> np.ndarray:
    """The library estimate ``z_hl`` of one task (Eqn 4.7 then ``z = Z w``).

    Args:
        lm: the layer the library belongs to.
        library: its :class:`~hlmdp.hierarchy.Library`.
        q_hat_B: ``(n_boundary,)`` boundary-reward estimate.
        q_T: ``(k,)`` subtask rewards, or None to fit the boundary rows only (Eqn 3.3).
        fit: ``"plain"`` / ``"weighted"`` / ``"nnls"`` as in :class:`OnlineMLMDP`.

    Returns:
        ``(n_states,)`` ``[max(Z w, 0); q̂_B]``. With the full library (``Library.from_task_basis``) and
        the true ``q_B`` this is the exact ``z``.
    """
    _check_choice("fit", fit, FITS)
    q = lm.check_task(q_hat_B)
    if q.ndim != 1:
        raise ValueError(f"q_hat_B must be one task of shape ({lm.n_boundary},), got {q.shape}")
    rows_A, rows_b = [library.Q], [q]
    if fit == "weighted":
        rows_A, rows_b = [library.Z], [task_basis(lm) @ q]
    if q_T is not None:
        q_T = np.asarray(q_T, dtype=np.float64)
        if q_T.shape != (library.k,):
            raise ValueError(f"q_T must have shape ({library.k},), got {q_T.shape}")
        rows_A.append(np.eye(library.k))
        rows_b.append(q_T)
    A, b = np.vstack(rows_A), np.concatenate(rows_b)
    if fit == "nnls":
        w = nnls(A, b)[0]
    else:
        w = np.linalg.lstsq(A, b, rcond=None)[0]
    return np.concatenate([np.maximum(library.Z @ w, 0.0), q])


def geometric_blend(z: np.ndarray, z_lib: np.ndarray, lam: Any) -> np.ndarray:
    """``z^(1 - lam) * z_lib^lam`` with ``x^0 = 1`` also at ``x = 0`` (so ``0 * log 0`` is 0, not NaN).

    At ``lam = 1`` (the first epoch of the narrative schedule) a boundary the agent has seen to be a non-goal
    has ``z = 0``; its weight ``1 - lam`` is 0, so the blend there is ``z_lib``, not NaN (a NaN row would
    silently fall back to passive sampling).
    """
    lam = np.asarray(lam, dtype=np.float64)
    keep = 1.0 - lam
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(keep == 0, 0.0, keep * np.log(z))
        b = np.where(lam == 0, 0.0, lam * np.log(z_lib))
    return np.exp(a + b)


class _Layer:
    """Dense per-layer arrays for the consultation (all small: ``k_l x (k_l + n_b)``)."""

    def __init__(self, lm: LMDP, lib: Library | None, fit: str, has_subtask_rows: bool = True) -> None:
        self.lm = lm
        self.P = lm.P[: lm.n_interior].toarray()  # (n_l, n_l + n_b)
        self.lib = lib
        if lib is None:  # top layer: solved exactly
            self.G = task_basis(lm)  # (n_l, n_b)
            return
        k = lib.k
        # rows P_IT[s] / sum: the belief over the next layer's states from a state of this layer
        self.read = lib.P_IT / lib.P_IT.sum(axis=1, keepdims=True)
        tot = lib.P_IT.sum(axis=1)
        self.p_enter = tot / (1.0 + tot)  # passive probability of entering any subtask state
        self.Lam = task_basis(lm) if fit == "weighted" else None
        A_B = lib.Z if fit == "weighted" else lib.Q
        self.A = np.vstack([A_B, np.eye(k)])
        self.pinv = np.linalg.pinv(self.A)  # (k, rows)
        self.gram = self.A.T @ self.A
        self.lip = float(np.linalg.eigvalsh(self.gram).max())


_HL_KEY = 0x484C  # spawn key of the subtask-decision stream ("HL")


def _child_stream(seed: Any) -> np.random.Generator:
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


class OnlineMLMDP(ZLearning):
    """Online (and deep) multitask LMDP agents: ``runs`` independent runs advanced together.

    Args:
        lm: the base LMDP (must be ``hierarchy.layers[0]``'s shape).
        runs: number of independent runs.
        hierarchy: a :class:`~hlmdp.hierarchy.Hierarchy` (its depth sets shallow vs deep) or a single
            :class:`~hlmdp.hierarchy.Library` of ``lm`` (one layer; its higher layer is built here).
        seed: int | Generator | None.
        sampling, weighted, alpha0, decay: as :class:`ZLearning` (controlled sampling is what makes the
            library matter; ``weighted`` is the importance weight of the base update).
        weighting: ``"narrative"`` (default, the schedule of Sec. 4.3's text), ``"literal"`` (Eqn 4.8 with
            ``gamma = a``) or
            ``"geometric"`` (variant: the narrative schedule blended in value space, module docstring).
        prior: initial ``q̂_B`` for every boundary state (optimistic 1, Alg. 2).
        fit: ``"plain"`` | ``"weighted"`` | ``"nnls"``.
        read: ``"entered"`` | ``"argmax"`` | ``"soft"``.
        consult: ``"passive"`` | ``"every"`` | ``"controlled"``.
        library_weight: None (the schedule of ``weighting``) or a constant weight of ``z_hl`` in ``z_eff``
            (0 gives the flat agent exactly).
        nnls_iter: projected-gradient steps per ``"nnls"`` refit.
        nongoal: ``"terminate"`` (default, Alg. 2 line 13) or ``"continue"`` (a departure: a non-goal exit
            reveals its ``q_B``, the agent stays where it was, steps keep counting; :mod:`hlmdp.agents.zlearning`
            derives the bound "terminate" puts on any agent).
        higher: ``"exact"`` (default) or ``"learned"``, how the layers above the base are valued (below).

    **Higher layers.** ``"exact"``: at each consult the top layer is solved exactly under ``q̂_B`` and every
    layer in between takes the library composition ``[Z w; q̂_B]`` passed down from above. ``"learned"``:
    Sec. 5.4 says the agent "learns both a base layer controller, and a higher layer controller" (and Sec. 6.5
    extends this to every layer) but gives no algorithm; the decisions made here:

    * each layer ``l >= 1`` holds its own estimate ``z^l`` over its interior (subtask) states, reset to 1 at
      each task (appendix A.2), with boundary values ``q̂_B`` (its boundary is the base boundary);
    * its transitions are the ones the layer below produces: at each consultation every layer's current
      state is read (``read``; ``"soft"`` uses the belief's argmax) and the move from the layer's previous
      state in this episode to the new one is a transition of that layer (entering a subtask state of layer
      ``l`` is a transition of layer ``l``); entering a base boundary state ``b`` is a transition of every
      layer from its current state to ``b``;
    * the update is the base's z-learning (Eqn 2.14) with the same importance weight ``p^l / u^l``
      (``u^l ∝ p^l z^l`` the layer's own controlled dynamics, as if the layer below had followed it),
      the layer's ``q_T`` as the state reward, and the same learning rate (Eqn A.5, epochs of the task);
    * going down, the top layer is valued by its learned ``z^L``; every layer in between blends its learned
      ``z^l`` with the composition ``[Z w; q̂_B]`` from above under the base's ``weighting`` and schedule
      (each layer is to the one above what the base is to layer 1).

    Attributes (besides the parent's ``z``, ``epoch``): ``q_hat``, ``q_T``, ``w``, ``z_hl``, ``consults``
    (``(runs,)`` number of higher-layer consultations in the current task); with ``higher="learned"``,
    ``z_up[l - 1]`` ``(runs, k_l)`` the learned interior desirabilities of layer ``l``.
    """

    def __init__(
        self,
        lm: LMDP,
        runs: int,
        hierarchy: Hierarchy | Library,
        *,
        seed: Any = None,
        sampling: str = "controlled",
        weighted: bool = True,
        alpha0: float = 1.0,
        decay: float = 0.05,
        weighting: str = "narrative",
        prior: float = 1.0,
        fit: str = "plain",
        read: str = "entered",
        consult: str = "passive",
        library_weight: float | None = None,
        nnls_iter: int = 100,
        nongoal: str = "terminate",
        higher: str = "exact",
    ) -> None:
        self._higher = _check_choice("higher", higher, HIGHER)
        self._weighting = _check_choice("weighting", weighting, WEIGHTINGS)
        self._fit = _check_choice("fit", fit, FITS)
        self._read = _check_choice("read", read, READS)
        self._consult_mode = _check_choice("consult", consult, CONSULTS)
        if not (np.isfinite(prior) and 0 <= prior <= 1):
            raise ValueError(f"prior (initial q̂_B) must lie in [0, 1], got {prior}")
        if library_weight is not None and not 0 <= library_weight <= 1:
            raise ValueError(f"library_weight must be None or in [0, 1], got {library_weight}")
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
        super().__init__(
            lm,
            runs,
            seed=seed,
            sampling=sampling,
            weighted=weighted,
            alpha0=alpha0,
            decay=decay,
            nongoal=nongoal,
        )
        self._prior = float(prior)
        self._library_weight = library_weight
        self._nnls_iter = int(nnls_iter)
        self.hierarchy = hierarchy
        self._layers = [
            _Layer(L, lib, fit) for L, lib in zip(hierarchy.layers[:-1], hierarchy.libraries, strict=True)
        ]
        self._layers.append(_Layer(hierarchy.layers[-1], None, fit))
        # Separate stream for subtask decisions: the base trajectory stays the flat agent's under library_weight=0.
        self._rng_hl = _child_stream(seed)
        R, k = self.runs, hierarchy.libraries[0].k
        self._q_true = np.zeros(lm.n_boundary)
        self.q_hat = np.full((R, lm.n_boundary), self._prior)
        self.q_T = np.zeros((R, k))
        self.w = np.zeros((R, k))
        self.z_hl = np.zeros((R, lm.n_states))
        self.consults = np.zeros(R, dtype=np.int64)
        sizes = [L.lm.n_interior for L in self._layers[1:]]
        self.z_up = [np.ones((R, k_l)) for k_l in sizes] if higher == "learned" else []
        self._at = [np.full(R, -1, dtype=np.int64) for _ in self.z_up]  # each layer's state this episode

    @property
    def higher(self) -> str:
        """How the layers above the base are valued: ``"exact"`` or ``"learned"``."""
        return self._higher

    # ------------------------------------------------------------------------------- task set-up
    def set_task(self, q_B: Any, z0: Any = None) -> None:
        """New task: resets ``z`` (parent), ``q̂_B`` to the prior, ``q_T`` to 0 and refits ``z_hl``."""
        super().set_task(q_B, z0)
        self._q_true = self.lm.check_task(q_B)
        R = self.runs
        self.q_hat = np.full((R, self.lm.n_boundary), self._prior)
        self.q_T[:] = 0.0
        self.w[:] = 0.0
        self.consults[:] = 0
        for z_l, at in zip(self.z_up, self._at, strict=True):
            z_l[:] = 1.0
            at[:] = -1
        everyone = np.arange(R)
        self.w = self._fit_w(0, self.q_hat, self.q_T, self.w)
        self.z_hl[everyone] = self._compose(0, self.w, self.q_hat)

    # ------------------------------------------------------------------------------ the library
    def _fit_w(self, layer: int, q_hat: np.ndarray, q_T: np.ndarray, w0: np.ndarray) -> np.ndarray:
        L = self._layers[layer]
        top = q_hat @ L.Lam.T if self._fit == "weighted" else q_hat
        b = np.hstack([top, q_T])  # (m, rows)
        if self._fit != "nnls":
            return b @ L.pinv.T
        c = b @ L.A  # (m, k) = A^T b per run
        w = np.maximum(w0, 0.0)
        step = 1.0 / L.lip
        for _ in range(self._nnls_iter):
            w = np.maximum(w - step * (w @ L.gram - c), 0.0)
        return w

    def _compose(self, layer: int, w: np.ndarray, q_hat: np.ndarray) -> np.ndarray:
        lib = self._layers[layer].lib
        return np.hstack([np.maximum(w @ lib.Z.T, 0.0), q_hat])

    def _mix_weight(self, runs_idx: np.ndarray) -> np.ndarray:
        if self._library_weight is not None:
            return np.full(runs_idx.size, float(self._library_weight))
        a = learning_rate(self.epoch[runs_idx], self.alpha0, self.decay)
        return 1.0 - a if self._weighting == "literal" else a

    def effective_z(self, runs_idx: Any = None) -> np.ndarray:
        """``z_eff`` ``(m, n_states)`` of the given runs (all by default) under the current mixing weight."""
        idx = np.arange(self.runs) if runs_idx is None else np.asarray(runs_idx)
        lam = self._mix_weight(idx)[:, None]
        return self._blend(self.z[idx], self.z_hl[idx], lam)

    def _blend(self, z: np.ndarray, z_lib: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``z_eff`` of a learned estimate ``z`` and a library estimate ``z_lib`` (rows) at weights ``lam`` ``(m, 1)``."""
        if self._weighting == "geometric":
            return geometric_blend(z, np.maximum(z_lib, 1e-300), lam)
        return (1.0 - lam) * z + lam * z_lib

    def _read_state(self, belief: np.ndarray) -> np.ndarray:
        if self._read == "soft":
            return belief
        if self._read == "argmax":
            t = belief.argmax(axis=1)
        else:
            c = np.cumsum(belief, axis=1)
            t = (self._rng_hl.random(belief.shape[0])[:, None] * c[:, -1:] > c).sum(axis=1)
            t = np.minimum(t, belief.shape[1] - 1)
        out = np.zeros_like(belief)
        out[np.arange(belief.shape[0]), t] = 1.0
        return out

    def consult(self, idx: np.ndarray, s: np.ndarray) -> None:
        """Consult the higher layers for runs ``idx`` at base states ``s`` (Alg. 2, Eqn 4.6-4.7).

        Reads each layer's current state from ``s`` (``read``), solves the top layer under ``q̂_B``, and going
        down in-paints every lower layer's subtask rewards ``q_T`` (Eqn 4.6) and refits its library weights
        ``w`` (Eqn 4.7); the base layer's fit gives the new library estimate ``z_hl``. Updates ``q_T``,
        ``w``, ``z_hl`` and ``consults`` of those runs in place. The agent calls it whenever a run enters
        a subtask state (``consult``); calling it directly forces a consultation.

        Args:
            idx: ``(m,)`` run indices.
            s: ``(m,)`` the runs' base interior states.
        """
        layers = self._layers
        depth = len(layers) - 1
        beliefs = [None, self._read_state(layers[0].read[s])]
        for l in range(1, depth):
            beliefs.append(self._read_state(beliefs[l] @ layers[l].read))
        q_hat = self.q_hat[idx]
        if self.z_up:
            for l in range(1, depth + 1):
                t = beliefs[l].argmax(axis=1)
                prev = self._at[l - 1][idx]
                has = prev >= 0
                if has.any():
                    self._learn_layer(l, idx[has], prev[has], t[has])
                self._at[l - 1][idx] = t
            z = np.hstack([self.z_up[depth - 1][idx], q_hat])  # learned top-layer desirability
            lam = self._mix_weight(idx)[:, None]
        else:
            z = np.hstack([q_hat @ layers[depth].G.T, q_hat])  # exact top-layer desirability under q̂_B
        w = None
        for l in range(depth, 0, -1):
            P, b = layers[l].P, beliefs[l]
            Pz = z @ P.T  # (m, k_l): normalisers of u at each higher state
            ok = Pz > 0
            c = np.where(ok, b / np.where(ok, Pz, 1.0), 0.0)
            bp = b @ P
            diff = (c @ P) * z - np.where(ok.any(axis=1, keepdims=True), bp, 0.0)
            norm = np.linalg.norm(diff, axis=1, keepdims=True)
            k_l = layers[l].lm.n_interior
            q_T = np.where(norm > 0, np.maximum(diff[:, :k_l], 0.0) / np.where(norm > 0, norm, 1.0), 0.0)
            w0 = self.w[idx] if l == 1 else np.zeros((idx.size, k_l))
            w = self._fit_w(l - 1, q_hat, q_T, w0)
            if l > 1:
                z = self._compose(l - 1, w, q_hat)
                if self.z_up:
                    z = self._blend(np.hstack([self.z_up[l - 2][idx], q_hat]), z, lam)
        self.q_T[idx] = q_T
        self.w[idx] = w
        self.z_hl[idx] = self._compose(0, w, q_hat)
        self.consults[idx] += 1

    def _learn_layer(self, l: int, r: np.ndarray, t: np.ndarray, t_next: np.ndarray) -> None:
        """z-learning (Eqn 2.14) of layer ``l``'s estimate on transitions ``t -> t_next`` of runs ``r``.

        ``t`` interior states of layer ``l``; ``t_next`` indices into its states ``[T_l | B]``. The importance
        weight is ``p^l / u^l`` with ``u^l ∝ p^l z^l`` (:func:`~hlmdp.agents.zlearning.update_target`).
        """
        L = self._layers[l]
        z_l = self.z_up[l - 1]
        z_full = np.hstack([z_l[r], self.q_hat[r]])  # (m, k_l + n_b)
        P = L.P[t]  # (m, k_l + n_b)
        z_next = z_full[np.arange(r.size), t_next]
        target = update_target(
            P,
            z_full,
            z_next,
            L.lm.q_I[t],
            t_next,
            sampling=self.sampling,
            weighted=self.weighted,
            z_samp_next=z_next,
        )
        a = learning_rate(self.epoch[r], self.alpha0, self.decay)
        z_l[r, t] += a * (target - z_l[r, t])

    def train(self, epochs: int, max_steps: int, *, overlap: bool = False) -> Curves:
        """As :meth:`ZLearning.train`; ``overlap=True`` is refused with ``higher="learned"`` (the higher
        layers' transitions are tracked per episode)."""
        if overlap and self.z_up:
            raise ValueError("overlap=True is not supported with higher='learned'; use overlap=False")
        return super().train(epochs, max_steps, overlap=overlap)

    def _episode(self, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
        for at in self._at:  # every layer starts the episode nowhere: its first state is read at a consult
            at[:] = -1
        return super()._episode(max_steps)

    # ------------------------------------------------------------------------------------ hooks
    # Subtask entry rules, one per ``consult`` mode: which of the runs enter a subtask state at this step.
    def _enter_every(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        return np.ones(states.size, dtype=bool)

    def _enter_passive(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        return self._rng_hl.random(states.size) < self._layers[0].p_enter[states]

    def _enter_controlled(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        z_eff = self.effective_z(runs_idx)
        P = self.lm.P[states]  # (m, n_states) sparse
        base = np.asarray(P.multiply(z_eff).sum(axis=1)).ravel()
        sub = (self._layers[0].lib.P_IT[states] * self.q_T[runs_idx]).sum(axis=1)
        tot = base + sub
        p = np.where(tot > 0, sub / np.where(tot > 0, tot, 1.0), 0.0)
        return self._rng_hl.random(states.size) < p

    _ENTRY_RULES = {"passive": _enter_passive, "every": _enter_every, "controlled": _enter_controlled}

    def sampling_z(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        """``z_eff`` of the runs after consulting the higher layer for those entering a subtask state."""
        go = self._ENTRY_RULES[self._consult_mode](self, states, runs_idx)
        if go.any():
            self.consult(runs_idx[go], states[go])
        return self.effective_z(runs_idx)

    def on_transition(
        self, runs_idx: np.ndarray, s: np.ndarray, s_next: np.ndarray, alpha: np.ndarray
    ) -> None:
        n_i = self.lm.n_interior
        hit = s_next >= n_i
        if not hit.any():
            return
        r, b = runs_idx[hit], s_next[hit] - n_i
        self.q_hat[r, b] = self._q_true[b]  # Eqn 4.10
        for l, at in enumerate(self._at, start=1):  # a base exit is a transition of every learned layer
            prev = at[r]
            has = prev >= 0
            if has.any():
                self._learn_layer(l, r[has], prev[has], self._layers[l].lm.n_interior + b[has])
        self.w[r] = self._fit_w(0, self.q_hat[r], self.q_T[r], self.w[r])
        self.z_hl[r] = self._compose(0, self.w[r], self.q_hat[r])


#: The deep agent is the same execution model on a hierarchy of depth > 1 (preferences passed down layer by layer).
DeepMLMDP = OnlineMLMDP


def expected_episode_steps(lm: LMDP, z: Any, q_B: Any, max_steps: int) -> dict:
    """Expected episode length of the controller ``u ∝ p z`` under the experiments' metric.

    Starts uniform over interior states; an episode ending in a goal boundary (``q_B > 0``) after ``t``
    steps counts ``t``; a non-goal boundary or no boundary within ``max_steps`` counts ``max_steps``
    (appendix A.4). Exact (distribution propagated ``max_steps`` times), no sampling.

    Returns:
        dict with ``mean_steps`` and ``p_goal`` (probability of reaching a goal within ``max_steps``).
    """
    q_B = lm.check_task(q_B)
    U = controlled(lm.P, np.asarray(z, dtype=np.float64)).tocsr()
    n_i = lm.n_interior
    U_II, U_IB = U[:n_i, :n_i].T.tocsr(), U[:n_i, n_i:].T.tocsr()
    goal = q_B > 0
    d = np.full(n_i, 1.0 / n_i)
    total, p_goal = 0.0, 0.0
    for t in range(1, max_steps + 1):
        exits = U_IB @ d
        g = exits[goal].sum()
        total += t * g + max_steps * exits[~goal].sum()
        p_goal += g
        d = U_II @ d
    total += max_steps * d.sum()
    return {"mean_steps": float(total), "p_goal": float(p_goal)}

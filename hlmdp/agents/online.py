"""The online multitask LMDP (Alg. 2, Sec. 4.3) and the deep-hierarchy agent (Sec. 6.5, A.6), batched over runs.

Each run keeps the base estimate ``z`` (flat z-learning, the parent class), the boundary-reward estimate
``q̂_B`` (the prior, optimistic ``1`` by Alg. 2 line 5, until a boundary state is entered, then the observed
``q_B(s')``, Eqn 4.10), the subtask rewards ``q_T`` in-painted by the higher layer (Eqn 4.6, ``0`` at task
start), the library weights ``w`` (Eqn 4.7, refitted whenever ``q̂_B`` or ``q_T`` changes) and the library
estimate ``z_hl``: interior ``max(Z w, 0)`` (``Z`` the exact desirabilities of the library tasks, so ``Z w``
is the desirability of the composed task ``Q w``, Eqn 3.2), boundary ``q̂_B`` (by definition ``z_B = q_B``:
the agent values an exit by what it knows of it, not by the library's blurred ``Q w``, which would pull it
into exits it has seen to be non-goals). Decision: the subtask rows of Eqn 4.7 (``Q_T = I``, the one-hot
extensions of Sec. 4.2) shape ``w`` only; ``z_hl`` lives on base states.

Next states are drawn from ``u ∝ p * z_eff`` with the effective controller (Eqn 4.8 and the schedule the
text of Sec. 4.3 describes: the library guides first, the flat estimate takes over as it is learned)::

    narrative (default): z_eff = (1 - a) z_base + a z_hl     # a = learning rate: library first, flat at the end
    literal (Eqn 4.8, gamma = a): z_eff = a z_base + (1 - a) z_hl
    geometric (variant, not in the thesis): z_eff = z_base^(1 - a) * z_hl^a   # blend in value space
    evidence (the library in control): u = (1 - a_s) u_base + a_s u_hl,  a_s = 1 / (1 + c n_s)

The ``geometric`` variant follows from one first principle: the controlled policy ``u ∝ p z`` is invariant
to a global scale of ``z``, so a blend of two estimates should be too. The arithmetic blend is not: the base
estimate starts at ``z = 1`` everywhere (A.2) while ``z_hl`` is a desirability of order ``q_I^distance``, so
the larger-magnitude term decides the policy whatever the weight. Blending values ``v = -log z`` linearly is
scale-free and keeps the narrative's schedule. ``z_hl`` is floored at ``1e-300`` there, so that a state the
library rates 0 is not forbidden.

``evidence`` keeps the library in control until the base estimate has earned it, from two sentences of
Sec. 4.3. (i) "The agent acts under the influence of both the base policy and the higher layer policy in a
graded fashion": what is blended is the two *policies*, ``u_base ∝ p z_base`` and ``u_hl ∝ p z_hl``, each
normalised over the successors of the current state ``s``, so the weight decides and not the magnitude (in
unexplored states ``z_base ≈ 1`` outweighs ``z_hl ≈ q_I^distance`` in the arithmetic blend whatever the
weight: on the ring of 200 the library's share of the narrative's normaliser is 0.25 at epoch 4, its weight
0.8). (ii) "It is sufficient to set gamma to be equal to the learning rate alpha (however this is
determined)": the rate is Eqn A.5's form with the evidence at ``s`` in place of the epoch, ``a_s = 1 / (1 + c
n_s)``, ``n_s`` the base updates made at ``s`` in the current task and ``c`` = ``evidence_decay``. The hand-off
then happens state by state where the base estimate has been updated, not on a clock that also runs in
states never visited; and as ``n_s`` grows ``a_s -> 0``, so "the asymptotic solution is equal to the flat
implementation" still holds. ``library_weight`` (a constant ``a``) applies to this mixture too. Layers in
between of a learned stack blend as ``"narrative"``. A side with no desirable successor gives its weight to
the other.

**Subtask transitions** (the augmented LMDP of Eqn 4.2, ``P_IT = alpha D``, rows renormalised) take no
time (Sec. 4.2): at each step a run first decides whether it enters a subtask state (``consult``; the thesis
leaves it open): ``"passive"`` (default) with the passive probability ``sum_t P_IT[s, t] / (1 + sum_t
P_IT[s, t])``, ``"every"`` at every step, ``"controlled"`` with the controlled probability, subtask state
``t`` valued at its current ``q_T[t]`` (so with ``q_T = 0`` at task start the higher layer is never
consulted). If it does, the higher layer is consulted (:meth:`OnlineMLMDP.consult`) and the run then makes
its ordinary move from the same base state under the updated ``z_eff``.

**Consultation** (``read`` = how each layer's current state is read from the one below: ``"entered"``
(default) drawn from ``P_IT[s] / sum``, ``"argmax"`` its most likely state, ``"soft"`` the belief itself).
The top layer is solved exactly under ``q̂_B`` (every layer's boundary is the base boundary,
:mod:`hlmdp.hierarchy`); going down, layer ``l``'s controlled minus passive row at its current state,
``d = u^l - p^l`` over ``[T_l | B]``, gives the subtask rewards of layer ``l - 1``, ``q_T = max(d_T, 0) /
||d||`` (Eqn 4.6, ``mu = 1/||u - p||``); layer ``l - 1`` fits its library to ``[q̂_B; q_T]`` and its
desirability ``[Z w; q̂_B]`` is passed down in turn. With one layer this is Alg. 2. ``fit``: ``"plain"``
``min ||[Q; I] w - [q̂_B; q_T]||`` (Eqn 4.7); ``"weighted"`` the boundary rows weighted by ``Lambda =
(I - M)^{-1} N`` (Eqn 3.6: ``min ||[Z; I] w - [Lambda q̂_B; q_T]||``); ``"nnls"`` the plain problem with
``w >= 0`` (projected gradient, warm-started, ``nnls_iter`` steps).

**Rounding.** Where a layer's controlled and passive rows agree (``u = p``, e.g. a learned layer at
``z = 1``), ``u - p`` is rounding noise that ``mu = 1/||u - p||`` would scale to unit norm; such a state
in-paints ``q_T = 0`` (no preference, as Alg. 2 line 2 starts; :data:`hlmdp.agents._stack.TAU`).

**Cost.** What changes only with ``q̂_B`` (the exact top layer's solve and in-painting, the boundary parts
of every normaliser and fit) is cached per run and updated when a boundary state is revealed
(:mod:`hlmdp.agents._stack`); ``z_eff`` is formed only at the successors the agent draws from, and
``z_hl``, a function of ``w`` and ``q̂_B``, is materialised when the attribute is read.

**Underflow.** A library whose ``Z`` underflows to 0 (a long ring at the thesis' cost: ``Z`` decays by a
constant factor per step) carries ``log Z`` (:attr:`hlmdp.hierarchy.Library.log_Z`); under ``"evidence"``
training then scores the successors in log space, each state's scores divided by their largest
(:meth:`OnlineMLMDP._log_scores`): the mixed policies are normalised per state, so that scale changes
nothing where ``Z`` is representable and keeps a preference where ``Z w`` would be 0 at every successor.
The other weightings blend magnitudes and read the plain ``Z``; so do ``z_hl`` and :meth:`sampling_z`.

Randomness: the flat learner's stream is the one of :class:`ZLearning` for the same ``seed``; the subtask
decisions draw from a separate child stream, so with ``library_weight=0`` the base agent's trajectory (and
curve) is exactly the flat agent's.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.agents._consult import Consultation
from hlmdp.agents._stack import Lib, Options, SeedLike, StackCache, Up, as_hierarchy, child_stream
from hlmdp.agents.base import Curves, learning_rate
from hlmdp.agents.estimates import expected_episode_steps, geometric_blend, library_estimate
from hlmdp.agents.zlearning import ZLearning
from hlmdp.hierarchy import Hierarchy, Library
from hlmdp.lmdp import LMDP

__all__ = ["DeepMLMDP", "OnlineMLMDP", "expected_episode_steps", "geometric_blend", "library_estimate"]


class OnlineMLMDP(Consultation, ZLearning):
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
            ``gamma = a``), ``"geometric"`` (variant: the narrative schedule blended in value space) or
            ``"evidence"`` (the library in control: the normalised policies mixed at a per-state weight
            annealed on the base layer's updates there; module docstring).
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
        subtask_weight: weight ``beta`` of Eqn 4.7's subtask rows, ``min ||A_B w - b_B||^2 + beta^2 ||w -
            q_T||^2`` at every layer: 1 (default, Eqn 4.7 as printed) or ``"balanced"`` (the rows' mean
            curvature equal, so that a higher layer's plan moves the layer below; ``dw / dq_T`` is about
            0.5 where Eqn 4.7 as printed gives 0.03 to 0.002 on the ring,
            :func:`hlmdp.agents._stack.subtask_weight_of`).
        evidence_decay: ``c`` of ``weighting="evidence"`` (``a_s = 1 / (1 + c n_s)``; 0 keeps the library in
            control for good).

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

    Attributes (besides the parent's ``z``, ``epoch``): ``q_hat``, ``q_T``, ``w``, ``z_hl`` (materialised from
    ``w`` and ``q̂_B`` when read), ``consults`` (``(runs,)`` number of higher-layer consultations in the
    current task); with ``higher="learned"``, ``z_up[l - 1]`` ``(runs, k_l)`` the learned interior
    desirabilities of layer ``l``.
    """

    def __init__(
        self,
        lm: LMDP,
        runs: int,
        hierarchy: Hierarchy | Library,
        *,
        seed: SeedLike = None,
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
        subtask_weight: float | str = 1.0,
        evidence_decay: float = 1e-3,
    ) -> None:
        self._ready = False  # set_task during ZLearning.__init__ sets up only the parent
        self._opt = Options(
            weighting, fit, read, consult, higher, float(prior), library_weight, int(nnls_iter), subtask_weight,
            evidence_decay,
        )  # fmt: skip
        hierarchy = as_hierarchy(lm, hierarchy)
        super().__init__(
            lm, runs, seed=seed, sampling=sampling, weighted=weighted, alpha0=alpha0, decay=decay,
            nongoal=nongoal,
        )  # fmt: skip
        self._prior = self._opt.prior
        self._build_stack(hierarchy)
        # Separate stream for subtask decisions: the base trajectory stays the flat agent's under library_weight=0.
        self._rng_hl = child_stream(seed)
        self._allocate()
        self._ready = True
        if self.q_B is not None:
            self.set_task(self.q_B)

    def _build_stack(self, hierarchy: Hierarchy) -> None:
        """The dense per-layer arrays of ``hierarchy`` (:class:`~hlmdp.agents._stack.Lib`, ``Up``)."""
        self.hierarchy = hierarchy
        opt = self._opt
        self._libs = [
            Lib(L, lib, opt.fit, opt.subtask_weight)
            for L, lib in zip(hierarchy.layers[:-1], hierarchy.libraries, strict=True)
        ]
        depth = hierarchy.depth
        self._ups = [
            Up(L, top=j == depth and opt.higher == "exact") for j, L in enumerate(hierarchy.layers[1:], 1)
        ]
        self._Zext = np.vstack(  # z_hl = max(Zext w, 0) + q_ext
            [self._libs[0].Z, np.zeros((self.lm.n_boundary, self._libs[0].lib.k))]
        )
        self._tables = opt.higher == "exact" and opt.fit != "nnls" and opt.read != "soft"
        log_Z = self._libs[0].lib.log_Z  # a library whose Z underflows: "evidence" scores in log space
        self._logZext = (
            np.vstack([log_Z, np.full((self.lm.n_boundary, log_Z.shape[1]), -np.inf)])
            if log_Z is not None and opt.weighting == "evidence"
            else None
        )

    def _allocate(self) -> None:
        """Per-run state at task start (no task yet): ``q̂_B`` at the prior, ``q_T = w = 0``, the caches."""
        R, k = self.runs, self._libs[0].lib.k
        self._q_true = np.zeros(self.lm.n_boundary)
        self._reset_q_hat()
        self.q_T = np.zeros((R, k))
        self.w = np.zeros((R, k))
        self.z_hl = np.zeros((R, self.lm.n_states))
        self.consults = np.zeros(R, dtype=np.int64)
        self.z_up = [np.ones((R, u.k)) for u in self._ups] if self._opt.higher == "learned" else []
        self._at = [np.full(R, -1, dtype=np.int64) for _ in self.z_up]  # each layer's state this episode
        self._cache = StackCache(self._ups, self._libs, R, np.array([self._prior]), tables=self._tables)
        self._training = False
        self._ensure_rates(256)
        evidence = self._opt.weighting == "evidence"
        self.visits = np.zeros((R, self.lm.n_interior), dtype=np.int64) if evidence else None

    @property
    def higher(self) -> str:
        """How the layers above the base are valued: ``"exact"`` or ``"learned"``."""
        return self._opt.higher

    @property
    def z_hl(self) -> np.ndarray:
        """``(runs, n_states)`` library estimate ``[max(Z w, 0); q̂_B]`` (Eqn 3.2), materialised on access.

        Writing into the returned array changes :meth:`effective_z` until the runs' next refit; training scores
        successors from ``w`` and ``q̂_B`` directly."""
        stale = np.flatnonzero(~self._fresh)
        if stale.size:
            self._z_hl[stale] = np.hstack([self._libs[0].compose(self.w[stale]), self.q_hat[stale]])
            self._fresh[stale] = True
        return self._z_hl

    @z_hl.setter
    def z_hl(self, value: np.ndarray) -> None:
        self._z_hl = np.asarray(value, dtype=np.float64)
        self._fresh = np.ones(self._z_hl.shape[0], dtype=bool)

    # ------------------------------------------------------------------------------- task set-up
    def set_task(self, q_B: ArrayLike, z0: ArrayLike | None = None) -> None:
        """New task: resets ``z`` (parent), ``q̂_B`` to the prior, ``q_T`` to 0 and refits ``z_hl``."""
        super().set_task(q_B, z0)
        if not self._ready:
            return
        self._q_true = self.lm.check_task(q_B)
        R, k = self.runs, self._libs[0].lib.k
        self._reset_q_hat()
        self.q_T = np.zeros((R, k))
        self.consults = np.zeros(R, dtype=np.int64)
        if self.visits is not None:
            self.visits[:] = 0
        for z_l, at in zip(self.z_up, self._at, strict=True):
            z_l[:] = 1.0
            at[:] = -1
        everyone = np.arange(R)
        values = np.append(self._q_true, self._prior)
        self._cache = StackCache(self._ups, self._libs, R, values, tables=self._tables)
        self._cache.refresh(everyone, self.q_hat)
        self.w = self._fit_w(0, everyone, self.q_T, np.zeros((R, k)))
        self.z_hl = np.zeros((R, self.lm.n_states))
        self._fresh[:] = False

    def _reset_q_hat(self) -> None:
        """``q̂_B`` at the prior, as the boundary block of ``_q_ext`` ``(runs, n_states)`` (interior 0), so that
        the library estimate at any successor is ``max(Zext w, 0) + q_ext`` (one gather)."""
        n_i = self.lm.n_interior
        self._q_ext = np.zeros((self.runs, self.lm.n_states))
        self._q_ext[:, n_i:] = self._prior
        self.q_hat = self._q_ext[:, n_i:]

    def _ensure_rates(self, epochs: int) -> None:
        """Tables over epochs ``0..epochs-1`` of the learning rate (Eqn A.5) and the mixing weight."""
        if getattr(self, "_rate_tab", np.zeros(0)).size >= epochs:
            return
        self._rate_tab = learning_rate(np.arange(epochs), self.alpha0, self.decay)
        self._lam_tab = 1.0 - self._rate_tab if self._opt.weighting == "literal" else self._rate_tab

    def _rates(self, idx: np.ndarray) -> np.ndarray:
        """Learning rates (Eqn A.5) of runs ``idx``: the same numbers as :func:`learning_rate`, one gather."""
        if not self._training:  # train() has sized the tables for every epoch it runs
            self._ensure_rates(2 * int(self.epoch.max(initial=0)) + 2)
        return self._rate_tab[self.epoch[idx]]

    def _mix_weight(self, runs_idx: np.ndarray) -> np.ndarray:
        if self._opt.library_weight is not None:
            return np.full(runs_idx.size, float(self._opt.library_weight))
        return self._lam_tab[self.epoch[runs_idx]]  # covered by _ensure_rates (train, consult)

    def effective_z(self, runs_idx: ArrayLike | None = None) -> np.ndarray:
        """``z_eff`` ``(m, n_states)`` of the given runs (all by default) under the current mixing weight.

        Raises:
            ValueError: with ``weighting="evidence"`` (a mixture of policies, one per source state: use
                :meth:`sampling_z`).
        """
        if self._opt.weighting == "evidence":
            raise ValueError(
                "weighting='evidence' mixes policies per source state: use sampling_z(states, runs)"
            )
        idx = np.arange(self.runs) if runs_idx is None else np.asarray(runs_idx)
        self._rates(idx)
        lam = self._mix_weight(idx)[:, None]
        return self._blend(self.z[idx], self.z_hl[idx], lam)

    def _blend(self, z: np.ndarray, z_lib: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``z_eff`` of a learned estimate ``z`` and a library estimate ``z_lib`` at weights ``lam`` (broadcast)."""
        if self._opt.weighting == "geometric":
            return geometric_blend(z, np.maximum(z_lib, 1e-300), lam)
        return (1.0 - lam) * z + lam * z_lib

    def train(self, epochs: int, max_steps: int, *, overlap: bool = False) -> Curves:
        """As :meth:`ZLearning.train`; ``overlap=True`` is refused with ``higher="learned"`` (the higher
        layers' transitions are tracked per episode)."""
        if overlap and self.z_up:
            raise ValueError("overlap=True is not supported with higher='learned'; use overlap=False")
        if self.has_task:  # q̂_B may have been written from outside since the last call
            if self.q_hat.base is not self._q_ext or self._q_ext.shape[0] != self.q_hat.shape[0]:
                q = np.array(self.q_hat, dtype=np.float64)
                self._reset_q_hat()
                self.q_hat[:] = q
            self._cache.refresh(np.arange(self.runs), self.q_hat)
        self._ensure_rates(int(self.epoch.max(initial=0)) + epochs + 1)
        self._training = True
        try:
            return super().train(epochs, max_steps, overlap=overlap)
        finally:
            self._training = False

    def _episode(self, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
        for at in self._at:  # every layer starts the episode nowhere: its first state is read at a consult
            at[:] = -1
        return super()._episode(max_steps)

    # ------------------------------------------------------------------------------------ hooks
    # Subtask entry rules, one per ``consult`` mode: which of the runs enter a subtask state at this step.
    def _enter_every(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        return np.ones(states.size, dtype=bool)

    def _enter_passive(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        return self._rng_hl.random(states.size) < self._libs[0].p_enter[states]

    def _enter_controlled(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        z_eff = self.effective_z(runs_idx)
        P = self.lm.P[states]  # (m, n_states) sparse
        base = np.asarray(P.multiply(z_eff).sum(axis=1)).ravel()
        sub = (self._libs[0].lib.P_IT[states] * self.q_T[runs_idx]).sum(axis=1)
        tot = base + sub
        p = np.where(tot > 0, sub / np.where(tot > 0, tot, 1.0), 0.0)
        return self._rng_hl.random(states.size) < p

    _ENTRY_RULES = {"passive": _enter_passive, "every": _enter_every, "controlled": _enter_controlled}

    def sampling_z(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        """``z_eff`` of the runs after consulting the higher layer for those entering a subtask state
        (``"evidence"``: the mixture ``(1 - a_s) z_base / N_base + a_s z_hl / N_hl`` at each run's state)."""
        go = self._ENTRY_RULES[self._opt.consult](self, states, runs_idx)
        if go.any():
            self.consult(runs_idx[go], states[go])
        if self._opt.weighting != "evidence":
            return self.effective_z(runs_idx)
        P = self.lm.P[states]  # (m, n_states) sparse
        zb, zl = self.z[runs_idx], self.z_hl[runs_idx]
        Nb, Nl = (np.asarray(P.multiply(v).sum(axis=1)).ravel() for v in (zb, zl))
        return self._mixture(
            zb, zl, Nb[:, None], Nl[:, None], self._evidence_weight(states, runs_idx)[:, None]
        )

    def _successor_z(self, s: np.ndarray, idx: np.ndarray, nb: np.ndarray, row: np.ndarray) -> np.ndarray:
        """:meth:`sampling_z` at the successors ``nb`` ``(K, m)`` only: the blend of Eqn 4.8 is elementwise."""
        go = self._ENTRY_RULES[self._opt.consult](self, s, idx)
        if go.any():
            self._consult(idx[go], s[go])
        if self._opt.weighting == "evidence":
            return self._score_evidence(s, idx, nb, row)
        return self._score(idx, nb, row)

    def _score(self, idx: np.ndarray, nb: np.ndarray, row: np.ndarray) -> np.ndarray:
        """``z_eff`` of runs ``idx`` at states ``nb`` ``(K, m)`` (``row = idx * n_states``), from ``w``, ``q̂_B``."""
        at = row + nb
        z_lib = np.maximum(np.einsum("kmj,mj->km", self._Zext[nb], self.w[idx]), 0.0)
        z_lib += self._q_ext.reshape(-1)[at]  # boundary successors: q̂_B (interior: + 0)
        return self._blend(self.z.reshape(-1)[at], z_lib, self._mix_weight(idx)[None, :])

    def _score_evidence(self, s: np.ndarray, idx: np.ndarray, nb: np.ndarray, row: np.ndarray) -> np.ndarray:
        """:meth:`_score` under ``"evidence"``: the policy mixture at the successors ``nb`` of states ``s``."""
        at = row + nb
        if self._logZext is None:
            z_lib = np.maximum(np.einsum("kmj,mj->km", self._Zext[nb], self.w[idx]), 0.0)
            z_lib += self._q_ext.reshape(-1)[at]
        else:
            z_lib = self._log_scores(idx, nb, at)
        z = self.z.reshape(-1)[at]
        pr = np.take(self._tables_T[1], s, axis=1)  # (K, m) passive probabilities of the successors
        Nb, Nl = np.einsum("km,km->m", pr, z), np.einsum("km,km->m", pr, z_lib)
        return self._mixture(z, z_lib, Nb, Nl, self._evidence_weight(s, idx))

    def _log_scores(self, idx: np.ndarray, nb: np.ndarray, at: np.ndarray) -> np.ndarray:
        """``z_lib`` at the successors ``nb`` ``(K, m)`` from the library's ``log Z`` (Eqn 3.2 in log space,
        :func:`hlmdp.tasks.signed_log_compose`), each column divided by its largest entry: the normalised
        policy ``u_hl`` of :meth:`_mixture` is unchanged by that per-state scale, and a library whose ``Z``
        underflows still tells the successors apart. Boundary successors: ``log q̂_B``."""
        w = self.w[idx]
        with np.errstate(divide="ignore"):
            e = self._logZext[nb] + np.log(np.abs(w))[None]  # (K, m, k)
            c = e.max(axis=2, keepdims=True)
            c = np.where(np.isfinite(c), c, 0.0)
            y = np.einsum("kmj,mj->km", np.exp(e - c), np.sign(w))
            lz = np.where(y > 0, np.log(np.where(y > 0, y, 1.0)) + c[..., 0], -np.inf)
            lz = np.where(nb >= self.lm.n_interior, np.log(self._q_ext.reshape(-1)[at]), lz)
        top = lz.max(axis=0)
        return np.exp(lz - np.where(np.isfinite(top), top, 0.0))

    def _evidence_weight(self, s: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """``a_s = 1 / (1 + c n_s)`` per run (``library_weight`` when set), module docstring."""
        if self._opt.library_weight is not None:
            return np.full(idx.size, float(self._opt.library_weight))
        return 1.0 / (1.0 + self._opt.evidence_decay * self.visits[idx, s])

    @staticmethod
    def _mixture(
        z: np.ndarray, z_lib: np.ndarray, Nb: np.ndarray, Nl: np.ndarray, a: np.ndarray
    ) -> np.ndarray:
        """``(1 - a) z / Nb + a z_lib / Nl`` (broadcast): ``p`` times it is the mixture of the two normalised
        policies. A side whose normaliser is 0 (no desirable successor) gives its weight to the other."""
        a = np.where(Nl > 0, np.where(Nb > 0, a, 1.0), 0.0)
        return (1.0 - a) * z / np.where(Nb > 0, Nb, 1.0) + a * z_lib / np.where(Nl > 0, Nl, 1.0)

    def on_transition(
        self, runs_idx: np.ndarray, s: np.ndarray, s_next: np.ndarray, alpha: np.ndarray
    ) -> None:
        if self.visits is not None:  # the evidence of "evidence": base updates at s in this task
            self.visits[runs_idx, s] += 1
        n_i = self.lm.n_interior
        hit = s_next >= n_i
        if not hit.any():
            return
        r, b = runs_idx[hit], s_next[hit] - n_i
        self.q_hat[r, b] = self._q_true[b]  # Eqn 4.10
        if self._training:  # only this method writes q̂_B while training: add the change to the caches
            self._cache.update(r, b, self.q_hat)
        else:
            changed = self._cache.stale(r, self.q_hat)
            if changed.size:
                self._cache.refresh(changed, self.q_hat)
        for l, at in enumerate(self._at, start=1):  # a base exit is a transition of every learned layer
            prev = at[r]
            has = prev >= 0
            if has.any():
                self._learn_layer(l, r[has], prev[has], self._ups[l - 1].k + b[has])
        self.w[r] = self._fit_w(0, r, self.q_T[r], self.w[r] if self._opt.fit == "nnls" else None)
        self._fresh[r] = False


#: The deep agent is the same execution model on a hierarchy of depth > 1 (preferences passed down layer by layer).
DeepMLMDP = OnlineMLMDP

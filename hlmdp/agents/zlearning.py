"""Batched flat z-learning (Eqn 2.14, Alg. 1) on an LMDP: ``R`` independent runs advanced together in numpy.

Conventions (thesis Sec. 2.2): states are interior first, ``P[s, s']`` row-stochastic, ``q = exp(r)``; the
learned estimate is ``z[r, s]`` of shape ``(runs, n_states)``. Each epoch is one episode per run: it starts
at a uniformly random interior state and ends on entering any boundary state or after ``max_steps``
transitions. Entering a boundary with ``q_B = 0`` (a non-goal) counts as ``max_steps`` (appendix A.4).

The update on a transition ``s -> s'`` (Eqn 2.14; Alg. 1 line 8 prints alpha and 1-alpha swapped, which
would weight the old estimate by the learning rate):

    z[s] <- (1 - a) z[s] + a * w * q_I[s] * z[s']

with ``a = alpha0 / (1 + decay * epoch)`` (Eqn A.5) and ``w`` Todorov's importance weight
``p(s'|s) / u(s'|s)`` when the next state was drawn from the controlled dynamics ``u ∝ p * z_sampling``
(``weighted=True``, the default), or ``w = 1`` (the literal Alg. 1 update, ``weighted=False``, whose fixed
point is *not* the optimal ``z``; see :func:`update_target`). On entering boundary ``b`` its true value
``q_B[b]`` is revealed and stored, ``z[b] := q_B[b]``, before the update uses it.

**Episode protocol** (``nongoal``). ``"terminate"`` (the default, Alg. 2 line 13 "Terminate at boundary
states", appendix A.4): entering any boundary state ends the episode; a non-goal exit counts as ``max_steps``.
``"continue"`` (a departure from Alg. 2): entering a non-goal boundary (``q_B = 0``) reveals its value and
updates ``z`` as above, but the agent stays at the state it left and the episode goes on, every attempted
step counting; only a goal boundary (``q_B > 0``) ends it (``steps`` = steps until the goal, ``max_steps``
if none is reached). Under "terminate", with the optimistic prior ``q̂_B = 1`` of Alg. 2 line 5, every
unseen exit looks like the goal, so any agent discovers the non-goal exits at most one per episode. With
``n_b`` exits, one goal and ``E`` epochs per task, an ideal agent that tries a new exit each episode finds the
goal at episode ``G`` uniform on ``1..n_b`` (it cannot tell the exits apart before entering them), succeeds
in ``max(0, E - G + 1)`` episodes, i.e. a success rate of ``E (E + 1) / (2 n_b E) = (E + 1) / (2 n_b)`` for
``E <= n_b``, and every failed episode costs ``max_steps``. On the ring (``n_b = 200``, ``E = 150``,
``max_steps = 1000``) that is 37.75% success and about ``0.6225 * 1000 + 0.3775 * 108.4 ≈ 663`` steps per
epoch (108: the optimal mean episode length from a uniform start; the goal-finding episode itself is
longer), whatever the agent's library. "continue" lifts this bound.

By default runs within an epoch step in lockstep; a finished run leaves the active set (the arrays are
compressed), so the cost is proportional to the agent-steps actually taken plus a small overhead per time
step. ``train(..., overlap=True)`` lets each run start its next episode as soon as its last one ended.
Next states are drawn by inverse CDF from padded successor tables built once from the CSR ``P``, with one
uniform per run and step; ``self.z`` is updated in place (kept C-contiguous).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.agents.base import BatchedLearner, Curves, learning_rate, padded_rows
from hlmdp.lmdp import LMDP
from hlmdp.utils import progress

__all__ = ["ZLearning", "update_target"]

SAMPLING = ("controlled", "passive")
NONGOAL = ("terminate", "continue")


def update_target(
    prob: np.ndarray,
    z_samp: np.ndarray,
    z_next: np.ndarray,
    q_s: np.ndarray,
    k: np.ndarray,
    *,
    sampling: str = "controlled",
    weighted: bool = True,
    norm: np.ndarray | None = None,
    z_samp_next: np.ndarray | None = None,
) -> np.ndarray:
    """The z-learning target ``w * q_s * z(s')`` for a batch of sampled transitions.

    Args:
        prob: ``(m, K)`` passive probabilities of each state's successors.
        z_samp: ``(m, K)`` sampling desirability of those successors (the ``u ∝ p * z_samp`` that drew ``s'``).
        z_next: ``(m,)`` learned ``z(s')`` of the drawn successor (boundary values already revealed).
        q_s: ``(m,)`` ``q_I`` of the current states.
        k: ``(m,)`` column of the drawn successor.
        sampling: ``"controlled"`` or ``"passive"``.
        weighted: apply Todorov's weight ``p(s'|s) / u(s'|s) = sum_k p_k z_samp_k / z_samp(s')``.
        norm, z_samp_next: optional precomputed ``sum_k p_k z_samp_k`` ``(m,)`` and ``z_samp(s')`` ``(m,)``
            (the batched agent has them from the draw); computed from ``prob``, ``z_samp``, ``k`` if omitted.

    Returns:
        ``(m,)`` targets. Rows whose successors all have ``z_samp = 0`` were drawn passively (weight 1).
        With ``weighted`` the expectation over ``u`` equals ``q_s * sum_k p_k z(k)`` -- the Bellman backup --
        so the true ``z`` is the fixed point; unweighted it is ``q_s * sum_k u_k z(k)``, biased to ``z``'s peaks.
    """
    target = q_s * z_next
    if sampling == "controlled" and weighted:
        if norm is None:
            norm = np.sum(prob * z_samp, axis=1)
        zs = np.take_along_axis(z_samp, k[:, None], axis=1)[:, 0] if z_samp_next is None else z_samp_next
        ok = (norm > 0) & (zs > 0)
        w = np.ones_like(norm)
        np.divide(norm, zs, out=w, where=ok)
        target = target * w
    return target


def _cumsum_rows(w: np.ndarray) -> np.ndarray:
    """Cumulative sum over axis 0 of a short-and-wide ``(K, m)`` array (row adds beat ``np.cumsum`` here)."""
    c = w.copy()
    for j in range(1, c.shape[0]):
        c[j] += c[j - 1]
    return c


class ZLearning(BatchedLearner):
    """``runs`` independent z-learning runs on one LMDP, advanced together in numpy (flat agent, Eqn 2.14).

    Args:
        lm: the LMDP (its ``P`` and ``q_I``; the task comes from :meth:`set_task`, default ``lm.q_B`` when
            it has a goal).
        runs: number of independent runs ``R``.
        seed: ``int | Generator | None``; one stream drives every draw, so the same seed gives the same curves.
        sampling: ``"controlled"`` -- next state drawn from ``u ∝ p * z_sampling`` (the agent acts on its
            estimate, Eqn 2.13); ``"passive"`` -- drawn from ``p``.
        weighted: with controlled sampling, multiply the update by ``p(s'|s) / u(s'|s)`` (the default: the
            importance weight that makes the optimal ``z`` the fixed point, :func:`update_target`);
            ``False`` is the literal Alg. 1 update.
        alpha0, decay: learning-rate schedule of Eqn A.5.
        nongoal: ``"terminate"`` (default, Alg. 2 line 13) or ``"continue"`` (a non-goal exit reveals its value
            and the agent stays where it was; module docstring).

    Attributes:
        z: ``(runs, n_states)`` current estimates; interior learned, boundary as observed.
        epoch: ``(runs,)`` epochs since the current task started (drives the learning rate).
        q_B: ``(n_boundary,)`` the current task (``None`` before one is set).
        agent_steps: total transitions taken so far (all runs).
    """

    label = "z-learning"
    task_argument = "q_B"

    def __init__(
        self,
        lm: LMDP,
        runs: int,
        *,
        seed: int | np.random.Generator | None = None,
        sampling: str = "controlled",
        weighted: bool = True,
        alpha0: float = 1.0,
        decay: float = 0.05,
        nongoal: str = "terminate",
    ) -> None:
        if not isinstance(lm, LMDP):
            raise TypeError(f"lm must be an hlmdp.LMDP, got {type(lm).__name__}")
        super().__init__(runs, seed=seed, alpha0=alpha0, decay=decay)
        if sampling not in SAMPLING:
            raise ValueError(f"sampling must be one of {SAMPLING}, got {sampling!r}")
        if not isinstance(weighted, bool | np.bool_):
            raise TypeError(f"weighted must be a bool, got {type(weighted).__name__}")
        if nongoal not in NONGOAL:
            raise ValueError(f"nongoal must be one of {NONGOAL}, got {nongoal!r}")
        self.nongoal = nongoal
        self.lm = lm
        self.sampling = sampling
        self.weighted = bool(weighted)
        self.n_interior = lm.n_interior
        self.n_states = lm.n_states
        self.nbr, self.prob = padded_rows(lm.P, np.arange(lm.n_interior))
        self.q_I = np.array(lm.q_I)
        self._tables_T = (np.ascontiguousarray(self.nbr.T), np.ascontiguousarray(self.prob.T))
        self.z = np.ones((self.runs, self.n_states))
        self.q_B: np.ndarray | None = None
        self._q_full: np.ndarray | None = None
        if np.any(lm.q_B > 0):
            self.set_task(lm.q_B)

    # ------------------------------------------------------------------------------------ tasks
    def set_task(self, q_B: ArrayLike, z0: ArrayLike | None = None) -> None:
        """Start a new task.

        Args:
            q_B: ``(n_boundary,)`` true boundary reward, revealed state by state on entering the boundary.
            z0: ``None`` -> ones over all states (appendix A.2); ``(n_states,)`` shared by all runs, or
                ``(runs, n_states)`` one per run. Copied. Its boundary part is the prior until observed.

        The epoch counter is reset to 0 (the learning rate returns to ``alpha0``).
        """
        q_B = self.lm.check_task(q_B)
        if q_B.ndim != 1:
            raise ValueError(f"set_task takes one task q_B of shape ({self.lm.n_boundary},), got {q_B.shape}")
        if not np.any(q_B > 0):
            raise ValueError("q_B has no goal (all zero): every episode would fail")
        z = self.per_run(z0, (self.n_states,), 1.0, "z0")
        if not np.all(np.isfinite(z)) or np.any(z < 0):
            raise ValueError("z0 must be finite and non-negative (z = exp(-v))")
        self.q_B = q_B
        self._q_full = np.concatenate([self.q_I, q_B])
        self.z = z
        self.epoch = np.zeros(self.runs, dtype=np.int64)

    @property
    def has_task(self) -> bool:
        return self.q_B is not None

    # ------------------------------------------------------------------------------------ hooks
    def sampling_z(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        """Desirability used to draw next states for the given runs: ``(len(runs_idx), n_states)``.

        Default ``self.z[runs_idx]`` (the fast path gathers from ``self.z`` directly when this is not
        overridden); online agents return their effective ``z``.
        """
        return self.z[runs_idx]

    def _successor_z(self, s: np.ndarray, idx: np.ndarray, nb: np.ndarray, row: np.ndarray) -> np.ndarray:
        """``(K, m)`` sampling desirability of the successors ``nb`` ``(K, m)`` of states ``s`` for runs ``idx``
        (``row = idx * n_states``): :meth:`sampling_z` read at the successors. A subclass that can score the
        successors without a full ``(m, n_states)`` row overrides this."""
        if type(self).sampling_z is ZLearning.sampling_z:
            return self.z.reshape(-1)[row + nb]
        return np.take_along_axis(self.sampling_z(s, idx), nb.T, axis=1).T

    def on_transition(
        self, runs_idx: np.ndarray, s: np.ndarray, s_next: np.ndarray, alpha: np.ndarray
    ) -> None:
        """Called after each batched update with the active runs, states, next states and rates (no-op)."""

    # --------------------------------------------------------------------------------- training
    def train(self, epochs: int, max_steps: int, *, overlap: bool = False) -> Curves:
        """Run ``epochs`` episodes per run; return the learning curves ``(runs, epochs)``.

        Args:
            epochs: episodes per run.
            max_steps: step limit per episode.
            overlap: ``False`` (default) -- epochs in lockstep: every run starts episode ``e`` together,
                finished runs wait (masked out) for the slowest, and ``self.epoch`` advances for all runs
                at once. ``True`` -- each run starts its next episode as soon as its last one ended
                (runs are independent, so the curves have the same distribution; the random stream is
                consumed differently, so they are not the same numbers). Far fewer time steps at small
                active sets; ``self.epoch[r]`` then advances per run. Hooks see the same calls either way.
        """
        epochs, max_steps = self.check_train(epochs, max_steps)
        self.z = np.ascontiguousarray(self.z, dtype=np.float64)
        if overlap:
            return self._train_overlapped(epochs, max_steps)
        return self.train_lockstep(epochs, max_steps)

    def _step(self, idx: np.ndarray, s: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """One batched transition and update for runs ``idx`` at states ``s``; returns ``s_next``."""
        nI, n = self.n_interior, self.n_states
        zf = self.z.reshape(-1)  # flat view: z[r, s] == zf[r * n + s], cheaper than 2-D fancy indexing
        # Successor tables transposed to (K, n_interior): per-step arrays are (K, m) with contiguous rows,
        # so the cumulative sum over successors runs along the long axis.
        nbrT, probT = self._tables_T
        K = nbrT.shape[0]
        controlled = self.sampling == "controlled"
        m = idx.size
        nb = np.take(nbrT, s, axis=1)  # (K, m); np.take is several times faster than nbrT[:, s]
        pr = np.take(probT, s, axis=1)
        row = idx * n
        if controlled:
            zsamp = self._successor_z(s, idx, nb, row)
            w = pr * zsamp
        else:
            zsamp, w = pr, pr
        c = _cumsum_rows(w)
        tot = c[-1]
        if controlled and not np.all(tot > 0):  # no desirable successor: passive row, weight 1
            dead = tot <= 0
            c[:, dead] = np.cumsum(pr[:, dead], axis=0)
            zsamp = zsamp.copy()
            zsamp[:, dead] = 1.0
            tot = c[-1]
        u = self.rng.random(m) * tot
        k = np.zeros(m, dtype=np.int64)  # inverse CDF: number of cumulative weights <= u
        for j in range(K - 1):  # the last column is never counted, so k <= K - 1 despite round-off
            k += c[j] <= u
        pick = k * m + np.arange(m)
        s_next = nb.reshape(-1)[pick]
        flat_next = row + s_next
        boundary = s_next >= nI
        if boundary.any():  # the true boundary value is revealed on entry
            zf[flat_next[boundary]] = self._q_full[s_next[boundary]]
        target = update_target(
            pr.T,
            zsamp.T,
            zf[flat_next],
            self.q_I[s],
            k,
            sampling=self.sampling,
            weighted=self.weighted,
            norm=tot,
            z_samp_next=zsamp.reshape(-1)[pick] if controlled else None,
        )
        flat_s = row + s
        zf[flat_s] += alpha * (target - zf[flat_s])
        self.agent_steps += m
        self.on_transition(idx, s, s_next, alpha)
        return s_next

    def _episode(self, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
        nI = self.n_interior
        steps = np.full(self.runs, max_steps, dtype=np.int64)
        success = np.zeros(self.runs, dtype=bool)
        idx = np.arange(self.runs)
        s = self.rng.integers(nI, size=self.runs)
        alpha_all = self.rates()
        for t in range(1, max_steps + 1):
            s_next = self._step(idx, s, alpha_all[idx])
            boundary = s_next >= nI
            if boundary.any() and self.nongoal == "continue":
                goal = boundary & (self._q_full[s_next] > 0)
                steps[idx[goal]] = t
                success[idx[goal]] = True
                s = np.where(boundary, s, s_next)[~goal]  # a non-goal exit: stay where it was
                idx = idx[~goal]
                if idx.size == 0:
                    break
            elif boundary.any():
                ended = idx[boundary]
                goal = self._q_full[s_next[boundary]] > 0
                steps[ended[goal]] = t
                success[ended[goal]] = True
                keep = ~boundary
                idx, s = idx[keep], s_next[keep]
                if idx.size == 0:
                    break
            else:
                s = s_next
        return steps, success

    def _train_overlapped(self, epochs: int, max_steps: int) -> Curves:
        nI, rng = self.n_interior, self.rng
        steps = np.full((self.runs, epochs), max_steps, dtype=np.int64)
        success = np.zeros((self.runs, epochs), dtype=bool)
        idx = np.arange(self.runs)
        s = rng.integers(nI, size=self.runs)
        t = np.zeros(self.runs, dtype=np.int64)  # steps so far in each active run's episode
        done = np.zeros(self.runs, dtype=np.int64)  # episodes finished in this call
        rate = learning_rate(np.arange(int(self.epoch.max()) + epochs + 1), self.alpha0, self.decay)
        bar = progress(total=self.runs * epochs, desc="z-learning")
        while idx.size:
            s_prev = s
            s = self._step(idx, s, rate[self.epoch[idx]])
            t += 1
            boundary = s >= nI
            if self.nongoal == "continue":
                goal_hit = boundary & (self._q_full[s] > 0)
                s = np.where(boundary & ~goal_hit, s_prev, s)  # a non-goal exit: stay where it was
                boundary = goal_hit
            end = boundary | (t >= max_steps)
            if end.any():
                ended = idx[end]
                goal = boundary[end] & (self._q_full[s[end]] > 0)
                e = done[ended]
                steps[ended[goal], e[goal]] = t[end][goal]
                success[ended[goal], e[goal]] = True
                done[ended] += 1
                self.epoch[ended] += 1
                bar.update(ended.size)
                s[end] = rng.integers(nI, size=ended.size)
                t[end] = 0
                keep = done[idx] < epochs
                if not keep.all():
                    idx, s, t = idx[keep], s[keep], t[keep]
        bar.close()
        return Curves(steps, success)

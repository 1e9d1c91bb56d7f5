"""Consultation of the higher layers by an online agent (Alg. 2 lines 14-15, Eqn 4.6-4.7; Sec. 6.5): the
descent through the layer stack, each layer's state read from the one below, and the learned layers' updates.

A mixin of :class:`hlmdp.agents.online.OnlineMLMDP` (it reads the agent's ``q_hat``, ``w``, ``q_T``, caches and
streams); the arithmetic of each step is in :mod:`hlmdp.agents._stack`.
"""

from __future__ import annotations

import numpy as np

from hlmdp.agents._stack import (
    Lib,
    Options,
    StackCache,
    Up,
    draw_state,
    fit_dense,
    in_paint,
    in_paint_dense,
    learn_layer,
)


class Consultation:
    """The consultation methods of :class:`~hlmdp.agents.online.OnlineMLMDP` (see its docstring)."""

    _libs: list[Lib]
    _ups: list[Up]
    _opt: Options
    _cache: StackCache
    _rng_hl: np.random.Generator
    z_up: list[np.ndarray]
    _at: list[np.ndarray]
    q_hat: np.ndarray
    q_T: np.ndarray
    w: np.ndarray
    consults: np.ndarray
    sampling: str
    weighted: bool

    def _fit_w(self, l: int, idx: np.ndarray, q_T: np.ndarray, w0: np.ndarray | None) -> np.ndarray:
        """Eqn 4.7 for library ``l`` of runs ``idx`` against ``[q̂_B; q_T]`` (the boundary part cached)."""
        lib = self._libs[l]
        if self._opt.fit == "nnls":
            return lib.fit_nnls(self.q_hat[idx], q_T, w0, self._opt.nnls_iter)
        return self._cache.wB[l][idx] + q_T @ lib.pinv_T.T

    def _read_layers(self, s: np.ndarray) -> list[np.ndarray]:
        """Each layer's current state read from base states ``s`` (``read``): state indices per layer for
        ``"entered"`` / ``"argmax"`` (one uniform per run and layer for ``"entered"``), beliefs for ``"soft"``."""
        out, cur = [], s
        for lib in self._libs:
            if self._opt.read == "soft":
                cur = lib.read[cur] if cur.ndim == 1 else cur @ lib.read
            elif self._opt.read == "argmax":
                cur = lib.amax[cur]
            else:
                cur = draw_state(lib.cum[cur], self._rng_hl.random(cur.size))
            out.append(cur)
        return out

    def consult(self, idx: np.ndarray, s: np.ndarray) -> None:
        """Consult the higher layers for runs ``idx`` at base states ``s`` (Alg. 2, Eqn 4.6-4.7).

        Reads each layer's current state from ``s`` (``read``), solves the top layer under ``q̂_B``, and going
        down in-paints every lower layer's subtask rewards ``q_T`` (Eqn 4.6) and refits its library weights
        ``w`` (Eqn 4.7); the base layer's fit gives the new library estimate ``z_hl``. Updates ``q_T``,
        ``w``, ``z_hl`` and ``consults`` of those runs in place. The agent calls it whenever a run enters
        a subtask state (``consult``); calling it directly forces a consultation from the current ``q̂_B``,
        computed from the layers' dense rows (training uses cached sums: the same numbers up to rounding).

        Args:
            idx: ``(m,)`` run indices.
            s: ``(m,)`` the runs' base interior states.
        """
        idx, s = np.asarray(idx), np.asarray(s)
        self._cache.refresh(idx, self.q_hat)
        if self.z_up:
            self._rates(idx)
        self._consult(idx, s, dense=True)

    def _learn_reads(self, idx: np.ndarray, reads: list[np.ndarray]) -> np.ndarray:
        """Learned layers: the move of every layer to its state just read is a transition (z-learned)."""
        for j, t in enumerate(reads, start=1):
            t = t if t.ndim == 1 else t.argmax(axis=1)
            prev = self._at[j - 1][idx]
            has = prev >= 0
            if has.any():
                self._learn_layer(j, idx[has], prev[has], t[has])
            self._at[j - 1][idx] = t
        return self._mix_weight(idx)[:, None]

    def _consult(self, idx: np.ndarray, s: np.ndarray, dense: bool = False) -> None:
        """:meth:`consult` on caches that are current for runs ``idx`` (``dense``: from the dense rows)."""
        reads = self._read_layers(s)
        depth = len(self._ups)
        dense = dense or self._opt.read == "soft"
        q_hat = self.q_hat[idx] if dense else None  # the cached paths read q̂_B through the caches
        lam = self._learn_reads(idx, reads) if self.z_up else None
        if self.z_up:
            zT = self.z_up[depth - 1][idx]  # learned top-layer desirability
        elif self._cache.tables and not dense:  # the exact top layer's in-painting and fit, per state
            tL = reads[depth - 1]
            q_T, w = self._cache.tab_qT[idx, tL], self._cache.tab_w[idx, tL]
            zT = self._cache.tab_z[idx, tL] if depth > 1 else None
            depth -= 1
        elif dense:
            zT = q_hat @ self._ups[-1].G.T  # exact top-layer desirability under q̂_B (Sec. 4.2)
        else:
            zT = self._cache.top[idx]  # the same, cached per q̂_B
        for j in range(depth, 0, -1):
            up, lib, t = self._ups[j - 1], self._libs[j - 1], reads[j - 1]
            nnls = self._opt.fit == "nnls"  # only the non-negative fit is warm-started
            w0 = (self.w[idx] if j == 1 else np.zeros((idx.size, up.k))) if nnls else None
            if dense:
                b = t if t.ndim == 2 else np.eye(up.k)[t]
                q_T = in_paint_dense(up, np.hstack([zT, q_hat]), b)
                w = lib.fit_nnls(q_hat, q_T, w0, self._opt.nnls_iter) if nnls else fit_dense(lib, q_hat, q_T)
            else:
                q_T = in_paint(up, self._cache, j - 1, idx, t, zT, self.q_hat)
                w = self._fit_w(j - 1, idx, q_T, w0)
            if j > 1:
                zT = np.maximum(w @ lib.lib.Z.T, 0.0) if dense else lib.compose(w)
                if self.z_up:
                    zT = self._blend(self.z_up[j - 2][idx], zT, lam)
        self.q_T[idx] = q_T
        self.w[idx] = w
        self._fresh[idx] = False
        self.consults[idx] += 1

    def _learn_layer(self, l: int, r: np.ndarray, t: np.ndarray, t_next: np.ndarray) -> None:
        """z-learning (Eqn 2.14) of layer ``l``'s estimate on transitions ``t -> t_next`` of runs ``r``."""
        weighted = self.sampling == "controlled" and self.weighted
        learn_layer(self._ups[l - 1], self.z_up[l - 1], self._cache.nb[l - 1], self.q_hat, r, t, t_next,
                    self._rates(r), weighted=weighted)  # fmt: skip

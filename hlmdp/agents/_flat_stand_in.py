"""Stand-in for the agents branch's flat :class:`ZLearning`, following ``AGENTS_API.md`` to the letter.

Used by :mod:`hlmdp.agents.online` only while ``hlmdp.agents.zlearning`` does not exist on this branch;
delete this file once the agents branch is merged (``online.py`` then imports the real one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hlmdp.lmdp import LMDP
from hlmdp.utils import as_generator


def learning_rate(epoch: Any, alpha0: float = 1.0, decay: float = 0.05) -> np.ndarray:
    """Eqn A.5: ``alpha0 / (1 + decay * epoch)``, epoch counted from the start of the task."""
    return alpha0 / (1.0 + decay * np.asarray(epoch, dtype=np.float64))


@dataclass
class Curves:
    """Learning curves of R runs: ``steps`` and ``success`` of shape ``(runs, epochs)``."""

    steps: np.ndarray
    success: np.ndarray


class ZLearning:
    """R independent z-learning runs on one LMDP, advanced together in numpy (flat agent, Eqn 2.14)."""

    def __init__(
        self,
        lm: LMDP,
        runs: int,
        *,
        seed: Any = None,
        sampling: str = "controlled",
        weighted: bool = True,
        alpha0: float = 1.0,
        decay: float = 0.05,
    ) -> None:
        if not isinstance(lm, LMDP):
            raise TypeError(f"lm must be an LMDP, got {type(lm).__name__}")
        if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or runs < 1:
            raise ValueError(f"runs must be a positive int, got {runs!r}")
        if sampling not in ("controlled", "passive"):
            raise ValueError(f"sampling must be 'controlled' or 'passive', got {sampling!r}")
        self.lm, self.runs = lm, int(runs)
        self.rng = as_generator(seed)
        self.sampling, self.weighted = sampling, bool(weighted)
        self.alpha0, self.decay = float(alpha0), float(decay)
        n_i = lm.n_interior
        P = lm.P[:n_i].tocsr()
        deg = np.diff(P.indptr)
        dmax = int(deg.max())
        self._nbr = np.zeros((n_i, dmax), dtype=np.int64)
        self._prob = np.zeros((n_i, dmax))
        for d in range(dmax):  # loop over neighbour slots (<= degree), not states
            has = deg > d
            self._nbr[has, d] = P.indices[P.indptr[:-1][has] + d]
            self._prob[has, d] = P.data[P.indptr[:-1][has] + d]
        self.q_task = np.zeros(lm.n_boundary)
        self.z = np.ones((self.runs, lm.n_states))
        self.epoch = np.zeros(self.runs, dtype=np.int64)

    def set_task(self, q_B: Any, z0: Any = None) -> None:
        self.q_task = self.lm.check_task(q_B)
        if self.q_task.ndim != 1:
            raise ValueError(
                f"q_B must be one task of shape ({self.lm.n_boundary},), got {self.q_task.shape}"
            )
        if z0 is None:
            self.z = np.ones((self.runs, self.lm.n_states))
        else:
            z0 = np.array(z0, dtype=np.float64)
            self.z = np.broadcast_to(z0, (self.runs, self.lm.n_states)).copy()
        self.epoch = np.zeros(self.runs, dtype=np.int64)

    def sampling_z(self, states: np.ndarray, runs_idx: np.ndarray) -> np.ndarray:
        return self.z[runs_idx]

    def on_transition(
        self, runs_idx: np.ndarray, s: np.ndarray, s_next: np.ndarray, alpha: np.ndarray
    ) -> None:
        return None

    def train(self, epochs: int, max_steps: int) -> Curves:
        lm, R, n_i = self.lm, self.runs, self.lm.n_interior
        steps = np.zeros((R, epochs), dtype=np.int64)
        success = np.zeros((R, epochs), dtype=bool)
        q_I = lm.q_I
        for e in range(epochs):
            s = self.rng.integers(n_i, size=R)
            active = np.ones(R, dtype=bool)
            taken = np.zeros(R, dtype=np.int64)
            alpha = learning_rate(self.epoch, self.alpha0, self.decay)
            for _ in range(max_steps):
                idx = np.flatnonzero(active)
                if idx.size == 0:
                    break
                st = s[idx]
                nbr, p = self._nbr[st], self._prob[st]
                if self.sampling == "controlled":
                    zs = self.sampling_z(st, idx)
                    zn = np.maximum(np.take_along_axis(zs, nbr, axis=1), 0.0) * (p > 0)
                    w = p * zn
                    tot = w.sum(axis=1)
                    dead = tot <= 0
                    w[dead] = p[dead]
                    tot[dead] = 1.0
                    u = w / tot[:, None]
                else:
                    u = p
                c = np.cumsum(u, axis=1)
                pick = (self.rng.random(idx.size)[:, None] * c[:, -1:] > c).sum(axis=1)
                pick = np.minimum(pick, nbr.shape[1] - 1)
                s2 = nbr[np.arange(idx.size), pick]
                b = s2 >= n_i
                if b.any():
                    self.z[idx[b], s2[b]] = self.q_task[s2[b] - n_i]
                iw = np.ones(idx.size)
                if self.sampling == "controlled" and self.weighted:
                    pp, uu = p[np.arange(idx.size), pick], u[np.arange(idx.size), pick]
                    iw = pp / uu
                a = alpha[idx]
                self.z[idx, st] = (1 - a) * self.z[idx, st] + a * iw * q_I[st] * self.z[idx, s2]
                self.on_transition(idx, st, s2, a)
                taken[idx] += 1
                s[idx] = s2
                if b.any():
                    done = idx[b]
                    goal = self.q_task[s2[b] - n_i] > 0
                    success[done[goal], e] = True
                    active[done] = False
            steps[:, e] = np.where(success[:, e], taken, max_steps)
            self.epoch += 1
        return Curves(steps=steps, success=success)

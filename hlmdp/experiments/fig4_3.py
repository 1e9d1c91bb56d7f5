"""Fig 4.3: power vs shifted inverse power iteration for the stationary distribution of stochastic matrices.

Settings: ``n_matrices`` random ``size x size`` matrices with i.i.d. uniform [0, 1) entries, each row then
normalised to sum 1 (dense, **row-stochastic**: the stationary ``x`` solves ``x P = x``; the thesis uses
left-stochastic matrices, ``A x = x`` with columns summing to 1, which is the same problem transposed).
Each matrix starts from its own uniform random positive ``x0`` (normalised to sum 1) and runs ``n_iter``
iterations of :func:`hlmdp.solvers.stationary_power` and :func:`hlmdp.solvers.stationary_inverse_power`
(shift ``delta``, Eqn 4.11). The reference ``x*`` is the exact solution of ``x (I - P) = 0, sum x = 1``.
The error is ``||x* - x_k||_2`` with every iterate normalised to sum 1.

Per seed (:func:`run_seed`: seeds run on any backend and resume) each matrix's error curves;
:func:`combine` pools them in seed order.

Results: ``direct_error`` / ``inverse_error`` (mean over matrices, length ``n_iter + 1`` incl. iteration 0),
``*_sd`` (standard deviation), ``*_q10`` / ``*_q90`` (10 % / 90 % quantiles), and the mean modulus of
the second eigenvalue (the power method's contraction rate).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np

from hlmdp.experiment import Config, Count, Experiment, Range
from hlmdp.experiments.common import pyplot
from hlmdp.solvers import stationary_inverse_power, stationary_power
from hlmdp.utils import progress


@dataclass(frozen=True)
class Fig43Config(Config):
    """``n_matrices`` random ``size x size`` matrices per seed, ``n_iter`` iterations, shift ``delta`` (Eqn 4.11)."""

    n_matrices: Count = 1000
    size: Annotated[int, Range(2)] = 50
    n_iter: Count = 20
    delta: Annotated[float, Range(0, 1, lo_open=True, hi_open=True)] = 1.0 - 1e-6


def random_row_stochastic(n_matrices: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_matrices, size, size)`` dense uniform random matrices with rows normalised to sum 1."""
    A = rng.random((n_matrices, size, size))
    return A / A.sum(axis=2, keepdims=True)


def stationary_exact(P: np.ndarray) -> np.ndarray:
    """``(m, n)`` stationary distributions of a stack of row-stochastic matrices (batched linear solve)."""
    m, n, _ = P.shape
    A = np.transpose(np.eye(n) - P, (0, 2, 1)).copy()  # (I - P)^T x^T = 0
    A[:, -1, :] = 1.0  # replace one (redundant) equation by sum x = 1
    b = np.zeros((m, n, 1))
    b[:, -1, 0] = 1.0
    return np.linalg.solve(A, b)[..., 0]


def run_seed(config: Fig43Config, seed: int) -> dict:
    """One seed's matrices: ``direct`` / ``inverse`` errors ``(n_matrices, n_iter + 1)`` and ``lam2``."""
    n_iter, size, delta = config.n_iter, config.size, config.delta
    rng = np.random.default_rng(seed)
    P = random_row_stochastic(config.n_matrices, size, rng)
    x_star = stationary_exact(P)
    x0 = rng.random((P.shape[0], size))
    direct, inverse = [], []
    for i in progress(range(P.shape[0]), desc=f"fig4_3 seed {seed}"):
        d = stationary_power(P[i], x0[i], n_iter)
        v = stationary_inverse_power(P[i], x0[i], n_iter, delta=delta)
        direct.append(np.linalg.norm(d - x_star[i], axis=1))
        inverse.append(np.linalg.norm(v - x_star[i], axis=1))
    ev = np.sort(np.abs(np.linalg.eigvals(P)), axis=1)
    return {"direct": np.array(direct), "inverse": np.array(inverse), "lam2": ev[:, -2]}


def combine(config: Fig43Config, per_seed: list[dict]) -> dict:
    """Pool the seeds' matrices (in seed order) into mean, sd and 10/90 % quantiles per iteration."""
    n_iter = config.n_iter
    direct = np.concatenate([np.asarray(r["direct"], dtype=float) for r in per_seed])
    inverse = np.concatenate([np.asarray(r["inverse"], dtype=float) for r in per_seed])
    lam2 = np.concatenate([np.asarray(r["lam2"], dtype=float) for r in per_seed])
    out = {"iterations": np.arange(n_iter + 1), "second_eigenvalue_mean": float(np.mean(lam2))}
    for name, err in (("direct", direct), ("inverse", inverse)):
        out[f"{name}_error"] = err.mean(axis=0)
        out[f"{name}_error_sd"] = err.std(axis=0)
        out[f"{name}_error_q10"] = np.quantile(err, 0.1, axis=0)
        out[f"{name}_error_q90"] = np.quantile(err, 0.9, axis=0)
    out["n_matrices_total"] = int(direct.shape[0])
    return out


def plot(record: dict):
    plt = pyplot()
    res = record["results"]
    it = np.asarray(res["iterations"])
    fig, ax = plt.subplots(figsize=(6, 4))
    floor = np.finfo(float).eps / 10  # an exact zero cannot be drawn on a log axis
    for name, label, colour in (
        ("direct", "power iteration", "C0"),
        ("inverse", "inverse power iteration", "C3"),
    ):
        mean = np.maximum(np.asarray(res[f"{name}_error"], dtype=float), floor)
        lo = np.maximum(np.asarray(res[f"{name}_error_q10"], dtype=float), floor)
        hi = np.maximum(np.asarray(res[f"{name}_error_q90"], dtype=float), floor)
        ax.semilogy(it, mean, "o-", ms=3, color=colour, label=label)
        ax.fill_between(it, lo, hi, color=colour, alpha=0.2)
    cfg = record["config"]
    ax.set_xlabel("iteration k")
    ax.set_ylabel(r"$\|x^* - x^k\|_2$")
    ax.set_title(
        f"{res['n_matrices_total']} random {cfg['size']}x{cfg['size']} row-stochastic matrices, "
        f"$\\delta = 1 - {1 - cfg['delta']:.0e}$",
        fontsize=9,
    )
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def peak_bytes(config: Fig43Config, n_seeds: int) -> float:
    """Estimated peak bytes: the ``n_matrices`` dense ``size x size`` matrices of a seed (and their solves), and every seed's errors."""
    return 4 * 8.0 * config.n_matrices * config.size**2 + n_seeds * 64.0 * config.n_matrices * (
        2 * config.n_iter + 3
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig4_3",
    title="Inverse power iteration converges in ~1 step; power iteration geometrically",
    thesis="Fig 4.3 (Sec. 4.4)",
    run_seed=run_seed,
    combine=combine,
    plot=plot,
    config=Fig43Config(),
    quick=replace(Fig43Config(), n_matrices=50),
)

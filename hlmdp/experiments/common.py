"""Helpers shared by the experiments: seeded streams, corner tasks, NMF fits, step statistics and plotting.

Not an experiment itself (it defines no ``EXPERIMENT``).
"""

from __future__ import annotations

import warnings

import numpy as np

from hlmdp import subtasks as st
from hlmdp.solvers import ConvergenceWarning
from hlmdp.utils import smooth

__all__ = [
    "SMOOTH_K",
    "corner_goals",
    "fit_nmf",
    "learner_bytes",
    "nmf_bytes",
    "on_grid",
    "plot_curve",
    "pyplot",
    "seed_rng",
    "show",
    "step_summary",
    "task_boundaries",
    "update_label",
]

SMOOTH_K = 10  # window of the centred moving average (Eqn A.6) the learning curves are drawn with


# ------------------------------------------------------------------------------------------------ running
def seed_rng(seed: int) -> np.random.Generator:
    """The generator of one seed's runs: the first child of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


def corner_goals(lm, names) -> list[np.ndarray]:
    """``q_B`` per four-rooms task name (``TL``, ``TR``, ``BL``, ``BR``): the goal at the corner's shadow."""
    return [lm.goal(lm.meta["corners"][t]) for t in names]


def fit_nmf(Z: np.ndarray, k: int, max_iter: int, **options) -> st.SubtaskNMF:
    """The thesis' NMF of ``Z`` with ``k`` subtasks (:class:`hlmdp.subtasks.SubtaskNMF`), fitted.

    The thesis' budget of ``max_iter = 100`` multiplicative updates stops before convergence, so the
    convergence warning is silenced here.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return st.SubtaskNMF(int(k), max_iter=max_iter, **options).fit(Z)


def learner_bytes(runs: int, n_states: int, steps: int = 0, arrays: int = 32) -> float:
    """Order-of-magnitude peak memory of batched learners (for :attr:`hlmdp.experiment.Experiment.peak_bytes`):
    ``arrays`` float64 ``(runs, n_states)`` arrays (estimates, successor tables, blends) and ``(runs, steps)``
    learning curves of steps and success."""
    return 8.0 * runs * (arrays * n_states + 2 * steps)


def nmf_bytes(n_rows: int, n_cols: int, k: int) -> float:
    """Order-of-magnitude peak memory of an NMF of an ``(n_rows, n_cols)`` basis with ``k`` subtasks
    (Eqn 3.9-3.11): the basis, its factors and their updates."""
    return 8.0 * 6 * (n_rows * n_cols + k * (n_rows + n_cols))


def update_label(sampling: str, weighted: bool) -> str:
    """How the z-learning update draws next states and whether it carries Todorov's weight ``w = p/u``."""
    return f"{sampling} sampling, " + (
        "importance-weighted (w = p/u)" if weighted else "literal Alg. 1 (unweighted)"
    )


def step_summary(steps, success, epochs: int, *, last30: bool = True) -> dict:
    """Statistics of ``(runs, tasks * epochs)`` episode lengths: ``mean_steps`` (all epochs and runs),
    ``sd`` over runs of each run's mean (``ddof=1``; 0 for one run), ``first30`` / ``last30`` (mean over
    each task's first / last 30 epochs), ``success`` (mean of ``success``) and ``curve`` (mean over runs)."""
    steps = np.asarray(steps, dtype=np.float64)
    R = steps.shape[0]
    per_task = steps.reshape(R, -1, epochs)
    m = min(30, epochs)
    out = {
        "mean_steps": float(steps.mean()),
        "sd": float(steps.mean(axis=1).std(ddof=1)) if R > 1 else 0.0,
        "first30": float(per_task[:, :, :m].mean()),
    }
    if last30:
        out["last30"] = float(per_task[:, :, -m:].mean())
    out["success"] = float(np.mean(success))
    out["curve"] = steps.mean(axis=0)
    return out


# ----------------------------------------------------------------------------------------------- plotting
def pyplot():
    """``matplotlib.pyplot``, imported when a figure is drawn."""
    import matplotlib.pyplot as plt  # heavy, and needed only to draw

    return plt


def plot_curve(ax, curve, *fmt, k: int = SMOOTH_K, **kw) -> None:
    """Draw a learning curve smoothed with the centred window of Eqn A.6."""
    ax.plot(smooth(np.asarray(curve), k), *fmt, **kw)


def task_boundaries(ax, n_tasks: int, epochs: int, **kw) -> None:
    """Vertical lines where each new task of a sequence of ``n_tasks`` starts (every ``epochs`` epochs)."""
    style = {"color": "0.8", "lw": 0.8} | kw
    for t in range(1, n_tasks):
        ax.axvline(t * epochs, **style)


def on_grid(coords, values, shape=None) -> np.ndarray:
    """``(H, W)`` image of per-interior-state ``values`` at ``coords`` (NaN at walls)."""
    coords = np.asarray(coords)
    values = np.asarray(values, dtype=np.float64)
    if shape is None:
        shape = tuple(coords.max(axis=0) + 1)
    img = np.full(shape, np.nan)
    img[coords[:, 0], coords[:, 1]] = values
    return img


def show(ax, coords, values, title="", cmap="viridis", marks=None):
    """Draw ``values`` on the grid in ``ax``; ``marks`` are interior indices outlined in red."""
    ax.imshow(on_grid(coords, values), cmap=cmap, interpolation="nearest")
    if marks is not None:
        rc = np.asarray(coords)[np.asarray(marks, dtype=int)]
        ax.scatter(rc[:, 1], rc[:, 0], s=40, facecolors="none", edgecolors="red", linewidths=1.5)
    ax.set_title(title, fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])

"""Fig 3.5: NMF subtasks of the four-rooms task basis for k = 2, 4 under three settings.

The thesis' figure is on four rooms (Sec. 3.3: "the full task basis Z in R^{104 x 104}"), so this is too.
Settings (each with the thesis' NMF, :class:`hlmdp.subtasks.SubtaskNMF`):

* ``uniform``: uniform passive dynamics (5 moves, each 1/5), uniform task distribution;
* ``right_drift``: the agent "preferentially transitions to the adjacent state to the right": the thesis
  gives no numbers for the grid, so we carry the corridor's drift (Fig 3.1: 6/9 with, 2/9 stay, 1/9
  against) over to the horizontal axis and keep vertical moves at 1/5 each: up 1/5, down 1/5,
  left 1/15, stay 2/15, right 6/15 (``drift_probs``, order up, down, left, right, stay); then shadow
  boundaries as usual;
* ``left_tasks``: uniform dynamics, goals in the left half (columns 0-4) ``left_weight`` = 10 times more
  likely than the others: NMF of the reweighted basis ``Z diag(w)`` (:func:`hlmdp.subtasks.reweighted_basis`).

No z-learning involved. Results per setting and k: ``D`` (columns scaled to max 1), ``room_mass`` (share of
each subtask's mass per room TL, TR, BL, BR), ``col_centroid`` / ``row_centroid`` (mass-weighted mean
column / row of each subtask), ``mean_col`` (mass-weighted mean column over all subtasks: drift and bias
should move it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from hlmdp import subtasks as st
from hlmdp.domains import four_rooms, four_rooms_layout, grid_passive
from hlmdp.experiment import Config, Count, Experiment, NonEmpty, Positive
from hlmdp.experiments.common import fit_nmf, nmf_bytes, pyplot, show
from hlmdp.lmdp import with_shadow_boundaries
from hlmdp.tasks import TaskBasis

RIGHT_DRIFT = (1 / 5, 1 / 5, 1 / 15, 6 / 15, 2 / 15)  # up, down, left, right, stay


@dataclass(frozen=True)
class Fig35Config(Config):
    """Subtask counts ``ks``, the weight ``left_weight`` of left-half goals and the NMF's ``max_iter``."""

    ks: Annotated[tuple[Count, ...], NonEmpty] = (2, 4)
    left_weight: Positive = 10.0
    max_iter: Count = 100


def right_drift_rooms():
    """Four rooms with the rightward passive drift described in the module docstring."""
    P_II, coords = grid_passive(four_rooms_layout(), probs=RIGHT_DRIFT)
    return with_shadow_boundaries(P_II, coords=coords, name="four_rooms_right_drift")


def _describe(lm, rooms, D) -> dict:
    mass = D / D.sum(axis=0)
    cols, rows = lm.coords[:, 1], lm.coords[:, 0]
    rm = np.stack([[mass[rooms == r, j].sum() for r in range(4)] for j in range(D.shape[1])])
    return {
        "D": D / D.max(axis=0),
        "room_mass": rm,
        "col_centroid": cols @ mass,
        "row_centroid": rows @ mass,
        "mean_col": float(cols @ D.sum(axis=1) / D.sum()),
    }


def run(config: Fig35Config, seeds: list[int]) -> dict:
    base = four_rooms()
    rooms = base.meta["rooms"]
    Z_uniform = TaskBasis.from_lmdp(base).Z
    Z_drift = TaskBasis.from_lmdp(right_drift_rooms()).Z
    w = np.where(base.coords[:, 1] <= 4, config.left_weight, 1.0)
    settings = {
        "uniform": Z_uniform,
        "right_drift": Z_drift,
        "left_tasks": st.reweighted_basis(Z_uniform, w),
    }
    out: dict = {"drift_probs": list(RIGHT_DRIFT), "task_weights": w, "settings": {}}
    for name, Z in settings.items():
        out["settings"][name] = {
            str(k): _describe(base, rooms, fit_nmf(Z, k, config.max_iter).D_) for k in config.ks
        }
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    lm = four_rooms()
    names = list(r["settings"])
    ks = list(r["settings"][names[0]])
    ncol = sum(int(k) for k in ks)
    fig, axes = plt.subplots(len(names), ncol, figsize=(1.8 * ncol, 2.0 * len(names)), squeeze=False)
    for i, name in enumerate(names):
        c = 0
        for k in ks:
            D = np.asarray(r["settings"][name][k]["D"])
            for j in range(D.shape[1]):
                show(axes[i, c], lm.coords, D[:, j], f"{name} k={k} #{j + 1}")
                c += 1
    fig.tight_layout()
    return fig


def peak_bytes(config: Fig35Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fits."""
    return nmf_bytes(104, 104, max(config.ks))


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_5",
    title="NMF subtasks (k=2,4): uniform, right drift, left-biased task distribution",
    thesis="Fig 3.5",
    run=run,
    plot=plot,
    config=Fig35Config(),
    quick=Fig35Config(),
)

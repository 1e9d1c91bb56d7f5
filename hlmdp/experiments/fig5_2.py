"""Fig 5.2: NMF subtasks (k = 4) vs betweenness centrality vs representation instability, four rooms.

Settings: four rooms, full basis ``Z``; :class:`hlmdp.subtasks.SubtaskNMF` (thesis settings) with
``k``; :func:`hlmdp.subtasks.instability` (Eqn 5.1 weights by least squares, Eqn 5.2 with
``p_is = P_II[i, s]``) and :func:`hlmdp.subtasks.betweenness` (networkx, directed interior transition
graph, unweighted shortest paths, Simsek & Barto). No z-learning involved.

Results: ``doorways`` (interior indices), ``top_betweenness`` / ``top_instability`` (interior indices of the
``top`` highest), their cells, ``doorway_rank_betweenness`` / ``doorway_rank_instability`` (0-based rank
of each doorway), ``overlap_*`` (how many of the top are doorways), ``ties_at_top_betweenness``,
``room_of_subtask`` (room label holding most of each subtask's mass), and the three maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hlmdp import subtasks as st
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment
from hlmdp.experiments.common import fit_nmf, nmf_bytes, pyplot, show
from hlmdp.tasks import TaskBasis


@dataclass(frozen=True)
class Fig52Config(Config):
    """``k`` subtasks (NMF with ``max_iter`` updates) and the ``top`` states ranked by each score."""

    k: Count = 4
    top: Count = 4
    max_iter: Count = 100


def _ranks(score: np.ndarray, items: np.ndarray) -> list[int]:
    order = np.argsort(-score, kind="stable")
    return [int(np.flatnonzero(order == i)[0]) for i in items]


def run(config: Fig52Config, seeds: list[int]) -> dict:
    lm = four_rooms()
    Z = TaskBasis.from_lmdp(lm).Z
    k, top = config.k, config.top
    D = fit_nmf(Z, k, config.max_iter).D_
    g = st.instability(lm, D, Z=Z)
    b = st.betweenness(lm)
    doors = np.asarray(lm.meta["doorways"])
    tb = np.argsort(-b, kind="stable")[:top]
    tg = np.argsort(-g, kind="stable")[:top]
    rooms = lm.meta["rooms"]
    mass = np.stack([[D[rooms == r, j].sum() for r in range(4)] for j in range(k)])
    return {
        "k": k,
        "doorways": doors,
        "doorway_cells": lm.coords[doors],
        "top_betweenness": tb,
        "top_betweenness_cells": lm.coords[tb],
        "top_instability": tg,
        "top_instability_cells": lm.coords[tg],
        "overlap_betweenness": int(np.isin(tb, doors).sum()),
        "overlap_instability": int(np.isin(tg, doors).sum()),
        "doorway_rank_betweenness": _ranks(b, doors),
        "doorway_rank_instability": _ranks(g, doors),
        "ties_at_top_betweenness": int(np.sum(np.isclose(b, b.max(), rtol=1e-12))),
        "room_of_subtask": mass.argmax(axis=1),
        "room_mass_fraction": mass / mass.sum(axis=1, keepdims=True),
        "betweenness": b,
        "instability": g,
        "D": D / D.max(axis=0),
    }


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    lm = four_rooms()
    D = np.asarray(r["D"])
    k = D.shape[1]
    fig, axes = plt.subplots(1, k + 2, figsize=(2.2 * (k + 2), 2.6))
    for j in range(k):
        show(axes[j], lm.coords, D[:, j], f"subtask {j + 1}")
    show(
        axes[k],
        lm.coords,
        r["betweenness"],
        "betweenness (top ringed)",
        cmap="magma",
        marks=r["top_betweenness"],
    )
    show(
        axes[k + 1],
        lm.coords,
        r["instability"],
        "instability g (top ringed)",
        cmap="magma",
        marks=r["top_instability"],
    )
    fig.suptitle("NMF subtasks vs betweenness vs instability (four rooms)", fontsize=9)
    fig.tight_layout()
    return fig


def peak_bytes(config: Fig52Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fit."""
    return nmf_bytes(960, 960, config.k)


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig5_2",
    title="NMF k=4 subtasks vs betweenness vs instability: doorways",
    thesis="Fig 5.2",
    run=run,
    plot=plot,
    config=Fig52Config(),
    quick=Fig52Config(),
)

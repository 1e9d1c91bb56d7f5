"""Fig 5.1: NMF subtasks of nested rooms and the hairpin maze (k = 4, 9, 16) and of taxi (k = 5).

Settings: the domains of ``hlmdp.domains`` (``nested_rooms()``: 16 rooms of 5x5 in four four-rooms blocks,
420 states; ``hairpin()``: 6 corridors, 339 states; ``taxi()``: Dietterich's 5x5 grid x 5 passenger
locations, 125 states), each with shadow boundaries; the full singleton basis ``Z`` and the thesis' NMF
(:class:`hlmdp.subtasks.SubtaskNMF`: KL, ``solver="mu"``, ``init="nndsvdar"``, ``random_state=0``,
``max_iter=100``). No z-learning involved.

Results per domain and k: ``D`` (columns scaled to max 1) and where each subtask's mass lies:

* nested rooms: ``room_purity`` / ``block_purity`` -- share of each column's mass in its dominant room
  (of 16) / block (of 4) -- and ``rooms_covered`` / ``blocks_covered`` (distinct dominant rooms / blocks);
* hairpin: ``corridor_purity`` and ``corridors_covered`` (6 corridors), and ``position`` (mass-weighted
  mean path distance from the maze's start, in steps, sorted);
* taxi: ``segment_mass`` (``(k, 5)`` share of each column's mass per passenger location R, G, Y, B, in-taxi)
  for the data matrix ``D`` and for the implied boundary reward ``z_B = N^{-1}(I - M) D`` (negative entries
  clipped to 0 for the share), ``labels`` (``pickup`` when the dominant segment is in-taxi, else
  ``dropoff_<station>``) for both, and ``labels_complete`` (the five labels pick-up + 4 drop-offs, each once).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np

from hlmdp.domains import hairpin, nested_rooms, taxi
from hlmdp.experiment import Config, Count, Experiment, NonEmpty
from hlmdp.experiments.common import fit_nmf, nmf_bytes, pyplot, show
from hlmdp.tasks import TaskBasis, implied_boundary_reward


@dataclass(frozen=True)
class Fig51Config(Config):
    """Subtask counts ``ks`` for nested rooms and the hairpin, ``taxi_k`` for taxi, the NMF's ``max_iter``."""

    ks: Annotated[tuple[Count, ...], NonEmpty] = (4, 9, 16)
    taxi_k: Count = 5
    max_iter: Count = 100


def _shares(labels: np.ndarray, n_labels: int, D: np.ndarray) -> np.ndarray:
    """``(k, n_labels)`` share of each column's mass per label (states labelled -1 are left out)."""
    D = np.maximum(D, 0.0)
    out = np.stack([[D[labels == g, j].sum() for g in range(n_labels)] for j in range(D.shape[1])])
    return out / D.sum(axis=0)[:, None]


def _fit(Z: np.ndarray, k: int, max_iter: int) -> np.ndarray:
    return fit_nmf(Z, k, max_iter).D_


def run(config: Fig51Config, seeds: list[int]) -> dict:
    mi = config.max_iter
    out: dict = {}
    lm = nested_rooms()
    Z = TaskBasis.from_lmdp(lm).Z
    out["nested_rooms"] = {}
    for k in config.ks:
        D = _fit(Z, k, mi)
        rs, bs = _shares(lm.meta["rooms"], 16, D), _shares(lm.meta["blocks"], 4, D)
        out["nested_rooms"][str(k)] = {
            "D": D / D.max(axis=0),
            "room_purity": rs.max(axis=1),
            "block_purity": bs.max(axis=1),
            "rooms_covered": len(set(rs.argmax(axis=1).tolist())),
            "blocks_covered": len(set(bs.argmax(axis=1).tolist())),
        }
    lm = hairpin()
    Z = TaskBasis.from_lmdp(lm).Z
    corr = lm.meta["corridors"]
    nc = int(lm.meta["n_corridors"])
    dist = lm.meta["path_distance"].astype(float)
    out["hairpin"] = {}
    for k in config.ks:
        D = _fit(Z, k, mi)
        cs = _shares(corr, nc, D)
        out["hairpin"][str(k)] = {
            "D": D / D.max(axis=0),
            "corridor_purity": cs.max(axis=1),
            "corridors_covered": len(set(cs.argmax(axis=1).tolist())),
            "position": np.sort(dist @ (D / D.sum(axis=0))),
        }
    lm = taxi()
    Z = TaskBasis.from_lmdp(lm).Z
    k = config.taxi_k
    D = _fit(Z, k, mi)
    zB = implied_boundary_reward(lm, D)
    seg = lm.meta["passenger"]
    names = [f"dropoff_{n}" for n in lm.meta["passenger_names"][:4]] + ["pickup"]
    res = {"D": D / D.max(axis=0)}
    for key, M in (("D", D), ("z_B", zB)):
        sm = _shares(seg, 5, M)
        labels = [names[i] for i in sm.argmax(axis=1)]
        res[f"segment_mass_{key}"] = sm
        res[f"labels_{key}"] = labels
        res[f"labels_complete_{key}"] = sorted(labels) == sorted(names)
    out["taxi"] = {str(k): res}
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    rows = []
    for name, build in (("nested_rooms", nested_rooms), ("hairpin", hairpin)):
        lm = build()
        for k, v in r[name].items():
            rows.append((f"{name} k={k}", lm.coords, np.asarray(v["D"])))
    lm = taxi()
    for k, v in r["taxi"].items():
        rows.append((f"taxi k={k} (segments R,G,Y,B,taxi top to bottom)", lm.coords, np.asarray(v["D"])))
    ncol = max(D.shape[1] for _, _, D in rows)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(1.1 * ncol, 1.4 * len(rows)), squeeze=False)
    for i, (title, coords, D) in enumerate(rows):
        for j in range(ncol):
            ax = axes[i, j]
            if j < D.shape[1]:
                lab = ""
                if title.startswith("taxi"):
                    lab = r["taxi"][title.split("=")[1].split()[0]]["labels_D"][j]
                show(ax, coords, D[:, j], lab)
            else:
                ax.axis("off")
        axes[i, 0].set_ylabel(title, fontsize=6)
    fig.tight_layout()
    return fig


def peak_bytes(config: Fig51Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fits."""
    return nmf_bytes(960, 960, max(*config.ks, config.taxi_k))


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig5_1",
    title="NMF subtasks: nested rooms and hairpin (k=4,9,16), taxi (k=5)",
    thesis="Fig 5.1",
    run=run,
    plot=plot,
    config=Fig51Config(),
    quick=replace(Fig51Config(), ks=(4,)),
)

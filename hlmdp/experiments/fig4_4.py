"""Fig 4.4: orthogonality of the NMF factors of the four-rooms task basis against k.

Settings: four rooms, full basis ``Z`` (104 x 104); for each ``k`` in ``k_min..k_max`` the thesis' NMF
(:class:`hlmdp.subtasks.SubtaskNMF`: KL loss, ``solver="mu"``, ``init="nndsvdar"``, ``random_state=0``,
``max_iter=100``). Measure (:func:`hlmdp.subtasks.orthogonality`): ``d_i = G_ii / sum_j G_ji`` with
``G = D^T D`` on the data matrix ``D`` (the thesis' ``W in R^{N x N_t}``), columns scaled to unit norm first
(NMF splits scale between its factors arbitrarily). "Formally diagonally dominant" means ``d_i > 1/2``
(the diagonal exceeds the sum of the rest of its column). No z-learning involved.

Results: ``k``, ``mean_d``, ``median_d``, ``min_d``, ``frac_dominant`` (share of columns with ``d_i > 1/2``),
``first_k_not_dominant`` (smallest k whose ``min_d <= 1/2``) and ``fit_seconds`` (time of the fits).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from hlmdp import subtasks as st
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment
from hlmdp.experiments.common import fit_nmf, nmf_bytes, pyplot
from hlmdp.tasks import TaskBasis
from hlmdp.utils import progress


@dataclass(frozen=True)
class Fig44Config(Config):
    """Subtask counts ``k_min..k_max`` and the NMF's ``max_iter``."""

    k_min: Count = 1
    k_max: Count = 104
    max_iter: Count = 100


def run(config: Fig44Config, seeds: list[int]) -> dict:
    Z = TaskBasis.from_lmdp(four_rooms()).Z
    ks = list(range(config.k_min, config.k_max + 1))
    out = {"k": ks, "mean_d": [], "median_d": [], "min_d": [], "frac_dominant": []}
    t0 = time.perf_counter()
    for k in progress(ks, desc="NMF k"):
        d = st.orthogonality(fit_nmf(Z, k, config.max_iter).D_)
        out["mean_d"].append(float(d.mean()))
        out["median_d"].append(float(np.median(d)))
        out["min_d"].append(float(d.min()))
        out["frac_dominant"].append(float(np.mean(d > 0.5)))
    out["fit_seconds"] = time.perf_counter() - t0
    bad = [k for k, m in zip(ks, out["min_d"], strict=True) if m <= 0.5]
    out["first_k_not_dominant"] = bad[0] if bad else None
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(r["k"], r["mean_d"], label="mean d")
    ax.plot(r["k"], r["median_d"], label="median d")
    ax.plot(r["k"], r["min_d"], lw=0.8, label="min d")
    ax.axhline(0.5, color="k", ls=":", lw=0.8, label="diagonal dominance")
    ax.set_xlabel("k (subtasks)")
    ax.set_ylabel("d = (D^T D)_ii / column sum")
    ax.set_title("Orthogonality of NMF factors (four rooms)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def peak_bytes(config: Fig44Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fits up to ``k_max``."""
    return nmf_bytes(104, 104, config.k_max)


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig4_4",
    title="Orthogonality (diagonal dominance of D^T D) of NMF factors vs k",
    thesis="Fig 4.4",
    run=run,
    plot=plot,
    config=Fig44Config(),
    quick=replace(Fig44Config(), k_max=16),
)

"""Fig 6.3: deep vs shallow subtask discovery on the multiscale city (Sec. 6.4).

Deep: the recursive hierarchy ``deep`` (default ``[960, 60, 15, 3]`` subtask states per layer above the
960-state base). Shallow: one NMF of the *base* task basis for each size in ``shallow``. Every subtask is
projected onto the base states (``Hierarchy.project``) and drawn. Statistic: ``purity`` — for each layer
(keyed by its size), the mean over its subtasks of the share of the projected mass inside the best room /
house / community (``purity[size][level]``); ``purity_matched[size]`` is the share at the level the size
should match (60 -> room, 15 -> house, 3 -> community; 960 -> room). Deterministic (NMF ``random_state=0``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np

from hlmdp.domains.city import city
from hlmdp.experiment import Config, Count, Experiment, Index, NonEmpty
from hlmdp.experiments.common import nmf_bytes, pyplot
from hlmdp.hierarchy import Hierarchy
from hlmdp.utils import progress

LEVELS = ("room", "house", "community")
MATCH = {60: "room", 15: "house", 3: "community", 960: "room"}


@dataclass(frozen=True)
class Fig63Config(Config):
    """Layer sizes of the ``deep`` hierarchy, the ``shallow`` NMF sizes, and how many subtasks to ``draw``."""

    deep: Annotated[tuple[Count, ...], NonEmpty] = (960, 60, 15, 3)
    shallow: tuple[Count, ...] = (60, 15, 3)
    draw: Index = 6


def _purity(lm, h, layer):
    k = h.libraries[layer].k
    out = {}
    V = np.stack([h.project(layer, j) for j in range(k)])  # (k, n)
    for lev in LEVELS:
        lab = lm.meta[lev]
        mass = np.stack([np.bincount(lab, weights=v, minlength=lab.max() + 1) for v in V])
        out[lev] = float(np.mean(mass.max(axis=1) / mass.sum(axis=1)))
    return out, V


def run(config: Fig63Config, seeds):
    lm = city()
    res = {"deep": {}, "shallow": {}}
    proj = {"deep": {}, "shallow": {}}
    deep = Hierarchy.build(lm, list(config.deep))
    for layer in progress(range(deep.depth), desc="deep layers"):
        k = deep.libraries[layer].k
        res["deep"][str(k)], V = _purity(lm, deep, layer)
        proj["deep"][str(k)] = V[: config.draw]
    for k in progress(config.shallow, desc="shallow"):
        h = Hierarchy.build(lm, [k])
        res["shallow"][str(k)], V = _purity(lm, h, 0)
        proj["shallow"][str(k)] = V[: config.draw]
    matched = {
        kind: {k: v[MATCH.get(int(k), "room")] for k, v in res[kind].items()} for kind in ("deep", "shallow")
    }
    return {
        "purity": res,
        "purity_matched": matched,
        "sizes": [lm.n_interior for lm in deep.layers],
        "projections": proj,
        "shape": list(lm.meta["shape"]),
    }


def plot(record):
    plt = pyplot()
    res = record["results"]
    H, W = res["shape"]
    rows = [(kind, k) for kind in ("deep", "shallow") for k in res["projections"][kind]]
    ncol = max(
        len(v[0]) if len(v) else 0 for kind in ("deep", "shallow") for v in res["projections"][kind].values()
    )
    ncol = min(ncol, record["config"]["draw"])
    fig, axes = plt.subplots(len(rows), ncol, figsize=(2.2 * ncol, 1.4 * len(rows)), squeeze=False)
    for i, (kind, k) in enumerate(rows):
        V = np.asarray(res["projections"][kind][k])
        for j in range(ncol):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            if j < len(V):
                ax.imshow(np.asarray(V[j]).reshape(H, W), cmap="viridis")
            if j == 0:
                lev = MATCH.get(int(k), "room")
                ax.set_ylabel(f"{kind} {k}\n{lev} {res['purity_matched'][kind][k]:.2f}", fontsize=7)
    fig.suptitle("City: subtasks projected onto base states (deep vs shallow)", fontsize=9)
    fig.tight_layout()
    return fig


def peak_bytes(config: Fig63Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fits of the layers."""
    return nmf_bytes(960, 960, max(*config.deep, *config.shallow))


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig6_3",
    title="City: deep hierarchy [960, 60, 15, 3] vs shallow NMF of the same sizes; purity of projected subtasks",
    thesis="Fig 6.3",
    run=run,
    plot=plot,
    config=Fig63Config(),
    quick=replace(Fig63Config(), deep=(15, 3), shallow=(3,), draw=3),
)

"""Fig 6.4: learning with deep hierarchies on the 200-state ring (Sec. 6.5, A.6).

Tasks Q1, Q3, Q2, Q4 (goals at positions 50, 150, 100, 200), ``epochs`` epochs each; agents flat and the
online/deep MLMDP on hierarchies ``[66]``, ``[66, 22]``, ``[66, 22, 7]`` (the ``k^k = N`` heuristic, Sec. 6.5),
default options (and the ``geometric`` weighting variant). The thesis gives no step limit and 100 steps cannot
show learning (the optimum needs about 108 from a uniform start), so every agent runs under each cap in ``caps`` (1000 and 300); the figure draws
``figure_cap`` (1000). R = ``len(seeds)`` runs batched with stream ``SeedSequence(seeds)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np

from hlmdp.agents import ZLearning, run_sequence
from hlmdp.agents.online import OnlineMLMDP, expected_episode_steps
from hlmdp.domains import ring
from hlmdp.experiment import Config, Count, Experiment, NonEmpty, Range
from hlmdp.experiments.common import (
    learner_bytes,
    nmf_bytes,
    plot_curve,
    pyplot,
    step_summary,
    task_boundaries,
)
from hlmdp.hierarchy import Hierarchy


@dataclass(frozen=True)
class Fig64Config(Config):
    """Ring of ``n`` states; task sequence ``tasks``, ``epochs`` episodes each under every step cap in
    ``caps`` (``figure_cap`` drawn); flat (``[]``) and layer sizes in ``hierarchies``, each library agent under
    every weighting in ``weightings`` (geometric: the named variant of :mod:`hlmdp.agents.online`)."""

    n: Annotated[int, Range(4)] = 200
    tasks: Annotated[tuple[Literal["Q1", "Q2", "Q3", "Q4"], ...], NonEmpty] = ("Q1", "Q3", "Q2", "Q4")
    epochs: Count = 150
    caps: Annotated[tuple[Count, ...], NonEmpty] = (1000, 300)
    figure_cap: Count = 1000
    hierarchies: Annotated[tuple[tuple[Count, ...], ...], NonEmpty] = ((), (66,), (66, 22), (66, 22, 7))
    weightings: Annotated[tuple[Literal["narrative", "literal", "geometric"], ...], NonEmpty] = (
        "narrative",
        "geometric",
    )


def _name(sizes):
    return "flat" if not sizes else "L" + "-".join(map(str, sizes))


def run(config: Fig64Config, seeds):
    lm = ring(config.n)
    tasks = [lm.goal(lm.meta["tasks"][t]) for t in config.tasks]
    ss = np.random.SeedSequence(seeds)
    R, E = len(seeds), config.epochs
    hierarchies = {}
    for sizes in config.hierarchies:
        if sizes:
            full = tuple(config.hierarchies[-1])
            # build the deepest once and reuse its lower layers: [66] and [66, 22] are its prefixes
            if full not in hierarchies:
                hierarchies[full] = Hierarchy.build(lm, list(full))
            h = hierarchies[full]
            d = len(sizes)
            if list(full[:d]) == list(sizes):
                hierarchies[tuple(sizes)] = Hierarchy(h.layers[: d + 1], h.libraries[:d])
            else:
                hierarchies[tuple(sizes)] = Hierarchy.build(lm, list(sizes))
    out = {}
    for cap in config.caps:
        agents = {}
        runs = [(sizes, w) for sizes in config.hierarchies for w in (config.weightings if sizes else [None])]
        for sizes, weighting in runs:
            name = _name(sizes) if weighting in (None, "narrative") else f"{_name(sizes)}_{weighting}"
            if sizes:
                agent = OnlineMLMDP(lm, R, hierarchies[tuple(sizes)], seed=ss, weighting=weighting)
            else:
                agent = ZLearning(lm, R, seed=ss)
            c = run_sequence(agent, tasks, E, cap, desc=f"{name} cap {cap}")
            agents[name] = step_summary(c.steps, c.success, E)
        optimal = [expected_episode_steps(lm, lm.solve(q), q, cap)["mean_steps"] for q in tasks]
        out[str(cap)] = {"agents": agents, "optimal_steps": optimal}
    return {"caps": out, "figure_cap": config.figure_cap, "tasks": list(config.tasks)}


def plot(record):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    caps = list(res["caps"])
    fig, axes = plt.subplots(1, len(caps), figsize=(6 * len(caps), 4), squeeze=False)
    for ax, cap in zip(axes[0], caps, strict=True):
        r = res["caps"][cap]
        for name, a in r["agents"].items():
            plot_curve(ax, a["curve"], label=f"{name} ({a['mean_steps']:.0f})")
        ax.axhline(np.mean(r["optimal_steps"]), color="k", ls=":", lw=0.8, label="optimal")
        task_boundaries(ax, len(res["tasks"]), cfg["epochs"])
        star = " (figure)" if int(cap) == int(res["figure_cap"]) else ""
        ax.set(xlabel="epoch", ylabel="steps per epoch", title=f"ring, cap {cap}{star}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


FULL = Fig64Config(seeds=10)


def peak_bytes(config: Fig64Config, n_seeds: int) -> float:
    """Estimated peak bytes: one batched run per seed for every agent on the ring, and each layer's NMF."""
    agents = len(config.hierarchies) * len(config.weightings) * len(config.caps)
    return learner_bytes(n_seeds, 2 * config.n, agents * len(config.tasks) * config.epochs) + nmf_bytes(
        config.n, config.n, config.n
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig6_4",
    title="Deep hierarchies on the ring: flat vs [66], [66, 22], [66, 22, 7], step caps 1000 and 300",
    thesis="Fig 6.4",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(
        FULL,
        seeds=2,
        epochs=3,
        caps=(100,),
        figure_cap=100,
        hierarchies=((), (66,), (66, 22, 7)),
        weightings=("narrative",),
    ),
)

"""The reacher2 and reacher3 graphs under continuing episodes: flat vs libraries vs deep, exact vs learned.

The graphs, targets and library sizes of ``mujoco_hierarchy`` (:data:`hlmdp.experiments.mujoco_hierarchy.CONFIG`:
reacher2 at its own 24^2 grid with ``k4``, ``k16``, ``k48`` and the ``k^k = N`` deep hierarchy; reacher3 at
16^3 cells with ``k16``, ``k64`` and ``[64, 8]``), the same task sequence, ``epochs`` epochs per task, cap
``max_steps`` and R = ``len(seeds)`` batched runs, with the departure ``nongoal="continue"`` of
``fig6_4_continue`` (a non-goal exit reveals ``q_B = 0``, the agent stays in its cell, every step counts).
Every hierarchy runs with ``higher="exact"`` and ``higher="learned"``. Results per graph: ``agents[name]`` (names
``flat``, ``k16_exact``, ``L144-36-9-2_learned``, ...) with the statistics of
:func:`hlmdp.experiments.fig6_4_continue.compare` and ``best_ratio`` (the best hierarchy's mean steps over
flat's), gathered over the graphs in ``best_ratio_to_flat[graph]``.

The agents blend under ``weighting``: the thesis' narrative schedule by default (Sec. 4.3's text), or
``"evidence"``, which keeps the library in control until the base layer has gathered evidence at a state
(``evidence_decay``; :class:`hlmdp.agents.online.OnlineMLMDP`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from hlmdp.agents.online import expected_episode_steps
from hlmdp.experiment import Config, Experiment, NonNegative
from hlmdp.experiments import mujoco_hierarchy as mh
from hlmdp.experiments.fig6_4_continue import compare, layer_name, plot_panels, prefix_hierarchies
from hlmdp.hierarchy import heuristic_sizes
from hlmdp.mujoco.discretise import discretise


@dataclass(frozen=True)
class MujocoContinueConfig(Config):
    """Reacher ``targets`` ``(x, y, radius)`` in order, ``epochs`` episodes of at most ``max_steps`` steps under
    ``nongoal``; the ``graphs`` (as in ``mujoco_hierarchy``), every hierarchy under each mode in ``highers``."""

    targets: tuple[tuple[float, float, float], ...] = mh.TARGETS
    epochs: int = 150
    max_steps: int = 100
    nongoal: Literal["terminate", "continue"] = "continue"
    highers: tuple[Literal["exact", "learned"], ...] = ("exact", "learned")
    weighting: Literal["narrative", "literal", "geometric", "evidence"] = "narrative"
    evidence_decay: NonNegative = 1e-3
    graphs: dict[str, mh.GraphSettings] = field(default_factory=lambda: dict(mh.CONFIG.graphs))


def _name(sizes) -> str:
    return layer_name(sizes, "k") if len(sizes) == 1 else layer_name(sizes)


def run(config: MujocoContinueConfig, seeds):
    out = {}
    for key, g in config.graphs.items():
        graph = discretise(g.scene, **g.overrides)
        lm = graph.lmdp
        tasks = [lm.goal(graph.region_cells(r)) for r in mh.regions(config.targets)]
        deep = heuristic_sizes(lm.n_interior) if g.deep == "heuristic" else list(g.deep)
        specs = [[k] for k in g.ks] + [deep]
        hier = prefix_hierarchies(lm, specs)
        named = {_name(s): hier[tuple(s)] for s in specs}
        agents = compare(
            lm, tasks, named, config.highers, seeds, epochs=config.epochs, max_steps=config.max_steps,
            nongoal=config.nongoal, weighting=config.weighting, evidence_decay=config.evidence_decay,
        )  # fmt: skip
        optimal = [expected_episode_steps(lm, lm.solve(q), q, config.max_steps)["mean_steps"] for q in tasks]
        ratios = {n: a["ratio_to_flat"] for n, a in agents.items() if n != "flat"}
        best = min(ratios, key=ratios.get)
        out[key] = {
            "cells": int(graph.n),
            "n_boundary": int(lm.n_boundary),
            "agents": agents,
            "optimal_steps": optimal,
            "best": best,
            "best_ratio": ratios[best],
        }
    return {
        "graphs": out,
        "best_ratio_to_flat": {key: g["best_ratio"] for key, g in out.items()},
        "targets": [list(map(float, t)) for t in config.targets],
    }


def plot(record):
    res, cfg = record["results"], record["config"]

    def title(key, r):
        return f"{key}: {r['cells']} cells, cap {cfg['max_steps']}, non-goal exits: {cfg['nongoal']}"

    ylim = (0, cfg["max_steps"] + 2)
    return plot_panels(res["graphs"], len(res["targets"]), cfg["epochs"], title, ylim=ylim)


FULL = MujocoContinueConfig(seeds=10)
QUICK = replace(FULL, seeds=2, epochs=3, max_steps=40, graphs=dict(mh.QUICK.graphs))

EXPERIMENT = Experiment(
    id="mujoco_hierarchy_continue",
    title="Reacher graphs, continuing episodes: flat vs libraries vs deep, exact vs learned higher layers",
    thesis="Sec. 4.3 / 6.5 protocols on MuJoCo graphs (departure: non-goal exits do not end the episode)",
    run=run,
    plot=plot,
    config=FULL,
    quick=QUICK,
)

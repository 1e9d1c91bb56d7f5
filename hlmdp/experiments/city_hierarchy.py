"""The city (Fig 6.2, 960 states) under continuing episodes: flat vs shallow vs deep [960, 60, 15, 3].

Tasks are room goals of the city (the shadows of the 16 cells of each room in ``rooms``; the rooms of
:func:`hlmdp.domains.city`'s ``meta["room"]`` labels, chosen in different houses and communities), presented
one after another, ``epochs`` epochs each, cap ``max_steps``, R = ``len(seeds)`` runs batched with stream
``SeedSequence(seeds)``, ``nongoal="continue"`` (:mod:`hlmdp.experiments.fig6_4_continue`). Agents: flat and
the hierarchies of ``hierarchies`` (default ``[60]``, ``[60, 15]``, ``[60, 15, 3]``, the layer sizes of
Fig 6.3; the shallower lists reuse the deep one's layers, so every agent shares the same base library of 60),
each with exact and learned higher layers. The question (Sec. 6.5): does depth make the agent learn faster
than the shallow hierarchy with the same base library?
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np

from hlmdp.agents.online import expected_episode_steps
from hlmdp.domains import city
from hlmdp.experiment import Config, Count, Experiment, Index, NonEmpty
from hlmdp.experiments.common import learner_bytes, nmf_bytes, pyplot
from hlmdp.experiments.fig6_4_continue import compare, layer_name, plot_agents, prefix_hierarchies


@dataclass(frozen=True)
class CityHierarchyConfig(Config):
    """Room-goal tasks ``rooms``, ``epochs`` episodes of at most ``max_steps`` steps under ``nongoal``; flat and
    the layer sizes in ``hierarchies``, each under every mode in ``highers``."""

    rooms: Annotated[tuple[Index, ...], NonEmpty] = (0, 59, 22, 37)
    epochs: Count = 100
    max_steps: Count = 1000
    nongoal: Literal["terminate", "continue"] = "continue"
    hierarchies: Annotated[tuple[tuple[Count, ...], ...], NonEmpty] = ((60,), (60, 15), (60, 15, 3))
    highers: Annotated[tuple[Literal["exact", "learned"], ...], NonEmpty] = ("exact", "learned")


def run(config: CityHierarchyConfig, seeds):
    lm = city()
    room = np.asarray(lm.meta["room"])
    for r in config.rooms:
        if not 0 <= r <= int(room.max()):
            raise ValueError(f"rooms must be room labels in [0, {int(room.max())}], got {r}")
    tasks = [lm.goal(np.flatnonzero(room == r)) for r in config.rooms]
    hier = prefix_hierarchies(lm, config.hierarchies)
    named = {layer_name(s): hier[tuple(s)] for s in config.hierarchies}
    agents = compare(
        lm, tasks, named, config.highers, seeds, epochs=config.epochs, max_steps=config.max_steps,
        nongoal=config.nongoal,
    )  # fmt: skip
    optimal = [expected_episode_steps(lm, lm.solve(q), q, config.max_steps)["mean_steps"] for q in tasks]
    return {"agents": agents, "optimal_steps": optimal, "rooms": list(config.rooms)}


def plot(record):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    title = f"city (960 states), room goals, cap {cfg['max_steps']}, non-goal exits: {cfg['nongoal']}"
    plot_agents(ax, res["agents"], res["optimal_steps"], len(res["rooms"]), cfg["epochs"], title)
    fig.tight_layout()
    return fig


FULL = CityHierarchyConfig(seeds=10)


def peak_bytes(config: CityHierarchyConfig, n_seeds: int) -> float:
    """Estimated peak bytes: one batched run per seed for every agent on the city, and each layer's NMF."""
    agents = 1 + len(config.hierarchies) * len(config.highers)
    return learner_bytes(n_seeds, 1920, agents * len(config.rooms) * config.epochs) + nmf_bytes(960, 960, 960)


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="city_hierarchy",
    title="City (960 states), continuing episodes: flat vs [60] vs [60, 15] vs [60, 15, 3], exact vs learned",
    thesis="Fig 6.2 / 6.3 / Sec. 6.5 (protocol departure: non-goal exits do not end the episode)",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, seeds=2, epochs=2, max_steps=50, rooms=(0, 59), hierarchies=((6,), (6, 2))),
)

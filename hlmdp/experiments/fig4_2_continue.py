"""Fig 4.2 under continuing episodes: four rooms, corner and room goals, flat vs k4 / k12 / k52, exact vs learned.

The protocol of ``fig4_2`` (tasks TL, BR, BL, TR, ``epochs`` epochs each, cap ``max_steps``, R = ``len(seeds)``
runs batched with stream ``SeedSequence(seeds)``, default online options) with the departure
``nongoal="continue"`` of ``fig6_4_continue`` (a non-goal exit reveals ``q_B = 0``, the agent stays where it was,
every step counts). Each library of ``k`` subtasks is a one-layer hierarchy (``k4``) whose higher layer is
either solved exactly at each consult (``k4_exact``) or z-learned (``k4_learned``). Results per goal kind
(``"corner"``: the corner's shadow; ``"room"``: the shadows of its room): ``agents[name]`` with the step
statistics of :func:`hlmdp.experiments.fig6_4_continue.compare`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Literal

from hlmdp.agents.online import expected_episode_steps
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment, NonEmpty
from hlmdp.experiments.common import learner_bytes, nmf_bytes
from hlmdp.experiments.fig4_2 import tasks_for
from hlmdp.experiments.fig6_4_continue import compare, layer_name, plot_panels
from hlmdp.hierarchy import Hierarchy


@dataclass(frozen=True)
class Fig42ContinueConfig(Config):
    """Tasks ``tasks`` for each goal kind in ``goals``, ``epochs`` episodes of at most ``max_steps`` steps under
    ``nongoal``; flat and a library per size in ``ks``, each under every mode in ``highers``."""

    tasks: Annotated[tuple[Literal["TL", "TR", "BL", "BR"], ...], NonEmpty] = ("TL", "BR", "BL", "TR")
    goals: Annotated[tuple[Literal["corner", "room"], ...], NonEmpty] = ("corner", "room")
    epochs: Count = 150
    max_steps: Count = 100
    nongoal: Literal["terminate", "continue"] = "continue"
    ks: tuple[Count, ...] = (4, 12, 52)
    highers: Annotated[tuple[Literal["exact", "learned"], ...], NonEmpty] = ("exact", "learned")


def run(config: Fig42ContinueConfig, seeds):
    lm = four_rooms()
    named = {layer_name([k], "k"): Hierarchy.build(lm, [k]) for k in config.ks}
    out = {}
    for goals in config.goals:
        tasks = tasks_for(lm, config.tasks, goals)
        agents = compare(
            lm, tasks, named, config.highers, seeds, epochs=config.epochs, max_steps=config.max_steps,
            nongoal=config.nongoal,
        )  # fmt: skip
        optimal = [expected_episode_steps(lm, lm.solve(q), q, config.max_steps)["mean_steps"] for q in tasks]
        out[goals] = {"agents": agents, "optimal_steps": optimal}
    return {"goals": out, "tasks": list(config.tasks)}


def plot(record):
    res, cfg = record["results"], record["config"]

    def title(goals, _):
        return f"four rooms, {goals} goals, cap {cfg['max_steps']}, non-goal exits: {cfg['nongoal']}"

    return plot_panels(res["goals"], len(res["tasks"]), cfg["epochs"], title)


FULL = Fig42ContinueConfig(seeds=10)


def peak_bytes(config: Fig42ContinueConfig, n_seeds: int) -> float:
    """Estimated peak bytes: one batched run per seed for every agent and goal kind, with its curves."""
    agents = (1 + len(config.ks) * len(config.highers)) * len(config.goals)
    return learner_bytes(n_seeds, 208, agents * len(config.tasks) * config.epochs) + nmf_bytes(
        104, 104, max(config.ks, default=1)
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig4_2_continue",
    title="Four rooms, continuing episodes: flat vs k4 / k12 / k52, exact vs learned higher layer",
    thesis="Fig 4.2 (protocol departure: non-goal exits do not end the episode)",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, seeds=2, epochs=3, max_steps=40, ks=(4,), tasks=("TL", "BR")),
)

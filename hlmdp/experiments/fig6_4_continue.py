"""Fig 6.4 under continuing episodes: the ring, flat vs [66], [66, 22], [66, 22, 7], exact vs learned higher layers.

The protocol of ``fig6_4`` (tasks Q1, Q3, Q2, Q4, ``epochs`` epochs each, cap ``max_steps``, R = ``len(seeds)``
runs batched with stream ``SeedSequence(seeds)``) with one departure from Alg. 2: ``nongoal="continue"``
(:mod:`hlmdp.agents.zlearning`): a non-goal exit reveals its ``q_B = 0`` and the agent stays where it was,
every step counting, so an episode ends only at the goal or the cap. Under Alg. 2's "terminate" any agent is
bounded at about 663 steps per epoch and 38% success on the ring (derivation in :mod:`hlmdp.agents.zlearning`),
whatever its library; "continue" is the protocol in which a hierarchy can show its worth.

Agents: ``flat`` (:class:`hlmdp.agents.ZLearning`) and, per layer-size list, the online/deep MLMDP with
``higher="exact"`` (the top layer solved under ``q̂_B`` at each consult) and ``higher="learned"`` (every layer
above the base z-learns, :class:`hlmdp.agents.online.OnlineMLMDP`), named ``L66_exact``, ``L66-22-7_learned``.
Statistics per agent (:func:`hlmdp.experiments.common.step_summary`): ``mean_steps``, ``sd``, ``success``,
``first30``, ``last30``, ``curve``; ``ratio_to_flat`` = ``mean_steps / flat mean_steps``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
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
from hlmdp.lmdp import LMDP
from hlmdp.utils import progress, quiet_progress

Higher = Literal["exact", "learned"]


@dataclass(frozen=True)
class Fig64ContinueConfig(Config):
    """Ring of ``n`` states; tasks ``tasks``, ``epochs`` episodes of at most ``max_steps`` steps each under
    ``nongoal``; flat and the layer sizes in ``hierarchies``, each under every mode in ``highers``; the online
    options ``weighting`` and ``consult`` (:class:`hlmdp.agents.online.OnlineMLMDP`)."""

    n: Annotated[int, Range(4)] = 200
    tasks: Annotated[tuple[Literal["Q1", "Q2", "Q3", "Q4"], ...], NonEmpty] = ("Q1", "Q3", "Q2", "Q4")
    epochs: Count = 150
    max_steps: Count = 1000
    nongoal: Literal["terminate", "continue"] = "continue"
    hierarchies: Annotated[tuple[tuple[Count, ...], ...], NonEmpty] = ((66,), (66, 22), (66, 22, 7))
    highers: Annotated[tuple[Higher, ...], NonEmpty] = ("exact", "learned")
    weighting: Literal["narrative", "literal", "geometric"] = "narrative"
    consult: Literal["passive", "every", "controlled"] = "passive"


def layer_name(sizes: Sequence[int], prefix: str = "L") -> str:
    """``L66-22-7`` for layer sizes ``(66, 22, 7)`` (``prefix`` ``"k"`` gives ``k4`` for ``(4,)``)."""
    return prefix + "-".join(map(str, sizes))


def prefix_hierarchies(lm: LMDP, specs: Sequence[Sequence[int]]) -> dict[tuple[int, ...], Hierarchy]:
    """One :class:`Hierarchy` per size list; a list that is a prefix of a deeper one reuses its layers."""
    out: dict[tuple[int, ...], Hierarchy] = {}
    for sizes in sorted((tuple(int(k) for k in s) for s in specs), key=len, reverse=True):
        if sizes in out:
            continue
        parent = next((h for s, h in out.items() if s[: len(sizes)] == sizes), None)
        if parent is None:
            out[sizes] = Hierarchy.build(lm, list(sizes))
        else:
            out[sizes] = Hierarchy(parent.layers[: len(sizes) + 1], parent.libraries[: len(sizes)])
    return out


def compare(
    lm: LMDP,
    tasks: Sequence[np.ndarray],
    hierarchies: Mapping[str, Hierarchy],
    highers: Sequence[str],
    seeds: Sequence[int],
    *,
    epochs: int,
    max_steps: int,
    nongoal: str,
    **online,
) -> dict:
    """Flat z-learning and every ``hierarchies[name]`` under every mode in ``highers`` on one task sequence.

    Every agent gets the stream ``SeedSequence(seeds)`` (R = ``len(seeds)`` runs batched) and the episode
    protocol ``nongoal``; ``online`` are further :class:`OnlineMLMDP` options. Returns ``{agent name: step
    statistics with seconds and ratio_to_flat}``, names ``flat`` and ``{name}_{higher}``.
    """
    ss = np.random.SeedSequence(list(seeds))
    R = len(seeds)
    agents: dict[str, dict] = {}
    runs = [("flat", None, None)] + [(n, h, m) for n, h in hierarchies.items() for m in highers]
    for name, h, mode in progress(runs, total=len(runs), desc="agents"):
        t0 = time.perf_counter()
        if h is None:
            agent = ZLearning(lm, R, seed=ss, nongoal=nongoal)
        else:
            agent = OnlineMLMDP(lm, R, h, seed=ss, nongoal=nongoal, higher=mode, **online)
            name = f"{name}_{mode}"
        with quiet_progress():  # the one bar is over the agents
            c = run_sequence(agent, tasks, epochs, max_steps)
        agents[name] = step_summary(c.steps, c.success, epochs) | {"seconds": time.perf_counter() - t0}
    flat = agents["flat"]["mean_steps"]
    for a in agents.values():
        a["ratio_to_flat"] = a["mean_steps"] / flat
    return agents


def run(config: Fig64ContinueConfig, seeds):
    lm = ring(config.n)
    tasks = [lm.goal(lm.meta["tasks"][t]) for t in config.tasks]
    hier = prefix_hierarchies(lm, config.hierarchies)
    named = {layer_name(s): hier[tuple(s)] for s in config.hierarchies}
    agents = compare(
        lm, tasks, named, config.highers, seeds, epochs=config.epochs, max_steps=config.max_steps,
        nongoal=config.nongoal, weighting=config.weighting, consult=config.consult,
    )  # fmt: skip
    optimal = [expected_episode_steps(lm, lm.solve(q), q, config.max_steps)["mean_steps"] for q in tasks]
    return {"agents": agents, "optimal_steps": optimal, "tasks": list(config.tasks)}


def plot_agents(ax, agents: Mapping[str, dict], optimal, n_tasks: int, epochs: int, title: str) -> None:
    """Learning curves of ``agents`` (learned higher layers dashed), the optimum dotted, task boundaries."""
    for name, a in agents.items():
        ls = "--" if name.endswith("_learned") else "-"
        plot_curve(ax, a["curve"], ls, lw=1.1, label=f"{name} ({a['mean_steps']:.0f})")
    ax.axhline(np.mean(optimal), color="k", ls=":", lw=0.8, label="optimal")
    task_boundaries(ax, n_tasks, epochs)
    ax.set(xlabel="epoch", ylabel="steps per epoch", title=title)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14))  # under the axes


def plot_panels(panels: Mapping[str, dict], n_tasks: int, epochs: int, title_of, *, ylim=None):
    """One :func:`plot_agents` panel per entry of ``panels`` (each with ``agents`` and ``optimal_steps``),
    side by side; ``title_of(key, panel)`` names each panel."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(7 * len(panels), 5.5), squeeze=False)
    for ax, (key, r) in zip(axes[0], panels.items(), strict=True):
        plot_agents(ax, r["agents"], r["optimal_steps"], n_tasks, epochs, title_of(key, r))
        if ylim is not None:
            ax.set_ylim(*ylim)
    fig.tight_layout()
    return fig


def plot(record):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    title = f"ring, cap {cfg['max_steps']}, non-goal exits: {cfg['nongoal']}"
    plot_agents(ax, res["agents"], res["optimal_steps"], len(res["tasks"]), cfg["epochs"], title)
    fig.tight_layout()
    return fig


FULL = Fig64ContinueConfig(seeds=10)


def peak_bytes(config: Fig64ContinueConfig, n_seeds: int) -> float:
    """Estimated peak bytes: one batched run per seed for every agent on the ring, and each layer's NMF."""
    agents = 1 + len(config.hierarchies) * len(config.highers)
    return learner_bytes(n_seeds, 2 * config.n, agents * len(config.tasks) * config.epochs) + nmf_bytes(
        config.n, config.n, config.n
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig6_4_continue",
    title="Ring, continuing episodes: flat vs [66], [66, 22], [66, 22, 7], exact vs learned higher layers",
    thesis="Fig 6.4 (protocol departure: non-goal exits do not end the episode)",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, seeds=2, n=40, epochs=3, max_steps=200, hierarchies=((12,), (12, 4))),
)

"""Fig 4.2: the online MLMDP on four rooms (Sec. 4.3, A.5) — literal corner goals, room goals, sensitivity.

Every agent runs the same task sequence (TL, BR, BL, TR by default), ``epochs`` epochs each, episodes of at
most ``max_steps`` steps, with the R = ``len(seeds)`` independent runs batched in one agent whose stream is
``SeedSequence(seeds)``. Statistics: ``mean_steps`` (all epochs, all runs), ``sd`` (over runs of each run's
mean), ``first30`` (mean over the first 30 epochs of each task), ``curve`` (mean over runs per epoch).
``library_steps`` is the exact expected episode length when following the library estimate with the
*true* ``q_B`` (no learning) and ``optimal_steps`` that of the optimal controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Annotated, Any, Literal

import numpy as np

from hlmdp.agents import ZLearning, run_sequence
from hlmdp.agents.online import OnlineMLMDP, expected_episode_steps, library_estimate
from hlmdp.domains import four_rooms
from hlmdp.experiment import (
    Config,
    Count,
    Experiment,
    NonEmpty,
    Positive,
    Range,
    SettingsError,
    settings_dict,
)
from hlmdp.experiments.common import (
    corner_goals,
    learner_bytes,
    nmf_bytes,
    plot_curve,
    pyplot,
    step_summary,
    task_boundaries,
)
from hlmdp.hierarchy import Hierarchy

ROOM_OF_CORNER = {"TL": 0, "TR": 1, "BL": 2, "BR": 3}  # four_rooms meta["rooms"] labels
Weighting = Literal[
    "narrative", "literal", "geometric"
]  # geometric: the named variant of hlmdp.agents.online


@dataclass(frozen=True)
class Fig42Config(Config):
    """The task sequence ``tasks`` with ``goals`` (``"corner"`` or ``"room"``), ``epochs`` episodes of at most
    ``max_steps`` steps each; the flat ``agents`` and an online MLMDP per library size in ``ks`` and
    ``weightings``, with the online options ``prior``, ``fit``, ``read``, ``consult`` (Alg. 2) and the
    hierarchy's ``alpha``."""

    tasks: Annotated[tuple[Literal["TL", "TR", "BL", "BR"], ...], NonEmpty] = ("TL", "BR", "BL", "TR")
    epochs: Count = 150
    max_steps: Count = 100
    agents: tuple[Literal["flat"], ...] = ("flat",)
    ks: tuple[Count, ...] = (4, 12, 52)
    weightings: Annotated[tuple[Weighting, ...], NonEmpty] = ("narrative", "literal", "geometric")
    goals: Literal["corner", "room"] = "corner"
    prior: Annotated[float, Range(0, 1)] = 1.0
    fit: Literal["plain", "weighted", "nnls"] = "plain"
    read: Literal["entered", "argmax", "soft"] = "entered"
    consult: Literal["passive", "every", "controlled"] = "passive"
    alpha: Positive = 1.0


def tasks_for(lm, names, goals):
    """``q_B`` per task: the corner's shadow ("corner") or the shadows of its whole room ("room")."""
    if goals == "corner":
        return corner_goals(lm, names)
    if goals == "room":
        rooms = lm.meta["rooms"]
        return [lm.goal(np.flatnonzero(rooms == ROOM_OF_CORNER[n])) for n in names]
    raise ValueError(f"goals must be 'corner' or 'room', got {goals!r}")


def run_agents(cfg: Fig42Config, seeds, lm=None, hierarchies=None):
    lm = lm or four_rooms()
    tasks = tasks_for(lm, cfg.tasks, cfg.goals)
    ss = np.random.SeedSequence(seeds)
    R, E, T = len(seeds), cfg.epochs, cfg.max_steps
    out, library_steps = {}, {}
    if "flat" in cfg.agents:
        c = run_sequence(ZLearning(lm, R, seed=ss), tasks, E, T, desc="flat")
        out["flat"] = step_summary(c.steps, c.success, E, last30=False)
    hierarchies = hierarchies if hierarchies is not None else {}
    for k in cfg.ks:
        h = hierarchies.get(k) or Hierarchy.build(lm, [k], alpha=cfg.alpha)
        hierarchies[k] = h
        library_steps[f"k{k}"] = [
            expected_episode_steps(lm, library_estimate(lm, h.libraries[0], q, fit=cfg.fit), q, T)[
                "mean_steps"
            ]
            for q in tasks
        ]
        for weighting in cfg.weightings:
            name = f"k{k}" if weighting == "narrative" else f"k{k}_{weighting}"
            agent = OnlineMLMDP(
                lm,
                R,
                h,
                seed=ss,
                weighting=weighting,
                prior=cfg.prior,
                fit=cfg.fit,
                read=cfg.read,
                consult=cfg.consult,
            )
            c = run_sequence(agent, tasks, E, T, desc=name)
            out[name] = step_summary(c.steps, c.success, E, last30=False)
    optimal = [expected_episode_steps(lm, lm.solve(q), q, T)["mean_steps"] for q in tasks]
    return {
        "agents": out,
        "library_steps": library_steps,
        "optimal_steps": optimal,
        "tasks": list(cfg.tasks),
        "goals": cfg.goals,
    }


def run(config: Fig42Config, seeds):
    return run_agents(config, seeds)


def plot(record):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    names = list(res["agents"])
    variants = sorted({n.split("_", 1)[1] if "_" in n else "narrative" for n in names if n != "flat"})
    fig, axes = plt.subplots(1, len(variants), figsize=(6 * len(variants), 4), squeeze=False)
    for ax, v in zip(axes[0], variants, strict=True):
        for n in names:
            if n != "flat" and (n.split("_", 1)[1] if "_" in n else "narrative") != v:
                continue
            a = res["agents"][n]
            plot_curve(ax, a["curve"], label=f"{n} ({a['mean_steps']:.1f})")
        task_boundaries(ax, len(res["tasks"]), cfg["epochs"])
        ax.set(
            xlabel="epoch",
            ylabel="steps per epoch",
            title=f"{record['id']}: {v} weighting",
            ylim=(0, cfg["max_steps"] + 2),
        )
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


BASE = Fig42Config(seeds=10)
QUICK = {"seeds": 2, "epochs": 15, "ks": (4, 12), "weightings": ("narrative", "literal")}

# ---------------------------------------------------------------------------------- sensitivity
FACTORS = {
    "prior": [1.0, 0.5, 0.1, 0.0],  # 0 = the pessimistic initialisation of Sec. 4.3
    "fit": ["plain", "weighted", "nnls"],
    "weightings": [["literal"], ["narrative"], ["geometric"]],
    "epochs": [150, 500, 1000],
    "goals": ["corner", "room"],
}
# The prototype's stack of four departures (room goals, prior 0.1, weighted fit, narrative weighting).
COMBINATION = {"goals": "room", "prior": 0.1, "fit": "weighted", "weightings": ["narrative"]}


@dataclass(frozen=True)
class Fig42SensitivityConfig(Fig42Config):
    """:class:`Fig42Config` (one weighting) plus the ``factors`` varied one at a time (setting -> values, as
    JSON) and one ``combination`` of changes."""

    factors: dict[str, tuple[Any, ...]] = field(default_factory=lambda: dict(FACTORS))
    combination: dict[str, Any] = field(default_factory=lambda: dict(COMBINATION))

    def __post_init__(self) -> None:
        super().__post_init__()
        allowed = Fig42Config.keys()
        for name, keys in (("factors", self.factors), ("combination", self.combination)):
            unknown = sorted(set(keys) - set(allowed))
            if unknown:
                raise SettingsError(f"{name} names no setting(s) {unknown}; settings: {allowed}")


def run_sensitivity(config: Fig42SensitivityConfig, seeds):
    lm = four_rooms()
    hierarchies: dict = {}
    base = replace(config, factors={}, combination={})
    plain = settings_dict(base)  # the values as JSON, as the factors give them
    variants = {"base": {}}
    for factor, values in config.factors.items():
        for v in values:
            if v != plain[factor]:
                variants[f"{factor}={v if not isinstance(v, list) else v[0]}"] = {factor: v}
    variants["combination"] = config.combination
    out = {}
    for name, change in variants.items():
        cfg = replace(base, **change)
        res = run_agents(cfg, seeds, lm=lm, hierarchies=hierarchies)
        agents = {a.split("_")[0]: r for a, r in res["agents"].items()}  # one weighting per variant
        out[name] = {
            "change": change,
            "weighting": cfg.weightings[0],
            "mean_steps": {a: r["mean_steps"] for a, r in agents.items()},
            "sd": {a: r["sd"] for a, r in agents.items()},
            "first30": {a: r["first30"] for a, r in agents.items()},
        }
    return {"variants": out}


def plot_sensitivity(record):
    plt = pyplot()
    var = record["results"]["variants"]
    names = list(var)
    agents = list(var[names[0]]["mean_steps"])
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(names)), 4))
    x = np.arange(len(names))
    width = 0.8 / len(agents)
    for i, a in enumerate(agents):
        ys = [var[n]["mean_steps"].get(a, np.nan) for n in names]
        ax.bar(x + i * width, ys, width, yerr=[var[n]["sd"].get(a, 0) for n in names], label=a)
    ax.set_xticks(x + 0.4 - width / 2, names, rotation=40, ha="right", fontsize=8)
    ax.set(ylabel="mean steps per epoch", title="fig4_2 sensitivity (one factor at a time)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


SENSITIVITY = Fig42SensitivityConfig(seeds=10, weightings=("literal",))


def peak_bytes(config: Fig42Config, n_seeds: int) -> float:
    """Estimated peak bytes: one batched run per seed for every agent, with its curves."""
    agents = 1 + len(config.ks) * len(config.weightings)
    return learner_bytes(n_seeds, 208, agents * len(config.tasks) * config.epochs) + nmf_bytes(
        104, 104, max(config.ks, default=1)
    )


EXPERIMENTS = [
    Experiment(
        peak_bytes=peak_bytes,
        id="fig4_2",
        title="Online MLMDP on four rooms, literal corner goals, k = 4, 12, 52 vs flat, both weightings",
        thesis="Fig 4.2",
        run=run,
        plot=plot,
        config=BASE,
        quick=QUICK,
    ),
    Experiment(
        peak_bytes=peak_bytes,
        id="fig4_2_rooms",
        title="Online MLMDP on four rooms with room goals (each task = the exits of the corner's room)",
        thesis="Fig 4.2 (Sec. 4.3 post-office argument)",
        run=run,
        plot=plot,
        config=replace(BASE, goals="room"),
        quick=QUICK,
    ),
    Experiment(
        peak_bytes=peak_bytes,
        id="fig4_2_sensitivity",
        title="Online MLMDP sensitivity: one factor at a time from the literal setup, plus one combination",
        thesis="Fig 4.2 (robustness)",
        run=run_sensitivity,
        plot=plot_sensitivity,
        config=SENSITIVITY,
        quick=replace(
            SENSITIVITY,
            seeds=2,
            epochs=10,
            ks=(4,),
            factors={
                "prior": [1.0, 0.1],
                "fit": ["plain", "nnls"],
                "epochs": [10, 20],
                "goals": ["corner", "room"],
            },
        ),
    ),
]

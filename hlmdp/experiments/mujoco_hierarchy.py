"""The whole stack on MuJoCo reacher graphs: flat z-learning vs the online MLMDP (Alg. 2, Sec. 4.3) vs a deep
hierarchy (Sec. 6.5), on the sampled reacher2 graph (24^2 cells) and a reacher3 graph of 16^3 cells.

Graphs come from :func:`hlmdp.mujoco.discretise.discretise` (disk-cached). Tasks are reacher targets: a
:class:`hlmdp.mujoco.scenes.TargetRegion` per ``targets`` entry ``(x, y, radius)``; its goal cells are the joint
cells whose fingertip can lie in the disc (decided on cell corners, :meth:`CellGraph.region_cells`), one task
with many primitive goal states (Sec. 6.2). Planning and learning happen on the graph LMDP exactly as the
thesis' agents do on grid LMDPs, with the protocol of ``fig4_2``: the tasks are presented one after another,
``epochs`` epochs each, episodes start uniformly over interior states and last at most ``max_steps`` steps,
the learning rate follows Eqn A.5, and the R = ``len(seeds)`` runs are batched in one agent with stream
``SeedSequence(seeds)``.

Agents per graph: ``flat`` (:class:`hlmdp.agents.ZLearning`); ``k{k}`` the online MLMDP (Alg. 2) with an NMF
library of ``k`` subtasks (default options: narrative weighting, plain fit, entered read, passive
consult); ``L{sizes}`` a deep hierarchy (``"heuristic"`` = the ``k^k = N`` sizes, or a hand-chosen list);
each library agent also under the ``geometric`` weighting variant (suffix ``_geometric``). Libraries that
are a prefix of a deeper hierarchy reuse its layers (one NMF per base library).

Choices the thesis leaves open: ``library_steps`` is the exact expected episode length of the library
estimate under the *true* ``q_B`` (no learning) and ``optimal_steps`` that of the exact solve (both by
:func:`hlmdp.agents.online.expected_episode_steps`); the NMF subtasks drawn are those of the ``subtask_k``
library the agents use (the thesis' NMF settings of Sec. 3.3), each reacher2 cell labelled by ``argmax_j D[s, j]``.
``execute`` runs the final controller of the flat agent and of one library agent (run 0, last task) back
in the simulator with :func:`hlmdp.mujoco.execute.execute`, against the exact solve and random controls.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from hlmdp.agents import ZLearning
from hlmdp.agents.base import run_sequence
from hlmdp.agents.online import OnlineMLMDP, expected_episode_steps, library_estimate
from hlmdp.desirability import Desirability
from hlmdp.experiment import Config, Experiment, Settings
from hlmdp.experiments.common import plot_curve, pyplot, step_summary, task_boundaries
from hlmdp.hierarchy import Hierarchy, heuristic_sizes
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import ExecutorOptions
from hlmdp.mujoco.render import heatmap_png, workspace_png
from hlmdp.mujoco.scenes import TargetRegion
from hlmdp.utils import progress


@dataclass(frozen=True)
class GraphSettings(Settings):
    """One scene's graph (``overrides`` of its discretisation settings), the library sizes ``ks``, the
    ``deep`` layer sizes (``"heuristic"``: the ``k^k = N`` sizes) and the drawn library ``subtask_k`` (or None)."""

    scene: str
    overrides: dict[str, Any] = field(default_factory=dict)
    ks: tuple[int, ...] = ()
    deep: Literal["heuristic"] | tuple[int, ...] = "heuristic"
    subtask_k: int | None = None


@dataclass(frozen=True)
class ExecuteSettings(Settings):
    """Which ``graph``'s final controllers of ``agents`` run back in the simulator: ``executor``,
    ``episodes`` from random starts, ``K`` physics steps per macro-step, at most ``max_steps`` macro-steps."""

    graph: str
    agents: tuple[str, ...] = ("flat",)
    executor: str = "greedy"
    episodes: int = 64
    K: int = 16
    max_steps: int = 100


@dataclass(frozen=True)
class MujocoHierarchyConfig(Config):
    """Reacher ``targets`` ``(x, y, radius)`` presented in order, ``epochs`` episodes of at most ``max_steps``
    steps each; library agents under each of ``weightings``; ``probes`` states of the final diagnostics;
    the ``graphs`` by key and the optional ``execute`` check."""

    targets: tuple[tuple[float, float, float], ...] = ()
    epochs: int = 150
    max_steps: int = 100
    weightings: tuple[Literal["narrative", "literal", "geometric"], ...] = ("narrative", "geometric")
    probes: int = 256
    graphs: dict[str, GraphSettings] = field(default_factory=dict)
    execute: ExecuteSettings | None = None


def _name(sizes) -> str:
    return f"k{sizes[0]}" if len(sizes) == 1 else "L" + "-".join(map(str, sizes))


def diagnostics(agent, q_B, *, probes: int = 256, seed: int = 0) -> dict:
    """Why a library does or does not steer, measured at the end of the last task.

    ``revealed_nongoal_share``: share of non-goal boundary states whose reward the agent has observed (its
    ``z_B = q_B = 0``; unobserved ones keep the prior), mean over runs. For library agents, also
    ``subtask_reward_share``: at ``probes`` random interior states, the share at which a consultation of the
    higher layer in-paints a nonzero subtask reward ``q_T`` (Eqn 4.6) given run 0's final ``q̂_B``, and
    ``subtask_reward_mean`` (mean ``sum q_T``). The probe overwrites the agent's per-run consultation state
    (``q_T``, ``w``, ``z_hl``), so it is taken after the agent's last use.
    """
    lm, n_i = agent.lm, agent.lm.n_interior
    goal = np.asarray(q_B) > 0
    out = {"revealed_nongoal_share": float((agent.z[:, n_i:][:, ~goal] == 0).mean())}
    if isinstance(agent, OnlineMLMDP):
        s = np.random.default_rng(seed).choice(n_i, size=min(probes, n_i), replace=False)
        m, k = s.size, agent.q_T.shape[1]
        agent.q_hat = np.repeat(agent.q_hat[:1], m, axis=0)
        agent.w = np.repeat(agent.w[:1], m, axis=0)
        agent.q_T, agent.z_hl = np.zeros((m, k)), np.zeros((m, lm.n_states))
        agent.consults = np.zeros(m, dtype=np.int64)
        agent.consult(np.arange(m), s)
        out["subtask_reward_share"] = float(np.mean(agent.q_T.sum(axis=1) > 0))
        out["subtask_reward_mean"] = float(agent.q_T.sum(axis=1).mean())
    return out


def regions(targets):

    return [
        TargetRegion((float(x), float(y)), float(r), label=f"target at ({x:g}, {y:g}), r {r:g}")
        for x, y, r in targets
    ]


def build_hierarchies(lm, specs: list) -> tuple[dict, dict]:
    """One :class:`Hierarchy` per layer-size list (``"heuristic"`` resolved); prefixes share layers.

    Returns ``({tuple(sizes): Hierarchy}, {name: build seconds})``; the deepest lists are built first so that
    a shallower list that is their prefix costs nothing.
    """
    resolved = [heuristic_sizes(lm.n_interior) if s == "heuristic" else [int(k) for k in s] for s in specs]
    out, secs = {}, {}
    for sizes in progress(sorted(resolved, key=len, reverse=True), total=len(resolved), desc="NMF"):
        t = tuple(sizes)
        if t in out:
            continue
        parent = next((h for s, h in out.items() if s[: len(t)] == t), None)
        if parent is not None:
            out[t] = Hierarchy(parent.layers[: len(t) + 1], parent.libraries[: len(t)])
            secs[_name(sizes)] = 0.0
            continue
        t0 = time.perf_counter()
        out[t] = Hierarchy.build(lm, sizes)
        secs[_name(sizes)] = time.perf_counter() - t0
    return out, secs


def run_graph(gcfg: GraphSettings, cfg: MujocoHierarchyConfig, seeds: list[int]) -> tuple[dict, object, dict]:
    """All agents on one scene's graph; returns (results, graph, {name: run 0's final z_eff of the last task})."""

    t0 = time.perf_counter()
    graph = discretise(gcfg.scene, **gcfg.overrides)
    load_s = time.perf_counter() - t0
    lm = graph.lmdp
    regs = regions(cfg.targets)
    goal_cells = [graph.region_cells(r) for r in regs]
    tasks = [lm.goal(c) for c in goal_cells]
    specs = [[k] for k in gcfg.ks] + [gcfg.deep]
    if gcfg.subtask_k:
        specs.append([gcfg.subtask_k])  # the drawn library, also when no agent uses it
    hier, nmf_s = build_hierarchies(lm, specs)
    ss = np.random.SeedSequence(seeds)
    R, E, T = len(seeds), cfg.epochs, cfg.max_steps
    agents, final, library_steps = {}, {}, {}
    t = time.perf_counter()
    flat = ZLearning(lm, R, seed=ss)
    c = run_sequence(flat, tasks, E, T, desc=f"{gcfg.scene} flat")
    agents["flat"] = _timed(c, E, t) | diagnostics(flat, tasks[-1])
    final["flat"] = flat.z[0].copy()
    order = [(k,) for k in gcfg.ks]
    deep = heuristic_sizes(lm.n_interior) if gcfg.deep == "heuristic" else gcfg.deep
    order.append(tuple(deep))
    for sizes in dict.fromkeys(order):
        h = hier[sizes]
        base = _name(sizes)
        library_steps[base] = [
            expected_episode_steps(lm, library_estimate(lm, h.libraries[0], q), q, T)["mean_steps"]
            for q in tasks
        ]
        for weighting in cfg.weightings:
            name = base if weighting == "narrative" else f"{base}_{weighting}"
            t = time.perf_counter()
            agent = OnlineMLMDP(lm, R, h, seed=ss, weighting=weighting)
            c = run_sequence(agent, tasks, E, T, desc=f"{gcfg.scene} {name}")
            agents[name] = _timed(c, E, t) | {"sizes": list(sizes)}
            final[name] = agent.effective_z(np.arange(1))[0]  # run 0's final controller (before the probe)
            agents[name] |= diagnostics(agent, tasks[-1], probes=cfg.probes, seed=seeds[0])
            del agent  # layer-0 dense arrays are n x 2n: do not keep one per agent on the 4k graph
    res = _graph_result(gcfg, graph, tasks, goal_cells, hier, order, T) | {
        "graph_s": load_s, "nmf_s": nmf_s, "agents": agents, "library_steps": library_steps,
    }  # fmt: skip
    return res, graph, final


def _graph_result(
    gcfg: GraphSettings, graph, tasks: list, goal_cells: list, hier: dict, order: list, T: int
) -> dict:
    """The graph's part of :func:`run_graph`'s results: its size and report, the libraries, the optimal
    and passive steps of the tasks, and the drawn subtasks."""
    lm = graph.lmdp
    optimal = [expected_episode_steps(lm, lm.solve(q), q, T)["mean_steps"] for q in tasks]
    passive = [expected_episode_steps(lm, np.ones(lm.n_states), q, T)["mean_steps"] for q in tasks]
    res = {
        "scene": gcfg.scene,
        "cells": int(graph.n),
        "n_boundary": int(lm.n_boundary),
        "grid": list(graph.settings.cells),
        "samples_per_cell": int(graph.settings.samples),
        "graph_build_s": graph.report.get("build_s"),
        "from_cache": bool(graph.from_cache),
        "successors_mean": graph.report.get("successors_mean"),
        "self_loop_share": graph.report.get("self_loop_share"),
        "goal_cells": [len(g) for g in goal_cells],
        "library_sizes": {_name(s): [int(lib.k) for lib in hier[s].libraries] for s in dict.fromkeys(order)},
        "optimal_steps": optimal,
        "passive_steps": passive,
    }
    if gcfg.subtask_k:
        D = hier[(gcfg.subtask_k,)].libraries[0].D
        res["subtasks"] = {
            "k": gcfg.subtask_k,
            "labels": D.argmax(axis=1),
            "cells_per_subtask": np.bincount(D.argmax(axis=1), minlength=D.shape[1]),
        }
    return res


def _timed(curves, epochs: int, t0: float) -> dict:
    """:func:`hlmdp.experiments.common.step_summary` of a run's curves, with the seconds since ``t0``."""
    return step_summary(curves.steps, curves.success, epochs) | {"seconds": time.perf_counter() - t0}


def execute_final(graph, final: dict, cfg: MujocoHierarchyConfig, seed: int) -> dict:
    """Run the last task's final controllers (run 0) in the simulator; exact solve and random as references."""

    ex = cfg.execute
    region = regions(cfg.targets)[-1]
    lm = graph.lmdp
    q = lm.goal(graph.region_cells(region))
    zs = {"exact": lm.solve(q)} | {name: final[name] for name in ex.agents}
    ss = np.random.SeedSequence(seed)
    s_start, *s_ex = ss.spawn(len(zs) + 2)
    starts = random_starts(graph, ex.episodes, exclude=region, seed=np.random.default_rng(s_start))
    out = {"executor": ex.executor, "episodes": ex.episodes, "task": region.label}
    options = ExecutorOptions(ex.executor, n_candidates=ex.K)
    for i, (name, z) in enumerate(zs.items()):
        t = time.perf_counter()
        task = Desirability.from_z(lm, z)
        ep = execute(
            graph, task, region, starts, options, seed=np.random.default_rng(s_ex[i]), max_steps=ex.max_steps
        )
        out[name] = ep.metrics() | {"seconds_wall": time.perf_counter() - t}
    t = time.perf_counter()
    ep = execute(
        graph, None, region, starts, "random", seed=np.random.default_rng(s_ex[-1]), max_steps=ex.max_steps
    )
    out["random"] = ep.metrics() | {"seconds_wall": time.perf_counter() - t}
    return out


def run(config: MujocoHierarchyConfig, seeds):
    t_all = time.perf_counter()
    out = {"graphs": {}}
    for key, gcfg in config.graphs.items():
        res, graph, final = run_graph(gcfg, config, seeds)
        if config.execute and key == config.execute.graph:
            res["execute"] = execute_final(graph, final, config, seeds[0])
        out["graphs"][key] = res
    out["targets"] = [list(map(float, t)) for t in config.targets]
    out["total_s"] = time.perf_counter() - t_all
    return out


# ------------------------------------------------------------------------------------------------ plot
def _subtask_image(record: dict, key: str, which: str):
    """The reacher2 subtask labels drawn by :mod:`hlmdp.mujoco.render` (workspace or joint space) as an image."""
    import tempfile
    from pathlib import Path

    import matplotlib.image as mpimg  # heavy, and needed only to draw

    g = record["config"]["graphs"][key]
    graph = discretise(g["scene"], **g.get("overrides", {}))
    sub = record["results"]["graphs"][key]["subtasks"]
    labels = np.asarray(sub["labels"], dtype=np.float64)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "sub.png"
        title = f"{g['scene']}: {sub['k']} NMF subtasks (argmax D)"
        if which == "workspace":
            workspace_png(graph, labels, p, log=False, cmap="tab10", label="subtask", title=title,
                          regions=regions(record["config"]["targets"]))  # fmt: skip
        else:
            heatmap_png(graph, labels, p, log=False, cmap="tab10", label="subtask", title=title,
                        axes=("shoulder (rad)", "wrist (rad)"))  # fmt: skip
        return mpimg.imread(p)


def plot(record):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    keys = list(res["graphs"])
    sub_key = next((k for k in keys if "subtasks" in res["graphs"][k]), None)
    ncol = len(keys) + (2 if sub_key else 0)
    fig, axes = plt.subplots(1, ncol, figsize=(6 * ncol, 4.6), squeeze=False)
    axes = axes[0]
    for ax, key in zip(axes, keys, strict=False):
        r = res["graphs"][key]
        for name, a in r["agents"].items():
            ls = "--" if name.endswith("_geometric") else "-"
            plot_curve(ax, a["curve"], ls, lw=1.1, label=f"{name} ({a['mean_steps']:.1f})")
        ax.axhline(np.mean(r["optimal_steps"]), color="k", ls=":", lw=0.8, label="optimal")
        task_boundaries(ax, len(res["targets"]), cfg["epochs"])
        ax.set(xlabel="epoch", ylabel="steps per epoch", ylim=(0, cfg["max_steps"] + 2),
               title=f"{key}: {r['cells']} cells, {len(res['targets'])} targets")  # fmt: skip
        ax.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.13))  # under the data
    if sub_key:
        for ax, which in zip(axes[len(keys) :], ("workspace", "joint"), strict=True):
            ax.imshow(_subtask_image(record, sub_key, which))
            ax.set_axis_off()
    fig.tight_layout()
    return fig


TARGETS = ((0.1, 0.1, 0.05), (-0.15, -0.05, 0.05), (0.05, -0.15, 0.05), (-0.1, 0.12, 0.05))
CONFIG = MujocoHierarchyConfig(
    seeds=10,
    targets=TARGETS,
    epochs=150,
    max_steps=100,
    weightings=("narrative", "geometric"),  # narrative: the default; geometric: the named variant
    probes=256,
    graphs={
        # reacher2: the scene's own grid; deep = the k^k = N heuristic ([144, 36, 9, 2] at 576 cells)
        "reacher2": GraphSettings(
            scene="reacher2", overrides={}, ks=(4, 16, 48), deep="heuristic", subtask_k=4
        ),
        # reacher3 at 16^3 = 4096 cells: the dense task basis takes ~11 s and one KL NMF of it 70-80 s at
        # k = 16 or 32 on an idle machine (elementwise n^2 work dominates), but its matmuls grow with k, so
        # the heuristic [819, 163, 32, 6] (~hours) is out of reach: libraries of 16 and 64, deep [64, 8].
        "reacher3": GraphSettings(
            scene="reacher3", overrides={"cells": [16, 16, 16]}, ks=(16, 64), deep=(64, 8)
        ),
    },
    execute=ExecuteSettings(
        graph="reacher2", agents=("flat", "k16"), executor="greedy", episodes=64, K=16, max_steps=100
    ),
)
QUICK = replace(
    CONFIG,
    seeds=2,
    epochs=12,
    max_steps=60,
    weightings=("narrative", "geometric"),
    graphs={
        "reacher2": GraphSettings(
            scene="reacher2",
            overrides={"cells": [12, 12], "samples": 16},
            ks=(4,),
            deep="heuristic",
            subtask_k=4,
        ),
        "reacher3": GraphSettings(
            scene="reacher3", overrides={"cells": [8, 8, 8], "samples": 8}, ks=(8,), deep=(8, 2)
        ),
    },
    execute=ExecuteSettings(
        graph="reacher2", agents=("flat", "k4"), executor="greedy", episodes=8, K=8, max_steps=40
    ),
)

# Labelled extension (not the fig4_2 protocol length): reacher2's flat, k16 and deep agents (both weightings)
# over 1000 epochs per task, to see whether the library helps once the exits have been observed (150 epochs
# reveal at most 150 of the 536 non-goal exits per run).
LONG = replace(CONFIG, epochs=1000, graphs={"reacher2": replace(CONFIG.graphs["reacher2"], ks=(16,))})
LONG_QUICK = replace(
    QUICK,
    epochs=30,
    # ks without subtask_k, as in LONG (the drawn library is then built on its own)
    graphs={"reacher2": replace(QUICK.graphs["reacher2"], ks=(8,))},
    execute=replace(QUICK.execute, agents=("flat", "k8")),
)

EXPERIMENTS = [
    Experiment(
        id="mujoco_hierarchy",
        title="Flat vs online MLMDP vs deep hierarchy on the reacher2 (24^2) and reacher3 (16^3) graphs",
        thesis="Sec. 4.3 / 6.5 protocols on MuJoCo graphs",
        run=run,
        plot=plot,
        config=CONFIG,
        quick=QUICK,
    ),
    Experiment(
        id="mujoco_hierarchy_long",
        title="reacher2: flat vs k16 vs the heuristic deep hierarchy over 1000 epochs per task",
        thesis="Sec. 4.3 / 6.5 protocols on MuJoCo graphs, long horizon",
        run=run,
        plot=plot,
        config=LONG,
        quick=LONG_QUICK,
    ),
]

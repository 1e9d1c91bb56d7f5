"""Does the hierarchy's gain hold as the domain grows? Flat vs every depth, exact and learned, ring and rooms.

The thesis claims the ring results are scale invariant ("the domain is fully extensible, and as such the
results are scale invariant", Sec. 6.5) and that depth helps (Sec. 6.2). Here both are measured: rings of
``rings`` states and four-room grids of room size ``rooms`` (``4 s^2 + 4`` states: 104, 404, 1604), each
with hierarchies of the thesis' factor ratio (layer ``l`` has ``n / factor^l`` states, Sec. 6.4; the ring of
200 gets [66, 22, 7, 2]) of every depth in ``depths`` whose top layer keeps at least 2 states, under every
mode in ``highers``, against flat z-learning on the same seeds (stream ``SeedSequence(seeds)``, R runs
batched), continuing episodes (``nongoal="continue"``, :mod:`hlmdp.agents.zlearning`), cap ``cap * n``.

Ring family (``ring_family``): ``"thesis"`` (default) keeps the per-step cost and shadow weight of
appendix A.1 (0.1, 0.1) at every ``n``, so desirability decays by the same factor per step whatever ``n`` and
a ring of 1800 is not a ring of 200 seen finer (its ``Z`` spans 300 orders of magnitude, 5400 underflows:
a region library then keeps ``log Z`` and the ``"evidence"`` agent scores from it, :mod:`hlmdp.agents.online`).
``"refined"`` makes ring(3n) ring(n) refined: cost and shadow weight scaled by ``(200 / n)^2``. A passive
walk on the ring is diffusive (``n^2`` steps to cross it), and ``z = q_I P z`` in the continuum limit is
``z'' = 2 c z`` per unit step, so ``z`` at a fixed *fraction* of the ring is invariant when ``c n^2`` is; the
shadow exits, one chance ``alpha`` per step, keep their rate per unit of diffusive time the same way.

Libraries: the NMF of each layer's task basis (Sec. 5.4 / 6.3) up to ``nmf_max`` base states, region
tasks above (``Hierarchy.build(..., library="regions")``: the NMF of a ring of 1800 at rank 600 takes about
ten minutes). Agent options: ``weighting`` (default ``"evidence"``, the library in control,
:mod:`hlmdp.agents.online`) and ``evidence_decay``.

Results: ``rows``, one per (domain, n, agent) with ``domain`` (``"ring"`` / ``"rooms"``), ``n`` (interior
states), ``agent`` (``flat``, ``L66-22_exact``, ...), ``depth`` (0 for flat), ``higher`` (None for flat),
``mean_steps`` and ``ratio_to_flat``; ``details[domain/n]`` the build times, the optimum's mean steps and
each agent's :func:`~hlmdp.experiments.common.step_summary` (curves included) and seconds.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np

from hlmdp.agents import ZLearning, run_sequence
from hlmdp.agents.online import OnlineMLMDP, expected_episode_steps
from hlmdp.domains import grid, ring
from hlmdp.experiment import Config, Count, Experiment, Length, NonNegative, Range
from hlmdp.experiments.common import pyplot, step_summary
from hlmdp.experiments.fig6_4_continue import layer_name
from hlmdp.hierarchy import Hierarchy
from hlmdp.lmdp import ALPHA, COST, LMDP
from hlmdp.utils import progress, quiet_progress

Higher = Literal["exact", "learned"]
RING_TASKS = ("Q1", "Q3", "Q2", "Q4")
ROOM_TASKS = ("TL", "BR", "BL", "TR")


@dataclass(frozen=True)
class HierarchyScalingConfig(Config):
    """Rings of ``rings`` states and four rooms of room sizes ``rooms``; the first ``tasks`` tasks of each
    (ring Q1, Q3, Q2, Q4; rooms TL, BR, BL, TR corners), ``epochs`` episodes each, cap ``cap * n``; layer sizes
    ``n / factor^l`` for each depth in ``depths``, under each mode in ``highers``."""

    rings: tuple[Annotated[int, Range(4)], ...] = (200, 600, 1800, 5400)
    rooms: tuple[Annotated[int, Range(2)], ...] = (5, 10, 20)
    tasks: Annotated[int, Range(1, 4)] = 4
    epochs: Count = 150
    cap: Count = 5
    factor: Annotated[int, Range(2)] = 3
    depths: Annotated[tuple[Count, ...], Length(1)] = (1, 2, 3, 4)
    highers: Annotated[tuple[Higher, ...], Length(1)] = ("exact", "learned")
    weighting: Literal["narrative", "literal", "geometric", "evidence"] = "evidence"
    evidence_decay: NonNegative = 1e-3
    nmf_max: Count = 700
    ring_family: Literal["thesis", "refined"] = "thesis"


def four_rooms_grid(s: int) -> LMDP:
    """Four rooms of ``s x s`` cells (walls on the middle row and column, a doorway in the middle of each
    wall; ``s = 5`` is the canonical four rooms' layout), ``meta["tasks"]`` the four corners."""
    n = 2 * s + 1
    free = np.ones((n, n), dtype=bool)
    free[s, :] = False
    free[:, s] = False
    mid = s // 2
    for r, c in ((s, mid), (s, s + 1 + mid), (mid, s), (s + 1 + mid, s)):
        free[r, c] = True
    lm = grid(["".join("." if f else "#" for f in row) for row in free], name=f"rooms{s}")
    corners = {"TL": (0, 0), "BR": (n - 1, n - 1), "BL": (n - 1, 0), "TR": (0, n - 1)}
    lm.meta["tasks"] = {k: int(lm.cell_index([v])[0]) for k, v in corners.items()}
    return lm


def ring_of(n: int, family: str) -> LMDP:
    """The ring of ``n`` states of ``family`` (module docstring: ``"refined"`` scales cost and shadow weight
    by ``(200 / n)^2``, so that ring(3n) is ring(n) refined)."""
    if family == "thesis":
        return ring(n)
    f = (200 / n) ** 2
    return ring(n, alpha=ALPHA * f, cost=COST * f)


def thesis_sizes(n: int, factor: int, depth: int) -> list[int] | None:
    """Layer sizes ``n // factor^l``, ``l = 1..depth`` (Sec. 6.4's factor ratio), None if a layer has < 2."""
    sizes = [n // factor**l for l in range(1, depth + 1)]
    return sizes if sizes[-1] >= 2 else None


def domain_cell(domain: str, lm: LMDP, names: Sequence[str], config: HierarchyScalingConfig, seeds) -> tuple:
    """Flat and every hierarchy on one domain: ``(rows, details)``."""
    n = lm.n_interior
    tasks = [lm.goal(lm.meta["tasks"][t]) for t in names[: config.tasks]]
    cap = config.cap * n
    specs = [(d, s) for d in config.depths if (s := thesis_sizes(n, config.factor, d)) is not None]
    t0 = time.perf_counter()
    library = "nmf" if n <= config.nmf_max else "regions"
    deepest = Hierarchy.build(lm, specs[-1][1], library=library) if specs else None
    build_s = time.perf_counter() - t0
    ss, R = np.random.SeedSequence(list(seeds)), len(seeds)
    agents: dict[str, dict] = {}
    rows = []
    runs = [("flat", 0, None)] + [(layer_name(s), d, m) for d, s in specs for m in config.highers]
    for name, depth, mode in progress(runs, total=len(runs), desc=f"{domain} {n}"):
        t = time.perf_counter()
        if mode is None:
            agent = ZLearning(lm, R, seed=ss, nongoal="continue")
        else:
            h = Hierarchy(deepest.layers[: depth + 1], deepest.libraries[:depth])
            agent = OnlineMLMDP(
                lm, R, h, seed=ss, nongoal="continue", higher=mode, weighting=config.weighting,
                evidence_decay=config.evidence_decay,
            )  # fmt: skip
            name = f"{name}_{mode}"
        with quiet_progress():
            c = run_sequence(agent, tasks, config.epochs, cap)
        agents[name] = step_summary(c.steps, c.success, config.epochs) | {"seconds": time.perf_counter() - t}
        rows.append({"domain": domain, "n": n, "agent": name, "depth": depth, "higher": mode,
                     "mean_steps": agents[name]["mean_steps"]})  # fmt: skip
    for row in rows:
        row["ratio_to_flat"] = row["mean_steps"] / agents["flat"]["mean_steps"]
    optimal = [expected_episode_steps(lm, lm.solve(q), q, cap)["mean_steps"] for q in tasks]
    details = {"library": library, "build_s": build_s, "optimal_steps": optimal, "agents": agents}
    return rows, details


def run(config: HierarchyScalingConfig, seeds):
    domains = [("ring", ring_of(n, config.ring_family), RING_TASKS) for n in config.rings]
    domains += [("rooms", four_rooms_grid(s), ROOM_TASKS) for s in config.rooms]
    rows, details = [], {}
    for domain, lm, names in domains:
        r, d = domain_cell(domain, lm, names, config, seeds)
        rows += r
        details[f"{domain}/{lm.n_interior}"] = d
    return {"rows": rows, "details": details}


def plot(record):
    plt = pyplot()
    rows = record["results"]["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), squeeze=False)
    for ax, domain in zip(axes[0], ("ring", "rooms"), strict=True):
        for higher, ls in (("exact", "-"), ("learned", "--")):
            for depth in sorted({r["depth"] for r in rows if r["depth"] > 0}):
                pts = sorted((r["n"], r["ratio_to_flat"]) for r in rows
                             if r["domain"] == domain and r["depth"] == depth and r["higher"] == higher)  # fmt: skip
                if pts:
                    ax.plot(*zip(*pts, strict=True), ls, marker="o", label=f"depth {depth} {higher}")
        if ax.lines:  # a domain with no sizes run stays empty
            ax.legend(fontsize=7)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set(xscale="log", xlabel="interior states n", ylabel="mean steps / flat", title=domain)
    fig.tight_layout()
    return fig


FULL = HierarchyScalingConfig(seeds=5)

EXPERIMENT = Experiment(
    id="hierarchy_scaling",
    title="Hierarchy gain vs domain size and depth: rings and four rooms, flat vs depth 1-4, exact and learned",
    thesis="Sec. 6.2 (depth), 6.5 (scale invariance of the ring results); protocol departure: continuing episodes",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, seeds=2, rings=(30,), rooms=(2,), tasks=1, epochs=3, depths=(1, 2)),
)

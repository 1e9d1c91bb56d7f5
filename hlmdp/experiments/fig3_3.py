"""Fig 3.3 / appendix A.3: the offline multitask LMDP (Alg. 1) on four rooms, exact vs roll-over vs reset.

Settings: four rooms (appendix A.1.1); tasks TL, BR, BL, TR (goal at the shadow of each corner cell),
presented in that order, ``epochs`` = 500 episodes each of at most ``max_steps`` = 100 steps; ``runs``
independent runs per seed, batched (:func:`hlmdp.agents.offline_mlmdp` on :class:`hlmdp.agents.ZLearning`).
Agents (``init``): ``exact`` -- ``z0 = Z w`` from the full singleton basis by least squares (Alg. 1 lines
2-4), i.e. the optimal ``z``; ``rollover`` -- keeps the previous task's learned ``z`` (boundary set to the new
``q_B``); ``reset`` -- ``z = 1`` everywhere (A.2). The learning rate returns to ``alpha0 = 1`` on each task and
decays with ``decay = 0.05`` (Eqn A.5).

z-learning update: next states are drawn from the controlled dynamics of the current estimate
(``sampling="controlled"``, Eqn 2.13 / Alg. 1 line 6) and the update ``z_s <- (1-a) z_s + a w q_s z_s'`` carries
Todorov's importance weight ``w = p/u`` (config ``weighted=True``, the default). With ``literal=True``
the same agents are also run with the unweighted update of Alg. 1 (``w = 1``), reported as ``curves_literal``.
Entering a non-goal boundary counts as ``max_steps`` (appendix A.4).

Per seed (:func:`run_seed`: seeds run on any backend and resume), each agent's runs are reduced to
per-epoch sums and centred sums of squares, pooled exactly over seeds by :func:`combine`.

Results: ``curves[agent]`` (mean steps per epoch over all runs, length 4 x 500 = 2000) and ``sd[agent]``
(standard deviation over runs), ``success[agent]`` (fraction of episodes ending at the goal per epoch),
``optimal_steps[task]`` (expected steps to absorption under the optimal controlled dynamics from a uniform
interior start, ``hitting_times(lm.controlled(z*), n_interior).mean()``; it counts exits into non-goal
shadows too, which are rare under ``u``), ``first20[agent][task]`` (mean steps over the first 20 epochs of each
task), ``last50[agent][task]``, ``random_steps[task]`` (exact mean steps per episode of the passive random walk under the
same step limit and non-goal rule) and ``init_error``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np

from hlmdp.agents import offline_mlmdp
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment, NonEmpty, NonNegative, Rate
from hlmdp.experiments.common import corner_goals, learner_bytes, plot_curve, pyplot, seed_rng, update_label
from hlmdp.solvers import hitting_times
from hlmdp.tasks import TaskBasis

AGENTS = ("exact", "rollover", "reset")
Corner = Literal["TL", "TR", "BL", "BR"]


@dataclass(frozen=True)
class Fig33Config(Config):
    """``runs`` batched runs per seed of the task sequence ``tasks``, ``epochs`` episodes of at most
    ``max_steps`` steps per task; z-learning ``sampling``, ``weighted`` update, ``literal`` also runs the
    unweighted update; learning rate ``alpha0`` with ``decay`` (Eqn A.5)."""

    runs: Count = 100
    tasks: Annotated[tuple[Corner, ...], NonEmpty] = ("TL", "BR", "BL", "TR")
    epochs: Count = 500
    max_steps: Count = 100
    sampling: Literal["controlled", "passive"] = "controlled"
    weighted: bool = True
    literal: bool = True
    alpha0: Rate = 1.0
    decay: NonNegative = 0.05


def random_walk_steps(lm, q_B: np.ndarray, max_steps: int) -> float:
    """Exact mean steps per episode of the passive random walk from a uniform interior start, with the
    episode rules of the agents (cut at ``max_steps``; a non-goal boundary counts as ``max_steps``)."""
    nI = lm.n_interior
    P_II = lm.P_II.toarray()
    to_goal = lm.P_IB.toarray() @ (q_B > 0).astype(float)  # per-step probability of entering a goal
    mass = np.full(nI, 1.0 / nI)
    expected, reached = 0.0, 0.0
    for t in range(1, max_steps + 1):
        hit = float(mass @ to_goal)
        expected += t * hit
        reached += hit
        mass = mass @ P_II
    return expected + max_steps * (1.0 - reached)


def _agents(lm, tasks, config, seed: int, weighted: bool) -> dict:
    """One seed's sufficient statistics per agent: ``n`` runs, per-epoch ``sum`` and centred sum of squares
    ``m2`` of the steps, per-epoch ``success`` sum, per-task ``init_error`` sum (so seeds pool exactly)."""
    library = TaskBasis.from_lmdp(lm)
    out = {}
    for init in AGENTS:
        res = offline_mlmdp(
            lm,
            tasks,
            init=init,
            library=library,
            epochs=config.epochs,
            max_steps=config.max_steps,
            runs=config.runs,
            seed=seed_rng(seed),
            sampling=config.sampling,
            weighted=weighted,
            alpha0=config.alpha0,
            decay=config.decay,
        )
        steps = np.asarray(res.steps, dtype=float)
        m = steps.mean(axis=0)
        out[init] = {
            "n": len(steps),
            "sum": steps.sum(axis=0),
            "m2": ((steps - m) ** 2).sum(axis=0),
            "success": np.asarray(res.success, dtype=float).sum(axis=0),
            "init_error": np.asarray(res.init_error, dtype=float).sum(axis=0),
        }
    return out


def _pool(stats: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean and standard deviation over all runs of all seeds (Chan et al.'s pairwise update of the centred
    sums of squares; with one seed exactly ``steps.mean(0)`` and ``steps.std(0)``), success rate, init error."""
    n = stats[0]["n"]
    mean = np.asarray(stats[0]["sum"], dtype=float) / n
    m2 = np.asarray(stats[0]["m2"], dtype=float)
    succ = np.asarray(stats[0]["success"], dtype=float)
    err = np.asarray(stats[0]["init_error"], dtype=float)
    for st in stats[1:]:
        nb = st["n"]
        mb = np.asarray(st["sum"], dtype=float) / nb
        delta = mb - mean
        m2 = m2 + np.asarray(st["m2"], dtype=float) + delta**2 * n * nb / (n + nb)
        mean = mean + delta * nb / (n + nb)
        succ = succ + np.asarray(st["success"], dtype=float)
        err = err + np.asarray(st["init_error"], dtype=float)
        n += nb
    return mean, np.sqrt(m2 / n), succ / n, err / n


def _summaries(per_seed: list[dict], names: list[str], epochs: int) -> dict:
    a, b = min(20, epochs), min(50, epochs)
    res = {"curves": {}, "sd": {}, "success": {}, "first20": {}, "last50": {}, "init_error": {}}
    for init in AGENTS:
        m, sd, success, err = _pool([p[init] for p in per_seed])
        res["curves"][init] = m
        res["sd"][init] = sd
        res["success"][init] = success
        res["first20"][init] = {t: float(m[j * epochs : j * epochs + a].mean()) for j, t in enumerate(names)}
        res["last50"][init] = {
            t: float(m[(j + 1) * epochs - b : (j + 1) * epochs].mean()) for j, t in enumerate(names)
        }
        res["init_error"][init] = {t: float(err[j]) for j, t in enumerate(names)}
    return res


def run_seed(config: Fig33Config, seed: int) -> dict:
    """One seed: every agent's statistics (``weighted``, and ``literal`` when asked) for :func:`combine`."""
    lm = four_rooms()
    tasks = corner_goals(lm, config.tasks)
    out = {"weighted": _agents(lm, tasks, config, seed, weighted=config.weighted)}
    if config.literal:
        out["literal"] = _agents(lm, tasks, config, seed, weighted=False)
    return out


def combine(config: Fig33Config, per_seed: list[dict]) -> dict:
    """Pool the seeds' statistics; add the optimal and random-walk references."""
    lm = four_rooms()
    names = list(config.tasks)
    tasks = corner_goals(lm, names)
    epochs = config.epochs
    optimal = {
        t: float(hitting_times(lm.controlled(lm.solve(q)), lm.n_interior).mean())
        for t, q in zip(names, tasks, strict=True)
    }
    out = _summaries([p["weighted"] for p in per_seed], names, epochs)
    out["update"] = update_label(config.sampling, config.weighted)
    out["optimal_steps"] = optimal
    out["tasks"] = names
    out["runs_total"] = config.runs * len(per_seed)
    out["random_steps"] = {
        t: random_walk_steps(lm, q, config.max_steps) for t, q in zip(names, tasks, strict=True)
    }
    if config.literal:
        lit = _summaries([p["literal"] for p in per_seed], names, epochs)
        out["curves_literal"] = lit["curves"]
        out["sd_literal"] = lit["sd"]
        out["first20_literal"] = lit["first20"]
        out["last50_literal"] = lit["last50"]
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    epochs = int(record["config"]["epochs"])
    panels = [("curves", "importance-weighted update")]
    if "curves_literal" in r:
        panels.append(("curves_literal", "literal Alg. 1 update"))
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4), squeeze=False)
    for ax, (key, title) in zip(axes[0], panels, strict=True):
        for init in AGENTS:
            plot_curve(ax, r[key][init], label=init, lw=1)
        for j, t in enumerate(r["tasks"]):
            ax.hlines(r["optimal_steps"][t], j * epochs, (j + 1) * epochs, colors="k", linestyles=":", lw=0.8)
            ax.axvline(j * epochs, color="grey", lw=0.5)
        ax.set_xlabel("epoch (tasks TL, BR, BL, TR)")
        ax.set_ylabel("steps per episode (smoothed, k=10)")
        ax.set_title(f"Offline MLMDP, {title}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


FULL = Fig33Config()


def peak_bytes(config: Fig33Config, n_seeds: int) -> float:
    """Estimated peak bytes: ``runs`` batched learners per seed and their curves, twice (weighted and literal)."""
    return (
        2 * learner_bytes(config.runs, 208, len(config.tasks) * config.epochs)
        + n_seeds * 64.0 * len(config.tasks) * config.epochs
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_3",
    title="Offline multitask LMDP: exact composition vs roll-over vs reset (four rooms)",
    thesis="Fig 3.3 / A.3",
    run_seed=run_seed,
    combine=combine,
    plot=plot,
    config=FULL,
    quick=replace(FULL, runs=8, epochs=40, literal=False),
)

"""Fig 3.3 / appendix A.3: the offline multitask LMDP (Alg. 1) on four rooms, exact vs roll-over vs reset.

Settings: four rooms (appendix A.1.1); tasks TL, BR, BL, TR (goal at the shadow of each corner cell),
presented in that order, ``epochs`` = 500 episodes each of at most ``max_steps`` = 100 steps; ``runs``
independent runs per seed, batched (:func:`hlmdp.tasks.offline_mlmdp` on :class:`hlmdp.agents.ZLearning`).
Agents (``init``): ``exact`` -- ``z0 = Z w`` from the full singleton basis by least squares (Alg. 1 lines
2-4), i.e. the optimal ``z``; ``rollover`` -- keeps the previous task's learned ``z`` (boundary set to the new
``q_B``); ``reset`` -- ``z = 1`` everywhere (A.2). The learning rate returns to ``alpha0 = 1`` on each task and
decays with ``decay = 0.05`` (Eqn A.5).

z-learning update: next states are drawn from the controlled dynamics of the current estimate
(``sampling="controlled"``, Eqn 2.13 / Alg. 1 line 6) and the update ``z_s <- (1-a) z_s + a w q_s z_s'`` carries
Todorov's importance weight ``w = p/u`` (config ``weighted=True``, the SPEC default). With ``literal=True``
the same agents are also run with the unweighted update of Alg. 1 (``w = 1``), reported as ``curves_literal``.
Entering a non-goal boundary counts as ``max_steps`` (appendix A.4).

Results: ``curves[agent]`` (mean steps per epoch over all runs, length 4 x 500 = 2000) and ``sd[agent]``
(standard deviation over runs), ``success[agent]`` (fraction of episodes ending at the goal per epoch),
``optimal_steps[task]`` (expected steps to absorption under the optimal controlled dynamics from a uniform
interior start, ``hitting_times(lm.controlled(z*), n_interior).mean()``; it counts exits into non-goal
shadows too, which are rare under ``u``), ``first20[agent][task]`` (mean steps over the first 20 epochs of each
task), ``last50[agent][task]``, ``random_steps[task]`` (exact mean steps per episode of the passive random walk under the
same step limit and non-goal rule) and ``init_error``.
"""

from __future__ import annotations

import numpy as np

from hlmdp.domains import four_rooms
from hlmdp.experiment import Experiment
from hlmdp.solvers import hitting_times
from hlmdp.tasks import TaskBasis, offline_mlmdp

AGENTS = ("exact", "rollover", "reset")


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


def _agents(lm, tasks, config, seeds, weighted: bool) -> dict:
    library = TaskBasis.from_lmdp(lm)
    out = {}
    for init in AGENTS:
        steps, success, init_err = [], [], []
        for seed in seeds:
            res = offline_mlmdp(
                lm,
                tasks,
                init=init,
                library=library,
                epochs=int(config["epochs"]),
                max_steps=int(config["max_steps"]),
                runs=int(config["runs"]),
                seed=np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0]),
                sampling=config["sampling"],
                weighted=weighted,
                alpha0=float(config["alpha0"]),
                decay=float(config["decay"]),
            )
            steps.append(res.steps)
            success.append(res.success)
            init_err.append(res.init_error)
        out[init] = (np.concatenate(steps), np.concatenate(success), np.concatenate(init_err))
    return out


def _summaries(raw: dict, names: list[str], epochs: int) -> dict:
    a, b = min(20, epochs), min(50, epochs)
    res = {"curves": {}, "sd": {}, "success": {}, "first20": {}, "last50": {}, "init_error": {}}
    for init, (steps, success, err) in raw.items():
        m = steps.mean(axis=0)
        res["curves"][init] = m
        res["sd"][init] = steps.std(axis=0)
        res["success"][init] = success.mean(axis=0)
        res["first20"][init] = {t: float(m[j * epochs : j * epochs + a].mean()) for j, t in enumerate(names)}
        res["last50"][init] = {
            t: float(m[(j + 1) * epochs - b : (j + 1) * epochs].mean()) for j, t in enumerate(names)
        }
        res["init_error"][init] = {t: float(err[:, j].mean()) for j, t in enumerate(names)}
    return res


def run(config: dict, seeds: list[int], *, quiet: bool) -> dict:
    lm = four_rooms()
    names = list(config["tasks"])
    corners = lm.meta["corners"]
    tasks = [lm.goal(corners[t]) for t in names]
    epochs = int(config["epochs"])
    optimal = {
        t: float(hitting_times(lm.controlled(lm.solve(q)), lm.n_interior).mean())
        for t, q in zip(names, tasks, strict=True)
    }
    if not isinstance(config["weighted"], bool) or not isinstance(config["literal"], bool):
        raise ValueError("weighted and literal must be true or false")
    out = _summaries(_agents(lm, tasks, config, seeds, weighted=config["weighted"]), names, epochs)
    out["update"] = f"{config['sampling']} sampling, " + (
        "importance-weighted (SPEC default)" if config["weighted"] else "literal Alg. 1 (unweighted)"
    )
    out["optimal_steps"] = optimal
    out["tasks"] = names
    out["runs_total"] = int(config["runs"]) * len(seeds)
    out["random_steps"] = {
        t: random_walk_steps(lm, q, int(config["max_steps"])) for t, q in zip(names, tasks, strict=True)
    }
    if config["literal"]:
        lit = _summaries(_agents(lm, tasks, config, seeds, weighted=False), names, epochs)
        out["curves_literal"] = lit["curves"]
        out["sd_literal"] = lit["sd"]
        out["first20_literal"] = lit["first20"]
        out["last50_literal"] = lit["last50"]
    return out


def plot(record: dict):
    import matplotlib.pyplot as plt

    from hlmdp.utils import smooth

    r = record["results"]
    epochs = int(record["config"]["epochs"])
    panels = [("curves", "importance-weighted update")]
    if "curves_literal" in r:
        panels.append(("curves_literal", "literal Alg. 1 update"))
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4), squeeze=False)
    for ax, (key, title) in zip(axes[0], panels, strict=True):
        for init in AGENTS:
            ax.plot(smooth(np.asarray(r[key][init]), 10), label=init, lw=1)
        for j, t in enumerate(r["tasks"]):
            ax.hlines(r["optimal_steps"][t], j * epochs, (j + 1) * epochs, colors="k", linestyles=":", lw=0.8)
            ax.axvline(j * epochs, color="grey", lw=0.5)
        ax.set_xlabel("epoch (tasks TL, BR, BL, TR)")
        ax.set_ylabel("steps per episode (smoothed, k=10)")
        ax.set_title(f"Offline MLMDP, {title}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


EXPERIMENT = Experiment(
    id="fig3_3",
    title="Offline multitask LMDP: exact composition vs roll-over vs reset (four rooms)",
    thesis="Fig 3.3 / A.3",
    run=run,
    plot=plot,
    config={
        "seeds": 1,
        "runs": 100,
        "tasks": ["TL", "BR", "BL", "TR"],
        "epochs": 500,
        "max_steps": 100,
        "sampling": "controlled",
        "weighted": True,
        "literal": True,
        "alpha0": 1.0,
        "decay": 0.05,
    },
    quick={"runs": 8, "epochs": 40, "literal": False},
)

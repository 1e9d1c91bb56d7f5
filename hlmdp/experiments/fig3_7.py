"""Fig 3.7: approximate offline multitasking with NMF task libraries of several sizes k (four rooms).

Settings: four rooms; tasks TL, BR, BL, TR presented in order, ``epochs`` = 150 episodes each of at most
``max_steps`` steps (the thesis gives 100 for Fig 3.3 and does not restate it for Fig 3.7; we keep 100).
For each ``k`` in ``ks`` the library is the NMF of the full basis (:class:`hlmdp.subtasks.SubtaskNMF`, thesis
settings) -- ``Z = D`` with the implied boundary rewards ``Q_B = N^{-1}(I - M) D`` (exact for shadow
boundaries, :func:`hlmdp.tasks.implied_boundary_reward`). On each new task the agent composes
``z0 = D w``, ``w = argmin ||Q_B w - q_B||`` (Alg. 1 line 3, ``compose_method="lstsq"``; ``"lambda"`` for
Eqn 3.6/3.7), negative entries clipped to 0, and then z-learns (:func:`hlmdp.agents.offline_mlmdp`).
References: ``k = 0`` is the reset agent (``z = 1``, no library) and ``"full"`` the exact singleton basis.

z-learning update: controlled sampling (Eqn 2.13) with Todorov's importance weight (``weighted=True``, the
default; set ``weighted=false`` for the literal Alg. 1 update). Learning rate Eqn A.5, reset per task.

Results: ``curves[k]`` (mean steps per epoch over runs, length 4 x ``epochs``), ``sd[k]``, ``mean_steps[k]``
(mean over all epochs and runs), ``first20[k]`` (mean over each task's first 20 epochs, averaged over tasks),
``task_error[k]`` (``||Q_B w - q_B||`` per task), ``init_error[k]`` (``||z0_I - z*_I||`` per task, mean over runs),
``monotone`` (is ``mean_steps`` non-increasing in k over the NMF libraries), and ``nmf_seconds``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Annotated, Literal

import numpy as np

from hlmdp.agents import offline_mlmdp
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment, NonEmpty
from hlmdp.experiments.common import (
    corner_goals,
    fit_nmf,
    learner_bytes,
    nmf_bytes,
    plot_curve,
    pyplot,
    seed_rng,
    update_label,
)
from hlmdp.tasks import TaskBasis


@dataclass(frozen=True)
class Fig37Config(Config):
    """``runs`` runs per seed of the task sequence ``tasks``, ``epochs`` episodes of at most ``max_steps``
    steps per task, for NMF libraries of each size in ``ks`` (``max_iter`` updates); ``compose_method`` of
    Alg. 1 line 3 and the ``weighted`` z-learning update."""

    runs: Count = 100
    ks: Annotated[tuple[Count, ...], NonEmpty] = (1, 2, 4, 8, 12, 24, 52, 104)
    tasks: Annotated[tuple[Literal["TL", "TR", "BL", "BR"], ...], NonEmpty] = ("TL", "BR", "BL", "TR")
    epochs: Count = 150
    max_steps: Count = 100
    compose_method: Literal["lstsq", "lambda", "nnls"] = "lstsq"
    weighted: bool = True
    max_iter: Count = 100


def run(config: Fig37Config, seeds: list[int]) -> dict:
    lm = four_rooms()
    full = TaskBasis.from_lmdp(lm)
    names = list(config.tasks)
    tasks = corner_goals(lm, names)
    epochs = config.epochs
    t0 = time.perf_counter()
    libraries: dict[str, TaskBasis | None] = {"0": None}
    for k in config.ks:
        libraries[str(k)] = fit_nmf(full.Z, k, config.max_iter).library(lm)
    nmf_seconds = time.perf_counter() - t0
    libraries["full"] = full
    out: dict = {key: {} for key in ("curves", "sd", "mean_steps", "first20", "task_error", "init_error")}
    for key, lib in libraries.items():
        steps, init_err, task_err = [], [], None
        for seed in seeds:
            res = offline_mlmdp(
                lm,
                tasks,
                init="reset" if lib is None else "exact",
                library=lib,
                compose_method=config.compose_method,
                epochs=epochs,
                max_steps=config.max_steps,
                runs=config.runs,
                seed=seed_rng(seed),
                sampling="controlled",
                weighted=config.weighted,
            )
            steps.append(res.steps)
            init_err.append(res.init_error)
            task_err = res.task_error
        steps = np.concatenate(steps)
        m = steps.mean(axis=0)
        a = min(20, epochs)
        out["curves"][key] = m
        out["sd"][key] = steps.std(axis=0)
        out["mean_steps"][key] = float(m.mean())
        out["first20"][key] = float(
            np.mean([m[j * epochs : j * epochs + a].mean() for j in range(len(names))])
        )
        out["task_error"][key] = dict(zip(names, np.asarray(task_err).tolist(), strict=True))
        out["init_error"][key] = dict(zip(names, np.concatenate(init_err).mean(axis=0).tolist(), strict=True))
    nmf_keys = [str(k) for k in sorted(config.ks)]
    ms = [out["mean_steps"][k] for k in nmf_keys]
    out.update(
        ks=nmf_keys,
        tasks=names,
        monotone=bool(np.all(np.diff(ms) <= 0)),
        nmf_seconds=nmf_seconds,
        update=update_label("controlled", config.weighted),
    )
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    cmap = plt.get_cmap("viridis")
    keys = ["0", *r["ks"], "full"]
    for i, key in enumerate(keys):
        label = {"0": "reset (no library)", "full": "full basis"}.get(key, f"k = {key}")
        color = "grey" if key == "0" else ("k" if key == "full" else cmap(i / max(1, len(keys) - 1)))
        plot_curve(axes[0], r["curves"][key], label=label, lw=1, color=color)
    axes[0].set_xlabel("epoch (tasks TL, BR, BL, TR)")
    axes[0].set_ylabel("steps per episode (smoothed, k=10)")
    axes[0].legend(fontsize=6)
    xs = [int(k) for k in r["ks"]]
    axes[1].semilogx(xs, [r["mean_steps"][k] for k in r["ks"]], "o-", label="NMF library")
    axes[1].axhline(r["mean_steps"]["0"], color="grey", ls=":", label="reset")
    axes[1].axhline(r["mean_steps"]["full"], color="k", ls=":", label="full basis")
    axes[1].set_xlabel("library size k")
    axes[1].set_ylabel("mean steps per episode")
    axes[1].legend(fontsize=7)
    fig.suptitle("Approximate offline multitasking (four rooms)", fontsize=9)
    fig.tight_layout()
    return fig


FULL = Fig37Config()


def peak_bytes(config: Fig37Config, n_seeds: int) -> float:
    """Estimated peak bytes: ``runs`` batched learners, their curves and the libraries' NMF fits."""
    return learner_bytes(config.runs, 208, len(config.tasks) * config.epochs * len(config.ks)) + nmf_bytes(
        104, 104, max(config.ks)
    )


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_7",
    title="Offline multitasking with NMF task libraries of size k",
    thesis="Fig 3.7",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, runs=8, epochs=30, ks=(2, 4, 12)),
)

"""Fig 3.4 / appendix A.4: mean steps to goal grows linearly with the initialisation error ``||z* - z0||``.

Settings (``config``): four rooms (appendix A.1.1), one fixed task -- the goal at the shadow of the
top-left corner cell ``(0, 0)`` (``task="TL"``). ``runs`` independent runs of flat z-learning
(:class:`hlmdp.agents.ZLearning`) x ``epochs`` episodes x ``max_steps`` steps. Next states are drawn from
the controlled dynamics of the agent's current estimate (Eqn 2.13, as Sec. 3.3 says) and the update carries
Todorov's importance weight (``sampling="controlled"``, ``weighted=True``, the default; set
``weighted=False`` for the literal Alg. 1 update). Learning rate Eqn A.5 (``alpha0 = 1``, ``decay = 0.05``).

Initialisation (A.4): ``z0 = lam * z* + (1 - lam) * z_rand`` with ``lam`` evenly spaced in ``[0, 1]`` over
the runs, ``z*`` the exact solution (``lm.solve``; power iteration gives the same to 1e-14), and ``z_rand``
i.i.d. uniform [0, 1) per state and per run, rescaled to the Euclidean norm of ``z*`` (over all states).
``boundary_prior`` decides the boundary part of ``z0``:

* ``"known"`` (default): ``z0_B = q_B``. Fig 3.4 sits in the offline setting of Sec. 3, where the agent
  "receives the corresponding boundary reward structure r_B" when a task is presented (A.3), so only the
  interior estimate is perturbed.
* ``"interpolated"``: the formula over all states; the boundary part is then a prior until the agent enters
  a boundary state and observes ``q_B``. Every unknown non-goal boundary is found by entering it, which
  costs a failed episode counted as ``max_steps`` (A.4), so mean steps saturate near ``max_steps``.

Note on the weighted update: when next states are drawn from ``u ∝ p z`` with the *same* ``z`` that is
being learned, the importance-weighted target ``w q z(s') = q sum_k p_k z_k`` does not depend on the drawn
``s'``: each update is an exact Bellman backup at the visited state (it uses the known ``p`` through the
weight). Trajectories are random, estimates carry no sampling noise. The literal update
(``weighted=False``) is a genuine stochastic approximation, biased towards ``z``'s peaks.

The reported error is normalised: ``init_error = ||z* - z0||_2 / ||z*||_2`` (over all states).

Per seed (:func:`run_seed`, so seeds run on any backend and resume): the seed's runs; :func:`combine` pools
them. Results: ``init_error`` and ``mean_steps`` (one value per run, seeds concatenated; a non-goal boundary or a
time-out counts ``max_steps``), ``pearson_r``, least-squares ``slope`` / ``intercept`` of mean steps on
init error, ``success_rate``, ``pearson_r_per_seed``, and the smoothed curve (Eqn A.6 centred window of
``smooth_k`` runs, ordered by init error) with its windowed standard deviation for the plot.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from hlmdp.agents import ZLearning
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment, NonNegative, Rate
from hlmdp.experiments.common import learner_bytes, pyplot, seed_rng
from hlmdp.utils import smooth


@dataclass(frozen=True)
class Fig34Config(Config):
    """One corner ``task``; ``runs`` runs per seed of ``epochs`` episodes of at most ``max_steps`` steps;
    z-learning ``sampling`` and ``weighted`` update, learning rate ``alpha0`` with ``decay`` (Eqn A.5);
    ``smooth_k`` the window of the plotted curve (Eqn A.6); ``boundary_prior`` the boundary part of ``z0``."""

    task: Literal["TL", "TR", "BL", "BR"] = "TL"
    runs: Count = 10_000
    epochs: Count = 50
    max_steps: Count = 1000
    sampling: Literal["controlled", "passive"] = "controlled"
    weighted: bool = True
    alpha0: Rate = 1.0
    decay: NonNegative = 0.05
    smooth_k: Count = 200
    boundary_prior: Literal["interpolated", "known"] = "known"


def run_seed(config: Fig34Config, seed: int) -> dict:
    """One seed's ``runs`` runs: ``init_error`` and ``mean_steps`` ``(runs,)``, ``success`` and ``pearson_r``."""
    lm = four_rooms()
    q_B = lm.goal([lm.meta["corners"][config.task]])
    z_star = lm.solve(q_B)
    R = config.runs
    rng = seed_rng(seed)
    lam = np.linspace(0.0, 1.0, R)[:, None]
    z_rand = rng.random((R, lm.n_states))
    z_rand *= np.linalg.norm(z_star) / np.linalg.norm(z_rand, axis=1, keepdims=True)
    z0 = lam * z_star + (1.0 - lam) * z_rand
    if config.boundary_prior == "known":  # the task's q_B is given up front (as in A.3)
        z0[:, lm.n_interior :] = q_B
    err = np.linalg.norm(z0 - z_star, axis=1) / np.linalg.norm(z_star)
    agent = ZLearning(
        lm,
        R,
        seed=rng,
        sampling=config.sampling,
        weighted=config.weighted,
        alpha0=config.alpha0,
        decay=config.decay,
    )
    agent.set_task(q_B, z0=z0)
    curves = agent.train(config.epochs, config.max_steps)
    ms = curves.steps.mean(axis=1)
    return {
        "init_error": err,
        "mean_steps": ms,
        "success": float(curves.success.mean()),
        "pearson_r": float(np.corrcoef(err, ms)[0, 1]),
    }


def combine(config: Fig34Config, per_seed: list[dict]) -> dict:
    """Pool the seeds' runs (concatenated in seed order) and fit the line and the smoothed curve."""
    err = np.concatenate([np.asarray(r["init_error"], dtype=float) for r in per_seed])
    ms = np.concatenate([np.asarray(r["mean_steps"], dtype=float) for r in per_seed])
    slope, intercept = np.polyfit(err, ms, 1)
    order = np.argsort(err, kind="stable")
    k = config.smooth_k
    mean_s = smooth(ms[order], k)
    sd_s = np.sqrt(np.maximum(smooth(ms[order] ** 2, k) - mean_s**2, 0.0))
    return {
        "init_error": err,
        "mean_steps": ms,
        "pearson_r": float(np.corrcoef(err, ms)[0, 1]),
        "pearson_r_per_seed": [float(r["pearson_r"]) for r in per_seed],
        "slope": float(slope),
        "intercept": float(intercept),
        "success_rate": float(np.mean([r["success"] for r in per_seed])),
        "optimal_mean_steps": float(ms[np.argmin(err)]),
        "smoothed_error": err[order],
        "smoothed_mean": mean_s,
        "smoothed_sd": sd_s,
    }


def plot(record: dict):
    plt = pyplot()
    res, cfg = record["results"], record["config"]
    err, ms = np.asarray(res["init_error"]), np.asarray(res["mean_steps"])
    x, m, sd = (np.asarray(res[k], dtype=float) for k in ("smoothed_error", "smoothed_mean", "smoothed_sd"))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.scatter(err, ms, s=2, alpha=0.25, color="C0", lw=0, label="runs")
    ax.plot(x, m, color="C3", label=f"moving average (k = {cfg['smooth_k']})")
    ax.fill_between(x, m - sd, m + sd, color="C3", alpha=0.2, label="± 1 sd")
    ax.set_xlabel(r"normalised initialisation error $\|z^* - z^0\|_2 / \|z^*\|_2$")
    ax.set_ylabel(f"mean steps over {cfg['epochs']} epochs")
    ax.set_title(
        f"four rooms, task {cfg['task']}, {len(err)} runs: r = {res['pearson_r']:.3f}, "
        f"{'weighted' if cfg['weighted'] else 'unweighted'} {cfg['sampling']} z-learning, z0_B {cfg['boundary_prior']}",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


FULL = Fig34Config()


def peak_bytes(config: Fig34Config, n_seeds: int) -> float:
    """Estimated peak bytes: ``runs`` batched learners and their curves."""
    return 2 * learner_bytes(config.runs, 208, config.epochs) + n_seeds * 64.0 * config.epochs


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_4",
    title="Mean steps to goal rise linearly with the initialisation error of z-learning",
    thesis="Fig 3.4 (Sec. 3.3, appendix A.4)",
    run_seed=run_seed,
    combine=combine,
    plot=plot,
    config=FULL,
    quick=replace(FULL, runs=300, epochs=20, max_steps=300, smooth_k=30),
)

"""LMDP (offline composition, zero-shot; Sec. 6.2) vs Q-learning (App. A.5) vs random, through the gymnasium API.

Environments and tasks (``config.envs``):

* ``hlmdp/FourRooms-v0`` (grid, Discrete): base task the bottom-right corner; composed task the OR of the
  bottom-left and top-right corners.
* ``hlmdp/PointMassFourRoomsMacro-v0`` / ``hlmdp/PointMassOpenMacro-v0`` (MuJoCo, one env step = one
  macro-step): base task ``"corner"`` (top-right 3 x 3 cells); composed task the OR of two scene goals
  (four rooms: ``corner_bl`` OR ``room_tl``; open: ``corner`` OR ``corner_bl``).

Policies, all evaluated by :func:`hlmdp.evaluate.evaluate` (``eval_episodes`` episodes x seeds):

* LMDP: :func:`hlmdp.policies.lmdp_policy` -- no training episodes. For the composed task the
  desirability of the OR is the sum of the basis tasks' desirabilities (``q_B`` of a union of disjoint goal
  sets is the sum, and ``z`` is linear in ``q_B``): solved offline once per basis goal, composed with no
  new experience. ``composition_error`` is ``max |z_1 + z_2 - z_OR| / z_OR`` over the interior, checking the
  composition the policy relies on (the policy itself is built from the OR task).
* Q-learning: :meth:`hlmdp.policies.QLearningPolicy.train` for each budget in ``budgets`` training
  episodes (a fresh learner per budget and seed), then greedy. On the grid it acts in the env's own
  Discrete spaces. **Continuous scenes (decision):** tabular Q-learning runs on the macro-step env through
  :class:`hlmdp.envs.cell_action_env.CellActionEnv` -- the observation is the LMDP graph's cell of the true
  position (the same cells the LMDP plans over) and the actions are the 9 controls ``{-1, 0, 1}^2`` -- so
  both methods see the same discretisation; Q-learning has no model, the LMDP has the sampled graph.
* Random: uniform actions from the env's action space (Box for MuJoCo).

``reachers`` (LMDP vs random only): ``hlmdp/Reacher2Macro-v0``, ``hlmdp/Reacher2-v0`` and dm_control's
``hlmdp/DMC-reacher-easy-v0`` with a new random target every episode, which the LMDP policy reads from the
observation and solves zero-shot; tabular Q over cells is not applicable there (the target is not part of
the cell, so one Q table cannot serve every target).

Per seed (:func:`run_seed`: seeds run on any backend and resume) every policy's per-episode success and
steps; :func:`combine` pools them exactly as :func:`hlmdp.evaluate.evaluate` pools several seeds.

Results: per env and task, ``lmdp`` / ``random`` / ``qlearning[budget]`` each with ``success`` (mean),
``success_sd`` (spread over seeds) and ``steps`` (mean env steps, failures counted at the limit).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from hlmdp.envs.cell_action_env import CellActionEnv
from hlmdp.evaluate import evaluate
from hlmdp.experiment import Config, Experiment
from hlmdp.experiments.common import pyplot
from hlmdp.mujoco.discretise import discretise
from hlmdp.policies import QLearningPolicy, RandomPolicy, lmdp_policy
from hlmdp.utils import progress

ENVS = {
    "FourRooms": {"id": "hlmdp/FourRooms-v0", "kind": "grid"},
    "PointMassFourRooms": {
        "id": "hlmdp/PointMassFourRoomsMacro-v0",
        "kind": "mujoco",
        "base": ["corner"],
        "composed": ["corner_bl", "room_tl"],
    },
    "PointMassOpen": {
        "id": "hlmdp/PointMassOpenMacro-v0",
        "kind": "mujoco",
        "base": ["corner"],
        "composed": ["corner", "corner_bl"],
    },
}


@dataclass(frozen=True)
class GymComparisonConfig(Config):
    """The ``envs`` (keys of :data:`ENVS`), Q-learning training ``budgets`` (episodes) with extra ``qlearning``
    options, ``eval_episodes`` per policy and seed, and the ``reachers`` (gymnasium ids) of LMDP vs random."""

    envs: tuple[Literal["FourRooms", "PointMassFourRooms", "PointMassOpen"], ...] = (
        "FourRooms",
        "PointMassFourRooms",
        "PointMassOpen",
    )
    budgets: tuple[int, ...] = (0, 10, 100, 1000)
    eval_episodes: int = 20
    qlearning: dict[str, Any] = field(default_factory=dict)
    reachers: tuple[str, ...] = ("hlmdp/Reacher2Macro-v0", "hlmdp/Reacher2-v0", "hlmdp/DMC-reacher-easy-v0")


def _episodes(res: dict) -> dict:
    """One seed's per-episode ``success`` and ``steps`` ``(episodes,)`` from :func:`hlmdp.evaluate.evaluate`."""
    return {m: np.asarray(res[m]["per_episode"][0], dtype=float) for m in ("success", "steps")}


def _summary(rows: list[dict]) -> dict:
    """Pool the seeds' episodes as :func:`hlmdp.evaluate.evaluate` does over several seeds: ``mean`` over all
    episodes, ``sd`` of the per-seed means (``ddof=1``; 0 for one seed)."""
    out = {}
    for m in ("success", "steps"):
        v = np.stack([np.asarray(r[m], dtype=float) for r in rows])  # (seeds, episodes)
        out[m] = float(v.mean())
        if m == "success":
            out["success_sd"] = float(v.mean(axis=1).std(ddof=1)) if len(v) > 1 else 0.0
    return {"success": out["success"], "success_sd": out["success_sd"], "steps": out["steps"]}


def _grid_tasks(env) -> tuple[list[dict], object, list[np.ndarray]]:
    """Base and composed options, the LMDP, and the composed task's two goal sets (interior indices)."""
    u = env.unwrapped
    corners = u.lmdp.meta["corners"]
    cell = {k: tuple(int(x) for x in u.lmdp.coords[v]) for k, v in corners.items()}
    base = {"goals": [cell["BR"]]}
    composed = {"goals": [cell["BL"], cell["TR"]]}
    return [base, composed], u.lmdp, [np.array([corners["BL"]]), np.array([corners["TR"]])]


def _composition_error(lm, goal_sets: list[np.ndarray]) -> float:
    """``max |sum_k z_k - z_OR| / z_OR`` over interior states: the OR task composed from its parts."""
    Z = lm.solve(np.stack([lm.goal(g) for g in goal_sets], axis=1))
    z_or = lm.solve(lm.goal(np.concatenate(goal_sets)))
    n = lm.n_interior
    return float(np.max(np.abs(Z[:n].sum(axis=1) - z_or[:n]) / z_or[:n]))


def run_seed(config: GymComparisonConfig, seed: int) -> dict:
    """One seed: per-episode success and steps of every policy on every env and task (pooled by :func:`combine`)."""
    budgets = list(config.budgets)
    E = config.eval_episodes
    q_kw = dict(config.qlearning)
    seeds = [seed]
    out: dict = {"envs": {}}
    for label in config.envs:
        spec = ENVS[label]
        env = gym.make(spec["id"])
        if spec["kind"] == "grid":
            tasks, lm, parts = _grid_tasks(env)
            q_env = env
        else:
            tasks = [{"goal": spec["base"]}, {"goal": spec["composed"]}]
            graph = discretise(env.unwrapped.scene_name)
            lm = graph.lmdp
            sc = env.unwrapped.scene
            parts = [graph.region_cells(sc.tasks[g]) for g in spec["composed"]]
            # overlapping parts (e.g. a union containing the base) are composed on their disjoint cells
            parts = [parts[0], np.setdiff1d(parts[1], parts[0])]
            q_env = CellActionEnv(env, graph)
        rec: dict = {"env_id": spec["id"], "composition_error": _composition_error(lm, parts)}
        for name, opts in zip(("base", "composed"), tasks, strict=True):
            r: dict = {"options": opts}
            r["lmdp"] = _episodes(
                evaluate(
                    env, lambda e, s, o=opts: lmdp_policy(e, options=o, seed=s), episodes=E,
                    seeds=seeds, options=opts,
                )
            )  # fmt: skip
            r["random"] = _episodes(
                evaluate(
                    env, lambda e, s: RandomPolicy(e.action_space), episodes=E, seeds=seeds, options=opts,
                )
            )  # fmt: skip
            r["qlearning"] = {}
            for b in progress(budgets, desc=f"{label} {name} Q-learning"):
                res = evaluate(
                    q_env,
                    lambda e, s, b=b, o=opts: QLearningPolicy.train(e, episodes=b, seed=s, options=o, **q_kw),
                    episodes=E, seeds=seeds, options=opts,
                )  # fmt: skip
                r["qlearning"][str(b)] = _episodes(res)
            rec[name] = r
        env.close()
        out["envs"][label] = rec

    reach: dict = {}
    for env_id in config.reachers:
        lm_res = evaluate(
            env_id,
            lambda e, s: lmdp_policy(e, seed=s),
            episodes=E,
            seeds=seeds,
        )
        rnd = evaluate(env_id, lambda e, s: RandomPolicy(e.action_space), episodes=E, seeds=seeds)
        reach[env_id] = {"lmdp": _episodes(lm_res), "random": _episodes(rnd)}
    out["reachers"] = reach
    return out


def combine(config: GymComparisonConfig, per_seed: list[dict]) -> dict:
    """Pool the seeds into the summaries (``success``, ``success_sd``, ``steps``) of every policy."""
    out: dict = {"budgets": list(config.budgets), "envs": {}}
    for label in config.envs:
        recs = [p["envs"][label] for p in per_seed]
        rec: dict = {"env_id": recs[0]["env_id"], "composition_error": recs[0]["composition_error"]}
        for name in ("base", "composed"):
            rs = [x[name] for x in recs]
            rec[name] = {
                "options": rs[0]["options"],
                "lmdp": _summary([x["lmdp"] for x in rs]),
                "random": _summary([x["random"] for x in rs]),
                "qlearning": {b: _summary([x["qlearning"][b] for x in rs]) for b in rs[0]["qlearning"]},
            }
        out["envs"][label] = rec
    out["reachers"] = {
        env_id: {k: _summary([p["reachers"][env_id][k] for p in per_seed]) for k in ("lmdp", "random")}
        for env_id in config.reachers
    }
    return out


def plot(record: dict):
    plt = pyplot()
    res = record["results"]
    budgets = np.asarray(res["budgets"], dtype=float)
    labels = list(res["envs"])
    fig, axes = plt.subplots(1, len(labels), figsize=(4.2 * len(labels), 3.6), squeeze=False)
    for ax, label in zip(axes[0], labels, strict=True):
        rec = res["envs"][label]
        for task, colour in (("base", "C0"), ("composed", "C3")):
            r = rec[task]
            q = [r["qlearning"][str(int(b))] for b in budgets]
            m = np.array([x["success"] for x in q])
            sd = np.array([x["success_sd"] for x in q])
            ax.errorbar(budgets, m, yerr=sd, fmt="o-", color=colour, capsize=3, label=f"Q-learning, {task}")
            ax.axhline(r["lmdp"]["success"], color=colour, ls="--", label=f"LMDP (0 episodes), {task}")
            ax.axhline(r["random"]["success"], color=colour, ls=":", alpha=0.7, label=f"random, {task}")
        ax.set_xscale("symlog", linthresh=1)
        ax.set_xlim(-0.1, budgets.max() * 1.5)
        ax.text(
            0.02, 0.03,
            f"LMDP: base {rec['base']['lmdp']['success']:.2f}, composed {rec['composed']['lmdp']['success']:.2f}",
            transform=ax.transAxes, fontsize=7,
        )  # fmt: skip
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("Q-learning training episodes")
        ax.set_ylabel("success rate")
        ax.set_title(f"{rec['env_id']}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6, loc="center right")
    fig.suptitle("LMDP zero-shot vs Q-learning vs random (composed task = OR of two goals)", fontsize=10)
    fig.tight_layout()
    return fig


FULL = GymComparisonConfig(seeds=5)

EXPERIMENT = Experiment(
    id="gym_comparison",
    title="LMDP (offline composition, zero-shot) vs Q-learning vs random through the gymnasium API",
    thesis="Sec. 6.2 composition, App. A.5 Q-learning",
    run_seed=run_seed,
    combine=combine,
    plot=plot,
    config=FULL,
    quick=replace(
        FULL,
        seeds=2,
        envs=("FourRooms", "PointMassFourRooms"),
        budgets=(0, 10, 100),
        eval_episodes=5,
        reachers=("hlmdp/DMC-reacher-easy-v0",),
    ),
)

"""A hierarchy learning online: flat z-learning against the online multitask LMDP on the four rooms.

Run it with ``python examples/hierarchy_online.py`` (about a minute: 10 runs x 4 tasks x 150 episodes, the
protocol of the thesis' Fig 4.2 with room goals); ``--quick`` runs 2 runs x 10 episodes per task.

What each agent knows: flat z-learning is model-free (it learns ``z`` from the transitions it samples);
the hierarchy's subtask library is built from the known passive dynamics (the NMF of the exact task basis,
Sec. 4.2), and the online agent learns its base ``z`` from samples as the flat agent does, with the library
guiding it while the base estimate is poor (Alg. 2). Tasks are presented one after another (Sec. 4.3).
"""

from __future__ import annotations

import argparse

import numpy as np

import hlmdp.domains as D
from hlmdp.agents import OnlineMLMDP, ZLearning, run_sequence
from hlmdp.agents.online import expected_episode_steps
from hlmdp.hierarchy import Hierarchy


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 runs x 10 episodes per task")
    args = parser.parse_args(argv)
    runs, epochs, max_steps = (2, 10, 100) if args.quick else (10, 150, 100)

    lm = D.four_rooms()
    rooms = lm.meta["rooms"]  # room label of every interior state (-1 on the doorways)
    tasks = [lm.goal(np.flatnonzero(rooms == r)) for r in (0, 3, 2, 1)]  # "reach room r", in turn

    # The library: k = 4 subtasks of the task basis, and the higher layer over them (Eqn 4.2-4.5).
    hierarchy = Hierarchy.build(lm, [4])
    print(hierarchy, "subtask states per layer:", hierarchy.sizes)

    # The same seed stream for every agent: runs are batched (one numpy array per quantity).
    def seeds() -> np.random.SeedSequence:
        return np.random.SeedSequence(list(range(runs)))

    agents = {
        "flat z-learning": ZLearning(lm, runs, seed=seeds()),
        "online MLMDP, k = 4 (narrative schedule)": OnlineMLMDP(lm, runs, hierarchy, seed=seeds()),
        "online MLMDP, k = 4 (geometric blend)": OnlineMLMDP(
            lm, runs, hierarchy, seed=seeds(), weighting="geometric"
        ),
    }
    results = {}
    for name, agent in agents.items():
        curves = run_sequence(agent, tasks, epochs, max_steps)  # steps, success: (runs, tasks * epochs)
        results[name] = float(curves.steps.mean())
        print(
            f"{name:42s} {results[name]:6.1f} steps per episode, {curves.success.mean():.0%} reach the goal"
        )
    optimum = np.mean([expected_episode_steps(lm, lm.solve(q), q, max_steps)["mean_steps"] for q in tasks])
    print(f"{'optimal policy (known task, exact solve)':42s} {optimum:6.1f}")
    return {"mean_steps": results, "optimum": float(optimum)}


if __name__ == "__main__":
    main()

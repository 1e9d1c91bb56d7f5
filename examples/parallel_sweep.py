"""A resumable sweep on a process pool, a Ray cluster or a Dask cluster: z-learning on the four rooms.

Run it with ``python examples/parallel_sweep.py --out results/sweep`` (process pool, all cores);
``--backend ray --address ray://head:10001`` or ``--backend dask --address tcp://head:8786`` send the same
cells to a cluster (``pip install 'hlmdp[ray]'`` / ``'hlmdp[dask]'`` on every node), and without
``--address`` a local cluster is started. ``--quick`` runs 2 seeds x 10 episodes per task.

Each cell (one agent and one seed) is a pure function of its config, so the numbers are the same, bit for
bit, on every backend and worker count. ``hlmdp.parallel.sweep`` writes ``OUT/<cell>.json`` as each cell
finishes and skips the cells already written: run the script again (or after killing it) and it resumes.
"""

from __future__ import annotations

import argparse

import numpy as np

import hlmdp.domains as D
from hlmdp.agents import OnlineMLMDP, ZLearning, run_sequence
from hlmdp.hierarchy import Hierarchy
from hlmdp.parallel import Backend, add_backend_arguments, sweep


def run_cell(config: dict) -> dict:
    """One cell: an agent learning the four room tasks in turn; module-level, plain data in and out."""
    lm = D.four_rooms()
    rooms = lm.meta["rooms"]
    tasks = [lm.goal(np.flatnonzero(rooms == r)) for r in (0, 3, 2, 1)]
    runs = 4
    if config["agent"] == "flat":
        agent = ZLearning(lm, runs, seed=config["seed"])
    else:
        agent = OnlineMLMDP(lm, runs, Hierarchy.build(lm, [4]), seed=config["seed"], weighting="geometric")
    curves = run_sequence(agent, tasks, config["epochs"], 100)
    return {"mean_steps": float(curves.steps.mean()), "success": float(curves.success.mean())}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds x 10 episodes per task")
    parser.add_argument("--out", default="results/sweep", help="folder of the per-cell JSON files")
    add_backend_arguments(parser, what="the cells")
    parser.set_defaults(backend="process")  # this script is about spreading work: a local pool by default
    args = parser.parse_args(argv)
    backend = Backend.from_args(args)
    seeds, epochs = (range(2), 10) if args.quick else (range(8), 150)

    cells = {
        f"{agent}_seed{s}": {"agent": agent, "seed": s, "epochs": epochs}
        for agent in ("flat", "k4")
        for s in seeds
    }
    results = sweep(run_cell, cells, args.out, backend=backend)
    for agent in ("flat", "k4"):
        steps = [results[f"{agent}_seed{s}"]["mean_steps"] for s in seeds]
        print(
            f"{agent:5s} {np.mean(steps):6.1f} steps per episode (sd {np.std(steps, ddof=1):.1f} over {len(steps)} seeds)"
        )
    return results


if __name__ == "__main__":
    main()

"""Quality targets of the MuJoCo embedding that depend on the sampling density: what samples per cell they take.

Rows (``python -m benchmarks --only mujoco_targets``), each against its target as the baseline:

* ``replay fidelity point_mass_four_rooms (M samples)``: share of ``replay`` macro-steps landing in the
  intended cell (3 seeds x 64 episodes from random starts, the scene's corner goal), at default settings
  (the local draw from the 16 recorded samples nearest the true position), for the scene's default
  ``M = 128`` and for ``M = 256``; target 0.75. The note gives the pair replay (``neighbours=None``: the
  stored ``s -> c'`` control nearest the true position, which cannot correct for the offset to its
  recorded start and so needs dense pairs), the ``target`` executor's fidelity and the graph's build time.
* ``reacher3 24^3 in-graph share, target executor``: the share of executed transitions already in the
  graph for the ``target`` executor at default settings (its verified look-ahead) on the 13,824-cell
  reacher3 graph (64 samples per cell), 32 episodes from random starts to the ``target`` task; target 0.9.
  The note gives success, steps, fidelity and the unverified executor (``verify=False``) on the same starts.
* ``reacher3 24^3 in-graph share, held out (M samples)``: for 200 random cells of the 13,824-cell reacher3
  grid, 2,048 passive macro-steps each (uniform start in the cell, uniform control); the first ``M`` play
  the graph's samples, the last 1,024 are held out, and the row is the share of held-out transitions whose
  next cell the first ``M`` already reached (the in-graph share of a random-control executor; measured
  0.50 / 0.89 for the random executor at 64 / 256 samples, ``hlmdp demo reacher3 --cells 24,24,24``).
  Target 0.9. The note estimates the full graph's sampling time at this ``M`` from the sampling rate measured
  here (the build target is 60 s).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import ExecutorOptions
from hlmdp.mujoco.grid import Grid
from hlmdp.mujoco.mjcf import compile_xml
from hlmdp.mujoco.scenes import read_model, scene
from hlmdp.mujoco.simulator import Simulator

SCENE = "point_mass_four_rooms"


def _replay_rows(quick: bool) -> list[dict]:
    sc = scene(SCENE)
    goal = sc.tasks["corner"]
    seeds, E = ((0,), 16) if quick else ((0, 1, 2), 64)
    rows = []
    for M in (32,) if quick else (sc.samples, 2 * sc.samples):
        g = discretise(SCENE, samples=M)
        z = g.solve(goal)
        fid = {"replay": [], "pair replay": [], "target": []}
        for ex in fid:
            opts = ExecutorOptions(ex.split()[-1], neighbours=None if ex == "pair replay" else 16)
            for s in seeds:
                starts = random_starts(g, E, exclude=goal, seed=100 + s)
                run = execute(g, z, goal, starts, opts, seed=s)
                fid[ex].append(run.metrics()["fidelity"])
        value = float(np.mean(fid["replay"]))
        built = f"built in {g.report['build_s']:.1f} s" + (
            " (when first built; cached here)" if g.from_cache else ""
        )
        rows.append(
            {
                "name": f"replay fidelity {SCENE} ({M} samples)",
                "value": value,
                "unit": "share",
                "baseline": 0.75,
                "ratio": value / 0.75,
                "note": f"per seed {np.round(fid['replay'], 3).tolist()}; pair replay "
                f"{np.mean(fid['pair replay']):.3f}; target executor "
                f"{np.mean(fid['target']):.3f}; {len(seeds)} seeds x {E} episodes; graph {g.n} cells {built}; "
                "baseline: target",
            }
        )
    return rows


def _coverage_rows(quick: bool) -> list[dict]:
    sc = scene("reacher3")
    st = sc.settings(cells=(24, 24, 24))
    grid = Grid(st)
    model = compile_xml(read_model("reacher3", render=False))
    ncell, T, test = (40, 512, 256) if quick else (200, 2048, 1024)
    rng = np.random.default_rng(0)
    pick = rng.choice(grid.n_all, ncell, replace=False)
    lo = grid.cell_lo(grid.unflat(pick))
    start = (lo[:, None, :] + rng.random((ncell, T, grid.d)) * grid.width).reshape(-1, grid.d)
    cr = model.actuator_ctrlrange
    ctrl = rng.uniform(cr[:, 0], cr[:, 1], size=(ncell * T, model.nu))
    t0 = time.perf_counter()
    with Simulator(model) as sim:
        end = sim.macro(sim.states_at(start), ctrl, st.hold, st.brake)[:, sim.qpos]
        rate = sim.steps / (time.perf_counter() - t0)
    nxt = grid.flat(grid.multi(end)[0]).reshape(ncell, T)
    rows = []
    for M in (64, 256) if quick else (64, 128, 256, 512, 1024):
        share = float(np.mean([np.isin(nxt[i, T - test :], nxt[i, :M]).mean() for i in range(ncell)]))
        succ = float(np.mean([np.unique(nxt[i, :M]).size for i in range(ncell)]))
        est = grid.n_all * M * (st.hold + st.brake) / rate
        rows.append(
            {
                "name": f"reacher3 24^3 in-graph share, held out ({M} samples)",
                "value": share,
                "unit": "share",
                "baseline": 0.9,
                "ratio": share / 0.9,
                "note": f"{ncell} cells x {T} passive macro-steps ({test} held out); {succ:.0f} successors/cell; "
                f"full graph sampling at this M ~{est:.0f} s ({rate:.3g} steps/s here); baseline: target",
            }
        )
    return rows


def _target_rows(quick: bool) -> list[dict]:
    sc = scene("reacher3")
    goal = sc.tasks["target"]
    cells, E = ((8, 8, 8), 8) if quick else ((24, 24, 24), 32)
    g = discretise("reacher3", cells=cells)
    z = g.solve(goal)
    starts = random_starts(g, E, exclude=goal, seed=100)
    m = execute(g, z, goal, starts, "target", seed=0).metrics()
    plain = execute(g, z, goal, starts, ExecutorOptions("target", verify=False), seed=0).metrics()
    value = float(m["in_graph"])
    return [
        {
            "name": f"reacher3 {cells[0]}^3 in-graph share, target executor",
            "value": value,
            "unit": "share",
            "baseline": 0.9,
            "ratio": value / 0.9,
            "note": f"success {m['success']:.2f}, {m['steps']:.1f} macro-steps, fidelity {m['fidelity']:.2f}; "
            f"verify=False: in-graph {plain['in_graph']:.2f}, fidelity {plain['fidelity']:.2f}; {E} episodes; "
            f"graph {g.n} cells x {g.settings.samples} samples; baseline: target",
        }
    ]


def run(quick: bool = False) -> list[dict]:
    return _replay_rows(quick) + _target_rows(quick) + _coverage_rows(quick)


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)

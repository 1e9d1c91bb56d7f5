"""Scale-out benchmarks: the same work on 1 and 2 process workers, measured side by side.

Rows (``python -m benchmarks --only parallel``):

* ``pool ceiling tasks/s (2 workers)``: pure-Python busy loops on the same pool, 2 vs 1 worker: the best
  ratio the machine allows at the moment (on an idle 2-core machine ~2).
* ``sweep seeds/s (2 workers)``: ``run_experiment(fig3_4, backend=Backend("process", workers=2))`` -- the per-seed
  form of Fig 3.4 (z-learning runs per seed) as ``hlmdp experiment fig3_4 --backend process --workers 2``
  runs it (pool start-up, per-seed JSON cells and the combine included, the plot left out) -- against the
  same with 1 worker (baseline). The two runs must give the same results (checked; the note says so).
* ``graph sampling steps/s (2 workers)``: a cold ``point_mass_four_rooms`` graph (``build_graph(...,
  backend=Backend("process", workers=2))``, physics steps of the macro-steps per second of sampling wall time)
  against 1 worker; the graphs must be identical (checked).

On a machine shared with other jobs the ratio is bounded by the idle cores: the note reports the load and the
cores the workers obtained (their CPU seconds over the wall time, pool start-up included).
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import tempfile
import time

import numpy as np

from hlmdp import parallel
from hlmdp.experiment import find_experiments, run_experiment
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.scenes import read_model, scene
from hlmdp.parallel import Backend
from hlmdp.utils import to_jsonable


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def _child_cpu() -> float:
    """CPU seconds of finished child processes (the pool's workers, once the pool has shut down)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _cores(cpu: float, wall: float) -> str:
    return f"cores obtained {cpu / wall:.2f}"


def _sweep_rows(quick: bool) -> list[dict]:
    exp = dataclasses.replace(find_experiments()["fig3_4"], plot=None)  # time the seeds, not the PNG
    seeds = 4 if quick else 8
    overrides = {"runs": 300 if quick else 1500, "epochs": 20}
    rates, results, cores = {}, {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:  # a fresh folder: no cell is resumed
            c0, t0 = _child_cpu(), time.perf_counter()
            rec = run_experiment(
                exp, tmp, quick=True, seeds=seeds, overrides=overrides,
                backend=Backend("process", workers=workers),
            )  # fmt: skip
            wall = time.perf_counter() - t0
            rates[workers] = seeds / wall
            cores[workers] = _cores(_child_cpu() - c0, wall)
            results[workers] = json.dumps(to_jsonable(rec["results"]))
    same = results[1] == results[2]
    return [
        {
            "name": "sweep seeds/s (2 workers)",
            "value": rates[2],
            "unit": "seeds/s",
            "baseline": rates[1],
            "ratio": rates[2] / rates[1],
            "note": f"fig3_4 per seed, {seeds} seeds x {overrides['runs']} runs, process backend vs "
            f"1 worker; same results: {same}; {cores[2]} (1 worker: {cores[1].split()[-1]}); {_load()}",
        }
    ]


def _sampling_rows(quick: bool) -> list[dict]:
    name = "point_mass_four_rooms"
    settings = scene(name).settings(samples=16 if quick else 64)
    xml = read_model(name, render=False)
    graphs, cores = {}, {}
    for workers in (1, 2):
        c0 = _child_cpu()
        graphs[workers] = build_graph(
            xml, settings, name=name, cache=False, backend=Backend("process", workers=workers)
        )
        cores[workers] = _cores(_child_cpu() - c0, graphs[workers].report["sampling_s"])
    rate = {w: g.report["steps_per_s"] for w, g in graphs.items()}
    a, b = graphs[1], graphs[2]
    same = (a.counts != b.counts).nnz == 0 and all(
        np.array_equal(a.samples[k], b.samples[k]) for k in a.samples
    )
    return [
        {
            "name": "graph sampling steps/s (2 workers)",
            "value": rate[2],
            "unit": "steps/s",
            "baseline": rate[1],
            "ratio": rate[2] / rate[1],
            "note": f"{name}, {a.n} cells x {settings.samples} samples, {a.report['chunks']} chunks, "
            f"{a.report['physics_steps']:,} steps, process backend vs 1 worker; identical graphs: {same}; "
            f"{cores[2]} (1 worker: {cores[1].split()[-1]}); {_load()}",
        }
    ]


def _busy(n: int) -> int:
    """Pure-Python CPU work (no numpy, no I/O): what the machine gives a process pool right now."""
    x = 0
    for i in range(n):
        x = (x * 31 + i) % 1_000_003
    return x


def _ceiling_rows(quick: bool) -> list[dict]:
    items = [300_000 if quick else 1_500_000] * 8
    rates = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        parallel.map(_busy, items, backend=Backend("process", workers=workers))
        rates[workers] = len(items) / (time.perf_counter() - t0)
    return [
        {
            "name": "pool ceiling tasks/s (2 workers)",
            "value": rates[2],
            "unit": "tasks/s",
            "baseline": rates[1],
            "ratio": rates[2] / rates[1],
            "note": f"8 pure-Python busy loops: the best ratio any process pool gets here now; {_load()}",
        }
    ]


def run(quick: bool = False) -> list[dict]:
    return _ceiling_rows(quick) + _sweep_rows(quick) + _sampling_rows(quick)

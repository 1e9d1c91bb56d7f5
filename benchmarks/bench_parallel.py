"""Scale-out benchmarks (issue 7): the same work on 1 and 2 process workers, measured side by side.

Rows (``python -m benchmarks --only parallel``):

* ``sweep seeds/s (2 workers)``: ``run_experiment(fig3_4, backend="process", workers=2)`` -- the per-seed
  form of Fig 3.4 (z-learning runs per seed) as ``hlmdp experiment fig3_4 --backend process --workers 2``
  runs it, pool start-up and the per-seed JSON cells included -- against the same with 1 worker (baseline).
  The two runs must give the same results (checked; the note says so).
* ``graph sampling steps/s (2 workers)``: a cold ``point_mass_four_rooms`` graph (``build_graph(...,
  backend="process", workers=2)``, physics steps of the macro-steps per second of sampling wall time)
  against 1 worker; the graphs must be identical (checked).

On a machine shared with other jobs the ratio is bounded by the idle cores: the note reports the load.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

import numpy as np


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def _sweep_rows(quick: bool) -> list[dict]:
    from hlmdp.experiment import find_experiments, run_experiment
    from hlmdp.utils import to_jsonable

    exp = find_experiments()["fig3_4"]
    seeds = 4 if quick else 8
    overrides = {"runs": 300 if quick else 1500, "epochs": 20}
    rates, results = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:  # a fresh folder: no cell is resumed
            t0 = time.perf_counter()
            rec = run_experiment(
                exp, tmp, quick=True, seeds=seeds, overrides=overrides, quiet=True,
                backend="process", workers=workers,
            )  # fmt: skip
            rates[workers] = seeds / (time.perf_counter() - t0)
            results[workers] = json.dumps(to_jsonable(rec["results"]))
    same = results[1] == results[2]
    return [
        {
            "name": "sweep seeds/s (2 workers)",
            "value": rates[2],
            "unit": "seeds/s",
            "baseline": rates[1],
            "ratio": rates[2] / rates[1],
            "note": f"fig3_4 per seed, {seeds} seeds x {overrides['runs']} runs, process backend vs 1 worker; "
            f"same results: {same}; {_load()}",
        }
    ]


def _sampling_rows(quick: bool) -> list[dict]:
    from hlmdp.mujoco.discretise import build_graph
    from hlmdp.mujoco.scenes import read_model, scene

    name = "point_mass_four_rooms"
    settings = scene(name).settings(samples=16 if quick else 64)
    xml = read_model(name, render=False)
    graphs = {}
    for workers in (1, 2):
        graphs[workers] = build_graph(
            xml, settings, name=name, cache=False, quiet=True, backend="process", workers=workers
        )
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
            f"{_load()}",
        }
    ]


def run(quick: bool = False) -> list[dict]:
    return _sweep_rows(quick) + _sampling_rows(quick)

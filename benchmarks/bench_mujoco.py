"""MuJoCo embedding benchmarks against their performance targets, all measured side by side in one run.

Rows (``python -m benchmarks --only mujoco``):

* ``sampling steps/s (1 thread)``: the discretiser's batched macro-steps (:class:`hlmdp.mujoco.simulator.
  Simulator`, ``mujoco.rollout`` on the calling thread) on ``point_mass_four_rooms`` against a plain Python
  loop of ``mj_step`` doing the same macro-steps (set the state, set ``ctrl``, step) on the same model.
  Target ratio >= 0.8.
* ``sampling steps/s (2 threads)``: the same with the rollout pool on 2 threads (baseline: the same loop).
* ``render frames/s 320x240``: ``mujoco.Renderer`` of the four-room scene, shadows and reflections off,
  against the same with both on. Target >= 100 frames/s (software OSMesa shares the 2 cores).
* ``graph build`` / ``solve``: a cold ``point_mass_four_rooms`` graph (no cache) and one task solved with the
  sparse LU (including the factorisation); targets <= 10 s and <= 0.1 s at ~600 cells (baseline: target).
* ``graph build reacher3 24^3`` / ``solve``: 13,824 cells, 48 samples each, power iteration (full run only);
  targets <= 60 s and <= 15 s.

Big builds, run by hand (not part of ``make bench``: about 15 minutes on 2 cores):
``python -m benchmarks.bench_mujoco --scale [--workers 2]``. Each build runs cold (no cache) in a child
process of its own, so its peak memory is its own (the child's and its pool's peak RSS):

* ``graph build reacher3 N^3``, N = 10, 22, 48 (1,000 / 10,648 / 110,592 cells, 64 samples each) and
  ``graph build reacher4 16^4`` (65,536 cells, 32 samples): build time, peak memory, physics steps/s;
  target <= 600 s and <= 8 GiB at 48^3. The note of the last reacher3 row gives the fitted growth exponent
  of build time in cells (``time ~ cells^b``, least squares in log-log).
* ``graph sampling reacher3 24^3 (2 vs 1 process workers)``: target ratio >= 1.5 on 2 free cores; the
  note gives the load average (a shared machine gives less).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import mujoco
import numpy as np

from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.render import gl_available, render_frames
from hlmdp.mujoco.scenes import load_model, scene
from hlmdp.mujoco.simulator import Simulator
from hlmdp.parallel import Backend

SCENE = "point_mass_four_rooms"


def _sampling_rows(quick: bool) -> list[dict]:
    sc = scene(SCENE)
    m = load_model(SCENE, render=False)
    n = 400 if quick else 3000
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.25, 0.25, size=(n, 2))
    u = rng.uniform(-1, 1, size=(n, 2))
    H, B = sc.hold, sc.brake
    steps = n * (H + B)

    # Plain loop: the same macro-steps, one mj_step at a time from Python.
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    for i in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q[i]
        d.ctrl[:] = u[i]
        for _ in range(H):
            mujoco.mj_step(m, d)
        d.ctrl[:] = 0
        for _ in range(B):
            mujoco.mj_step(m, d)
    loop_rate = steps / (time.perf_counter() - t0)
    end_loop = d.qpos.copy()

    rows = []
    for threads in (1, 2):
        with Simulator(m, nthread=threads) as sim:
            s0 = sim.states_at(q)
            sim.macro(s0[:10], u[:10], H, B)  # warm the pool
            t0 = time.perf_counter()
            final = sim.macro(s0, u, H, B)
            rate = steps / (time.perf_counter() - t0)
        same = np.allclose(final[-1, sim.qpos], end_loop, atol=1e-12)
        rows.append(
            {
                "name": f"sampling steps/s ({threads} thread{'s' if threads > 1 else ''})",
                "value": rate,
                "unit": "steps/s",
                "baseline": loop_rate,
                "ratio": rate / loop_rate,
                "note": f"{n} macro-steps of {H}+{B} on {SCENE}; baseline: Python mj_step loop; "
                f"same final state as the loop: {same}" + ("; target ratio >= 0.8" if threads == 1 else ""),
            }
        )
    return rows


def _render_rows(quick: bool) -> list[dict]:
    ok, why = gl_available()
    if not ok:
        return [
            {"name": "render frames/s 320x240", "value": None, "unit": "frames/s", "baseline": None,
             "ratio": None, "note": f"skipped: {why}"}
        ]  # fmt: skip
    m = load_model(SCENE)
    T = 60 if quick else 300
    q = np.stack([np.linspace(-0.25, 0.25, T), np.linspace(-0.2, 0.25, T)], axis=1)
    render_frames(m, q[:5])
    t0 = time.perf_counter()
    render_frames(m, q, shadows=True, reflections=True)
    slow = T / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    render_frames(m, q)
    fast = T / (time.perf_counter() - t0)
    return [
        {
            "name": "render frames/s 320x240",
            "value": fast,
            "unit": "frames/s",
            "baseline": slow,
            "ratio": fast / slow,
            "note": f"{why}; shadows/reflections off vs on (baseline); target >= 100 frames/s",
        }
    ]


def _graph_rows(quick: bool) -> list[dict]:
    overrides = {"samples": 16} if quick else {}
    t0 = time.perf_counter()
    g = discretise(SCENE, cache=False, **overrides)
    build = time.perf_counter() - t0
    q = g.region_goal(scene(SCENE).tasks["corner"])
    t0 = time.perf_counter()
    g.lmdp.solve(q)
    solve = time.perf_counter() - t0
    return [
        {"name": f"graph build {SCENE}", "value": build, "unit": "s", "baseline": 10.0, "ratio": 10.0 / build,
         "note": f"{g.n} cells x {g.settings.samples} samples, no cache, {g.report['nthread']} threads; baseline: target"},
        {"name": f"solve {SCENE}", "value": solve, "unit": "s", "baseline": 0.1, "ratio": 0.1 / solve,
         "note": "sparse LU incl. factorisation, one task; baseline: target"},
    ]  # fmt: skip


def _reacher3_rows(quick: bool) -> list[dict]:
    """reacher3 at 24^3 = 13,824 cells: cold build and a power-iteration solve (LU fill-in is too slow)."""
    if quick:
        return []
    t0 = time.perf_counter()
    g = discretise("reacher3", cache=False, cells=(24, 24, 24), samples=48)
    build = time.perf_counter() - t0
    q = g.region_goal(scene("reacher3").tasks["target"])
    t0 = time.perf_counter()
    z = g.lmdp.solve(q, method="power")
    solve = time.perf_counter() - t0
    res = g.lmdp.residual(z, q)
    return [
        {"name": "graph build reacher3 24^3", "value": build, "unit": "s", "baseline": 60.0, "ratio": 60.0 / build,
         "note": f"{g.n} cells x 48 samples, hold 6 + brake 8, no cache; baseline: target"},
        {"name": "solve reacher3 24^3 (power)", "value": solve, "unit": "s", "baseline": 15.0, "ratio": 15.0 / solve,
         "note": f"power iteration to tol 1e-14, Bellman residual {res:.1e}; baseline: target"},
    ]  # fmt: skip


def _build_child(scene_name: str, cells: tuple[int, ...], samples: int, backend: str, workers) -> dict:
    """One cold build in this process (the child of :func:`_build`): its report and peak memory."""
    import resource  # POSIX only, and only the child needs it

    t0 = time.perf_counter()
    where = Backend(backend, workers)
    g = discretise(scene_name, cache=False, cells=cells, samples=samples, backend=where)
    wall = time.perf_counter() - t0
    peak = max(resource.getrusage(w).ru_maxrss for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    keep = (
        "cells",
        "physics_steps",
        "steps_per_s",
        "sampling_s",
        "chunks",
        "successors_mean",
        "drift_max_cells",
    )
    return {"wall_s": wall, "peak_gib": peak / 2**20, **{k: g.report[k] for k in keep}}


def _build(scene_name: str, cells: tuple[int, ...], samples: int, backend="serial", workers=None) -> dict:
    """:func:`_build_child` in a fresh Python process (its own peak RSS), with the load average around it."""
    code = (
        "import json, sys; from benchmarks.bench_mujoco import _build_child; "
        f"print(json.dumps(_build_child({scene_name!r}, {tuple(cells)!r}, {samples}, {backend!r}, {workers!r})))"
    )
    load0 = os.getloadavg()[0]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "load": (load0, os.getloadavg()[0])}


def _growth_exponent(cells: list[float], seconds: list[float]) -> float:
    """``b`` of ``seconds ~ cells^b`` (least squares in log-log)."""
    return float(np.polyfit(np.log(cells), np.log(seconds), 1)[0])


def scale_rows(workers: int | None = None) -> list[dict]:
    """The big builds (run by hand): reacher3 at 10^3 ... 48^3 cells and reacher4 at 16^4, each cold in its
    own process; then 2 vs 1 process workers on reacher3 24^3."""
    backend = "serial" if workers is None else "process"
    runs = [("reacher3", (k, k, k), 64) for k in (10, 22, 48)] + [("reacher4", (16,) * 4, 32)]
    rows, sizes, times = [], [], []
    for name, cells, samples in runs:
        r = _build(name, cells, samples, backend, workers)
        label = "^".join((str(cells[0]), str(len(cells))))
        if name == "reacher3":
            sizes.append(r["cells"])
            times.append(r["wall_s"])
        fit = f"; build time ~ cells^{_growth_exponent(sizes, times):.2f}" if len(sizes) == 3 else ""
        rows.append({
            "name": f"graph build {name} {label}", "value": r["wall_s"], "unit": "s", "baseline": 600.0,
            "ratio": 600.0 / r["wall_s"],
            "note": f"{r['cells']:,} cells x {samples} samples, {r['physics_steps']:,} steps at "
                    f"{r['steps_per_s']:.3g} steps/s, peak {r['peak_gib']:.2f} GiB, {backend}"
                    f"{'' if workers is None else f' x{workers}'}, load {r['load'][0]:.1f}-{r['load'][1]:.1f} "
                    f"on {os.cpu_count()} cores{fit}; baseline: target 600 s",
        })  # fmt: skip
    rate = {w: _build("reacher3", (24, 24, 24), 64, "process", w) for w in (1, 2)}
    s1, s2 = rate[1]["steps_per_s"], rate[2]["steps_per_s"]
    rows.append({
        "name": "graph sampling reacher3 24^3 (2 vs 1 process workers)", "value": s2, "unit": "steps/s",
        "baseline": s1, "ratio": s2 / s1,
        "note": f"target ratio 1.5 on 2 free cores; load {rate[1]['load'][0]:.1f} (1 worker), "
                f"{rate[2]['load'][0]:.1f} (2 workers) on {os.cpu_count()} cores",
    })  # fmt: skip
    return rows


def run(quick: bool = False) -> list[dict]:
    return _sampling_rows(quick) + _render_rows(quick) + _graph_rows(quick) + _reacher3_rows(quick)


if __name__ == "__main__":
    if "--scale" in sys.argv:
        w = sys.argv[sys.argv.index("--workers") + 1] if "--workers" in sys.argv else None
        for row in scale_rows(None if w is None else int(w)):
            print(row)
    else:
        for row in run(quick="--quick" in sys.argv):
            print(row)

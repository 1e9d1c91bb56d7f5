"""``hlmdp demo SCENE --out DIR``: a MuJoCo scene end to end (the README's ``make demo``).

1. Build (or load from the cache) the scene's cell graph (:func:`hlmdp.mujoco.discretise.discretise`).
2. Solve a goal task and a second task together (one sparse LU, two right-hand sides) into a
   :class:`hlmdp.tasks.TaskBasis`; compose their OR zero-shot (``q1 + q2 = Q_B w`` with ``w = (1, 1)``, so
   ``z = Z w``, Eqn 3.2) and check the composition against a direct solve of ``q1 + q2``.
3. Execute the goal in simulation from several random starts with every executor (``resample``, ``greedy``,
   ``target``, ``replay``) and a random-control baseline, and the composed goal with ``--composed-executor``.
4. For scenes with a subtask rank (``point_mass_four_rooms``: 4), distil NMF subtasks from the full
   singleton-goal task basis (:class:`hlmdp.subtasks.SubtaskNMF`) and check whether the rooms emerge.
5. For reachers, *reach and hold*: from random starts, the ``receding`` executor (re-deciding every
   ``hold`` steps from the moving arm) reaches the goal and the local hold controller
   (:class:`hlmdp.mujoco.control.JacobianPD`) keeps the fingertip there, physics step by physics step for
   ``hold_seconds``; the share of steps with the fingertip inside the target is the *time in target*
   (dm_control's reward counts exactly these steps). The goal video shows these episodes.
6. Write ``DIR/summary.json``, desirability heat-maps (PNG), MP4/GIF videos, and print a short table.

``summary.json`` holds ``graph`` (cells, build_s, solve_s, ...), ``executors`` (``resample``, ``greedy``,
``target``, ``replay``, ``receding``: success, steps, seconds, fidelity (null without an intended cell),
in_graph, predicted_steps), ``random`` and ``composed`` (same keys), ``reach_and_hold`` (reachers:
``time_in_target`` per episode and its mean, ``first_contact_s``; null otherwise), ``subtasks`` (or
null), the episodes, seeds and settings.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from sklearn.metrics import adjusted_rand_score

from hlmdp.desirability import Desirability
from hlmdp.mujoco.cache import cache_dir
from hlmdp.mujoco.control import PD_GAINS, JacobianPD
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import EXECUTORS, PLANNING_EXECUTORS, ExecutorOptions, choose_controls
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.render import (
    floor_heat_model,
    gl_available,
    heatmap_png,
    render_frames,
    workspace_png,
    write_video,
)
from hlmdp.mujoco.scenes import SCENES, Scene, load_model, read_model, scene
from hlmdp.mujoco.simulator import Simulator
from hlmdp.parallel import Backend, add_backend_arguments
from hlmdp.subtasks import SubtaskNMF
from hlmdp.tasks import TaskBasis
from hlmdp.utils import mujoco_threads, output_dir, versions, write_json

__all__ = ["SOLVERS", "DemoConfig", "add_arguments", "check", "main", "run_demo", "written_files"]


@dataclass(frozen=True)
class DemoConfig:
    """The demo's settings (one CLI flag each; see :func:`add_arguments`).

    Attributes:
        quick: small budget: fewer samples per cell (a quarter, at least 8) and episodes (8), short videos.
        seed: seed of the starts and executors.
        episodes: episodes per executor (None: 64, quick 8).
        task: goal task of the scene (None: its first).
        compose: second task, OR-composed with the goal (None: the scene's next one).
        n_candidates: sampled controls per macro-step (``resample`` / ``greedy`` / ``receding``).
        max_steps: macro-step limit per episode.
        composed_executor: executor of the composed goal (any but ``random``).
        nthread: rollout threads.
        backend: where the graph's sampling chunks run (:class:`hlmdp.parallel.Backend`).
        cells, samples: grid and samples-per-cell overrides (None: the scene's).
        solver: z solver (``auto``: sparse LU up to 5000 cells, else power iteration).
        subtasks: NMF rank of the subtasks distilled from the full task basis (None: the scene's; 0: none).
        video: render MP4/GIF videos.
        cache: read and write the graph cache.
        hold_seconds: length of each reach-and-hold episode (reachers; quick: a third).
    """

    quick: bool = False
    seed: int = 0
    episodes: int | None = None
    task: str | None = None
    compose: str | None = None
    n_candidates: int = 32
    max_steps: int = 100
    composed_executor: str = "target"
    nthread: int | None = None
    backend: Backend = field(default_factory=Backend)
    cells: tuple[int, ...] | None = None
    samples: int | None = None
    solver: str = "auto"
    subtasks: int | None = None
    video: bool = True
    cache: bool = True
    hold_seconds: float = 4.0

    def __post_init__(self) -> None:
        for key, lo, none_ok in (
            ("seed", 0, False), ("episodes", 1, True), ("n_candidates", 1, False), ("max_steps", 1, False),
            ("nthread", 0, True), ("samples", 1, True), ("subtasks", 0, True),
        ):  # fmt: skip
            v = getattr(self, key)
            if v is None and none_ok:
                continue
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ValueError(
                    f"{key} must be an integer >= {lo}{' or None' if none_ok else ''}, got {v!r}"
                )
        if self.cells is not None:
            c = self.cells
            if (
                not isinstance(c, tuple)
                or not c
                or any(isinstance(k, bool) or not isinstance(k, int) for k in c)
            ):
                raise ValueError(f"cells must be a tuple of positive ints such as (24, 24), got {c!r}")
            if min(c) < 1:
                raise ValueError(f"cells must all be >= 1, got {c!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.composed_executor not in PLANNING_EXECUTORS:
            raise ValueError(
                f"composed_executor must be one of {', '.join(PLANNING_EXECUTORS)}, got {self.composed_executor!r}"
            )

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> DemoConfig:
        """The config of parsed :func:`add_arguments` flags (``ValueError`` names a bad one)."""
        return cls(
            quick=args.quick, seed=args.seed, episodes=args.episodes, task=args.task, compose=args.compose,
            n_candidates=args.n_candidates, max_steps=args.max_steps, composed_executor=args.composed_executor, nthread=args.nthread,
            backend=Backend.from_args(args),
            cells=None if args.cells is None else _cells(args.cells),
            samples=args.samples, solver=args.solver, subtasks=args.subtasks, video=not args.no_video,
            cache=not args.no_cache, hold_seconds=args.hold_seconds,
        )  # fmt: skip

    @property
    def n_episodes(self) -> int:
        if self.episodes is not None:
            return self.episodes
        return 8 if self.quick else 64


SOLVERS = ("auto", "direct", "power", "inverse_power")


def _cells(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise ValueError(
            f"--cells must be comma-separated positive integers such as 24,24, got {text!r}"
        ) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    # the demo's scenes: those with a goal and a second task to compose (dm_control's own scenes have none)
    p.add_argument(
        "scene", choices=sorted(n for n, s in SCENES.items() if len(s.tasks) >= 2), help="scene to run"
    )
    p.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    p.add_argument(
        "--quick", action="store_true", help="small budget: fewer samples and episodes, short videos"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the starts and executors (default 0)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per executor (default 64, quick 8)")
    p.add_argument("--task", default=None, help="goal task of the scene (default its first)")
    p.add_argument(
        "--compose", default=None, help="second task, OR-composed with the goal (default its second)"
    )
    p.add_argument(
        "--n-candidates", type=int, default=32, help="sampled controls per macro-step for resample/greedy"
    )
    p.add_argument("--max-steps", type=int, default=100, help="macro-step limit per episode")
    p.add_argument("--composed-executor", default="target", help="executor for the composed goal")
    p.add_argument("--cells", default=None, help="grid override, e.g. 24,24,24 (default the scene's)")
    p.add_argument(
        "--samples", type=int, default=None, help="sampled macro-steps per cell (default the scene's)"
    )
    p.add_argument(
        "--solver",
        default="auto",
        choices=SOLVERS,
        help="z solver (auto: sparse LU up to 5000 cells, else power iteration)",
    )
    p.add_argument(
        "--subtasks",
        type=int,
        default=None,
        help="NMF rank of subtasks distilled from the full task basis (default the scene's; 0: none)",
    )
    p.add_argument(
        "--hold-seconds",
        type=float,
        default=4.0,
        help="reachers: length of each reach-and-hold episode (default 4)",
    )
    p.add_argument("--nthread", type=int, default=None, help="rollout threads (default min(2, cpus))")
    add_backend_arguments(p, what="the graph's sampling")
    p.add_argument("--no-video", action="store_true", help="skip MP4/GIF rendering")
    p.add_argument(
        "--no-cache", action="store_true", help="rebuild the graph, ignore and do not write the cache"
    )
    p.add_argument("--quiet", action="store_true", default=None, help="no progress bars")


def check(scene_name: str, out: str | os.PathLike, cfg: DemoConfig) -> Path:
    """Check everything a run needs before it starts: the scene, its tasks, the discretisation overrides,
    ``$HLMDP_THREADS``, ``$HLMDP_CACHE`` and the output folder (created). ``ValueError`` names the bad one."""
    sc = scene(scene_name)
    _tasks(sc, cfg)
    sc.settings(**_overrides(sc, cfg))
    if cfg.nthread is None:
        mujoco_threads()
    if cfg.cache:
        cache_dir()
    return output_dir(out, what="--out folder")


def written_files(out: str | os.PathLike, summary: dict) -> list[Path]:
    """Every file the demo wrote into ``out`` (figures, videos, subtask maps and ``summary.json``)."""
    out = Path(out)
    files = summary.get("files", {})
    names = [*files.get("heatmaps", []), *files.get("videos", [])]
    names += (summary.get("subtasks") or {}).get("files", [])
    return [out / n for n in names] + [out / "summary.json"]


@contextlib.contextmanager
def _quiet(quiet: bool | None) -> Iterator[None]:
    """Progress bars off while the block runs when ``quiet`` (the ``--quiet`` flag), as under ``HLMDP_QUIET=1``."""
    before = os.environ.get("HLMDP_QUIET")
    if quiet:
        os.environ["HLMDP_QUIET"] = "1"
    try:
        yield
    finally:
        if quiet:
            if before is None:
                os.environ.pop("HLMDP_QUIET", None)
            else:
                os.environ["HLMDP_QUIET"] = before


def main(args: argparse.Namespace) -> int:
    try:
        cfg = DemoConfig.from_args(args)
        check(args.scene, args.out, cfg)
        with _quiet(args.quiet):
            summary = run_demo(args.scene, args.out, cfg)
    except (ValueError, TypeError, OSError) as err:  # incl. a divergent scene and a lock timeout
        print(f"hlmdp demo: {err}", file=sys.stderr)
        return 2
    print(format_table(summary))
    for f in written_files(args.out, summary):
        print(f"wrote {f}")
    print(f"done in {summary['total_s']:.1f} s")
    return 0


def _row(m: dict) -> str:
    def f(v, fmt):
        return format("-", fmt[0] + fmt[1:].split(".")[0]) if v is None else format(v, fmt)

    return (
        f"{m['success']:>7.2f} {f(m['steps'], '>7.1f')} {f(m['seconds'], '>7.1f')} "
        f"{f(m['fidelity'], '>8.2f')} {f(m['in_graph'], '>8.3f')} {f(m.get('predicted_steps'), '>9.1f')}"
    )


def format_table(summary: dict) -> str:
    g = summary["graph"]
    lines = [
        f"{summary['scene']}: {g['cells']} cells, build {g['build_s']:.2f} s"
        f"{' (cached)' if g['from_cache'] else ''}, solve {g['solve_s'] * 1e3:.1f} ms, "
        f"{summary['episodes']} episodes, goal {summary['tasks']['goal']!r}",
        f"{'executor':<10} {'success':>7} {'steps':>7} {'sim s':>7} {'fidelity':>8} {'in_graph':>8} {'predicted':>9}",
    ]
    for k, m in summary["executors"].items():
        lines.append(f"{k:<10} {_row(m)}")
    lines.append(f"{'random':<10} {_row(summary['random'])}")
    lines.append(
        f"{'composed':<10} {_row(summary['composed'])}   ({summary['composed']['executor']}, OR of goals)"
    )
    hold = summary.get("reach_and_hold")
    if hold:
        lines.append(
            f"reach and hold ({hold['executor']}, {hold['seconds']:g} s): time in target "
            f"{hold['time_in_target']:.2f}, reached {hold['reached']:.2f}"
        )
    sub = summary.get("subtasks")
    if sub:
        extra = f", rooms ARI {sub['rooms_ari']:.2f}" if "rooms_ari" in sub else ""
        lines.append(f"NMF subtasks k={sub['k']}: cells per subtask {list(sub['cells_per_subtask'])}{extra}")
    return "\n".join(lines)


def run_demo(
    scene_name: str, out: str | os.PathLike, config: DemoConfig | None = None, **options: Any
) -> dict[str, Any]:
    """Run the demo and return (and write) its summary; see the module docstring.

    Args:
        scene_name: a registered scene.
        out: output folder.
        config: the :class:`DemoConfig` (default its defaults).
        **options: :class:`DemoConfig` fields overriding ``config`` (``backend`` may be a kind, with
            ``workers`` and ``address`` beside it, as for :meth:`hlmdp.parallel.Backend.of`).
    """
    cfg = _config(config, options)
    t_start = time.perf_counter()
    sc = scene(scene_name)
    task, compose = _tasks(sc, cfg)
    out = output_dir(out, what="output folder")
    graph = discretise(
        scene_name, cache=cfg.cache, nthread=cfg.nthread, backend=cfg.backend, **_overrides(sc, cfg)
    )
    r1, r2 = sc.tasks[task], sc.tasks[compose]
    plan = _solve(graph, r1, r2, (task, compose), cfg.solver)
    runs = _execute_all(graph, plan, r1, r2, cfg)
    hold = _reach_and_hold(graph, plan["task1"], r1, cfg) if "reacher" in sc.tags else None
    k = sc.subtasks if cfg.subtasks is None else cfg.subtasks
    sub = _subtasks(graph, sc, k, out, seed=cfg.seed) if k > 0 else None
    goal_run = runs["greedy"] if hold is None else hold["episodes"]
    files = _write_figures(
        out, graph, sc, (task, compose), plan["z1"], plan["z_or"], goal_run, runs["composed"],
        quick=cfg.quick, video=cfg.video,
    )  # fmt: skip
    summary = _summary(scene_name, graph, cfg, (task, compose), (r1, r2), plan, runs, sub, files)
    summary["reach_and_hold"] = None if hold is None else hold["summary"]
    summary["total_s"] = time.perf_counter() - t_start
    write_json(out / "summary.json", summary)
    return summary


def _config(config: DemoConfig | None, options: dict[str, Any]) -> DemoConfig:
    """``config`` with the keyword ``options`` applied; ``TypeError`` names an unknown one."""
    cfg = config or DemoConfig()
    options = dict(options)
    known = {f.name for f in dataclasses.fields(DemoConfig)} | {"workers", "address"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"run_demo() got unknown option(s) {unknown}; options are {sorted(known)}")
    backend = options.pop("backend", cfg.backend)
    if "workers" in options or "address" in options:
        kind = backend.kind if isinstance(backend, Backend) else backend
        backend = Backend(kind, options.pop("workers", None), options.pop("address", None))
    return dataclasses.replace(cfg, backend=Backend.of(backend), **options)


def _tasks(sc: Scene, cfg: DemoConfig) -> tuple[str, str]:
    """The goal task and the task composed with it (defaults: the scene's first and next)."""
    names = list(sc.tasks)
    task = cfg.task or names[0]
    compose = cfg.compose or next(n for n in names if n != task)
    for t in (task, compose):
        if t not in sc.tasks:
            raise ValueError(f"scene {sc.name!r} has no task {t!r}; its tasks: {', '.join(names)}")
    return task, compose


def _overrides(sc: Scene, cfg: DemoConfig) -> dict[str, Any]:
    """Discretisation overrides: a quarter of the samples per cell (at least 8) when quick, then the flags."""
    overrides: dict[str, Any] = {"samples": max(8, sc.samples // 4)} if cfg.quick else {}
    if cfg.cells is not None:
        overrides["cells"] = cfg.cells
    if cfg.samples is not None:
        overrides["samples"] = cfg.samples
    return overrides


def _solve(graph: CellGraph, r1: Any, r2: Any, names: tuple[str, str], solver: str) -> dict[str, Any]:
    """Solve both tasks at once, re-solve the first, and compose their OR zero-shot (Eqn 3.2)."""
    lm = graph.lmdp
    cells1, cells2 = graph.region_cells(r1), graph.region_cells(r2)
    q1, q2 = lm.goal(cells1), lm.goal(cells2)
    shared = np.intersect1d(cells1, cells2)
    if shared.size:  # q1 + q2 would exceed 1 there: the OR of Eqn 3.2 with w = (1, 1) needs disjoint goals
        raise ValueError(
            f"{graph.name}: the goal regions {names[0]!r} and {names[1]!r} share {shared.size} cell(s) "
            f"(e.g. cell {int(shared[0])}); the zero-shot OR needs disjoint regions: choose other tasks"
        )
    # Sparse LU fill-in grows fast on 3-D grids (~15 s at 14k cells); power iteration converges quickly
    # there because every step leaves to a shadow with probability alpha / (1 + alpha).
    method = solver if solver != "auto" else ("direct" if graph.n <= 5000 else "power")
    t0 = time.perf_counter()
    Z = lm.solve(np.stack([q1, q2], axis=1), method=method)  # two tasks at once (the task basis)
    solve_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    lm.solve(q1, method=method)  # re-solve (the direct solver reuses its cached factorisation)
    resolve_s = time.perf_counter() - t0
    residual = max(lm.residual(Z[:, 0], q1), lm.residual(Z[:, 1], q2))
    # Zero-shot OR composition from the two-task basis (Eqn 3.2: q_B = Q_B w => z_I = Z w, here w = (1, 1)),
    # checked against solving the composed task directly.
    basis = TaskBasis(lm, Z[: lm.n_interior], np.stack([q1, q2], axis=1), names=list(names))
    comp = basis.compose(q1 + q2)
    z_direct = lm.solve(q1 + q2, method=method)
    comp_err = float(np.max(np.abs(comp.z - z_direct) / np.maximum(np.abs(z_direct), 1e-300)))
    return {
        "cells1": cells1, "cells2": cells2, "z1": Z[:, 0], "z_or": comp.z, "comp": comp, "comp_err": comp_err,
        "method": method, "solve_s": solve_s, "resolve_s": resolve_s, "residual": residual,
        "task1": Desirability.from_z(lm, Z[:, 0]), "task_or": Desirability.from_z(lm, comp.z),
    }  # fmt: skip


def _execute_all(graph: CellGraph, plan: dict, r1: Any, r2: Any, cfg: DemoConfig) -> dict[str, Any]:
    """Every executor on the goal and ``cfg.composed_executor`` on the OR of both goals, each from its own
    seed stream; with the graph's predicted macro-steps."""
    E, task1, task_or = cfg.n_episodes, plan["task1"], plan["task_or"]
    s_starts, s_comp, *s_exec = np.random.SeedSequence(cfg.seed).spawn(2 + len(EXECUTORS) + 1)
    starts = random_starts(graph, E, exclude=r1, seed=np.random.default_rng(s_starts))
    starts_c = _starts_outside(graph, E, [r1, r2], np.random.default_rng(s_comp))
    start_cells = graph.locate(starts)
    pred_u = float(np.mean(graph.predicted_steps(task1, plan["cells1"], start_cells)))
    pred_p = float(np.mean(graph.predicted_steps(None, plan["cells1"], start_cells)))
    both = np.union1d(plan["cells1"], plan["cells2"])
    pred_c = float(np.mean(graph.predicted_steps(task_or, both, graph.locate(starts_c))))

    kw = dict(max_steps=cfg.max_steps, nthread=cfg.nthread)
    record = 0 if not cfg.video else (1 if cfg.quick else 2)
    runs: dict[str, Any] = {"metrics": {}, "execute_s": {}}
    for i, ex in enumerate(EXECUTORS):
        t0 = time.perf_counter()
        ep = execute(graph, None if ex == "random" else task1, r1, starts, ExecutorOptions(ex, cfg.n_candidates),
                     seed=np.random.default_rng(s_exec[i]), record=record if ex in ("greedy", "random") else 0,
                     **kw)  # fmt: skip
        runs["execute_s"][ex] = time.perf_counter() - t0
        runs[ex] = ep
        runs["metrics"][ex] = {**ep.metrics(), "predicted_steps": pred_p if ex == "random" else pred_u}
    t0 = time.perf_counter()
    ep_c = execute(graph, task_or, _AnyRegion([r1, r2]), starts_c,
                   ExecutorOptions(cfg.composed_executor, cfg.n_candidates), seed=np.random.default_rng(s_exec[-1]),
                   record=record, **kw)  # fmt: skip
    runs["execute_s"]["composed"] = time.perf_counter() - t0
    runs["composed"] = ep_c
    runs["composed_metrics"] = {
        **ep_c.metrics(), "predicted_steps": pred_c, "executor": cfg.composed_executor,
        "reached": _which_goal(graph, ep_c, [r1, r2]),
    }  # fmt: skip
    return runs


@dataclass
class _Recorded:
    """Recorded true ``qpos`` trajectories (what :func:`_write_figures` draws)."""

    trajectories: list[np.ndarray]


def _reach_and_hold(graph: CellGraph, task: Desirability, region: Any, cfg: DemoConfig) -> dict[str, Any]:
    """Reach with ``receding`` and hold with :class:`JacobianPD`, physics step by physics step (module step 5).

    Every episode starts at rest at a random start outside the goal and runs ``hold_seconds``; while the
    fingertip is within the hand-off radius of the target centre the local hold acts, elsewhere the
    executor re-decides every ``hold`` steps (no braking). ``time_in_target`` is the share of steps with the
    true fingertip inside the target (``region.contains``).
    """
    model = graph.model
    E = cfg.n_episodes
    seconds = cfg.hold_seconds / (3 if cfg.quick else 1)
    T = max(1, round(seconds / model.opt.timestep))
    ss_starts, ss_exec = np.random.SeedSequence([cfg.seed, 13]).spawn(2)
    starts = random_starts(graph, E, exclude=region, seed=np.random.default_rng(ss_starts))
    rng = np.random.default_rng(ss_exec)
    local = JacobianPD.of(model, PD_GAINS["reacher"])
    options = ExecutorOptions("receding", cfg.n_candidates)
    target = np.asarray(region.pos, dtype=np.float64)
    hold_every = graph.settings.hold
    record = 0 if not cfg.video else (1 if cfg.quick else 2)
    inside = np.zeros((E, T), dtype=bool)
    trajectories = []
    d = mujoco.MjData(model)
    with Simulator(model, nthread=1) as sim:
        for e in range(E):
            mujoco.mj_resetData(model, d)
            d.qpos[:] = starts[e]
            traj = [d.qpos.copy()]
            k, ctrl = 0, np.zeros(model.nu)
            for t in range(T):
                if local.active(d.qpos, target):
                    ctrl, k = local.control(d.qpos.copy(), d.qvel.copy(), target), 0
                else:
                    if k % hold_every == 0:
                        state = sim.states_at(d.qpos[None].copy(), d.qvel[None].copy())
                        ctrl = choose_controls(graph, task, state, options, rng=rng, sim=sim)[0][0]
                    k += 1
                d.ctrl[:] = ctrl
                mujoco.mj_step(model, d)
                inside[e, t] = bool(region.contains(model, d.qpos[None])[0])
                if e < record:
                    traj.append(d.qpos.copy())
            if e < record:
                trajectories.append(np.array(traj))
    share = inside.mean(axis=1)
    hit = inside.any(axis=1)
    first = np.where(hit, inside.argmax(axis=1) + 1, -1) * model.opt.timestep
    summary = {
        "executor": "receding + local hold",
        "episodes": E,
        "seconds": T * model.opt.timestep,
        "time_in_target": float(share.mean()),
        "time_in_target_per_episode": share.tolist(),
        "reached": float(hit.mean()),
        "first_contact_s": [float(f) if f >= 0 else None for f in first],
        "hand_off_radius": local.near,
    }
    return {"summary": summary, "episodes": _Recorded(trajectories)}


def _summary(
    scene_name: str, graph: CellGraph, cfg: DemoConfig, names: tuple[str, str], regions: tuple[Any, Any],
    plan: dict, runs: dict, sub: dict | None, files: dict,
) -> dict[str, Any]:  # fmt: skip
    """The ``summary.json`` document (module docstring)."""
    rep, st, comp = graph.report, graph.settings, plan["comp"]
    metrics = runs["metrics"]
    composed = runs["composed_metrics"]
    return {
        "scene": scene_name,
        "graph": {
            "cells": graph.n,
            "build_s": rep.get("build_s") if not graph.from_cache else rep.get("load_s"),
            "sampling_build_s": rep.get("build_s"),
            "from_cache": graph.from_cache,
            "solve_s": plan["solve_s"],
            "resolve_s": plan["resolve_s"],
            "solver": plan["method"],
            "solve_residual": plan["residual"],
            **{k: rep[k] for k in _GRAPH_KEYS},
            "samples_per_cell": st.samples,
            "hold": st.hold,
            "brake": st.brake,
            "key": graph.key[:16],
            **{k: rep.get(k) for k in ("chunks", "backend", "workers")},
        },
        "tasks": {
            "goal": names[0],
            "goal_label": regions[0].label,
            "goal_cells": len(plan["cells1"]),
            "compose": names[1],
            "compose_label": regions[1].label,
            "compose_cells": len(plan["cells2"]),
            "composition_weights": comp.w,
            "composition_task_error": comp.error,
            "composition_max_rel_error": plan["comp_err"],
        },
        "executors": {k: metrics[k] for k in PLANNING_EXECUTORS},
        "random": metrics["random"],
        "composed": {
            **{k: v for k, v in composed.items() if k != "reached"},
            "tasks": list(names),
            "reached": composed["reached"],
        },
        "subtasks": sub,
        "episodes": cfg.n_episodes,
        "seeds": {"demo": cfg.seed, "graph": st.seed},
        "settings": {
            "K": cfg.n_candidates,
            "max_steps": cfg.max_steps,
            "quick": cfg.quick,
            "macro_step_s": _macro_s(graph),
        },
        "execute_s": runs["execute_s"],
        "files": files,
        "versions": versions(),
    }


_GRAPH_KEYS = (
    "successors_mean",
    "self_loop_share",
    "unreached",
    "landings_in_walls",
    "landings_outside",
    "drift_max_cells",
    "steps_per_s",
)


def _subtasks(graph, sc, k: int, out: Path, *, seed: int) -> dict:
    """NMF subtasks of the full (singleton-goal) task basis; do the scene's rooms emerge?

    The basis is dense ``(n, n)``, so this is for graphs of a few thousand cells at most. Each cell is
    labelled by its strongest subtask (``argmax_j D[s, j]``); with rooms defined, the labels of the cells
    inside rooms are compared with the rooms (adjusted Rand index; 1 = the rooms exactly).
    """
    if graph.n > 5000:
        raise ValueError(f"NMF subtasks need the dense {graph.n} x {graph.n} task basis; use --subtasks 0")
    t0 = time.perf_counter()
    basis = TaskBasis.from_lmdp(graph.lmdp)
    nmf = SubtaskNMF(k, random_state=seed, max_iter=300).fit(basis.Z)
    fit_s = time.perf_counter() - t0
    labels = nmf.D_.argmax(axis=1)
    res: dict[str, Any] = {
        "k": k,
        "fit_s": fit_s,
        "reconstruction_err": float(nmf.reconstruction_err_),
        "cells_per_subtask": np.bincount(labels, minlength=k).tolist(),
    }
    if sc.rooms:
        model = graph.model
        room = -np.ones(graph.n, dtype=np.int64)
        for i, r in enumerate(sc.rooms.values()):
            room[r.contains(model, graph.centres)] = i
        inside = room >= 0
        res["rooms_ari"] = float(adjusted_rand_score(room[inside], labels[inside]))
        res["rooms"] = list(sc.rooms)
        # for each subtask: the room holding most of its cells, and that share
        best = [np.bincount(room[inside & (labels == j)], minlength=len(sc.rooms)) for j in range(k)]
        res["subtask_room"] = [list(sc.rooms)[int(b.argmax())] if b.sum() else None for b in best]
        res["subtask_room_share"] = [float(b.max() / b.sum()) if b.sum() else None for b in best]
    files = []
    if graph.grid.d == 2:
        heatmap_png(graph, labels.astype(float), out / "subtasks.png", log=False, cmap="tab10",
                    label="subtask (argmax of D)", title=f"{sc.name}: {k} NMF subtasks of the task basis",
                    axes=_axes(graph, "point_mass" in getattr(sc, "tags", ("point_mass",))))  # fmt: skip
        files.append("subtasks.png")
    if "reacher" in getattr(sc, "tags", ()):
        workspace_png(graph, labels.astype(float), out / "subtasks_workspace.png", log=False, cmap="tab10",
                      label="subtask (argmax of D)", title=f"{sc.name}: {k} NMF subtasks on the workspace")  # fmt: skip
        files.append("subtasks_workspace.png")
    res["files"] = files
    return res


def _axes(graph, point_mass: bool) -> tuple[str, str]:
    if point_mass:
        return ("x (m)", "y (m)")
    m = graph.model
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    return (f"{names[0]} (rad)", f"{names[1]} (rad)")


def _macro_s(graph) -> float:
    return (graph.settings.hold + graph.settings.brake) * graph.model.opt.timestep


class _AnyRegion:
    """The union (OR) of regions: success when the true state lies in any of them."""

    def __init__(self, regions):
        self.regions = regions
        self.label = " OR ".join(getattr(r, "label", "?") for r in regions)

    def contains(self, model, qpos):
        return np.any([r.contains(model, qpos) for r in self.regions], axis=0)


def _starts_outside(graph, n, regions, rng):
    ok = np.ones(graph.n, dtype=bool)
    for r in regions:
        ok[graph.region_cells(r)] = False
    out = random_starts(graph, 4 * n, seed=rng)
    keep = out[ok[graph.locate(out)]]
    if len(keep) < n:
        raise ValueError("too few start cells outside the goal regions")
    return keep[:n]


def _which_goal(graph, ep, regions) -> dict:
    """How many successful composed episodes ended in each region (judged on the final true state)."""
    return {
        getattr(r, "label", str(i)): int((r.contains(graph.model, ep.final) & ep.success).sum())
        for i, r in enumerate(regions)
    }


def _write_figures(out, graph, sc, tasks, z1, z_or, ep_goal, ep_comp, *, quick, video) -> dict:
    files: dict[str, Any] = {}
    r1, r2 = sc.tasks[tasks[0]], sc.tasks[tasks[1]]
    n = graph.n
    point_mass = "point_mass" in sc.tags
    if graph.grid.d == 2:
        axes = _axes(graph, point_mass)
        heatmap_png(graph, z1[:n], out / "heatmap_goal.png", title=f"{sc.name}: z of goal {tasks[0]!r}",
                    regions=[r1] if point_mass else [], trajectories=ep_goal.trajectories if point_mass else None,
                    axes=axes)  # fmt: skip
        heatmap_png(graph, z_or[:n], out / "heatmap_composed.png",
                    title=f"z of {tasks[0]!r} OR {tasks[1]!r} (zero-shot)", regions=[r1, r2] if point_mass else [],
                    trajectories=ep_comp.trajectories if point_mass else None, axes=axes)  # fmt: skip
        files["heatmaps"] = ["heatmap_goal.png", "heatmap_composed.png"]
    if not point_mass:
        workspace_png(
            graph, z1[:n], out / "workspace_goal.png", regions=[r1], title=f"{sc.name}: z of {tasks[0]!r}"
        )
        workspace_png(graph, z_or[:n], out / "workspace_composed.png", regions=[r1, r2],
                      title=f"{sc.name}: z of {tasks[0]!r} OR {tasks[1]!r}")  # fmt: skip
        files.setdefault("heatmaps", []).extend(["workspace_goal.png", "workspace_composed.png"])
    if not video:
        return files
    ok, why = gl_available()
    if not ok:
        print(
            f"no video: no GL backend could be loaded ({why}); set MUJOCO_GL=osmesa or egl", file=sys.stderr
        )
        files["video_skipped"] = why
        return files
    t0 = time.perf_counter()
    nframes = 0
    for tag, ep, z, reg in (("goal", ep_goal, z1, r1), ("composed", ep_comp, z_or, None)):
        if not ep.trajectories:
            continue
        model = floor_heat_model(read_model(sc.name), graph, z[:n]) if point_mass else load_model(sc.name)
        target = None
        if not point_mass and hasattr(r1, "pos"):
            target = ("target", np.asarray((reg or r1).pos))
        traj = np.concatenate(ep.trajectories)
        frames = render_frames(model, traj, every=2, target=target)
        nframes += len(frames)
        fps = 1.0 / (2 * graph.model.opt.timestep)
        write_video(frames, out / f"{tag}.mp4", fps=fps)
        files.setdefault("videos", []).append(f"{tag}.mp4")
        if tag == "goal":
            write_video(frames[::2][: 150 if not quick else 40], out / "goal.gif", fps=fps / 2)
            files["videos"].append("goal.gif")
    files["render_s"] = time.perf_counter() - t0
    files["frames"] = nframes
    return files

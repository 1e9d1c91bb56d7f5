"""A MuJoCo scene end to end: ``hlmdp demo SCENE`` (the README's ``make demo``), and the experiment ``mujoco_demo``.

1. Build (or load from the cache) the scene's cell graph (:func:`hlmdp.mujoco.discretise.discretise`).
2. Solve a goal task and a second task together (one sparse LU, two right-hand sides) into a
   :class:`hlmdp.tasks.TaskBasis`; compose their OR zero-shot (``q1 + q2 = Q_B w`` with ``w = (1, 1)``, so
   ``z = Z w``, Eqn 3.2) and check the composition against a direct solve of ``q1 + q2``.
3. Execute the goal in simulation from several random starts with every executor (``resample``, ``greedy``,
   ``target``, ``replay``, ``receding``) and a random-control baseline, and the composed goal (the union of
   both regions) with ``composed_executor`` (:func:`hlmdp.mujoco.execute.execute`).
4. For scenes with a subtask rank (``point_mass_four_rooms``: 4), distil NMF subtasks from the full
   singleton-goal task basis (:class:`hlmdp.subtasks.SubtaskNMF`) and check whether the rooms emerge.
5. For reachers, *reach and hold*: the LMDP policy (:class:`hlmdp.policies.MuJoCoLMDPPolicy`, ``receding``
   with the local controller :class:`hlmdp.mujoco.control.JacobianPD`) in the reacher env, physics step by
   physics step for ``hold_seconds`` from random starts; the share of steps with the fingertip inside the
   target is the *time in target* (dm_control's reward counts exactly these steps). The goal video shows
   these episodes.
6. ``hlmdp demo`` writes ``OUT/summary.json``, desirability heat-maps (PNG) and MP4/GIF videos, and prints
   a short table; ``OUT`` defaults to ``results/demo/<scene>``, so two scenes never mix their files.

``summary.json`` holds ``graph`` (cells, build_s, solve_s, ...), ``executors`` (``resample``, ``greedy``,
``target``, ``replay``, ``receding``: success, steps, seconds, fidelity (null without an intended cell),
in_graph, predicted_steps), ``random`` and ``composed`` (same keys), ``reach_and_hold`` (reachers:
``time_in_target`` per episode and its mean, ``first_contact_s``; null otherwise), ``subtasks`` (or
null), the episodes, seeds and settings.

As an experiment of the runner (``hlmdp experiment mujoco_demo``), each seed ``s`` is one demo run with
demo seed ``seed + s`` (no figures; the runner keeps each seed's summary, so an interrupted run resumes),
and the figure compares the executors' success over the seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from hlmdp.experiment import Config, Experiment, SettingsError
from hlmdp.experiments._demo_checks import check_sizes
from hlmdp.experiments._demo_figures import subtask_figures, write_figures
from hlmdp.experiments._demo_steps import execute_all, reach_and_hold, solve_tasks, subtasks
from hlmdp.mujoco.cache import cache_dir
from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.executors import PLANNING_EXECUTORS
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import SCENES, Scene, scene
from hlmdp.parallel import Backend, add_backend_arguments
from hlmdp.utils import mujoco_threads, output_dir, versions, write_json

__all__ = [
    "EXPERIMENT",
    "DemoConfig",
    "add_arguments",
    "check",
    "format_table",
    "main",
    "run_demo",
    "written_files",
]

SOLVERS = ("auto", "direct", "power", "inverse_power")
# the demo's scenes: those with a goal and a second task to compose (dm_control's own scenes have none)
DEMO_SCENES = tuple(sorted(n for n, s in SCENES.items() if len(s.tasks) >= 2))


@dataclass(frozen=True)
class DemoConfig(Config):
    """The demo's settings (one CLI flag each; see :func:`add_arguments`).

    Attributes:
        scene: the scene (one of :data:`DEMO_SCENES`).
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
        video: render MP4/GIF videos (``hlmdp demo``).
        cache: read and write the graph cache.
        hold_seconds: length of each reach-and-hold episode (reachers; quick: a third).
    """

    scene: str = "point_mass_four_rooms"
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
    solver: Literal["auto", "direct", "power", "inverse_power"] = "auto"
    subtasks: int | None = None
    video: bool = True
    cache: bool = True
    hold_seconds: float = 4.0

    def __post_init__(self) -> None:
        super().__post_init__()  # the declared types
        for key, lo, none_ok in (
            ("seed", 0, False), ("episodes", 1, True), ("n_candidates", 1, False), ("max_steps", 1, False),
            ("nthread", 0, True), ("samples", 1, True), ("subtasks", 0, True),
        ):  # fmt: skip
            v = getattr(self, key)
            if v is not None and v < lo:
                raise SettingsError(
                    f"{key} must be an integer >= {lo}{' or None' if none_ok else ''}, got {v!r}"
                )
        if self.cells is not None and not self.cells:
            raise SettingsError(
                f"cells must be a tuple of positive ints such as (24, 24), got {self.cells!r}"
            )
        if self.cells is not None and min(self.cells) < 1:
            raise SettingsError(f"cells must all be >= 1, got {self.cells!r}")
        if self.composed_executor not in PLANNING_EXECUTORS:
            raise SettingsError(
                f"composed_executor must be one of {', '.join(PLANNING_EXECUTORS)}, got {self.composed_executor!r}"
            )
        if self.scene not in DEMO_SCENES:
            raise SettingsError(f"scene must be one of {', '.join(DEMO_SCENES)}, got {self.scene!r}")
        if not self.hold_seconds > 0:
            raise SettingsError(f"hold_seconds must be > 0, got {self.hold_seconds!r}")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> DemoConfig:
        """The config of parsed :func:`add_arguments` flags (``ValueError`` names a bad one)."""
        return cls(
            scene=args.scene, quick=args.quick, seed=args.seed, episodes=args.episodes, task=args.task,
            compose=args.compose, n_candidates=args.n_candidates, max_steps=args.max_steps,
            composed_executor=args.composed_executor, nthread=args.nthread, backend=Backend.from_args(args),
            cells=None if args.cells is None else _cells(args.cells), samples=args.samples, solver=args.solver,
            subtasks=args.subtasks, video=not args.no_video, cache=not args.no_cache, hold_seconds=args.hold_seconds,
        )  # fmt: skip

    @property
    def n_episodes(self) -> int:
        if self.episodes is not None:
            return self.episodes
        return 8 if self.quick else 64


def _cells(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise ValueError(
            f"--cells must be comma-separated positive integers such as 24,24, got {text!r}"
        ) from None


# ------------------------------------------------------------------------------------------- the run
def run_demo(
    scene_name: str, out: str | Path | None = None, config: DemoConfig | None = None, **options: object
) -> dict:
    """Run the demo on ``scene_name`` and return its summary; with ``out``, write ``summary.json``, the
    heat-maps and the videos there (see the module docstring).

    Args:
        scene_name: a scene of :data:`DEMO_SCENES`.
        out: output folder (None: write nothing).
        config: the :class:`DemoConfig` (default its defaults).
        **options: :class:`DemoConfig` fields overriding ``config`` (``backend``: a
            :class:`hlmdp.parallel.Backend` or its kind).
    """
    cfg = _config(config, {**options, "scene": scene_name})
    t_start = time.perf_counter()
    sc = scene(cfg.scene)
    names = _tasks(sc, cfg)
    out = None if out is None else output_dir(out, what="output folder")
    graph = discretise(
        cfg.scene, cache=cfg.cache, nthread=cfg.nthread, backend=cfg.backend, **_overrides(sc, cfg)
    )
    r1, r2 = sc.tasks[names[0]], sc.tasks[names[1]]
    plan = solve_tasks(graph, r1, r2, names, cfg.solver)
    runs = execute_all(graph, plan, r1, r2, cfg)
    hold = reach_and_hold(graph, plan["task1"], r1, cfg) if "reacher" in sc.tags else None
    k = sc.subtasks if cfg.subtasks is None else cfg.subtasks
    sub = None
    if k > 0:
        sub, labels = subtasks(graph, sc, k, seed=cfg.seed)
        sub["files"] = [] if out is None else subtask_figures(out, graph, sc, k, labels)
    files = {}
    if out is not None:
        goal_run = runs["greedy"] if hold is None else hold["episodes"]
        z1, z_or = plan["task1"].z, plan["task_or"].z
        files = write_figures(out, graph, sc, names, z1, z_or, goal_run, runs["composed"], quick=cfg.quick,
                              video=cfg.video)  # fmt: skip
    summary = _summary(graph, cfg, names, (r1, r2), plan, runs, sub, files)
    summary["reach_and_hold"] = None if hold is None else hold["summary"]
    summary["total_s"] = time.perf_counter() - t_start
    if out is not None:
        write_json(out / "summary.json", summary)
    return summary


def _config(config: DemoConfig | None, options: dict) -> DemoConfig:
    """``config`` with the keyword ``options`` applied; ``TypeError`` names an unknown one."""
    cfg = config or DemoConfig()
    known = {f.name for f in dataclasses.fields(DemoConfig)} - {"seeds"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(f"run_demo() got unknown option(s) {unknown}; options are {sorted(known)}")
    if "backend" in options:
        options = {**options, "backend": Backend.of(options["backend"])}
    return dataclasses.replace(cfg, **options)


def _tasks(sc: Scene, cfg: DemoConfig) -> tuple[str, str]:
    """The goal task and the task composed with it (defaults: the scene's first and next)."""
    names = list(sc.tasks)
    task = cfg.task or names[0]
    compose = cfg.compose or next(n for n in names if n != task)
    for t in (task, compose):
        if t not in sc.tasks:
            raise ValueError(f"scene {sc.name!r} has no task {t!r}; its tasks: {', '.join(names)}")
    return task, compose


def _overrides(sc: Scene, cfg: DemoConfig) -> dict:
    """Discretisation overrides: a quarter of the samples per cell (at least 8) when quick, then the flags."""
    overrides: dict = {"samples": max(8, sc.samples // 4)} if cfg.quick else {}
    if cfg.cells is not None:
        overrides["cells"] = cfg.cells
    if cfg.samples is not None:
        overrides["samples"] = cfg.samples
    return overrides


_GRAPH_KEYS = (
    "successors_mean",
    "self_loop_share",
    "unreached",
    "landings_in_walls",
    "landings_outside",
    "drift_max_cells",
    "steps_per_s",
)


def _summary(
    graph: CellGraph, cfg: DemoConfig, names: tuple[str, str], regions: tuple, plan: dict, runs: dict,
    sub: dict | None, files: dict,
) -> dict:  # fmt: skip
    """The ``summary.json`` document (module docstring)."""
    rep, st, comp = graph.report, graph.settings, plan["comp"]
    metrics, composed = runs["metrics"], runs["composed_metrics"]
    return {
        "scene": cfg.scene,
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
        # "K": the number of candidate controls, under the key earlier summaries used
        "settings": {
            "K": cfg.n_candidates,
            "max_steps": cfg.max_steps,
            "quick": cfg.quick,
            "macro_step_s": (st.hold + st.brake) * graph.model.opt.timestep,
        },
        "execute_s": runs["execute_s"],
        "files": files,
        "versions": versions(),
    }


# ------------------------------------------------------------------------------------ the experiment
def run_seed(config: DemoConfig, seed: int) -> dict:
    """One demo run with demo seed ``config.seed + seed`` (no files); its summary."""
    return run_demo(config.scene, None, dataclasses.replace(config, seed=config.seed + seed))


def combine(config: DemoConfig, per_seed: list[dict]) -> dict:
    """The seeds' summaries, and each executor's success and steps per seed."""
    rows = {**{k: [s["executors"][k] for s in per_seed] for k in PLANNING_EXECUTORS},
            "random": [s["random"] for s in per_seed], "composed": [s["composed"] for s in per_seed]}  # fmt: skip
    return {
        "scene": config.scene,
        "success": {k: [m["success"] for m in ms] for k, ms in rows.items()},
        "steps": {k: [m["steps"] for m in ms] for k, ms in rows.items()},
        "summaries": per_seed,
    }


def plot(record: dict):  # -> matplotlib.figure.Figure
    """Success of every executor, the random baseline and the composed goal (mean and range over seeds)."""
    import matplotlib.pyplot as plt  # heavy, and needed only to draw

    res = record["results"]
    names = list(res["success"])
    s = np.array([res["success"][k] for k in names], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    ax.bar(names, s.mean(axis=1), yerr=[s.mean(axis=1) - s.min(axis=1), s.max(axis=1) - s.mean(axis=1)],
           color="tab:blue", alpha=0.8, capsize=3)  # fmt: skip
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success")
    ax.set_title(f"{res['scene']}: {len(record['seeds'])} seed(s)", fontsize=9)
    fig.tight_layout()
    return fig


CONFIG = DemoConfig()
QUICK = DemoConfig(scene="point_mass_open", quick=True, video=False, episodes=4, max_steps=40)

EXPERIMENT = Experiment(
    id="mujoco_demo",
    title="A MuJoCo scene end to end: graph, solve, executors, zero-shot OR composition, subtasks",
    thesis="Sec. 3.2 (zero-shot composition) and Sec. 3.3 (subtasks) on a sampled MuJoCo graph",
    run_seed=run_seed,
    combine=combine,
    plot=plot,
    config=CONFIG,
    quick=QUICK,
)


# ------------------------------------------------------------------------------------- the command
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``hlmdp demo SCENE`` (one per :class:`DemoConfig` field)."""
    p.add_argument("scene", choices=DEMO_SCENES, help="scene to run")
    p.add_argument("--out", default=None, help="output folder (default results/demo/<scene>)")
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
        "--n-candidates", type=int, default=32, help="sampled controls per macro-step (resample/greedy)"
    )
    p.add_argument("--max-steps", type=int, default=100, help="macro-step limit per episode")
    p.add_argument("--composed-executor", default="target", help="executor for the composed goal")
    p.add_argument("--cells", default=None, help="grid override, e.g. 24,24,24 (default the scene's)")
    p.add_argument(
        "--samples", type=int, default=None, help="sampled macro-steps per cell (default the scene's)"
    )
    p.add_argument("--solver", default="auto", choices=SOLVERS,
                   help="z solver (auto: sparse LU up to 5000 cells, else power iteration)")  # fmt: skip
    p.add_argument("--subtasks", type=int, default=None,
                   help="NMF rank of subtasks distilled from the full task basis (default the scene's; 0: none)")  # fmt: skip
    p.add_argument("--hold-seconds", type=float, default=4.0,
                   help="reachers: length of each reach-and-hold episode (default 4)")  # fmt: skip
    p.add_argument(
        "--nthread",
        type=int,
        default=None,
        help="rollout threads (default min(2, cpus); 0 or 1: in this thread)",
    )
    add_backend_arguments(p, what="the graph's sampling")
    p.add_argument("--no-video", action="store_true", help="skip MP4/GIF rendering")
    p.add_argument(
        "--no-cache", action="store_true", help="rebuild the graph, ignore and do not write the cache"
    )
    p.add_argument("--quiet", action="store_true", default=None, help="no progress bars")


def check(cfg: DemoConfig, out: str | Path) -> Path:
    """Check everything a run needs before it starts: the scene's tasks, the discretisation overrides,
    the run's size (:func:`check_sizes`), ``$HLMDP_THREADS``, ``$HLMDP_CACHE`` and the output folder
    (created). ``ValueError`` names the bad one."""
    sc = scene(cfg.scene)
    _tasks(sc, cfg)
    try:
        settings = sc.settings(**_overrides(sc, cfg))
    except (TypeError, ValueError) as err:
        raise ValueError(f"--cells / --samples: {err}") from None
    threads = mujoco_threads() if cfg.nthread is None else max(cfg.nthread, 1)
    check_sizes(cfg, settings, threads)
    if cfg.cache:
        cache_dir()
    return output_dir(out, what="--out folder")


def written_files(out: str | Path, summary: dict) -> list[Path]:
    """Every file the demo wrote into ``out`` (figures, videos, subtask maps and ``summary.json``)."""
    out = Path(out)
    files = summary.get("files", {})
    names = [*files.get("heatmaps", []), *files.get("videos", [])]
    names += (summary.get("subtasks") or {}).get("files", [])
    return [out / n for n in names] + [out / "summary.json"]


def main(args: argparse.Namespace) -> int:
    """``hlmdp demo``: run, print the table and the files written; a bad flag is one line on stderr, exit 2."""
    try:
        cfg = DemoConfig.from_args(args)
        out = check(cfg, args.out if args.out is not None else Path("results") / "demo" / cfg.scene)
        summary = run_demo(cfg.scene, out, cfg)
    except (ValueError, TypeError, OSError) as err:  # incl. a divergent scene and a lock timeout
        print(f"hlmdp demo: {err}", file=sys.stderr)
        return 2
    print(format_table(summary))
    if summary["graph"]["from_cache"] and cfg.backend.kind != "serial":
        print(f"hlmdp demo: note: the graph came from the cache (nothing sampled), so --backend "
              f"{cfg.backend.kind} did nothing; --no-cache samples it again", file=sys.stderr)  # fmt: skip
    for f in written_files(out, summary):
        print(f"wrote {f}")
    print(f"done in {summary['total_s']:.1f} s")
    return 0


def _row(m: dict) -> str:
    def f(v: float | None, fmt: str) -> str:
        return format("-", fmt[0] + fmt[1:].split(".")[0]) if v is None else format(v, fmt)

    return (
        f"{m['success']:>7.2f} {f(m['steps'], '>7.1f')} {f(m['seconds'], '>7.1f')} "
        f"{f(m['fidelity'], '>8.2f')} {f(m['in_graph'], '>8.3f')} {f(m.get('predicted_steps'), '>9.1f')}"
    )


def format_table(summary: dict) -> str:
    """The summary as a short text table: one row per executor, then the composed goal, reach and hold, NMF."""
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

"""Running the thesis experiments: one :class:`Experiment` per figure, found in the ``experiments/`` folder.

Each file ``experiments/<id>.py`` defines ``EXPERIMENT = Experiment(...)`` (or a list ``EXPERIMENTS``):
its settings as plain data (``config``, with ``quick`` overrides for a smoke run), a ``run`` that takes
``(config, seeds, quiet=...)`` and returns JSON-able numbers, and a ``plot`` that takes the whole result
record and returns a matplotlib figure. :func:`run_experiment` adds seeds, settings, versions and timing
and writes ``<out>/<id>.json`` and ``<out>/<id>.png`` atomically. Experiments import ``hlmdp``; the
package never imports them except here, by file.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hlmdp.utils import atomic_path, quiet_default, versions, write_json

__all__ = ["Experiment", "experiments_dir", "find_experiments", "run_experiment"]


@dataclass(frozen=True)
class Experiment:
    """One reproducible experiment.

    Attributes:
        id: CLI id (``fig4_3``).
        title: one line describing what it shows.
        run: ``run(config, seeds, *, quiet) -> dict`` of JSON-able results.
        run_seed, combine: the per-seed form, which backends can parallelise and sweeps can resume:
            ``run_seed(config, seed, *, quiet) -> dict`` (a pure, module-level function) and
            ``combine(config, per_seed) -> dict``. Used instead of ``run`` when given.
        plot: ``plot(record) -> matplotlib.figure.Figure`` drawn from the full record (or None).
        config: full-size settings (plain data); ``config["seeds"]`` is the default number of seeds.
        quick: overrides applied by ``--quick`` (must finish in well under a minute).
        thesis: the figure or section reproduced.
    """

    id: str
    title: str
    run: Callable[..., dict] | None = None
    plot: Callable[[dict], Any] | None = None
    config: dict = field(default_factory=dict)
    quick: dict = field(default_factory=dict)
    thesis: str = ""
    run_seed: Callable[..., dict] | None = None
    combine: Callable[[dict, list[dict]], dict] | None = None

    def __post_init__(self) -> None:
        if self.run is None and (self.run_seed is None or self.combine is None):
            raise ValueError(f"experiment {self.id!r} needs run, or run_seed together with combine")


def experiments_dir() -> Path:
    """The ``experiments/`` folder: ``$HLMDP_EXPERIMENTS``, else beside the package (repo checkout), else ``./experiments``."""
    env = os.environ.get("HLMDP_EXPERIMENTS")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent.parent / "experiments"
    return here if here.is_dir() else Path.cwd() / "experiments"


def find_experiments(directory: str | os.PathLike | None = None) -> dict[str, Experiment]:
    """Import every ``experiments/*.py`` module and collect its ``EXPERIMENT`` / ``EXPERIMENTS``."""
    d = Path(directory) if directory is not None else experiments_dir()
    if not d.is_dir():
        raise ValueError(f"experiments folder {d} not found; set HLMDP_EXPERIMENTS or run from the repo root")
    root = str(d.resolve().parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    pkg = sys.modules.get(d.name)
    if pkg is not None and str(d.resolve()) not in [
        str(Path(p).resolve()) for p in getattr(pkg, "__path__", [])
    ]:
        for name in [m for m in sys.modules if m == d.name or m.startswith(d.name + ".")]:
            del sys.modules[name]  # a same-named experiments package from another folder
        sys.path.remove(root)
        sys.path.insert(0, root)
    found: dict[str, Experiment] = {}
    for f in sorted(d.glob("*.py")):
        if f.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{d.name}.{f.stem}")
        exps = getattr(mod, "EXPERIMENTS", None) or ([mod.EXPERIMENT] if hasattr(mod, "EXPERIMENT") else [])
        for e in exps:
            if e.id in found:
                raise ValueError(f"experiment id {e.id!r} defined twice (second in {f})")
            found[e.id] = e
    return found


def run_experiment(
    exp: Experiment,
    out: str | os.PathLike,
    *,
    quick: bool = False,
    seeds: int | list[int] | None = None,
    overrides: dict | None = None,
    quiet: bool | None = None,
    backend: str = "serial",
    workers: int | None = None,
    address: str | None = None,
) -> dict:
    """Run ``exp`` and write ``out/<id>.json`` (and ``out/<id>.png`` when it has a plot), atomically.

    Args:
        exp: the experiment.
        out: output folder.
        quick: apply ``exp.quick`` overrides.
        seeds: number of seeds (seeds ``0..n-1``) or an explicit list; default ``config["seeds"]`` (or 1).
        overrides: further config overrides (``--set key=value``).
        quiet: silence progress bars (default: quiet under ``CI=true``).
        backend, workers, address: where per-seed experiments run (:func:`hlmdp.parallel.map`); each
            seed's result is kept in ``out/.cells/<id>/`` so an interrupted run resumes.

    Returns:
        The record written to JSON: ``id``, ``title``, ``thesis``, ``quick``, ``seeds``, ``config``,
        ``results``, ``versions``, ``started``, ``seconds``.
    """
    config = dict(exp.config)
    if quick:
        config.update(exp.quick)
    if overrides:
        unknown = set(overrides) - set(config)
        if unknown:
            raise ValueError(f"{exp.id} has no setting(s) {sorted(unknown)}; settings: {sorted(config)}")
        config.update(overrides)
    if seeds is None:
        seeds = int(config.get("seeds", 1))
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("at least one seed is needed")
    config["seeds"] = len(seed_list)
    quiet = quiet_default() if quiet is None else quiet
    started = datetime.now(UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    if exp.run_seed is not None:
        results = _run_per_seed(exp, config, seed_list, Path(out), quiet, backend, workers, address)
    elif backend != "serial":
        raise ValueError(f"{exp.id} has no per-seed form (run_seed + combine); run it with backend='serial'")
    else:
        results = exp.run(config, seed_list, quiet=quiet)
    record = {
        "id": exp.id,
        "title": exp.title,
        "thesis": exp.thesis,
        "quick": quick,
        "seeds": seed_list,
        "config": config,
        "results": results,
        "versions": versions(),
        "started": started,
        "seconds": time.perf_counter() - t0,
    }
    out = Path(out)
    write_json(out / f"{exp.id}.json", record)
    if exp.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = exp.plot(record)
        with atomic_path(out / f"{exp.id}.png") as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png")
        plt.close(fig)
    return record


def _seed_cell(args: tuple) -> dict:
    run_seed, config, seed, quiet = args
    return run_seed(config, seed, quiet=quiet)


def _run_per_seed(exp, config, seeds, out: Path, quiet, backend, workers, address) -> dict:
    import hashlib
    import json

    from hlmdp import parallel

    # Cells are keyed by the settings too, so a changed config never reuses stale per-seed results.
    key = hashlib.sha256(
        json.dumps({k: v for k, v in config.items() if k != "seeds"}, sort_keys=True, default=str).encode()
    ).hexdigest()[:12]
    cell_dir = out / ".cells" / exp.id / key
    cells = {f"seed{s}": {"seed": s} for s in seeds}
    fn = _SeedRunner(exp.run_seed, config, quiet)
    per = parallel.sweep(fn, cells, cell_dir, backend=backend, workers=workers, address=address, quiet=quiet)
    return exp.combine(config, [per[f"seed{s}"] for s in seeds])


class _SeedRunner:
    """Picklable ``cell -> run_seed(config, cell["seed"])`` for the sweep."""

    def __init__(self, run_seed, config, quiet):
        self.run_seed, self.config, self.quiet = run_seed, config, quiet

    def __call__(self, cell: dict) -> dict:
        from hlmdp.utils import to_jsonable

        return to_jsonable(self.run_seed(self.config, cell["seed"], quiet=self.quiet))

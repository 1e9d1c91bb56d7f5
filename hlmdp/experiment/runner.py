"""Running the thesis experiments: one :class:`Experiment` per figure, packaged in :mod:`hlmdp.experiments`;
:func:`find_experiments` finds them and :func:`run_experiment` runs one and writes its record."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.machinery
import importlib.util
import json
import os
import pkgutil
import sys
import time
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hlmdp import parallel
from hlmdp.experiment.settings import Config, ConfigLike, SettingsError, settings_dict
from hlmdp.parallel import Backend
from hlmdp.utils import available_memory, check_path, save_figure, to_jsonable, versions, write_json

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Experiment", "check_run", "experiments_dir", "find_experiments", "run_experiment"]

PACKAGE = "hlmdp.experiments"


@dataclass(frozen=True)
class Experiment:
    """One reproducible experiment.

    Attributes:
        id: CLI id (``fig4_3``).
        title: one line describing what it shows.
        run: ``run(config, seeds) -> dict`` of JSON-able results.
        run_seed, combine: the per-seed form, which backends can parallelise and sweeps can resume:
            ``run_seed(config, seed) -> dict`` (a pure, module-level function) and
            ``combine(config, per_seed) -> dict``. Used instead of ``run`` when given.
        plot: ``plot(record) -> matplotlib.figure.Figure`` drawn from the full record (or None).
        config: full-size settings, a :class:`Config` (a plain dict is accepted too);
            ``config.seeds`` is the default number of seeds.
        quick: the settings of ``--quick`` (must finish in well under a minute): a ``dataclasses.replace``
            of ``config``, or a dict of overrides of it.
        thesis: the figure or section reproduced.
        peak_bytes: ``peak_bytes(config, n_seeds) -> float``, an estimate of the run's peak memory from its
            sizes, so that a run the machine cannot hold is refused before it starts (:func:`check_run`).
    """

    id: str
    title: str
    run: Callable[..., dict] | None = None
    plot: Callable[[dict], Figure] | None = None
    config: ConfigLike = field(default_factory=dict)
    quick: ConfigLike = field(default_factory=dict)
    thesis: str = ""
    run_seed: Callable[..., dict] | None = None
    combine: Callable[[ConfigLike, list[dict]], dict] | None = None
    peak_bytes: Callable[[ConfigLike, int], float] | None = None

    def __post_init__(self) -> None:
        if self.run is None and (self.run_seed is None or self.combine is None):
            raise ValueError(f"experiment {self.id!r} needs run, or run_seed together with combine")
        if isinstance(self.config, Config):
            if isinstance(self.quick, Mapping):
                object.__setattr__(self, "quick", self._replace(self.config, self.quick))
            elif type(self.quick) is not type(self.config):
                raise TypeError(
                    f"experiment {self.id!r}: quick must be a {type(self.config).__name__} or a dict of overrides"
                )
        elif not isinstance(self.config, Mapping):
            raise TypeError(f"experiment {self.id!r}: config must be a Config dataclass or a dict")

    def _replace(self, config: ConfigLike, overrides: Mapping) -> ConfigLike:
        allowed = config.keys() if isinstance(config, Config) else list(config)
        unknown = sorted(set(overrides) - set(allowed))
        if unknown:
            raise SettingsError(f"{self.id} has no setting(s) {unknown}; settings: {sorted(allowed)}")
        if not isinstance(config, Config):
            return {**config, **overrides}
        try:
            return dataclasses.replace(config, **overrides)
        except SettingsError as err:
            raise SettingsError(f"{self.id}: {err}") from None

    def settings(self, *, quick: bool = False, overrides: Mapping | None = None) -> ConfigLike:
        """The settings of a run: ``config`` (or ``quick``) with ``overrides`` applied and checked.

        Raises:
            SettingsError: an override names no setting (the message lists the allowed ones) or has the
                wrong type or value.
        """
        if quick:
            base = self.quick if isinstance(self.config, Config) else {**self.config, **self.quick}
        else:
            base = self.config
        return self._replace(base, overrides or {})


def experiments_dir() -> Path:
    """The folder experiments are found in: ``$HLMDP_EXPERIMENTS``, else the packaged :mod:`hlmdp.experiments`."""
    env = os.environ.get("HLMDP_EXPERIMENTS")
    if env:
        return Path(env)
    return Path(importlib.import_module(PACKAGE).__file__).parent


_FOLDERS: dict[str, Path] = {}  # package name -> folder, for experiment folders loaded by path


def _folder_package(d: Path) -> str:
    """Import folder ``d`` as a package named after it, by file location (``sys.path`` is left alone)."""
    d = d.resolve()
    name = d.name
    if not name.isidentifier():
        raise ValueError(f"experiments folder name {name!r} must be a valid Python identifier")
    if name in sys.modules and _FOLDERS.get(name) != d:
        if name not in _FOLDERS:
            raise ValueError(
                f"cannot load experiments folder {d}: a module named {name!r} is already imported"
            )
        for m in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
            del sys.modules[m]  # a same-named experiments folder loaded earlier from elsewhere
    if name not in sys.modules:
        init = d / "__init__.py"
        if init.exists():
            spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(d)])
        else:
            spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
            spec.submodule_search_locations = [str(d)]
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        if spec.loader is not None:
            try:
                spec.loader.exec_module(module)
            except Exception as err:  # the folder's __init__.py: any error it raises, as one line
                del sys.modules[name]
                raise ValueError(f"experiments folder {d}: __init__.py does not load: {_why(err)}") from None
        _FOLDERS[name] = d
    return name


def _why(err: BaseException) -> str:
    where = f" (line {err.lineno})" if isinstance(err, SyntaxError) and err.lineno else ""
    return f"{type(err).__name__}: {err.msg if isinstance(err, SyntaxError) else err}{where}"


def _where(info: pkgutil.ModuleInfo) -> str:
    return f"experiment module {Path(getattr(info.module_finder, 'path', '.')) / info.name}.py"


def _load(name: str, info: pkgutil.ModuleInfo) -> types.ModuleType:
    """Import one experiment module; any error it raises (a syntax error, a failing import) becomes one
    ``ValueError`` line naming the file."""
    try:
        return importlib.import_module(name)
    except Exception as err:
        sys.modules.pop(name, None)
        raise ValueError(f"{_where(info)} does not load: {_why(err)}") from None


def find_experiments(directory: str | os.PathLike | None = None) -> dict[str, Experiment]:
    """Every experiment, by id: from the modules of :mod:`hlmdp.experiments`, or of ``directory`` (or
    ``$HLMDP_EXPERIMENTS``) when given. Modules whose name starts with ``_`` are skipped; a module
    contributes its ``EXPERIMENT`` / ``EXPERIMENTS``, if any.

    Raises:
        ValueError: the folder is missing, or a module in it does not load (the message names the file and
            the error, e.g. a ``SyntaxError`` with its line).
    """
    if directory is None and os.environ.get("HLMDP_EXPERIMENTS"):
        directory = os.environ["HLMDP_EXPERIMENTS"]
    if directory is None:
        package = importlib.import_module(PACKAGE)
    else:
        d = check_path(directory, "experiments folder")
        if not d.is_dir():
            raise ValueError(f"experiments folder {d} not found")
        package = importlib.import_module(_folder_package(d))
    found: dict[str, Experiment] = {}
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.ispkg:
            continue
        mod = _load(f"{package.__name__}.{info.name}", info)
        exps = getattr(mod, "EXPERIMENTS", None) or ([mod.EXPERIMENT] if hasattr(mod, "EXPERIMENT") else [])
        if not isinstance(exps, list | tuple) or not all(isinstance(e, Experiment) for e in exps):
            raise ValueError(f"{_where(info)}: EXPERIMENT must be an Experiment (EXPERIMENTS a list of them)")
        for e in exps:
            if e.id in found:
                raise ValueError(f"experiment id {e.id!r} defined twice (second in {mod.__name__})")
            found[e.id] = e
    return found


def run_experiment(
    exp: Experiment,
    out: str | os.PathLike,
    *,
    quick: bool = False,
    seeds: int | list[int] | None = None,
    overrides: dict | None = None,
    backend: Backend | str = "serial",
) -> dict:
    """Run ``exp`` and write ``out/<id>.json`` (and ``out/<id>.png`` when it has a plot), atomically.

    Args:
        exp: the experiment.
        out: output folder.
        quick: run ``exp.quick`` instead of ``exp.config``.
        seeds: number of seeds (seeds ``0..n-1``) or an explicit list; default ``config.seeds``.
        overrides: further settings (``--set key=value``), each checked against the settings' fields.
        backend: where per-seed experiments run: a :class:`hlmdp.parallel.Backend`, or its kind
            (``"process"``). Each seed's result is kept in ``out/.cells/<id>/`` so an interrupted run
            resumes.

    Returns:
        The record written to JSON: ``id``, ``title``, ``thesis``, ``quick``, ``seeds``, ``config``,
        ``results``, ``versions``, ``started``, ``seconds``.

    Raises:
        SettingsError: an override names no setting or has the wrong type or value.
    """
    backend = Backend.of(backend)
    config, seed_list = check_run(exp, quick=quick, seeds=seeds, overrides=overrides, backend=backend)
    started = datetime.now(UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    if exp.run_seed is not None:
        results = _run_per_seed(exp, config, seed_list, Path(out), backend)
    else:
        results = exp.run(config, seed_list)
    record = {
        "id": exp.id,
        "title": exp.title,
        "thesis": exp.thesis,
        "quick": quick,
        "seeds": seed_list,
        "config": settings_dict(config),
        "results": results,
        "versions": versions(),
        "started": started,
        "seconds": time.perf_counter() - t0,
    }
    _write_record(exp, Path(out), record)
    return record


SEED_BYTES = 16_384  # the runner's own memory per seed: its cell, its result, its entries in the record


def check_run(
    exp: Experiment,
    *,
    quick: bool = False,
    seeds: int | list[int] | None = None,
    overrides: Mapping | None = None,
    backend: Backend | str = "serial",
) -> tuple[ConfigLike, list[int]]:
    """Everything :func:`run_experiment` checks before it starts, without running: the settings with
    ``overrides`` (types and declared bounds), the seeds, the backend, and the run's estimated memory
    against what the machine has available. Returns ``(config, seed list)``.

    Raises:
        SettingsError: a bad override. ValueError: bad seeds, a per-seed backend for an experiment without
            a per-seed form, or a run too large for the machine (the message gives the estimate).
    """
    backend = Backend.of(backend)
    config = exp.settings(quick=quick, overrides=overrides)
    if exp.run_seed is None and backend.kind != "serial":
        raise ValueError(f"{exp.id} has no per-seed form (run_seed + combine); run it with backend 'serial'")
    n_seeds = _n_seeds(config, seeds)
    _check_memory(exp, config, n_seeds)
    seed_list = list(range(n_seeds)) if not isinstance(seeds, list | tuple) else [int(s) for s in seeds]
    if isinstance(config, Config):
        return dataclasses.replace(config, seeds=n_seeds), seed_list
    return {**config, "seeds": n_seeds}, seed_list


def _n_seeds(config: ConfigLike, seeds: int | list[int] | tuple[int, ...] | None) -> int:
    """How many seeds a run has: ``seeds`` (a count or a list of distinct non-negative ints), else
    ``config.seeds``."""
    if seeds is None:
        seeds = config.seeds if isinstance(config, Config) else config.get("seeds", 1)
    if isinstance(seeds, list | tuple):
        bad = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0]
        if bad or not seeds or len(set(seeds)) != len(seeds):
            raise ValueError(
                f"seeds must be a non-empty list of distinct integers >= 0, got {list(seeds)[:8]!r}"
            )
        return len(seeds)
    if isinstance(seeds, bool) or not isinstance(seeds, int | np.integer) or seeds < 1:
        raise ValueError(f"seeds must be an integer >= 1 (a count) or a list of seeds, got {seeds!r}")
    return int(seeds)


def _check_memory(exp: Experiment, config: ConfigLike, n_seeds: int) -> None:
    """Refuse a run whose estimated memory (:attr:`Experiment.peak_bytes` plus :data:`SEED_BYTES` per seed)
    exceeds the memory this machine has available."""
    need = n_seeds * SEED_BYTES + (
        float(exp.peak_bytes(config, n_seeds)) if exp.peak_bytes is not None else 0.0
    )
    have = available_memory()
    if have is not None and need > have:
        raise ValueError(
            f"{exp.id} with {n_seeds} seed(s) needs about {_bytes(need)} of memory, more than the "
            f"{_bytes(have)} this machine has available; use fewer --seeds or smaller sizes (--set)"
        )


def _bytes(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if n < 1024 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PB"


def _write_record(exp: Experiment, out: Path, record: dict) -> None:
    """``out/<id>.json`` and, when the experiment plots, ``out/<id>.png``, each written atomically."""
    write_json(out / f"{exp.id}.json", record)
    if exp.plot is not None:
        import matplotlib  # heavy, and only needed to draw: loaded when an experiment plots

        matplotlib.use("Agg")
        save_figure(exp.plot(record), out / f"{exp.id}.png", dpi=120, bbox_inches="tight")


def _run_per_seed(exp: Experiment, config: ConfigLike, seeds: list[int], out: Path, backend: Backend) -> dict:
    # Cells are keyed by the settings too, so a changed config never reuses stale per-seed results.
    plain = {k: v for k, v in settings_dict(config).items() if k != "seeds"}
    key = hashlib.sha256(json.dumps(plain, sort_keys=True, default=str).encode()).hexdigest()[:12]
    cell_dir = out / ".cells" / exp.id / key
    cells = {f"seed{s}": {"seed": s} for s in seeds}
    fn = _SeedRunner(exp.run_seed, config)
    per = parallel.sweep(fn, cells, cell_dir, backend=backend)
    return exp.combine(config, [per[f"seed{s}"] for s in seeds])


class _SeedRunner:
    """Picklable ``cell -> run_seed(config, cell["seed"])`` for the sweep."""

    def __init__(self, run_seed: Callable[..., dict], config: ConfigLike) -> None:
        self.run_seed, self.config = run_seed, config

    def __call__(self, cell: dict) -> dict:
        return to_jsonable(self.run_seed(self.config, cell["seed"]))

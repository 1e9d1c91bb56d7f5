"""Running the thesis experiments: one :class:`Experiment` per figure, packaged in :mod:`hlmdp.experiments`.

Each module ``hlmdp/experiments/<id>.py`` defines ``EXPERIMENT = Experiment(...)`` (or a list
``EXPERIMENTS``): its settings as a frozen :class:`Config` dataclass (``config``; ``quick`` is a
``dataclasses.replace`` of it for a smoke run), a ``run`` that takes ``(config, seeds)`` and
returns JSON-able numbers (or the per-seed pair ``run_seed`` / ``combine``), and a ``plot`` that takes the
whole result record and returns a matplotlib figure. :func:`run_experiment` adds seeds, settings, versions
and timing and writes ``<out>/<id>.json`` and ``<out>/<id>.png`` atomically. The record's ``config`` is
``dataclasses.asdict`` of the settings as JSON types, so a record can be read (and re-plotted) without the
dataclass. Experiments import ``hlmdp``; the library never imports them except here, by module name.
"""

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
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hlmdp import parallel
from hlmdp.parallel import Backend
from hlmdp.utils import save_figure, to_jsonable, versions, write_json

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "Config",
    "Experiment",
    "Settings",
    "SettingsError",
    "experiments_dir",
    "find_experiments",
    "run_experiment",
    "settings_dict",
]

PACKAGE = "hlmdp.experiments"


class SettingsError(ValueError):
    """A setting that does not exist or has the wrong type or value; the message names it."""


# ---------------------------------------------------------------------------------------------------------
# Typed settings
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    """A frozen dataclass whose fields are checked against their declared types on construction.

    Subclasses declare typed fields with defaults (``int``, ``float``, ``bool``, ``str``, ``Literal[...]``,
    ``tuple[T, ...]``, ``tuple[A, B]``, ``dict[str, T]``, unions, ``Any`` and nested :class:`Settings`).
    Values may arrive as JSON (``--set key=value``): lists become tuples, ints become floats where a float
    is declared, and a nested :class:`Settings` may be given as a dict. Any other mismatch raises
    :class:`SettingsError` naming the field.
    """

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _coerce(getattr(self, f.name), hints[f.name], f.name))

    @classmethod
    def keys(cls) -> list[str]:
        """The setting names, in declaration order."""
        return [f.name for f in dataclasses.fields(cls)]


@dataclass(frozen=True)
class Config(Settings):
    """The base of every experiment's settings; ``seeds`` is the default number of seeds."""

    seeds: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < 1:
            raise SettingsError(f"seeds must be at least 1, got {self.seeds}")


def _hints(cls: type) -> dict[str, object]:
    return typing.get_type_hints(cls)


def _type_name(tp: object) -> str:
    origin = typing.get_origin(tp)
    if tp is Any:
        return "anything"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of ({_type_name(args[0])})"
        return f"a list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if origin is dict:
        return f"an object of ({_type_name(typing.get_args(tp)[1])})"
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return f"an object with keys {[f.name for f in dataclasses.fields(tp)]}"
    names = {bool: "true or false", int: "an int", float: "a number", str: "a string"}
    return names.get(tp, getattr(tp, "__name__", str(tp)))


def _bad(value: object, tp: object, key: str) -> SettingsError:
    return SettingsError(f"{key} must be {_type_name(tp)}, got {value!r}")


_UNIONS = (types.UnionType, typing.Union)
_SCALARS = {bool: (bool,), int: (int,), float: (int, float), str: (str,), type(None): (type(None),)}


def _coerce(value: object, tp: object, key: str) -> object:
    """``value`` checked against (and, for JSON shapes, converted to) the declared type ``tp``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Literal:
        if not any(type(value) is type(a) and value == a for a in typing.get_args(tp)):
            raise _bad(value, tp, key)
        return value
    if origin in _UNIONS:
        return _coerce_union(value, tp, key)
    if origin is tuple:
        return _coerce_tuple(value, tp, key)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise _bad(value, tp, key)
        k_tp, v_tp = typing.get_args(tp)
        return {_coerce(k, k_tp, key): _coerce(v, v_tp, f"{key}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return _coerce_nested(value, tp, key)
    if tp not in _SCALARS:
        raise TypeError(f"setting {key}: unsupported declared type {tp!r}")
    if not isinstance(value, _SCALARS[tp]) or (isinstance(value, bool) and tp is not bool):
        raise _bad(value, tp, key)  # (bool is an int subclass, but true is no count)
    return float(value) if tp is float else value


def _coerce_union(value: object, tp: object, key: str) -> object:
    """The first arm of the union that accepts ``value``."""
    args = typing.get_args(tp)
    errors = []
    for arg in args:
        try:
            return _coerce(value, arg, key)
        except SettingsError as err:
            errors.append(err)
    arms = [i for i, a in enumerate(args) if a is not type(None)]
    if value is not None and len(arms) == 1:
        raise errors[arms[0]]  # ``X | None`` given a wrong X: say what is wrong with it
    raise _bad(value, tp, key)


def _coerce_tuple(value: object, tp: object, key: str) -> tuple:
    """A JSON list (or a tuple) as ``tuple[T, ...]`` or the fixed-length ``tuple[A, B, ...]``."""
    if not isinstance(value, list | tuple):
        raise _bad(value, tp, key)
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        args = (args[0],) * len(value)
    elif len(value) != len(args):
        raise _bad(value, tp, key)
    return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))


def _coerce_nested(value: object, tp: type, key: str) -> object:
    """A nested settings dataclass, or a JSON object of its fields."""
    if isinstance(value, tp):
        return value
    if not isinstance(value, Mapping):
        raise _bad(value, tp, key)
    names = [f.name for f in dataclasses.fields(tp)]
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise SettingsError(f"{key} has no setting(s) {unknown}; settings: {names}")
    try:
        return tp(**value)
    except SettingsError as err:
        raise SettingsError(f"{key}.{err}") from None
    except TypeError as err:  # a required field is missing
        raise SettingsError(f"{key}: {err}") from None


def settings_dict(config: ConfigLike) -> dict:
    """Settings as plain JSON data: ``dataclasses.asdict`` of a :class:`Settings` (tuples as lists)."""
    raw = dataclasses.asdict(config) if dataclasses.is_dataclass(config) else dict(config)
    return json.loads(json.dumps(to_jsonable(raw)))


# ---------------------------------------------------------------------------------------------------------
# Experiments
# ---------------------------------------------------------------------------------------------------------
ConfigLike = Config | Mapping[str, object]  # an experiment's settings: a Config, or a plain dict of them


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
            spec.loader.exec_module(module)
        _FOLDERS[name] = d
    return name


def find_experiments(directory: str | os.PathLike | None = None) -> dict[str, Experiment]:
    """Every experiment, by id: from the modules of :mod:`hlmdp.experiments`, or of ``directory`` (or
    ``$HLMDP_EXPERIMENTS``) when given. Modules whose name starts with ``_`` are skipped; a module
    contributes its ``EXPERIMENT`` / ``EXPERIMENTS``, if any."""
    if directory is None and os.environ.get("HLMDP_EXPERIMENTS"):
        directory = os.environ["HLMDP_EXPERIMENTS"]
    if directory is None:
        package = importlib.import_module(PACKAGE)
    else:
        d = Path(directory)
        if not d.is_dir():
            raise ValueError(f"experiments folder {d} not found")
        package = importlib.import_module(_folder_package(d))
    found: dict[str, Experiment] = {}
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.ispkg:
            continue
        mod = importlib.import_module(f"{package.__name__}.{info.name}")
        exps = getattr(mod, "EXPERIMENTS", None) or ([mod.EXPERIMENT] if hasattr(mod, "EXPERIMENT") else [])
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
    config = exp.settings(quick=quick, overrides=overrides)
    seed_list = _seed_list(config, seeds)
    if isinstance(config, Config):
        config = dataclasses.replace(config, seeds=len(seed_list))
    else:
        config = {**config, "seeds": len(seed_list)}
    started = datetime.now(UTC).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    if exp.run_seed is not None:
        results = _run_per_seed(exp, config, seed_list, Path(out), backend)
    elif backend.kind != "serial":
        raise ValueError(f"{exp.id} has no per-seed form (run_seed + combine); run it with backend='serial'")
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


def _seed_list(config: ConfigLike, seeds: int | list[int] | None) -> list[int]:
    """The seeds of a run: ``0..seeds-1`` for a count (default ``config.seeds``), or the given list."""
    if seeds is None:
        seeds = int(config.seeds if isinstance(config, Config) else config.get("seeds", 1))
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("at least one seed is needed")
    return seed_list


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

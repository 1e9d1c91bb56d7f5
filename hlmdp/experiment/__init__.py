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

from hlmdp.experiment.runner import Experiment, check_run, experiments_dir, find_experiments, run_experiment
from hlmdp.experiment.settings import (
    Config,
    ConfigLike,
    Count,
    Index,
    Length,
    NonEmpty,
    NonNegative,
    Positive,
    Range,
    Rate,
    Settings,
    SettingsError,
    settings_dict,
)

__all__ = [
    "Config",
    "ConfigLike",
    "Count",
    "Experiment",
    "Index",
    "Length",
    "NonEmpty",
    "NonNegative",
    "Positive",
    "Range",
    "Rate",
    "Settings",
    "SettingsError",
    "check_run",
    "experiments_dir",
    "find_experiments",
    "run_experiment",
    "settings_dict",
]

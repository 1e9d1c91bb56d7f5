"""Command line: ``hlmdp experiment``, ``hlmdp demo``, ``hlmdp evaluate`` (and ``hlmdp --version``).

A bad argument, setting, output path or environment variable ends in one line on stderr naming it, and
exit status 2; every file written is printed.

Subcommands owned by other modules are attached lazily: a module that provides
``add_arguments(parser)`` and ``main(args) -> int`` (``hlmdp.experiments.mujoco_demo``, ``hlmdp.evaluate``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from hlmdp import __version__
from hlmdp.experiment import SettingsError, find_experiments, run_experiment
from hlmdp.parallel import Backend, add_backend_arguments
from hlmdp.utils import output_dir, quiet_progress

__all__ = ["main"]

_PLUGINS = {
    "demo": (
        "hlmdp.experiments.mujoco_demo",
        "run a MuJoCo scene end to end (graph, solve, execute, render)",
    ),
    "evaluate": ("hlmdp.evaluate", "evaluate a policy in a registered gymnasium environment"),
}


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _experiment(args: argparse.Namespace) -> int:
    try:
        found = find_experiments(args.dir)
    except ValueError as err:  # a missing or unloadable --dir folder
        print(f"hlmdp experiment: {err}", file=sys.stderr)
        return 2
    if args.list or not args.ids:
        width = max(len(k) for k in found) if found else 0
        for k, e in found.items():
            print(f"{k:<{width}}  {e.thesis:<12}  {e.title}")
        return 0
    ids = list(found) if args.ids == ["all"] else args.ids
    unknown = [i for i in ids if i not in found]
    if unknown:
        print(f"unknown experiment(s): {', '.join(unknown)}; try 'hlmdp experiment --list'", file=sys.stderr)
        return 2
    overrides = {}
    for item in args.set or []:
        if "=" not in item:
            print(f"--set expects key=value, got {item!r}", file=sys.stderr)
            return 2
        k, v = item.split("=", 1)
        overrides[k] = _parse_value(v)
    try:  # every id's settings, the seeds, the backend and the output folder are checked before any runs
        for i in ids:
            found[i].settings(quick=args.quick, overrides=overrides)
        if args.seeds is not None and args.seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
        backend = Backend.from_args(args)
        out = output_dir(args.out, what="--out folder")
    except (SettingsError, ValueError) as err:
        print(f"hlmdp experiment: {err}", file=sys.stderr)
        return 2
    for i in ids:
        try:
            rec = run_experiment(
                found[i],
                out,
                quick=args.quick,
                seeds=args.seeds,
                overrides=overrides or None,
                backend=backend,
            )
        except OSError as err:  # the disk filled up or the folder went away mid-run
            print(f"hlmdp experiment: {i}: cannot write its results: {err}", file=sys.stderr)
            return 2
        written = [out / f"{i}.json"] + ([out / f"{i}.png"] if found[i].plot is not None else [])
        print(f"{i}: {rec['seconds']:.1f} s -> {', '.join(str(w) for w in written)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hlmdp", description="Hierarchical multitask LMDPs: experiments, MuJoCo demos, evaluation."
    )
    p.add_argument("--version", action="version", version=f"hlmdp {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("experiment", help="run thesis experiments (JSON + PNG per id)")
    e.add_argument("ids", nargs="*", help="experiment ids, or 'all'")
    e.add_argument("--list", action="store_true", help="list the experiments")
    e.add_argument("--quick", action="store_true", help="tiny budget smoke run")
    e.add_argument("--seeds", type=int, default=None, help="number of seeds (default: the experiment's)")
    e.add_argument("--out", default="results/experiments", help="output folder")
    e.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting (JSON value)")
    e.add_argument(
        "--dir", default=None, help="a folder of experiment modules (default: the packaged hlmdp.experiments)"
    )
    e.add_argument("--quiet", action="store_true", default=None, help="no progress bars")
    add_backend_arguments(e, what="each seed")
    e.set_defaults(func=_experiment)
    for name, (modname, help_) in _PLUGINS.items():
        sp = sub.add_parser(name, help=help_)
        try:
            mod = importlib.import_module(modname)
        except ImportError as err:
            sp.set_defaults(func=lambda a, err=err, n=name: _unavailable(n, err))
            sp.add_argument("rest", nargs=argparse.REMAINDER)
            continue
        mod.add_arguments(sp)
        sp.set_defaults(func=mod.main)
    return p


def _unavailable(name: str, err: Exception) -> int:
    print(f"'hlmdp {name}' is not available: {err}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with quiet_progress(getattr(args, "quiet", None)):  # --quiet silences every progress bar of the command
        return int(args.func(args) or 0)

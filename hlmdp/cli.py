"""Command line: ``hlmdp experiment``, ``hlmdp demo``, ``hlmdp evaluate`` (and ``hlmdp --version``).

Every input is checked before any work starts: a bad argument, setting, output path or environment
variable (every ``HLMDP_*`` one and ``MUJOCO_GL``, for every subcommand) ends in one line on stderr naming
it, and exit status 2; every file written is printed. Ctrl-C (SIGINT) and SIGTERM end a command with one
line, exit status 130 / 143, worker processes ended and no half-written file; an interrupted experiment
says whether rerunning the same command resumes it.

Subcommands owned by other modules are attached lazily: a module that provides
``add_arguments(parser)`` and ``main(args) -> int`` (``hlmdp.mujoco.demo``, ``hlmdp.evaluate``).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import signal
import sys
from collections.abc import Iterator
from types import FrameType
from typing import NoReturn

from hlmdp import __version__
from hlmdp.experiment import Experiment, SettingsError, check_run, find_experiments, run_experiment
from hlmdp.parallel import Backend, add_backend_arguments
from hlmdp.utils import check_environment, output_dir, quiet_progress

__all__ = ["Terminated", "main"]

_PLUGINS = {
    "demo": ("hlmdp.mujoco.demo", "run a MuJoCo scene end to end (graph, solve, execute, render)"),
    "evaluate": ("hlmdp.evaluate", "evaluate a policy in a registered gymnasium environment"),
}


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's ``KeyboardInterrupt`` so that the same cleanup runs
    (temporary files removed, worker processes ended); the command exits with status 143."""


class _UsageError(Exception):
    """A command line argparse refuses; :func:`main` prints it as one line and returns 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``prog: error: message``) instead of usage and error."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message}")


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _overrides(items: list[str] | None) -> dict:
    overrides = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        overrides[k] = _parse_value(v)
    return overrides


def _experiment(args: argparse.Namespace) -> int:
    try:
        found = find_experiments(args.dir)
    except ValueError as err:  # a missing --dir folder, or a module in it that does not load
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
    try:  # every id's settings, seeds and size, the backend and the output folder, before any runs
        overrides = _overrides(args.set)
        if args.seeds is not None and args.seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
        backend = Backend.from_args(args)
        for i in ids:
            check_run(found[i], quick=args.quick, seeds=args.seeds, overrides=overrides, backend=backend)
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
        except KeyboardInterrupt as err:
            print(f"hlmdp experiment: {i}: {_interrupted(found[i])}", file=sys.stderr)
            return _status(err)
        except ConnectionError as err:  # a cluster address that does not answer
            print(f"hlmdp experiment: {i}: {err}", file=sys.stderr)
            return 2
        except (
            OSError
        ) as err:  # the disk filled up or the folder went away mid-run (the message names the file)
            print(f"hlmdp experiment: {i}: cannot write its results: {err}", file=sys.stderr)
            return 2
        written = [out / f"{i}.json"] + ([out / f"{i}.png"] if found[i].plot is not None else [])
        print(f"{i}: {rec['seconds']:.1f} s -> {', '.join(str(w) for w in written)}")
    return 0


def _interrupted(exp: Experiment) -> str:
    if exp.run_seed is not None:  # finished seeds are kept in <out>/.cells and skipped on the next run
        return "interrupted; rerun the same command to resume"
    return "interrupted; nothing was written for it (it has no per-seed form, so a rerun starts it again)"


def _status(err: KeyboardInterrupt) -> int:
    return 128 + (signal.SIGTERM if isinstance(err, Terminated) else signal.SIGINT)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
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


def _raise_terminated(signum: int, frame: FrameType | None) -> NoReturn:
    raise Terminated


@contextlib.contextmanager
def _signals() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` in the main thread while a command runs (Ctrl-C already raises
    ``KeyboardInterrupt``), so both unwind through the same cleanup."""
    try:
        old = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals to the caller
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv: list[str] | None = None) -> int:
    """Run one ``hlmdp`` command; returns its exit status (2 for a bad input, 130 / 143 when interrupted)."""
    try:  # before argparse imports the subcommands' modules, which read MUJOCO_GL when they load
        unknown = check_environment()
    except ValueError as err:
        print(f"hlmdp: {err}", file=sys.stderr)
        return 2
    for name in unknown:
        print(f"hlmdp: note: ignoring unknown environment variable {name}", file=sys.stderr)
    words = sys.argv[1:] if argv is None else argv
    prog = " ".join(["hlmdp", *words[:1]]) if words[:1] and not words[0].startswith("-") else "hlmdp"
    with _signals():
        try:
            args = build_parser().parse_args(argv)
            with quiet_progress(getattr(args, "quiet", None)):  # --quiet silences every progress bar
                return int(args.func(args) or 0)
        except _UsageError as err:
            print(err, file=sys.stderr)
            return 2
        except KeyboardInterrupt as err:
            print(f"{prog}: interrupted", file=sys.stderr)
            return _status(err)

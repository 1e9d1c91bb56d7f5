"""Command line: ``hlmdp experiment``, ``hlmdp demo``, ``hlmdp evaluate`` (and ``hlmdp --version``).

Every input is checked before any work starts: a bad argument, setting, output path or environment
variable (every ``HLMDP_*`` one and ``MUJOCO_GL``, for every subcommand) ends in one line on stderr naming
it, and exit status 2; every file written is printed. Ctrl-C (SIGINT) and SIGTERM end a command with one
line, exit status 130 / 143, worker processes ended and no half-written file; an interrupted experiment
says whether rerunning the same command resumes it.

Subcommands owned by other modules are attached lazily: a module that provides
``add_arguments(parser)`` and ``main(args) -> int`` (``hlmdp.experiments.mujoco_demo``, ``hlmdp.evaluate``).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import json
import shutil
import signal
import sys
import textwrap
from collections.abc import Callable, Collection, Iterator
from types import FrameType
from typing import NoReturn

from hlmdp import __version__, parallel
from hlmdp.environment import check_environment
from hlmdp.experiment import Experiment, SettingsError, check_run, find_experiments, run_experiment
from hlmdp.parallel import Backend, Terminated, add_backend_arguments
from hlmdp.utils import PathError, output_dir, output_file, quiet_progress

__all__ = ["main"]

_PLUGINS = {
    "demo": (
        "hlmdp.experiments.mujoco_demo",
        "run a MuJoCo scene end to end (graph, solve, execute, render)",
    ),
    "evaluate": ("hlmdp.evaluate", "evaluate a policy in a registered gymnasium environment"),
}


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
        print(_listing(found))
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
        for i in ids:  # the record and figure paths too: nothing is written through a link or onto a device
            for name in [f"{i}.json"] + ([f"{i}.png"] if found[i].plot is not None else []):
                output_file(out / name, what="output file")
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
        except (ConnectionError, PathError) as err:  # a cluster that does not answer, an output path replaced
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


def _listing(found: dict[str, Experiment]) -> str:
    """``experiment --list``: each id with its title, then the thesis part it reproduces, both wrapped to the
    terminal so no column runs past the edge."""
    width = min(max((len(k) for k in found), default=0), 28)
    cols = max(shutil.get_terminal_size((100, 24)).columns, width + 40)
    lines = []
    for k, e in found.items():
        pad = " " * (width + 2)
        title = textwrap.wrap(e.title, cols - len(pad)) or [""]
        lines.append(f"{k:<{width}}  {title[0]}" if len(k) <= width else f"{k}\n{pad}{title[0]}")
        lines += [pad + t for t in title[1:]]
        lines += textwrap.wrap(f"thesis: {e.thesis}", cols, initial_indent=pad, subsequent_indent=pad + "  ")
    return "\n".join(lines)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help with every flag's default (``(default: X)``) unless its text already names it or it has none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, argparse.SUPPRESS)
            or action.option_strings == []
            or isinstance(action, argparse._HelpAction | argparse._VersionAction)
        ):
            return text
        return f"{text} (default: %(default)s)"


def _interrupted(exp: Experiment) -> str:
    if exp.run_seed is not None:  # finished seeds are kept in <out>/.cells and skipped on the next run
        return "interrupted; rerun the same command to resume"
    return "interrupted; nothing was written for it (it has no per-seed form, so a rerun starts it again)"


def _status(err: KeyboardInterrupt | None = None) -> int:
    """128 + the signal: 143 for SIGTERM, 130 for Ctrl-C."""
    term = isinstance(err, Terminated) or (err is None and parallel.stop_requested() == signal.SIGTERM)
    return 128 + (signal.SIGTERM if term else signal.SIGINT)


def build_parser(plugins: Collection[str] | None = None) -> argparse.ArgumentParser:
    """The ``hlmdp`` parser. ``plugins``: the subcommands of :data:`_PLUGINS` whose modules are imported
    for their arguments (default all); the others are listed with their help but take no arguments here.
    :func:`main` imports only the one it runs (the demo's module alone pulls in scikit-learn and SciPy's
    statistics, seconds of start-up that ``hlmdp evaluate`` and ``hlmdp experiment`` never use)."""
    p = _Parser(
        prog="hlmdp",
        description="Hierarchical multitask LMDPs: experiments, MuJoCo demos, evaluation.",
        formatter_class=_Formatter,
    )
    p.add_argument("--version", action="version", version=f"hlmdp {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser(
        "experiment", help="run thesis experiments (JSON + PNG per id)", formatter_class=_Formatter
    )
    e.add_argument("ids", nargs="*", help="experiment ids, or 'all' (none: list them)")
    e.add_argument("--list", action="store_true", help="list the experiments (id, title, thesis part)")
    e.add_argument("--quick", action="store_true", help="tiny budget smoke run (each experiment's own)")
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
        sp = sub.add_parser(name, help=help_, formatter_class=_Formatter)
        if plugins is not None and name not in plugins:
            sp.add_argument("rest", nargs=argparse.REMAINDER)  # not this command: never parsed
            continue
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


def _stop(signum: int, frame: FrameType | None) -> NoReturn:
    parallel.request_stop(signum)  # noted too, in case the exception is lost in a finaliser
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


@contextlib.contextmanager
def _signals() -> Iterator[None]:
    """While a command runs, SIGTERM raises :class:`~hlmdp.parallel.Terminated` in the main thread and
    Ctrl-C ``KeyboardInterrupt`` (unless SIGINT is ignored, as in a shell's background job), so both
    unwind through the same cleanup."""
    parallel.reset_stop()
    try:
        old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
        signal.signal(signal.SIGTERM, _stop)
        if old[signal.SIGINT] is not signal.SIG_IGN:
            signal.signal(signal.SIGINT, _stop)
    except ValueError:  # not the main thread: leave signals to the caller
        yield
        return
    hook = sys.unraisablehook
    sys.unraisablehook = functools.partial(_unraisable, hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in old.items():
            signal.signal(s, handler)
        parallel.reset_stop()  # a stop of this command must not end the caller's later work


def _unraisable(hook: Callable[[object], None], info: object) -> None:
    """A stop raised inside a finaliser cannot propagate (it is re-raised from the work loop instead):
    leave it unprinted; anything else goes to the usual hook."""
    if not isinstance(getattr(info, "exc_value", None), KeyboardInterrupt):
        hook(info)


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
    command = words[:1] if words[:1] and not words[0].startswith("-") else []
    prog = " ".join(["hlmdp", *command])
    with _signals():
        try:
            args = build_parser(plugins=command or None).parse_args(argv)
            with quiet_progress(getattr(args, "quiet", None)):  # --quiet silences every progress bar
                status = int(args.func(args) or 0)
            if parallel.stop_requested() is not None and status not in (130, 143):  # its exception was lost
                print(f"{prog}: interrupted", file=sys.stderr)
                return _status()
            return status
        except _UsageError as err:
            print(err, file=sys.stderr)
            return 2
        except KeyboardInterrupt as err:
            print(f"{prog}: interrupted", file=sys.stderr)
            return _status(err)

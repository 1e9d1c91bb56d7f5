"""One small execution layer: pure work functions mapped over a backend.

Backends:

* ``"serial"``: in this process (the default for tests).
* ``"process"``: stdlib ``ProcessPoolExecutor`` (the default on one machine).
* ``"ray"`` / ``"dask"``: optional extras (``pip install hlmdp[ray]`` / ``hlmdp[dask]``), imported lazily;
  ``address`` connects to an existing cluster, otherwise a local one is started (Ray: a cluster already
  initialised in the process, e.g. by :func:`init_ray`, is reused).

Every function that places work takes one ``backend: Backend | str`` (a kind string is shorthand for
``Backend(kind)``); the CLI declares its flags with :func:`add_backend_arguments` and reads them back with
:meth:`Backend.from_args`.

Work functions must be pure and importable (module-level): they receive plain data (configs, seeds,
XML strings), never live ``MjModel`` objects, and their results depend only on their arguments, so a
map gives the same numbers, bit for bit, on every backend. Workers pin BLAS/OpenMP (threadpoolctl) and
MuJoCo's rollout threads (``HLMDP_THREADS=1``) to one thread when several share a machine.

:func:`sweep` runs a grid of named cells and writes one JSON file per cell as it finishes, skipping
cells already written, so an interrupted sweep resumes where it stopped. Each cell file carries the
SHA-256 of its result: a cell file that is not a finished cell of the sweep (edited, replaced by other
JSON, truncated) is run again with a :class:`CellWarning`, never handed on.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import signal
import socket
import sys
import warnings
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from hlmdp.utils import max_workers, progress, quiet_default, quiet_progress, to_jsonable, write_json

__all__ = [
    "BACKENDS",
    "Backend",
    "CellWarning",
    "Terminated",
    "add_backend_arguments",
    "check_stop",
    "init_ray",
    "map",
    "request_stop",
    "reset_stop",
    "stop_requested",
    "sweep",
]

BACKENDS = ("serial", "process", "ray", "dask")
DASK_CONNECT_TIMEOUT = 10.0  # seconds to reach a dask scheduler at an address before giving up
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "HLMDP_THREADS")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's ``KeyboardInterrupt`` (by :mod:`hlmdp.cli`), so the
    same cleanup runs: temporary files removed, worker processes ended."""


_STOPS: list[int] = []  # signals that asked the running command to stop (noted by hlmdp.cli's handlers)


def request_stop(signum: int) -> None:
    """Note that ``signum`` (SIGINT or SIGTERM) asked the work to stop; the handler then raises."""
    _STOPS.append(int(signum))


def reset_stop() -> None:
    """Forget earlier stop requests (a new command starts)."""
    _STOPS.clear()


def stop_requested() -> int | None:
    """The signal that asked the work to stop, if any (:func:`request_stop`)."""
    return _STOPS[-1] if _STOPS else None


def check_stop() -> None:
    """Raise again a stop whose exception was lost: a signal handler that raises while a ``__del__`` or a
    weakref callback runs has its exception printed and dropped, and the work would go on. Long loops call
    it once per unit of work (a result here, an episode in :func:`hlmdp.evaluate.evaluate`); it costs a list
    lookup."""
    if _STOPS:
        raise Terminated if _STOPS[-1] == signal.SIGTERM else KeyboardInterrupt


def _process_worker() -> None:
    """Process-pool initialiser: one thread each (:func:`_pin_threads`); Ctrl-C is left to the parent, which
    ends the pool (a worker interrupted mid-task would print its own traceback), and SIGTERM ends a worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler, inherited by fork
    _pin_threads()


def _pin_threads() -> None:
    """Worker initialiser: one thread for BLAS/OpenMP (threadpoolctl: the libraries are already loaded
    in a forked worker, so environment variables alone would come too late) and for MuJoCo's rollout
    pools (``HLMDP_THREADS``, read by :func:`hlmdp.utils.mujoco_threads`)."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    try:  # threadpoolctl comes with scikit-learn; without it the env vars still apply to new libraries
        from threadpoolctl import threadpool_limits  # optional, only in workers

        threadpool_limits(1)
    except ImportError:
        pass


@dataclass(frozen=True)
class Backend:
    """Where work runs: the kind of backend with its worker count and cluster address, as one value.

    Attributes:
        kind: one of :data:`BACKENDS`.
        workers: worker processes on this machine: the ``process`` pool or a local ray/dask cluster (None:
            one per core), at most :func:`hlmdp.utils.max_workers`. Not for ``serial`` (it runs in this process)
            nor beside an ``address`` (a running cluster brings its own workers).
        address: ray/dask cluster address (``"ray://host:10001"``, ``"tcp://host:8786"``); None starts a
            local cluster. Only for ray and dask.

    A setting that would do nothing (``workers`` on ``serial``, an ``address`` on ``process``) is refused
    rather than ignored.
    """

    kind: str = "serial"
    workers: int | None = None
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise ValueError(f"unknown backend {self.kind!r}; choose one of {', '.join(BACKENDS)}")
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ValueError(f"workers must be a positive int or None, got {w!r}")
        if self.address is not None and (not isinstance(self.address, str) or not self.address.strip()):
            raise TypeError(f"address must be a non-empty str or None, got {self.address!r}")
        if self.kind == "serial" and (w is not None or self.address is not None):
            what = "workers" if w is not None else "address"
            raise ValueError(
                f"{what} does nothing on the serial backend (it runs in this process); choose backend "
                f"'process', 'ray' or 'dask', or drop {what}"
            )
        if self.kind == "process" and self.address is not None:
            raise ValueError("address is for ray and dask clusters; the process backend runs on this machine")
        if w is not None and self.address is not None:
            raise ValueError(
                f"workers sets the size of a local {self.kind} cluster; the cluster at {self.address} brings its "
                f"own workers: drop workers"
            )
        if w is not None and w > max_workers():
            raise ValueError(
                f"workers={w} is more than this machine runs: at most {max_workers()} worker processes on "
                f"its {os.cpu_count() or 1} CPUs"
            )

    @classmethod
    def of(cls, backend: Backend | str) -> Backend:
        """``backend`` itself, or ``Backend(backend)`` for a kind string (``"process"``)."""
        if isinstance(backend, Backend):
            return backend
        if not isinstance(backend, str):
            raise TypeError(f"backend must be a Backend or one of {', '.join(BACKENDS)}, got {backend!r}")
        return cls(backend)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Backend:
        """The backend of parsed :func:`add_backend_arguments` flags (serial where they are absent)."""
        return cls(
            getattr(args, "backend", "serial"), getattr(args, "workers", None), getattr(args, "address", None)
        )


def add_backend_arguments(p: argparse.ArgumentParser, *, what: str) -> None:
    """The ``--backend``, ``--workers`` and ``--address`` flags of a command (read back by
    :meth:`Backend.from_args`); ``what`` names the work they place, e.g. ``"sampling"``."""
    p.add_argument(
        "--backend",
        default="serial",
        choices=BACKENDS,
        help=f"where {what} runs (the results are the same on every backend)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"worker count of {what} on process/ray/dask (default: one per core)",
    )
    p.add_argument("--address", default=None, help="ray/dask cluster address (default: start a local one)")


T = TypeVar("T")
R = TypeVar("R")


def map(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    backend: Backend | str = "serial",
    desc: str | None = None,
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[fn(x) for x in items]`` on a backend, results in input order.

    Args:
        fn: a pure, module-level function of one argument.
        items: its arguments (plain data).
        backend: a :class:`Backend`, or one of :data:`BACKENDS` (its default worker count and a local cluster).
        desc: progress-bar label.
        on_result: called as ``on_result(index, result)`` in the parent as each result arrives.
    """
    backend = Backend.of(backend)
    items = list(items)
    out: list[R | None] = [None] * len(items)
    quiet = quiet_default()  # handed on to the workers, whose progress bars it also silences
    bar = progress(total=len(items), desc=desc or getattr(fn, "__name__", "map"))

    def done(i: int, r: R) -> None:
        check_stop()
        out[i] = r
        if on_result is not None:
            on_result(i, r)
        bar.update(1)

    try:
        if backend.kind == "serial" or not items:
            for i, x in enumerate(items):
                done(i, fn(x))
        elif backend.kind == "process":
            _map_process(fn, items, backend, quiet, done)
        elif backend.kind == "ray":
            _map_ray(fn, items, backend, quiet, done)
        else:
            _map_dask(fn, items, backend, quiet, done)
    finally:
        bar.close()
    return out


def _map_process(fn, items, backend: Backend, quiet: bool, done) -> None:
    """The process pool. On any exception in the parent (a worker's error, Ctrl-C, SIGTERM) the pool's
    processes are ended at once rather than left to finish their tasks."""
    try:
        pickle.dumps(fn)
    except (pickle.PicklingError, AttributeError, TypeError) as err:
        name = getattr(fn, "__qualname__", type(fn).__name__)
        raise TypeError(
            f"{name} cannot be sent to a worker process ({err}); the process backend needs a module-level "
            f"function (no lambda or local function), or use backend 'serial'"
        ) from None
    ex = ProcessPoolExecutor(max_workers=backend.workers or os.cpu_count(), initializer=_process_worker)
    try:
        futs = {ex.submit(_call, fn, quiet, x): i for i, x in enumerate(items)}
        for f in as_completed(futs):
            done(futs[f], f.result())
    except BaseException:
        procs = list((getattr(ex, "_processes", None) or {}).values())  # the pool keeps no public handle
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5)
        raise
    ex.shutdown(wait=True)


def _call(fn: Callable[[T], R], quiet: bool, x: T) -> R:
    """``fn(x)`` in a worker, with the parent's progress setting (a context variable does not cross processes)."""
    with quiet_progress(quiet):
        return fn(x)


# How long a cluster address may take to accept a TCP connection before it counts as not answering.
CONNECT_TIMEOUT_S = 10.0


def _check_reachable(address: str, kind: str) -> None:
    """``ConnectionError`` naming ``address`` unless its ``host:port`` (after any ``scheme://``) accepts a TCP
    connection within :data:`CONNECT_TIMEOUT_S`; an address without a port is left to the cluster client."""
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection(
            (host.strip("[]") or "127.0.0.1", int(port)), timeout=CONNECT_TIMEOUT_S
        ).close()
    except OSError as err:
        raise ConnectionError(f"cannot connect to the {kind} cluster at {address}: {err}") from None


def init_ray(backend: Backend | str = "ray") -> bool:
    """Connect to the Ray cluster at ``backend.address``, or start a local one of ``backend.workers`` CPUs
    (default all cores), unless Ray is already initialised in this process; True if this call started it
    (the caller shuts it down).

    Workers get one BLAS/MuJoCo thread each, and a local cluster's workers see the driver's import path.
    A map on ``"ray"`` reuses a running cluster, so tests and sessions pay its start-up once.
    """
    try:
        import ray  # optional extra: hlmdp[ray]
    except ImportError as err:
        raise ImportError("the ray backend needs ray: pip install 'hlmdp[ray]'") from err
    backend = Backend.of(backend)
    if backend.kind != "ray":
        raise ValueError(f"init_ray needs a ray backend, got {backend.kind!r}")
    if ray.is_initialized():
        return False
    env = dict.fromkeys(_THREAD_VARS, "1")
    if backend.address:
        _check_reachable(backend.address, "ray")  # ray.init retries an unreachable GCS for minutes
        kw = {"address": backend.address}
    else:  # a local cluster on loopback; its workers see the driver's import path
        kw = {"num_cpus": backend.workers or os.cpu_count(), "_node_ip_address": "127.0.0.1"}
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    try:
        ray.init(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env}, **kw)
    except (ConnectionError, TimeoutError, RuntimeError, OSError) as err:
        if not backend.address:
            raise
        raise ConnectionError(f"cannot connect to the ray cluster at {backend.address}: {err}") from None
    return True


def _map_ray(fn, items, backend: Backend, quiet: bool, done) -> None:
    started = init_ray(backend)
    import ray  # optional extra: importable, init_ray checked it

    try:
        remote, shared = ray.remote(num_cpus=1)(_call), ray.put(fn)  # fn sent once, not per item
        refs = {remote.remote(shared, quiet, x): i for i, x in enumerate(items)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            done(refs[ready[0]], ray.get(ready[0]))
    finally:
        if started:
            ray.shutdown()


def _map_dask(fn, items, backend: Backend, quiet: bool, done) -> None:
    try:
        from dask.distributed import Client, LocalCluster  # optional extra: hlmdp[dask]
        from dask.distributed import as_completed as dask_completed
    except ImportError as err:
        raise ImportError("the dask backend needs dask.distributed: pip install 'hlmdp[dask]'") from err
    cluster = None
    if backend.address:
        try:
            client = Client(backend.address, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as err:
            raise ConnectionError(f"cannot connect to the dask cluster at {backend.address}: {err}") from None
    else:
        cluster = LocalCluster(
            n_workers=backend.workers or os.cpu_count(),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
        client = Client(cluster)
    try:
        client.run(_pin_threads)
        futs = client.map(_call, [fn] * len(items), [quiet] * len(items), items, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        for f in dask_completed(futs):
            done(index[f.key], f.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class CellWarning(UserWarning):
    """A stored sweep cell was unusable (not a finished cell of this sweep) and is run again."""


def _digest(result: object) -> str:
    return hashlib.sha256(json.dumps(result, sort_keys=True).encode()).hexdigest()


def _finished(path: Path, name: str, config: dict) -> object:
    """The stored result of a finished cell with this config, else None (a cell file that is not a
    finished cell of this sweep warns :class:`CellWarning`; one for another config is silently rerun)."""
    if not path.exists():
        return None
    try:
        stored = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        why = f"unreadable ({err})"
    else:
        if not isinstance(stored, dict) or not {"cell", "config", "result", "digest"} <= set(stored):
            why = "not a cell file (needs cell, config, result and digest)"
        elif stored["cell"] != name:  # e.g. another seed's file copied over this one
            why = f"cell {stored['cell']!r}, not {name!r}"
        elif stored["config"] != _roundtrip(config):
            return None  # the cell's settings changed: run it again
        elif stored["digest"] != _digest(stored["result"]):
            why = "edited or replaced (its result does not match its digest)"
        else:
            return stored["result"]
    warnings.warn(f"sweep cell {path} is {why}; running the cell again", CellWarning, stacklevel=3)
    return None


def _roundtrip(obj: object) -> object:
    return json.loads(json.dumps(to_jsonable(obj)))


def _run_cell(args: tuple[Callable[[dict], object], dict]) -> object:
    fn, config = args
    return fn(config)


def sweep(
    fn: Callable[[dict], object],
    cells: Mapping[str, dict],
    out: str | os.PathLike,
    *,
    backend: Backend | str = "serial",
) -> dict[str, object]:
    """Run ``fn(config)`` for every named cell, writing ``out/<name>.json`` as each finishes.

    Cells whose JSON already exists with the same config (a finished cell: files are written atomically)
    are skipped and loaded, so re-running an interrupted sweep resumes it; a cell whose config changed is
    run again. ``backend`` is where the cells run (:func:`map`). Returns ``{name: result}`` for all
    cells, as JSON types (lists, floats, ``"inf"``).
    """
    backend = Backend.of(backend)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in cells:
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"cell name {name!r} must be a plain file name")
    results: dict[str, object] = {}
    todo = []
    for name in cells:
        stored = _finished(out / f"{name}.json", name, cells[name])
        if stored is None:  # missing, unreadable or for another config: run it (again)
            todo.append(name)
        else:
            results[name] = stored

    def save(i: int, r: object) -> None:
        name = todo[i]
        plain = _roundtrip(r)  # fresh and resumed results have the same (JSON) types
        write_json(
            out / f"{name}.json",
            {"cell": name, "config": cells[name], "result": plain, "digest": _digest(plain)},
        )
        results[name] = plain

    map(
        _run_cell,
        [(fn, dict(cells[n])) for n in todo],
        backend=backend,
        desc="sweep",
        on_result=save,
    )
    return {n: results[n] for n in cells}

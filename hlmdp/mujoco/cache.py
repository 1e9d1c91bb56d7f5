"""The disk cache of cell graphs.

Graphs and every sampled (start, control, landing) are cached as ``.npz`` under ``$HLMDP_CACHE`` (default
``~/.cache/hlmdp``), keyed by a hash of the compiled model XML, the MuJoCo version, the sampling RNG scheme
(:data:`hlmdp.mujoco.sampling.RNG_SCHEME`) and all settings; writes are atomic and a stale or corrupt file
is rebuilt, never trusted. A build holds an exclusive ``flock`` on ``<file>.lock``, so processes asking
for the same graph at once (the seeds of an experiment on a process pool) sample it once: the others wait
and load it. The builder writes its pid into the lock file; a waiter says which pid it waits for, gives up
after ``$HLMDP_LOCK_TIMEOUT`` seconds (default :data:`LOCK_TIMEOUT`) with a message naming the pid and the
lock file, and takes over a lock whose pid is dead (held on only by an orphaned child). Temporary files of
an interrupted save (a killed builder) are removed by the next builder of the same graph, and those of
any graph once they are :data:`STALE_TEMP_S` seconds old.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import sys
import time
import types
import warnings
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
import scipy.sparse as sp

from hlmdp.mujoco.cells import CellSpace
from hlmdp.mujoco.graph import SAMPLE_FIELDS, CellGraph, cell_lmdp
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.mjcf import compiled_xml
from hlmdp.mujoco.sampling import RNG_SCHEME
from hlmdp.utils import atomic_path

__all__ = [
    "FORMAT_VERSION",
    "LOCK_TIMEOUT",
    "STALE_TEMP_S",
    "CacheLockTimeout",
    "build_lock",
    "cache_dir",
    "cache_key",
    "cache_path",
    "canonical_key",
    "check_name",
    "clean_temp_files",
    "load_graph",
    "save_graph",
]

FORMAT_VERSION = 1
LOCK_TIMEOUT = 3600.0  # seconds a build waits for another builder of the same graph (``$HLMDP_LOCK_TIMEOUT``)
LOCK_NOTICE = 10.0  # seconds of waiting after which the waiter says whom it waits for
STALE_TEMP_S = 600.0  # a temporary file of another graph this old is left over from a killed save
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")


class CacheLockTimeout(TimeoutError):
    """Another process held a graph's build lock for longer than the lock timeout."""


def cache_dir() -> Path:
    """``$HLMDP_CACHE`` or ``~/.cache/hlmdp``, with a ``mujoco`` subfolder for graphs.

    Raises:
        ValueError: ``$HLMDP_CACHE`` (or its ``mujoco`` subfolder) is an existing file, not a folder.
    """
    root = Path(os.environ.get("HLMDP_CACHE") or "~/.cache/hlmdp").expanduser()
    for p in (root, root / "mujoco"):
        if p.exists() and not p.is_dir():
            raise ValueError(
                f"the graph cache folder {str(p)!r} (HLMDP_CACHE) is a file; set HLMDP_CACHE to a folder"
            )
    return root / "mujoco"


def check_name(name: str) -> str:
    """``name`` if it is a plain file name (letters, digits, ``_ . + -``, not starting with a dot), the
    cache file's stem; else ``ValueError`` (a name like ``../x`` would write outside the cache folder)."""
    if not isinstance(name, str):
        raise TypeError(f"scene name must be a str, got {type(name).__name__}")
    if not _NAME.fullmatch(name):
        raise ValueError(
            f"scene name {name!r} must be a plain file name (letters, digits, '_', '.', '+', '-'; "
            "no '/' and no leading dot)"
        )
    return name


def cache_key(xml: str, settings: GridSettings) -> str:
    """Hex SHA-256 of the compiled XML, the MuJoCo version, the RNG scheme, the file format and the settings."""
    return canonical_key(compiled_xml(xml), settings)


def canonical_key(compiled: str, settings: GridSettings) -> str:
    """:func:`cache_key` of a model whose compiled XML (:func:`hlmdp.mujoco.mjcf.compile_spec`) is at hand."""
    blob = json.dumps(
        {
            "format": FORMAT_VERSION,
            "rng": RNG_SCHEME,
            "mujoco": mujoco.__version__,
            "xml": hashlib.sha256(compiled.encode()).hexdigest(),
            "settings": settings.as_dict(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def cache_path(name: str, key: str) -> Path:
    """The cache file of graph ``name`` (a plain file name, :func:`check_name`) with cache key ``key``."""
    return cache_dir() / f"{check_name(name)}-{key[:16]}.npz"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _stopped(pid: int) -> bool:
    """Whether ``pid`` is stopped (``SIGSTOP``, Ctrl-Z): state ``T`` in ``/proc/<pid>/stat`` (Linux)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in ("T", "t")
    except (OSError, IndexError):
        return False


def _holder(fh: io.TextIOBase) -> int | None:
    """The pid written into an open lock file, if any."""
    fh.seek(0)
    text = fh.read().strip()
    return int(text) if text.isdigit() else None


def _timeout(timeout: float | None) -> float:
    if timeout is not None:
        return float(timeout)
    env = os.environ.get("HLMDP_LOCK_TIMEOUT")
    if not env:
        return LOCK_TIMEOUT
    try:
        value = float(env)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise ValueError(f"HLMDP_LOCK_TIMEOUT must be a number of seconds >= 0, got {env!r}")
    return value


def _same_file(fh: io.TextIOBase, lock: Path) -> bool:
    try:
        return os.stat(lock).st_ino == os.fstat(fh.fileno()).st_ino
    except FileNotFoundError:
        return False


def _acquire(fcntl: types.ModuleType, lock: Path, path: Path, limit: float, poll: float) -> io.TextIOBase:
    """The open, exclusively locked ``lock`` file (see :func:`build_lock`): waits for a live holder, takes
    over a dead one's, and raises :class:`CacheLockTimeout` after ``limit`` seconds."""
    t0 = time.monotonic()
    told = False
    while True:
        fh = open(lock, "a+")  # closed below, or by build_lock when the lock is released
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(fh)
            if pid is not None and not _pid_alive(pid) and _same_file(fh, lock):
                # the builder died; an orphaned child still holds the flock: replace the lock file
                lock.unlink(missing_ok=True)
                warnings.warn(f"took over the graph lock {lock} of dead pid {pid}", stacklevel=4)
                fh.close()
                continue
            fh.close()
            waited = time.monotonic() - t0
            who = f"pid {pid}" if pid is not None else "another process"
            if pid is not None and _stopped(pid):
                who += f" (stopped: resume it with 'kill -CONT {pid}')"
            if waited >= limit:
                raise CacheLockTimeout(
                    f"gave up after {waited:.0f} s waiting for {who}, which holds the graph lock {lock}; "
                    f"if no build is running, {f'stop pid {pid} or ' if pid is not None else ''}delete {lock}"
                ) from None
            if not told and waited >= min(LOCK_NOTICE, limit / 2):
                print(
                    f"hlmdp: waiting for {who} to finish building {path.name} (lock {lock})", file=sys.stderr
                )
                told = True
            time.sleep(poll)
            continue
        if not _same_file(fh, lock):  # taken over (unlinked) between open and flock: lock the new file
            fh.close()
            continue
        return fh


@contextlib.contextmanager
def build_lock(path: Path, *, timeout: float | None = None, poll: float = 0.2) -> Iterator[None]:
    """An exclusive ``flock`` on ``<path>.lock`` while a graph is loaded or built (POSIX; elsewhere none).

    The holder writes its pid into the lock file. A waiter says, after :data:`LOCK_NOTICE` seconds, which
    pid it waits for; it takes over the lock of a dead pid (the lock file is replaced), and raises
    :class:`CacheLockTimeout` after ``timeout`` seconds (default ``$HLMDP_LOCK_TIMEOUT``, else
    :data:`LOCK_TIMEOUT`) naming the pid and the lock file to delete.
    """
    try:
        import fcntl  # POSIX only
    except ImportError:  # no flock: concurrent builders each build (the atomic writes stay correct)
        yield
        return
    limit = _timeout(timeout)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(
            f"cannot create the graph cache folder {str(path.parent)!r} (HLMDP_CACHE): {err}"
        ) from None
    lock = path.with_name(path.name + ".lock")
    fh = _acquire(fcntl, lock, path, limit, poll)
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield
    finally:
        with contextlib.suppress(OSError):
            fh.truncate(0)
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def clean_temp_files(path: Path, *, max_age: float = STALE_TEMP_S) -> list[Path]:
    """Remove the temporary files interrupted saves left beside cache file ``path``: every one of ``path``
    itself (call it holding ``path``'s :func:`build_lock`: no other save of it can be running) and those of
    other graphs older than ``max_age`` seconds. Returns the removed paths."""
    removed = []
    now = time.time()
    mine = f".{path.stem}."
    for tmp in path.parent.glob(".*.npz"):
        try:
            old = now - tmp.stat().st_mtime > max_age
            if tmp.name.startswith(mine) or old:
                tmp.unlink()
                removed.append(tmp)
        except FileNotFoundError:  # removed meanwhile by another builder
            continue
    return removed


def save_graph(path: Path, g: CellGraph) -> None:
    """Write ``g`` to ``path`` atomically (counts as COO triplets, the samples as they are)."""
    c = g.counts.tocoo()
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(
            f,
            format=np.array(FORMAT_VERSION),
            key=np.array(g.key),
            name=np.array(g.name),
            settings=np.array(json.dumps(g.settings.as_dict())),
            report=np.array(json.dumps(g.report)),
            index=g.index,
            counts_row=c.row.astype(np.int32),
            counts_col=c.col.astype(np.int32),
            counts_val=c.data.astype(np.int32),
            **{f"s_{k}": v for k, v in g.samples.items()},
        )


def load_graph(path: Path, key: str, space: CellSpace, xml: str, name: str) -> CellGraph:
    """Load and validate a cached graph of the cell space ``space``; any inconsistency raises ``ValueError``."""
    settings = space.settings
    # Read the bytes first: np.load on a corrupt file can leave its handle open when it raises.
    with np.load(io.BytesIO(path.read_bytes()), allow_pickle=False) as f:
        if int(f["format"]) != FORMAT_VERSION or str(f["key"]) != key:
            raise ValueError("stale cache (format or key differs)")
        if json.loads(str(f["settings"])) != json.loads(json.dumps(settings.as_dict())):
            raise ValueError("stale cache (settings differ)")
        if not np.array_equal(f["index"], space.index):
            raise ValueError("cell index differs from the model's free cells")
        n = space.n
        counts = sp.csr_matrix(
            (f["counts_val"].astype(np.float64), (f["counts_row"], f["counts_col"])), shape=(n, n)
        )
        samples = {k: f[f"s_{k}"] for k in SAMPLE_FIELDS}
        report = json.loads(str(f["report"]))
    _check_loaded(space, counts, samples)
    lm = cell_lmdp(counts, space, name)
    report = {**report, "from_cache": True}
    return CellGraph(
        space=space, lmdp=lm, counts=counts, samples=samples, report=report, key=key, xml=xml, name=name,
        from_cache=True,
    )  # fmt: skip


def _check_loaded(space: CellSpace, counts: sp.csr_matrix, samples: dict[str, np.ndarray]) -> None:
    n, M = space.n, space.settings.samples
    if n == 0:
        raise ValueError("the cached graph has no free cell")
    rows = np.asarray(counts.sum(axis=1)).ravel()
    if not np.all(rows == M):
        raise ValueError("count rows do not sum to the number of samples per cell")
    N = n * M
    if any(len(v) != N for v in samples.values()):
        raise ValueError("sample arrays have the wrong length")
    if not np.all(np.diff(samples["cell"].astype(np.int64) * n + samples["next"]) >= 0):
        raise ValueError("samples are not sorted by (cell, next)")

"""Small shared utilities: seeding, progress bars, atomic file output, provenance."""

from __future__ import annotations

import contextlib
import contextvars
import ctypes.util
import errno
import json
import os
import platform
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator
from importlib import metadata
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "PathError",
    "as_generator",
    "atomic_path",
    "available_memory",
    "check_count",
    "check_path",
    "check_regular",
    "ensure_gl_backend",
    "file_kind",
    "file_mode",
    "max_workers",
    "mujoco_threads",
    "open_regular",
    "output_dir",
    "output_file",
    "parse_threads",
    "progress",
    "quiet_default",
    "quiet_progress",
    "save_figure",
    "smooth",
    "to_jsonable",
    "versions",
    "write_json",
]


def as_generator(seed: int | np.random.Generator | np.random.SeedSequence | None) -> np.random.Generator:
    """Normalise ``int | Generator | SeedSequence | None`` to a ``numpy.random.Generator`` (no global state)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    if seed is None or isinstance(seed, int | np.integer | np.random.SeedSequence):
        return np.random.default_rng(seed)
    raise TypeError(f"seed must be an int, numpy Generator, SeedSequence or None, got {type(seed).__name__}")


def check_count(name: str, value: object, least: int) -> int:
    """``value`` as an int, or ``ValueError`` naming ``name`` unless it is an integer (not a bool) ``>= least``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)


# Set by quiet_progress(); None defers to the environment (CI, HLMDP_QUIET).
_QUIET: contextvars.ContextVar[bool | None] = contextvars.ContextVar("hlmdp_quiet", default=None)


@contextlib.contextmanager
def quiet_progress(quiet: bool | None = True) -> Iterator[None]:
    """Silence hlmdp's progress bars inside the block (``quiet=False`` shows them, ``None`` defers to the
    environment). The one switch for progress output: the CLI's ``--quiet`` sets it, and so can any caller::

        with quiet_progress():
            run_experiment(exp, "out")

    Parallel maps hand the setting on to their workers (:func:`hlmdp.parallel.map`).
    """
    if quiet is not None and not isinstance(quiet, bool):
        raise TypeError(f"quiet must be True, False or None, got {quiet!r}")
    token = _QUIET.set(quiet)
    try:
        yield
    finally:
        _QUIET.reset(token)


def quiet_default() -> bool:
    """Whether progress bars are silent here: as :func:`quiet_progress` set it, else under ``CI=true`` or
    ``HLMDP_QUIET=1``."""
    quiet = _QUIET.get()
    if quiet is not None:
        return quiet
    return os.environ.get("CI", "").lower() in ("1", "true", "yes") or os.environ.get("HLMDP_QUIET") == "1"


def progress(
    iterable: Iterable | None = None,
    *,
    total: int | None = None,
    desc: str | None = None,
    quiet: bool | None = None,
    **kw: object,
):
    """A tqdm progress bar, silent under :func:`quiet_progress`, ``CI=true`` or ``HLMDP_QUIET=1``
    (``quiet`` overrides all of them for this bar)."""
    disable = quiet_default() if quiet is None else quiet
    return tqdm(iterable, total=total, desc=desc, disable=disable, leave=False, dynamic_ncols=True, **kw)


def _umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux ``/proc``)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere: read it by setting it, and put it straight back
    os.umask(mask)
    return mask


class PathError(ValueError):
    """A path hlmdp does not write to or cannot use (empty, too long, a link, a device, a FIFO, a folder where a
    file goes, not writable); the message names it."""


NAME_MAX = 255  # bytes in one path component (Linux, macOS and Windows filesystems alike)
PATH_MAX = 4096  # bytes in a whole path (Linux)

_KINDS = (
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISREG, "an existing file"),
)


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, for messages: ``"a symbolic link"``, ``"a FIFO (named pipe)"``, ..."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_path(path: str | os.PathLike, what: str = "path") -> Path:
    """``path`` as a :class:`~pathlib.Path`, or ``ValueError`` naming ``what`` when it is empty, a component
    is longer than :data:`NAME_MAX` bytes or the whole longer than :data:`PATH_MAX` (no filesystem takes it)."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text:
        raise PathError(f"{what} is empty; give a path ('.' for the current folder)")
    if "\0" in text:
        raise PathError(f"{what} {text!r} contains a NUL character")
    raw = os.fsencode(text)
    if len(raw) > PATH_MAX:
        raise PathError(f"{what} is {len(raw)} bytes long; paths are limited to {PATH_MAX} bytes")
    for part in Path(text).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise PathError(
                f"{what} has a component of {len(os.fsencode(part))} bytes ({part[:40]}...); a file or folder "
                f"name is limited to {NAME_MAX} bytes"
            )
    return Path(text)


def check_regular(path: str | os.PathLike, what: str = "output file") -> Path:
    """``path`` if nothing is there or a regular file is (never followed if a link); else ``ValueError``
    naming it: hlmdp writes no file through a symbolic link, onto a device, a FIFO, a socket or a folder."""
    p = check_path(path, what)
    try:
        mode = os.lstat(p).st_mode
    except (
        FileNotFoundError,
        NotADirectoryError,
    ):  # nothing there (a file in the way is its folder's problem)
        return p
    except OSError as err:
        raise PathError(f"cannot check {what} {str(p)!r}: {err.strerror or err}") from None
    if not stat.S_ISREG(mode):
        raise PathError(
            f"{what} {str(p)!r} is {file_kind(mode)}, not a regular file; hlmdp does not write through it "
            f"(remove it or choose another path)"
        )
    return p


def file_mode(path: str | os.PathLike) -> int:
    """The permission bits a file written at ``path`` gets: those of the regular file it replaces, else
    ``0o666`` less the user's umask (what ``open(path, "w")`` gives; a link's target never counts)."""
    try:
        st = os.lstat(path)
    except OSError:
        return 0o666 & ~_umask()
    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, what: str = "output file") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it over ``path`` (never a half file).

    ``path`` must be absent or a regular file (:func:`check_regular`, checked before and again just before
    the rename, so a link, device or FIFO put there meanwhile is not replaced either). The file ends with the
    mode :func:`file_mode` gives (``mkstemp`` alone would leave it ``0600``). An ``OSError`` while writing
    (a full disk) names ``path``; the temporary file is removed whatever happens (also on Ctrl-C).
    """
    path = check_regular(path, what)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.stem[: NAME_MAX - 20]}.", suffix=path.suffix, dir=path.parent
        )
    except OSError as err:
        raise OSError(err.errno, f"cannot write {what} {str(path)!r}: {err.strerror or err}") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        try:
            yield tmp
            check_regular(path, what)
            os.chmod(tmp, file_mode(path))
            os.replace(tmp, path)
        except OSError as err:
            raise OSError(err.errno, f"cannot write {what} {str(path)!r}: {err.strerror or err}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def open_regular(path: str | os.PathLike, mode: str = "a+", *, what: str = "file") -> IO:
    """Open ``path`` as a regular file and nothing else: a symbolic link is not followed, and a device, FIFO,
    socket or folder there raises ``ValueError`` naming it (a FIFO is never waited on). For files hlmdp
    rewrites in place, such as lock files: open with ``"a+"`` (created ``0o666`` less the umask if absent),
    then ``truncate`` without touching anything outside the file. ``mode`` is one of ``r``, ``r+``, ``a``,
    ``a+``, ``w``, ``w+``, each optionally with ``b``.
    """
    base = mode.replace("b", "")
    flags = {
        "r": os.O_RDONLY,
        "r+": os.O_RDWR,
        "a": os.O_WRONLY | os.O_CREAT | os.O_APPEND,
        "a+": os.O_RDWR | os.O_CREAT | os.O_APPEND,
        "w": os.O_WRONLY | os.O_CREAT,
        "w+": os.O_RDWR | os.O_CREAT,
    }
    if base not in flags or mode.count("b") > 1:
        raise PathError(f"mode must be one of {', '.join(flags)} (optionally with 'b'), got {mode!r}")
    p = check_path(path, what)
    nofollow = getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(p, flags[base] | nofollow | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as err:
        if os.path.islink(p):
            raise PathError(
                f"{what} {str(p)!r} is a symbolic link; hlmdp does not follow it (remove it)"
            ) from None
        if err.errno in (errno.ENXIO, errno.EISDIR):  # a FIFO without a reader, a folder
            check_regular(p, what)
        raise OSError(err.errno, f"cannot open {what} {str(p)!r}: {err.strerror or err}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise PathError(
            f"{what} {str(p)!r} is {file_kind(st.st_mode)}, not a regular file; hlmdp does not use it"
        )
    os.set_blocking(fd, True)
    if base.startswith("w"):
        os.ftruncate(fd, 0)
    return os.fdopen(fd, mode.replace("w", "r+") if base.startswith("w") else mode)


def output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Create (if needed) and return the folder ``path``; ``ValueError`` if it is empty, too long, something
    other than a folder (a link to a folder is a folder), or not writable."""
    p = check_path(path, what)
    if p.exists() and not p.is_dir():
        raise PathError(
            f"{what} {str(p)!r} is {file_kind(os.stat(p).st_mode)}, not a folder; choose another path"
        )
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PathError(f"cannot create {what} {str(p)!r}: {err.strerror or err}") from None
    try:  # a real write, not os.access: root passes access checks on read-only filesystems
        fd, probe = tempfile.mkstemp(prefix=".hlmdp-probe.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise PathError(f"{what} {str(p)!r} is not writable: {err.strerror or err}") from None
    return p


def output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check that the file ``path`` can be written (its folder is created): absent or a regular file
    (:func:`check_regular`) in a writable folder; ``ValueError`` naming it if not."""
    if check_path(path, what).is_dir():
        raise PathError(f"{what} {str(path)!r} is a folder; give a file path")
    p = check_regular(path, what)
    output_dir(p.parent, what=f"folder of the {what}")
    if p.exists() and not os.access(p, os.W_OK):
        raise PathError(f"{what} {str(p)!r} is not writable; choose another path")
    return p


def to_jsonable(obj: object) -> object:
    """Convert numpy scalars/arrays (and nested containers) to JSON-serialisable Python objects."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        f = float(obj)
        return f if np.isfinite(f) else (None if np.isnan(f) else ("inf" if f > 0 else "-inf"))
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike, obj: object) -> Path:
    """Write ``obj`` as indented JSON atomically (temp file, then rename)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_jsonable(obj), indent=2) + "\n")
    return path


def save_figure(fig: Figure, path: str | os.PathLike, **savefig_kw: object) -> Path:
    """Save a matplotlib figure as PNG atomically (temp file, then rename) and close it."""
    import matplotlib.pyplot as plt  # matplotlib is heavy: loaded only by code that plots

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", **savefig_kw)
    plt.close(fig)
    return path


def versions() -> dict[str, str]:
    """Versions of Python, the platform and the packages results depend on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("hlmdp", "numpy", "scipy", "scikit-learn", "networkx", "mujoco", "dm-control", "gymnasium"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def smooth(x: ArrayLike, k: int = 10, axis: int = -1) -> np.ndarray:
    """Centred moving average of Eqn A.6 (window ``k``; the window shrinks at both ends).

    ``x_hat[i]`` is the mean of ``x[max(i - k//2, 0) : min(i + k//2, n - 1) + 1]``.
    """
    k = check_count("k (the smoothing window)", k, 1)
    x = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)
    n = x.shape[-1]
    h = k // 2
    c = np.concatenate([np.zeros((*x.shape[:-1], 1)), np.cumsum(x, axis=-1)], axis=-1)
    i = np.arange(n)
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h, n - 1) + 1
    out = (c[..., hi] - c[..., lo]) / (hi - lo)
    return np.moveaxis(out, -1, axis)


def ensure_gl_backend() -> str:
    """Choose a headless OpenGL backend for MuJoCo when the user has not: OSMesa, else EGL.

    Sets ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM`` to match) only when unset, before anything imports
    MuJoCo's or dm_control's renderers. Returns the backend in force.
    """
    if "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    return os.environ["MUJOCO_GL"]


def available_memory() -> int | None:
    """Bytes of memory this machine can give a new run (Linux ``MemAvailable``, else free physical pages),
    or None where the OS does not say."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def max_workers() -> int:
    """The most threads or worker processes hlmdp starts on this machine: 4 per CPU, at least 32."""
    return max(32, 4 * (os.cpu_count() or 1))


def mujoco_threads(default: int = 2) -> int:
    """Threads for MuJoCo rollout pools: ``$HLMDP_THREADS`` (set to 1 in parallel workers), else
    ``min(default, cpu_count)``. ``ValueError`` unless ``$HLMDP_THREADS`` is an integer in
    ``1..``:func:`max_workers`."""
    env = os.environ.get("HLMDP_THREADS")
    if env:
        return parse_threads(env)
    return max(1, min(default, os.cpu_count() or 1))


def parse_threads(text: str) -> int:
    """The value of ``$HLMDP_THREADS``: an integer in ``1..``:func:`max_workers`, else ``ValueError``."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"HLMDP_THREADS must be a positive integer, got {text!r}")
    if n > max_workers():
        raise ValueError(
            f"HLMDP_THREADS={text} is more than this machine runs: at most {max_workers()} threads "
            f"(4 per CPU, at least 32)"
        )
    return n

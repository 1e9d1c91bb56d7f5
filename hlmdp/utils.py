"""Small shared utilities: seeding, progress bars, atomic file output, provenance."""

from __future__ import annotations

import contextlib
import contextvars
import ctypes.util
import json
import os
import platform
import sys
import tempfile
from collections.abc import Iterable, Iterator
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "as_generator",
    "atomic_path",
    "check_count",
    "ensure_gl_backend",
    "file_mode",
    "mujoco_threads",
    "output_dir",
    "output_file",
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


def file_mode(path: str | os.PathLike) -> int:
    """The permission bits a file written at ``path`` gets: those of the file it replaces, else
    ``0o666`` less the user's umask (what ``open(path, "w")`` would give)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it over ``path`` (never a half file).

    The file ends with the mode :func:`file_mode` gives (``mkstemp`` alone would leave it ``0600``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, file_mode(path))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Create (if needed) and return the folder ``path``; ``ValueError`` if it is a file or not writable."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is an existing file, not a folder; choose another path")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"cannot create {what} {str(p)!r}: {err.strerror or err}") from None
    try:  # a real write, not os.access: root passes access checks on read-only filesystems
        fd, probe = tempfile.mkstemp(prefix=".hlmdp-probe.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ValueError(f"{what} {str(p)!r} is not writable: {err.strerror or err}") from None
    return p


def output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check that the file ``path`` can be written (its folder is created); ``ValueError`` if not."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a folder; give a file path")
    output_dir(p.parent, what=f"folder of the {what}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{what} {str(p)!r} is not writable; choose another path")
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


def mujoco_threads(default: int = 2) -> int:
    """Threads for MuJoCo rollout pools: ``$HLMDP_THREADS`` (set to 1 in parallel workers), else
    ``min(default, cpu_count)``."""
    env = os.environ.get("HLMDP_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ValueError(f"HLMDP_THREADS must be a positive integer, got {env!r}") from None
        if n < 1:
            raise ValueError(f"HLMDP_THREADS must be a positive integer, got {env!r}")
        return n
    return max(1, min(default, os.cpu_count() or 1))

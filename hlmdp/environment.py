"""The environment variables hlmdp reads, each checked before a command does any work (:func:`check_environment`)."""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Mapping
from pathlib import Path

from hlmdp.utils import check_path, file_kind, parse_threads

__all__ = ["ENVIRONMENT", "MUJOCO_GL_VALUES", "check_environment"]


def _seconds(text: str) -> float:  # HLMDP_LOCK_TIMEOUT: seconds >= 0 (inf: wait for ever)
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:  # also NaN
        raise ValueError(f"HLMDP_LOCK_TIMEOUT must be a number of seconds >= 0, got {text!r}")
    return value


def _folder(name: str, text: str, what: str, *, exists: bool) -> Path:
    p = check_path(Path(text).expanduser(), name)
    if p.exists() and not p.is_dir():
        mode = os.stat(p).st_mode
        kind = "a file" if stat.S_ISREG(mode) else file_kind(mode)
        raise ValueError(f"the {what} {str(p)!r} ({name}) is {kind}; set {name} to a folder")
    if exists and not p.is_dir():
        raise ValueError(f"the {what} {str(p)!r} ({name}) does not exist; set {name} to a folder")
    return p


def _quiet_flag(text: str) -> str:
    if text not in ("", "0", "1"):
        raise ValueError(f"HLMDP_QUIET must be 1 (quiet) or 0, got {text!r}")
    return text


# MUJOCO_GL values both MuJoCo and dm_control accept (the backend of their renderers, or none).
MUJOCO_GL_VALUES = (
    "osmesa",
    "egl",
    "glfw",
    "on",
    "enable",
    "enabled",
    "true",
    "1",
    "",
    "off",
    "disable",
    "disabled",
    "false",
    "0",
)


def _gl(text: str) -> str:
    if text not in MUJOCO_GL_VALUES:
        raise ValueError(
            f"MUJOCO_GL must be osmesa, egl or glfw (or off to disable rendering), got {text!r}; unset it to let "
            f"hlmdp choose"
        )
    return text


# Every environment variable hlmdp reads, with the check of its value.
ENVIRONMENT: dict[str, Callable[[str], object]] = {
    "HLMDP_CACHE": lambda v: _folder("HLMDP_CACHE", v, "graph cache folder", exists=False),
    "HLMDP_EXPERIMENTS": lambda v: _folder("HLMDP_EXPERIMENTS", v, "experiments folder", exists=True),
    "HLMDP_LOCK_TIMEOUT": _seconds,
    "HLMDP_QUIET": _quiet_flag,
    "HLMDP_THREADS": parse_threads,
    "MUJOCO_GL": _gl,
}


def check_environment(environ: Mapping[str, str] | None = None) -> list[str]:
    """Check every ``HLMDP_*`` variable and ``MUJOCO_GL`` (:data:`ENVIRONMENT`) before any work: the first bad
    value raises ``ValueError`` naming it, the value and what is allowed. Returns the names of unknown
    ``HLMDP_*`` variables (a typo such as ``HLMDP_THREAD``), which hlmdp ignores."""
    env = os.environ if environ is None else environ
    for name, check in ENVIRONMENT.items():
        if name in env and (env[name] or name in ("MUJOCO_GL", "HLMDP_QUIET")):
            check(env[name])
    return sorted(k for k in env if k.startswith("HLMDP_") and k not in ENVIRONMENT)

"""The solvers against frozen copies of their previous code, side by side in one run, on open grids.

Rows (``python -m benchmarks --only solvers``; ``--quick`` runs the smallest size of each):

* ``direct solve n=<N>``: build ``I - M``, factorise, solve one right-hand side ``N q_B`` on an open
  ``side x side`` grid (``N = side**2`` interior states, shadow boundaries, goals at every 97th state's
  shadow so that ``z`` stays normal). ``value`` is :attr:`hlmdp.lmdp.LMDP.factorisation` (by
  :func:`hlmdp.solvers.sparse_lu`) and its solve; ``baseline`` the previous code (``splu`` with SuperLU's
  default ``COLAMD`` ordering and partial pivoting). Each in a fresh subprocess, so the note's ``peak`` is
  that process's ``ru_maxrss`` (SuperLU's C allocations included); ``residual`` is
  ``||(I - M) z - b||_inf / ||b||_inf``. Medians of ``repeats`` subprocesses.
* ``log_solve n=<N>``: :func:`hlmdp.solvers.log_solve` (default ``"auto"``) with one corner goal, where ``z``
  underflows float64 and the potential spans several bands, against the previous band rule (one rescaled
  solve up to two bands, which overflows on open grids and falls back to Newton, the start potential
  computed twice);
  the note gives the number of rescaled LUs and ``max |log z - log z_old|``.
* ``power step n=<N>``: one step of the power loop (``z <- M z + b`` and its convergence test every
  :data:`hlmdp.solvers.iterative.POWER_CHECK_EVERY` steps) against one sparse product ``M @ z``
  (``baseline``: the ratio is SpMV time / step time, target >= 1 / 1.2); the note also gives the previous
  loop (test every step, ``M @ z + b``) per step in SpMV units. In-process, medians of 5 interleaved runs.

``ratio`` = baseline / value throughout (a speed-up above 1).
"""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hlmdp.domains import grid
from hlmdp.solvers import iterative, log_space
from hlmdp.solvers._base import TINY, _prepare

GOAL_EVERY = 97


# ------------------------------------------------------------------ frozen copies of the previous code
def _old_factorisation(lm) -> spla.SuperLU:
    """``LMDP.factorisation`` as it was: ``splu`` with SuperLU's defaults."""
    return spla.splu((sp.identity(lm.n_interior, format="csc") - lm.M).tocsc())


def _old_iterate(step, z, *, tol, max_iter):
    """The power loop as it was: the relative change tested after every step."""
    for _ in range(max_iter):
        z_new = step(z)
        normal = np.abs(z_new) >= TINY
        diff = np.abs(z_new - z)
        change = float(np.max(diff[normal] / np.abs(z_new[normal]))) if normal.any() else 0.0
        z = z_new
        if change <= tol:
            break
    return z


def _old_scaled_direct_log(M, log_b, R, max_rounds):
    """``_scaled_direct_log`` as it was (one solve up to ``2 BAND``, every band solved, own potential)."""
    L, BAND = log_space, log_space.BAND
    sub = M[R][:, R].tocsr()
    sub.eliminate_zeros()
    sub.sort_indices()
    log_data, log_bR = np.log(sub.data), log_b[R]
    dist, shift = L._most_likely_path_potential(sub, np.isfinite(log_bR).astype(float), log_bR)
    x = shift - dist
    if float(np.max(x) - np.min(x)) <= 2 * BAND or max_rounds < 2:
        return L._rescaled_solve(sub, log_data, log_bR, x), 1
    known, pot, rounds = np.zeros(R.size, dtype=bool), np.full(R.size, -np.inf), 0
    while not known.all() and rounds < max_rounds - 1:
        rounds += 1
        U = np.flatnonzero(~known)
        gl = L._log_goal_mass(sub, log_data, log_bR, known, pot, U) if known.any() else log_bR[U]
        A = sub[U][:, U].tocsr()
        d, sh = L._most_likely_path_potential(A, np.isfinite(gl).astype(float), gl)
        xu = sh - d
        band = np.flatnonzero(xu >= np.max(xu) - BAND)
        Ab = A[band][:, band].tocsr()
        yb = L._rescaled_solve(Ab, np.log(Ab.data), gl[band], xu[band])
        pot[U[band]] = np.where(np.isfinite(yb), yb, xu[band])
        known[U[band]] = True
    if not known.all():
        return np.full(R.size, np.nan), rounds
    return L._rescaled_solve(sub, log_data, log_bR, pot), rounds + 1


def _old_log_solve(lm, q_B, tol: float = 1e-8, max_iter: int = 200) -> np.ndarray:
    """``log_solve(method="auto")`` as it was, on the old band rule."""
    L = log_space
    q_B = _prepare(lm, q_B)
    b = lm.N @ q_B
    with np.errstate(divide="ignore"):
        log_b = np.log(b)
    M = lm.M.tocsr()
    M.eliminate_zeros()
    dist, shift = L._most_likely_path_potential(M, b, log_b)
    R = np.flatnonzero(np.isfinite(dist))
    x = shift - dist[R]
    x_scaled, _ = _old_scaled_direct_log(M, log_b, R, max_rounds=max_iter)
    x = (
        x_scaled
        if np.all(np.isfinite(x_scaled))
        else np.maximum(x, np.where(np.isfinite(x_scaled), x_scaled, -np.inf))
    )
    if L._log_gap(M, b, R, x) > tol:
        x = L._newton_log(M, b, R, x, tol, max_iter)
    out = np.full(lm.n_states, -np.inf)
    out[R] = x
    with np.errstate(divide="ignore"):
        out[lm.n_interior :] = np.log(q_B)
    return out


# --------------------------------------------------------------------------------- measurements
def _open_grid(side: int):
    return grid(["." * side] * side, name=f"open{side}")


def _count_lus(fn):
    """Run ``fn()`` counting the rescaled solves of :mod:`hlmdp.solvers.log_space` (one LU each)."""
    real, calls = log_space._rescaled_solve, []

    def counted(*args):
        calls.append(1)
        return real(*args)

    log_space._rescaled_solve = counted
    try:
        return fn(), len(calls)
    finally:
        log_space._rescaled_solve = real


def measure(what: str, side: int, save: str | None = None) -> dict:
    """One subprocess row: ``direct`` / ``direct_old`` / ``log`` / ``log_old`` on a ``side x side`` grid
    (``log z`` saved to ``save``, a ``.npy`` path, when given)."""
    lm = _open_grid(side)
    if what.startswith("direct"):
        q_B = lm.goal(np.arange(0, lm.n_interior, GOAL_EVERY))
        t0 = time.perf_counter()
        lu = _old_factorisation(lm) if what == "direct_old" else lm.factorisation
        b = np.asarray(lm.N @ q_B)
        z = lu.solve(b)
        seconds = time.perf_counter() - t0
        A = sp.identity(lm.n_interior, format="csr") - lm.M
        res = float(np.max(np.abs(A @ z - b)) / np.max(np.abs(b)))
        return {"seconds": seconds, "residual": res, "lu_nnz": int(lu.L.nnz + lu.U.nnz)}
    q_B = lm.goal([0])
    fn = (lambda: _old_log_solve(lm, q_B)) if what == "log_old" else (lambda: lm.log_solve(q_B))
    t0 = time.perf_counter()
    x, n_lu = _count_lus(fn)
    seconds = time.perf_counter() - t0
    if save:
        np.save(save, x)
    return {"seconds": seconds, "residual": lm.residual(x, q_B, log=True), "n_lu": n_lu}


def _subprocess(what: str, side: int, timeout: float, save: str | None = None) -> dict:
    code = (
        "import json, resource; from benchmarks.bench_solvers import measure; "
        f"r = measure({what!r}, {side}, {save!r}); "
        "r['peak_gib'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20; print(json.dumps(r))"
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return {"seconds": math.nan, "error": f"timed out after {timeout:.0f} s"}
    if proc.returncode != 0:
        return {"seconds": math.nan, "error": (proc.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median_runs(what: str, side: int, repeats: int, timeout: float) -> dict:
    runs = [_subprocess(what, side, timeout) for _ in range(repeats)]
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return runs[0]
    best = sorted(ok, key=lambda r: r["seconds"])[len(ok) // 2]
    return {**best, "peak_gib": max(r["peak_gib"] for r in ok)}


def _row(name: str, new: dict, old: dict, note: str) -> dict:
    value, base = new.get("seconds"), old.get("seconds")
    good = value is not None and base is not None and math.isfinite(value) and math.isfinite(base)
    errors = "; ".join(f"{k}: {r['error']}" for k, r in (("new", new), ("old", old)) if "error" in r)
    return {
        "name": name,
        "value": value,
        "unit": "s",
        "baseline": base,
        "ratio": base / value if good else None,
        "note": errors or note,
    }


def direct_rows(sides, repeats: int, timeout: float) -> list[dict]:
    rows = []
    for side in sides:
        reps = repeats if side <= 316 else 1
        new, old = (
            _median_runs("direct", side, reps, timeout),
            _median_runs("direct_old", side, reps, timeout),
        )
        note = ""
        if "error" not in new and "error" not in old:
            note = (
                f"peak {new['peak_gib']:.2f} GiB vs {old['peak_gib']:.2f} GiB; residual {new['residual']:.1e} vs "
                f"{old['residual']:.1e}; LU nnz {new['lu_nnz']:.3g} vs {old['lu_nnz']:.3g}; median of {reps}"
            )
        rows.append(_row(f"direct solve n={side * side}", new, old, note))
    return rows


def log_rows(sides, timeout: float) -> list[dict]:
    rows = []
    tmp = tempfile.mkdtemp(prefix="bench-solvers-")
    for side in sides:
        paths = {w: os.path.join(tmp, f"{w}_{side}.npy") for w in ("log", "log_old")}
        new, old = (_subprocess(w, side, timeout, paths[w]) for w in ("log", "log_old"))
        note = ""
        if "error" not in new and "error" not in old:
            a, b = (np.load(paths[w]) for w in ("log", "log_old"))
            fin = np.isfinite(a) & np.isfinite(b)
            note = (
                f"{new['n_lu']} vs {old['n_lu']} rescaled LUs; log residual {new['residual']:.1e} vs "
                f"{old['residual']:.1e}; max |log z - log z_old| {np.max(np.abs(a[fin] - b[fin])):.1e}; "
                f"peak {new['peak_gib']:.2f} vs {old['peak_gib']:.2f} GiB"
            )
        rows.append(_row(f"log_solve n={side * side}", new, old, note))
    return rows


def _median_time(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _power_row(side: int, steps: int, repeats: int = 5) -> dict:
    lm = _open_grid(side)
    M, b = lm.M, lm.N @ lm.goal([0])
    z0 = np.ones(lm.n_interior)
    tol = 1e-300  # never reached: every run takes ``steps`` steps
    step = iterative._affine_step(M, b)
    every = iterative.POWER_CHECK_EVERY

    def spmv() -> None:
        for _ in range(steps):
            M @ z0

    def new() -> None:
        iterative._iterate(step, z0, tol=tol, max_iter=steps, history=None, what="power", check_every=every)

    def old() -> None:
        _old_iterate(lambda z: M @ z + b, z0, tol=tol, max_iter=steps)

    times = {f: [] for f in (spmv, new, old)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(repeats):  # interleaved, so that a change of the machine's load hits all three
            for f in times:
                times[f].append(_median_time(f, 1))
    t_spmv, t_new, t_old = (float(np.median(times[f])) for f in (spmv, new, old))
    return {
        "name": f"power step n={side * side}",
        "value": t_new / steps,
        "unit": "s",
        "baseline": t_spmv / steps,
        "ratio": t_spmv / t_new,
        "note": (
            f"step = {t_new / t_spmv:.2f} SpMV (previous loop {t_old / t_spmv:.2f} SpMV, "
            f"{t_old / t_new:.2f}x slower); {steps} steps, medians of {repeats} interleaved"
        ),
    }


def power_rows(sides, steps: int) -> list[dict]:
    return [_power_row(side, steps) for side in sides]


def run(quick: bool = False) -> list[dict]:
    timeout = 1800.0
    if quick:
        return direct_rows([100], 3, timeout) + log_rows([100], timeout) + power_rows([316], 50)
    return (
        direct_rows([100, 316, 1000], 3, timeout)
        + log_rows([316, 600, 1000], timeout)
        + power_rows([316, 1000], 200)
    )


if __name__ == "__main__":  # one subprocess row by hand: python -m benchmarks.bench_solvers WHAT SIDE
    r = measure(sys.argv[1], int(sys.argv[2]))
    r["peak_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(json.dumps(r))

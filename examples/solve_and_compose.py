"""Solve a task on the thesis' four-room grid, compose new tasks zero-shot, and solve where z underflows.

Run it with ``python examples/solve_and_compose.py`` (``--quick`` is accepted by every example; this one is
fast at any budget). It shows, in order:

1. one task ("reach the top-left corner") solved exactly: the desirability ``z``, the optimal controlled
   dynamics ``u(s'|s) ∝ p(s'|s) z(s')`` (Eqn 2.13) and the expected steps to the goal from every state;
2. a task library (every singleton goal, one sparse LU) composing "top-left OR bottom-right" and a
   weighted blend with no new solve (Eqn 3.2), equal to the direct solve to machine precision;
3. a long corridor where ``z`` leaves float64: ``solve`` refuses, ``log_solve`` gives finite ``log z``.
"""

from __future__ import annotations

import argparse

import numpy as np

import hlmdp.domains as D
from hlmdp.solvers import UnderflowError, hitting_times
from hlmdp.tasks import TaskBasis


def steps_map(lm, steps: np.ndarray) -> str:
    """The expected steps of every free cell, as text rows (``#`` a wall)."""
    rows, cols = lm.coords.max(axis=0) + 1
    grid = np.full((rows, cols), "  #", dtype=object)
    for (r, c), t in zip(lm.coords, steps, strict=True):
        grid[r, c] = f"{t:3.0f}"
    return "\n".join(" ".join(row) for row in grid)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny budget (no effect here: it is fast)")
    parser.parse_args(argv)

    # 1. One task. States are interior first; the four-room grid gives each interior state its own
    #    "shadow" boundary state, and a task is the boundary vector q_B (1 at a goal's shadow, 0 elsewhere).
    lm = D.four_rooms()
    corners = lm.meta["corners"]  # interior indices of the four corner cells
    q_tl = lm.goal(corners["TL"])
    z = lm.solve(q_tl)  # (n_states,), z[n_interior:] == q_tl
    U = lm.controlled(z)  # optimal controlled dynamics, CSR, row-stochastic
    steps = hitting_times(U, lm.n_interior)  # expected steps to the goal from each interior state
    print(f"{lm}: Bellman residual {lm.residual(z, q_tl):.1e}")
    # (the goal cell itself shows ~3 steps: its shadow exit is one low-probability passive move, appendix A.1)
    print("expected steps to the top-left corner under the optimal policy:")
    print(steps_map(lm, steps))

    # 2. Composition. Z holds the desirability of every singleton-goal task; any task in their span is
    #    solved by its weights (Eqn 3.2): z_I = Z w for q_B = Q_B w.
    basis = TaskBasis.from_lmdp(lm)
    q_or = lm.goal([corners["TL"], corners["BR"]])
    either = basis.compose(q_or)  # a Composition: z over all states, weights w, task error
    direct = lm.solve(q_or)
    blend = 0.3 * lm.goal(corners["TL"]) + 1.0 * lm.goal(corners["BR"])  # prefer bottom-right
    blended = basis.compose(blend)
    or_error = float(np.max(np.abs(either.z - direct)))
    blend_error = float(np.max(np.abs(blended.z - lm.solve(blend))))
    cell = int(lm.cell_index([(8, 8)])[0])  # a cell in the bottom-right room
    steps_or = hitting_times(lm.controlled(either.z), lm.n_interior)
    print(f"TL OR BR composed without a new solve: max |z - direct| = {or_error:.1e}")
    print(f"0.3 TL + 1.0 BR: max |z - direct| = {blend_error:.1e}")
    print(f"from cell (8, 8): {steps[cell]:.1f} steps to TL alone, {steps_or[cell]:.1f} to TL OR BR")

    # 3. Log space. On a 3000-state corridor z at the far end is below float64's smallest normal number,
    #    so the policy computed from z would be wrong there: solve() raises instead of returning it.
    long = D.corridor(3000)
    goal = long.goal(0)  # reach the leftmost cell
    try:
        long.solve(goal)
        refused = False
    except UnderflowError as err:
        refused = True
        print(f"corridor(3000): solve refused: {str(err).splitlines()[0][:90]}...")
    log_z = long.log_solve(goal)
    finite = bool(np.all(np.isfinite(log_z[: long.n_interior])))
    print(
        f"log_solve: log z from {log_z[: long.n_interior].max():.1f} to {log_z[: long.n_interior].min():.1f}"
    )
    return {
        "residual": lm.residual(z, q_tl),
        "or_error": or_error,
        "blend_error": blend_error,
        "steps_tl": float(steps[cell]),
        "steps_or": float(steps_or[cell]),
        "underflow_refused": refused,
        "log_z_finite": finite,
    }


if __name__ == "__main__":
    main()

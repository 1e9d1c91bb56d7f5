"""Fig 3.1: compositional desirabilities in a 1-D corridor -- concurrent OR, weighted blends, drift.

Settings: ``corridor(n)`` (shadow boundaries of appendix A.1 with ``alpha = 0.1``, ``r_I = -0.1``), two goals at
the shadows of interior cells ``goals`` (0-based). Three panels, each computed by composition from the
two single-goal solutions ``z1``, ``z2`` (:class:`hlmdp.tasks.TaskBasis`), and checked against a direct
solve of the composed task:

* *concurrent*: uniform dynamics, ``q_B = e_a + e_b`` so ``z = z1 + z2`` (OR);
* *blends*: uniform dynamics, ``q_B = w1 e_a + w2 e_b`` for each ``(w1, w2)`` in ``weights``;
* *drift*: the same blends under the thesis' left drift ``LEFT 6/9, STAY 2/9, RIGHT 1/9``
  (``corridor(n, drift=THESIS_DRIFT)``).

No learning, so no z-learning update is involved. Results per panel and blend: ``z`` (interior),
``velocity`` (expected displacement ``E_u[s' - s]`` over interior successors under the optimal controlled
dynamics, the policy's direction), ``split`` (the cell where the policy turns from heading to the left
goal to heading to the right one, i.e. the first cell between the goals with velocity > 0) and
``compose_error`` (``max |composed z - directly solved z|``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np
import scipy.sparse as sp

from hlmdp.domains import THESIS_DRIFT, corridor
from hlmdp.experiment import Config, Experiment, Index, NonEmpty, NonNegative, Range, SettingsError
from hlmdp.experiments.common import pyplot
from hlmdp.tasks import TaskBasis


@dataclass(frozen=True)
class Fig31Config(Config):
    """Corridor length ``n``, the two goal cells ``goals`` (0-based interior) and the blends ``weights``."""

    n: Annotated[int, Range(2)] = 30
    goals: tuple[Index, Index] = (7, 22)
    weights: Annotated[tuple[tuple[NonNegative, NonNegative], ...], NonEmpty] = (
        (1.0, 1.0),
        (1.0, 0.5),
        (1.0, 0.2),
        (0.5, 1.0),
        (0.2, 1.0),
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.goals[0] < self.goals[1] < self.n:
            raise SettingsError(
                f"goals must be two increasing cells in 0..{self.n - 1}, got {list(self.goals)}"
            )


def _velocity(lm, z) -> np.ndarray:
    U = sp.csr_matrix(lm.controlled(z))[: lm.n_interior, : lm.n_interior].tocoo()
    v = np.bincount(U.row, weights=U.data * (U.col - U.row), minlength=lm.n_interior)
    return v


def _panel(lm, goals, weights) -> list[dict]:
    basis = TaskBasis.from_lmdp(lm, list(goals))
    a, b = goals
    out = []
    for w in weights:
        q_B = basis.Q_B @ np.asarray(w, dtype=np.float64)
        comp = basis.compose(q_B)
        z_direct = lm.solve(q_B)
        v = _velocity(lm, comp.z)
        between = np.arange(a + 1, b)
        right = between[v[between] > 0]
        out.append(
            {
                "weights": list(w),
                "z": comp.z[: lm.n_interior],
                "velocity": v,
                "split": int(right[0]) if right.size else None,
                "compose_error": float(np.max(np.abs(comp.z - z_direct))),
            }
        )
    return out


def run(config: Fig31Config, seeds: list[int]) -> dict:
    goals = config.goals
    uniform = corridor(config.n)
    drift = corridor(config.n, drift=THESIS_DRIFT)
    weights = list(config.weights)
    return {
        "goals": list(goals),
        "concurrent": _panel(uniform, goals, [(1.0, 1.0)]) + _panel(uniform, goals, [(1.0, 0.0), (0.0, 1.0)]),
        "blends": _panel(uniform, goals, weights),
        "drift": _panel(drift, goals, weights),
        "drift_probs": list(THESIS_DRIFT),
    }


def plot(record: dict):
    plt = pyplot()
    res = record["results"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True)
    for col, key, title in (
        (0, "concurrent", "Concurrent execution (uniform)"),
        (1, "blends", "Linear composition (uniform)"),
        (2, "drift", "Non-uniform dynamics (L 6/9, S 2/9, R 1/9)"),
    ):
        for entry in res[key]:
            lab = "w=" + ",".join(f"{x:g}" for x in entry["weights"])
            axes[0, col].plot(entry["z"], label=lab)
            axes[1, col].plot(entry["velocity"], label=lab)
        for g in res["goals"]:
            axes[0, col].axvline(g, color="k", lw=0.5, ls=":")
            axes[1, col].axvline(g, color="k", lw=0.5, ls=":")
        axes[1, col].axhline(0, color="k", lw=0.5)
        axes[0, col].set_title(title, fontsize=9)
        axes[0, col].legend(fontsize=6)
        axes[1, col].set_xlabel("corridor cell")
    axes[0, 0].set_ylabel("desirability z")
    axes[1, 0].set_ylabel("E[s' - s] under u")
    fig.tight_layout()
    return fig


FULL = Fig31Config()


def peak_bytes(config: Fig31Config, n_seeds: int) -> float:
    """Estimated peak bytes: the ``n x n`` grid: a few dozen arrays over its ``2 n^2`` states."""
    return 8.0 * 64 * 2 * config.n**2


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_1",
    title="Corridor compositions: concurrent OR, weighted blends, drift",
    thesis="Fig 3.1",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, n=20, goals=(4, 15)),
)

"""Subtask discovery by non-negative matrix factorisation of the task basis (thesis Sec. 3.3, chapter 5).

``Z ~ D W`` with ``Z`` the ``(n_interior, n_tasks)`` task basis, ``D >= 0`` the ``(n_interior, k)`` data
matrix whose columns are the distilled subtasks' desirabilities, and ``W >= 0`` the ``(k, n_tasks)``
weights (Eqn 3.9-3.11).

Contents (every name is importable from :mod:`hlmdp.subtasks`):

* :mod:`hlmdp.subtasks.nmf` -- :class:`SubtaskNMF`, a scikit-learn estimator and transformer (learned
  ``D_``, ``W_``, ``reconstruction_err_``); :func:`warm_nmf_path`, the fits at ``k = k_min..k_max``, each
  warm-started from the one before (monotone); :func:`kl_divergence` (Eqn 3.11); :func:`reweighted_basis`,
  ``Z diag(w)`` for a task distribution.
* :mod:`hlmdp.subtasks.rank` -- rank selection: :func:`error_steps`, :func:`knee`, :func:`spectrum_groups`,
  :func:`gavish_donoho_threshold`, :func:`gavish_donoho_rank`.
* :mod:`hlmdp.subtasks.compare` -- subtask comparison (Sec. 5.3): :func:`state_weights` (Eqn 5.1),
  :func:`instability` (Eqn 5.2), :func:`betweenness` (networkx); :func:`orthogonality`, the
  diagonal-dominance measure of Fig 4.4.
"""

from hlmdp.subtasks.compare import betweenness, instability, orthogonality, state_weights
from hlmdp.subtasks.nmf import SubtaskNMF, kl_divergence, reweighted_basis, warm_nmf_path
from hlmdp.subtasks.rank import (
    error_steps,
    gavish_donoho_rank,
    gavish_donoho_threshold,
    knee,
    spectrum_groups,
)

__all__ = [
    "SubtaskNMF",
    "betweenness",
    "error_steps",
    "gavish_donoho_rank",
    "gavish_donoho_threshold",
    "instability",
    "kl_divergence",
    "knee",
    "orthogonality",
    "reweighted_basis",
    "spectrum_groups",
    "state_weights",
    "warm_nmf_path",
]

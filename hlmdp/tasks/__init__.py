"""Task bases and composition of the offline multitask LMDP (thesis chapter 3).

A *task* is its exponentiated boundary reward ``q_B`` (``(n_boundary,)``). A *task library* (or basis) holds
tasks as the columns of ``Q_B`` (``(n_boundary, n_tasks)``) next to their desirabilities ``Z``
(``(n_interior, n_tasks)``, interior states only). Because the linear Bellman equation is linear in the
boundary, ``q_B = Q_B w  =>  z_I = Z w`` (Eqn 3.2); for a task outside ``span(Q_B)`` the weights are found by
least squares (Eqn 3.3) or by the ``Lambda``-weighted least squares of Eqn 3.6/3.7.

Contents (modules :mod:`~hlmdp.tasks.basis`, :mod:`~hlmdp.tasks.compose`, :mod:`~hlmdp.tasks.boundary`,
:mod:`~hlmdp.tasks.regions`, :mod:`~hlmdp.tasks.chaining`):

* :class:`TaskBasis` -- the library (full singleton-goal basis, any subset of it, or distilled tasks) and
  :meth:`TaskBasis.compose`, returning a :class:`Composition` (``z`` over all states, ``w``, ``error``);
  :func:`log_compose` composes in log space (:func:`signed_log_compose` for weights of any sign, batched;
  :func:`log_columns` the log desirabilities of tasks whose linear solve underflowed).
* :func:`implied_boundary_reward` -- ``z_B = N^{-1} (I - M) z_I`` for any interior desirability.
* :func:`task_basis` -- ``Z = (I - M)^{-1} N``, the desirabilities of every singleton-goal task at once.
* :func:`region_partition` -- connected regions of the interior (graph-Voronoi cells around farthest-point
  landmarks), the tasks of :meth:`TaskBasis.from_regions` (an ``O(n L)`` basis for subtask discovery on
  graphs where the ``n x n`` basis does not fit).
* :func:`and_chain` -- greedy AND-chaining of goals (Sec. 3.4), batched over runs.

The offline multitask agent of Alg. 1 that learns on top of these is :func:`hlmdp.agents.offline_mlmdp`.

Conventions (Eqn 3.4-3.5): ``S = [I | B]``, ``P`` row-stochastic, ``M = diag(q_I) P_II``,
``N = diag(q_I) P_IB``.
"""

from hlmdp.tasks.basis import TaskBasis, task_basis
from hlmdp.tasks.boundary import implied_boundary_reward
from hlmdp.tasks.chaining import ChainResult, and_chain
from hlmdp.tasks.compose import Composition, log_columns, log_compose, signed_log_compose
from hlmdp.tasks.regions import Regions, region_partition

__all__ = [
    "ChainResult",
    "Composition",
    "Regions",
    "TaskBasis",
    "and_chain",
    "implied_boundary_reward",
    "log_columns",
    "log_compose",
    "region_partition",
    "signed_log_compose",
    "task_basis",
]

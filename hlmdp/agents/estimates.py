"""Library estimates and blends of the online agents, and the exact episode length of a controller.

* :func:`library_estimate` -- the library's desirability for one task (Eqn 4.7, then ``z = Z w``, Eqn 3.2);
* :func:`geometric_blend` -- ``z^(1 - lam) z_lib^lam``, the value-space blend of the ``geometric`` weighting;
* :func:`expected_episode_steps` -- the expected steps per episode of a controller ``u ∝ p z`` under the
  experiments' metric (appendix A.4), exact.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import nnls

from hlmdp.agents._stack import FITS, check_choice
from hlmdp.hierarchy import Library
from hlmdp.lmdp import LMDP
from hlmdp.solvers import controlled
from hlmdp.tasks import task_basis

__all__ = ["expected_episode_steps", "geometric_blend", "library_estimate"]


def library_estimate(
    lm: LMDP, library: Library, q_hat_B: ArrayLike, q_T: ArrayLike | None = None, *, fit: str = "plain"
) -> np.ndarray:
    """The library estimate ``z_hl`` of one task (Eqn 4.7 then ``z = Z w``).

    Args:
        lm: the layer the library belongs to.
        library: its :class:`~hlmdp.hierarchy.Library`.
        q_hat_B: ``(n_boundary,)`` boundary-reward estimate.
        q_T: ``(k,)`` subtask rewards, or None to fit the boundary rows only (Eqn 3.3).
        fit: ``"plain"`` / ``"weighted"`` / ``"nnls"`` as in :class:`OnlineMLMDP`.

    Returns:
        ``(n_states,)`` ``[max(Z w, 0); q̂_B]``. With the full library (``Library.from_task_basis``) and
        the true ``q_B`` this is the exact ``z``.
    """
    check_choice("fit", fit, FITS)
    q = lm.check_task(q_hat_B)
    if q.ndim != 1:
        raise ValueError(f"q_hat_B must be one task of shape ({lm.n_boundary},), got {q.shape}")
    rows_A, rows_b = [library.Q], [q]
    if fit == "weighted":
        rows_A, rows_b = [library.Z], [task_basis(lm) @ q]
    if q_T is not None:
        q_T = np.asarray(q_T, dtype=np.float64)
        if q_T.shape != (library.k,):
            raise ValueError(f"q_T must have shape ({library.k},), got {q_T.shape}")
        rows_A.append(np.eye(library.k))
        rows_b.append(q_T)
    A, b = np.vstack(rows_A), np.concatenate(rows_b)
    if fit == "nnls":
        w = nnls(A, b)[0]
    else:
        w = np.linalg.lstsq(A, b, rcond=None)[0]
    return np.concatenate([np.maximum(library.Z @ w, 0.0), q])


def geometric_blend(z: np.ndarray, z_lib: np.ndarray, lam: ArrayLike) -> np.ndarray:
    """``z^(1 - lam) * z_lib^lam`` with ``x^0 = 1`` also at ``x = 0`` (so ``0 * log 0`` is 0, not NaN).

    At ``lam = 1`` (the first epoch of the narrative schedule) a boundary the agent has seen to be a non-goal
    has ``z = 0``; its weight ``1 - lam`` is 0, so the blend there is ``z_lib``, not NaN (a NaN row would
    silently fall back to passive sampling).
    """
    lam = np.asarray(lam, dtype=np.float64)
    keep = 1.0 - lam
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(keep == 0, 0.0, keep * np.log(z))
        b = np.where(lam == 0, 0.0, lam * np.log(z_lib))
    return np.exp(a + b)


def expected_episode_steps(lm: LMDP, z: ArrayLike, q_B: ArrayLike, max_steps: int) -> dict:
    """Expected episode length of the controller ``u ∝ p z`` under the experiments' metric.

    Starts uniform over interior states; an episode ending in a goal boundary (``q_B > 0``) after ``t``
    steps counts ``t``; a non-goal boundary or no boundary within ``max_steps`` counts ``max_steps``
    (appendix A.4). Exact (distribution propagated ``max_steps`` times), no sampling.

    Returns:
        dict with ``mean_steps`` and ``p_goal`` (probability of reaching a goal within ``max_steps``).
    """
    q_B = lm.check_task(q_B)
    U = controlled(lm.P, np.asarray(z, dtype=np.float64)).tocsr()
    n_i = lm.n_interior
    U_II, U_IB = U[:n_i, :n_i].T.tocsr(), U[:n_i, n_i:].T.tocsr()
    goal = q_B > 0
    d = np.full(n_i, 1.0 / n_i)
    total, p_goal = 0.0, 0.0
    for t in range(1, max_steps + 1):
        exits = U_IB @ d
        g = exits[goal].sum()
        total += t * g + max_steps * exits[~goal].sum()
        p_goal += g
        d = U_II @ d
    total += max_steps * d.sum()
    return {"mean_steps": float(total), "p_goal": float(p_goal)}

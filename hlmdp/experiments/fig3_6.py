"""Fig 3.6: reconstruction error of the four-rooms task basis against the number of subtasks k.

Settings: four rooms (appendix A.1.1), full singleton basis ``Z`` (104 x 104). For each ``k`` in ``ks``,
:class:`hlmdp.subtasks.SubtaskNMF` with the thesis' settings (generalised KL loss, multiplicative updates,
``init="nndsvdar"``, ``random_state=0``, ``max_iter``). No learning (no z-learning update involved).

Results: ``k``; ``recon_error`` (scikit-learn's ``reconstruction_err_`` = ``sqrt(2 D_KL)``),
``kl_divergence`` (Eqn 3.11), ``frobenius``; ``n_iter`` of the **warm-started path**
(:func:`hlmdp.subtasks.warm_nmf_path`: the fit at ``k`` starts from the fit at ``k - 1`` plus one new
component, and the independent fit at ``k`` replaces it where that is lower, so the error cannot rise with
``k``, the monotone fall the thesis describes), and the same of the
independent fits (one NMF per ``k`` from the ``nndsvdar`` start, not monotone at ``max_iter = 100``) with the
suffix ``_independent``; the steps of the (monotone) curve
(:func:`hlmdp.subtasks.error_steps`: ranks whose gain beats both neighbours', most prominent first) and
its knee; ``singular_values`` of ``Z``; ``gavish_donoho_threshold`` (``2.858 * median``) and
``gavish_donoho_rank`` (count strictly above); ``spectrum_multiplets`` (exactly degenerate groups,
``rtol=1e-6``) and ``spectrum_clusters`` (groups separated by relative gaps > ``cluster_rtol``);
``monotone`` and the increases where it is not; ``check``: the curve for ``k <= check_k_max`` refitted with
``check_max_iter`` and ``check_tol`` (scikit-learn's default ``tol=1e-4`` would stop the refit early; a sensitivity check of the thesis' 100-iteration budget).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np

from hlmdp import subtasks as st
from hlmdp.domains import four_rooms
from hlmdp.experiment import Config, Count, Experiment, Index, NonEmpty, Positive, Range
from hlmdp.experiments.common import fit_nmf, nmf_bytes, pyplot
from hlmdp.tasks import TaskBasis
from hlmdp.utils import progress


@dataclass(frozen=True)
class Fig36Config(Config):
    """The curve over ``k_min..k_max`` with the NMF's ``max_iter``; ``cluster_rtol`` the gaps that split the
    spectrum; the refit check up to ``check_k_max`` (below 3: none) with ``check_max_iter`` and ``check_tol``."""

    k_min: Count = 1
    k_max: Count = 104
    max_iter: Count = 100
    cluster_rtol: Annotated[
        tuple[Annotated[float, Range(0, 1, lo_open=True, hi_open=True)], ...], NonEmpty
    ] = (0.05, 0.1, 0.15)
    check_k_max: Index = 24
    check_max_iter: Count = 1000
    check_tol: Positive = 1e-6


def _record(ks, fits) -> dict:
    return {
        "k": [int(k) for k in ks],
        "recon_error": [m.reconstruction_err_ for m in fits],
        "kl_divergence": [m.divergence_ for m in fits],
        "frobenius": [m.frobenius_err_ for m in fits],
        "n_iter": [m.n_iter_ for m in fits],
    }


def independent_fits(Z: np.ndarray, ks, max_iter: int, **nmf_options) -> list:
    """One NMF per ``k`` from the thesis' start (``nndsvdar``), each on its own."""
    return [fit_nmf(Z, k, max_iter, **nmf_options) for k in progress(ks, desc="NMF k")]


def fit_curve(Z: np.ndarray, ks, max_iter: int, **nmf_options) -> dict:
    """The independent fits' curve (``k``, ``recon_error``, ``kl_divergence``, ``frobenius``, ``n_iter``)."""
    return _record(ks, independent_fits(Z, ks, max_iter, **nmf_options))


def _increases(ks, err) -> list[dict]:
    inc = np.flatnonzero(np.diff(err) > 0)
    return [{"from_k": ks[i], "to_k": ks[i + 1], "by": float(err[i + 1] - err[i])} for i in inc]


def run(config: Fig36Config, seeds: list[int]) -> dict:
    lm = four_rooms()
    Z = TaskBasis.from_lmdp(lm).Z
    ks = list(range(config.k_min, config.k_max + 1))
    t0 = time.perf_counter()
    fits = independent_fits(Z, ks, config.max_iter)
    indep = _record(ks, fits)
    t1 = time.perf_counter()
    # the monotone path: warm-started from k - 1, or the independent fit at k where that is lower
    out = _record(ks, st.warm_nmf_path(Z, ks, independent=fits, max_iter=config.max_iter))
    out["fit_seconds"] = t1 - t0
    out["warm_fit_seconds"] = time.perf_counter() - t1
    err = np.asarray(out["recon_error"])
    err_ind = np.asarray(indep["recon_error"])
    s = np.linalg.svd(Z, compute_uv=False)
    inc = _increases(ks, err)
    out.update(
        {f"{key}_independent": indep[key] for key in ("recon_error", "kl_divergence", "frobenius", "n_iter")},
        steps=st.error_steps(ks, err),
        knee=st.knee(ks, err),
        gain=(-np.diff(err)).tolist(),
        monotone=not inc,
        increases=inc,
        steps_independent=st.error_steps(ks, err_ind),
        knee_independent=st.knee(ks, err_ind),
        monotone_independent=not _increases(ks, err_ind),
        increases_independent=_increases(ks, err_ind),
        singular_values=s,
        gavish_donoho_threshold=st.gavish_donoho_threshold(Z),
        gavish_donoho_rank=st.gavish_donoho_rank(Z),
        spectrum_multiplets=st.spectrum_groups(s, rtol=1e-6),
        spectrum_clusters={str(r): st.spectrum_groups(s, rtol=r) for r in config.cluster_rtol},
    )
    if config.check_k_max >= 3:
        # Sensitivity: the same curve with a larger NMF budget, to tell steps of Z from unconverged fits.
        kc = list(range(1, config.check_k_max + 1))
        chk = fit_curve(Z, kc, config.check_max_iter, tol=config.check_tol)
        ec = np.asarray(chk["recon_error"])
        out["check"] = {
            "max_iter": config.check_max_iter,
            "tol": config.check_tol,
            "n_iter": chk["n_iter"],
            "k": kc,
            "recon_error": ec,
            "gain": (-np.diff(ec)).tolist(),
            "steps": st.error_steps(kc, ec),
            "monotone": bool(np.all(np.diff(ec) <= 0)),
        }
    return out


def plot(record: dict):
    plt = pyplot()
    r = record["results"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    mi = record["config"]["max_iter"]
    axes[0].plot(r["k"], r["recon_error"], ".-", ms=3, label=f"warm-started path, max_iter={mi}")
    axes[0].plot(
        r["k"], r["recon_error_independent"], ".", ms=3, alpha=0.6, label=f"independent fits, max_iter={mi}"
    )
    if "check" in r:
        axes[0].plot(
            r["check"]["k"], r["check"]["recon_error"], ".-", ms=3, label=f"max_iter={r['check']['max_iter']}"
        )
    axes[0].legend(fontsize=7)
    for k in r["steps"][:3]:
        axes[0].axvline(k, color="r", lw=0.6, ls=":")
    axes[0].set_xlabel("k (subtasks)")
    axes[0].set_ylabel("reconstruction error sqrt(2 KL)")
    axes[0].set_title(f"NMF of Z (steps at k = {r['steps'][:3]}, knee {r['knee']})", fontsize=9)
    s = np.asarray(r["singular_values"])
    axes[1].semilogy(np.arange(1, s.size + 1), s, ".", ms=4)
    axes[1].axhline(r["gavish_donoho_threshold"], color="r", lw=0.8, label="2.858 median")
    axes[1].set_xlabel("index")
    axes[1].set_ylabel("singular value of Z")
    axes[1].set_title(f"spectrum (Gavish-Donoho rank {r['gavish_donoho_rank']})", fontsize=9)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    return fig


FULL = Fig36Config()


def peak_bytes(config: Fig36Config, n_seeds: int) -> float:
    """Estimated peak bytes: the NMF fits up to ``k_max``."""
    return 2 * nmf_bytes(104, 104, max(config.k_max, config.check_k_max))


EXPERIMENT = Experiment(
    peak_bytes=peak_bytes,
    id="fig3_6",
    title="Reconstruction error of the four-rooms task basis vs number of subtasks",
    thesis="Fig 3.6",
    run=run,
    plot=plot,
    config=FULL,
    quick=replace(FULL, k_max=16, check_k_max=0),
)

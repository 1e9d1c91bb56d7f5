"""hierarchy_scaling on --quick: one row per (domain, n, agent) with exactly the documented keys."""

import json

import numpy as np
import pytest

from hlmdp.experiment import find_experiments, run_experiment
from hlmdp.experiments.hierarchy_scaling import four_rooms_grid, ring_of, thesis_sizes

KEYS = {"domain", "n", "agent", "depth", "higher", "mean_steps", "ratio_to_flat"}


def test_quick_rows(tmp_path):
    rec = run_experiment(find_experiments()["hierarchy_scaling"], tmp_path, quick=True)
    rows = rec["results"]["rows"]
    cfg = rec["config"]
    cells = {(r["domain"], r["n"]) for r in rows}
    assert cells == {("ring", 30), ("rooms", 20)}
    for domain, n in cells:
        cell = [r for r in rows if (r["domain"], r["n"]) == (domain, n)]
        flat = [r for r in cell if r["agent"] == "flat"]
        assert len(flat) == 1 and flat[0]["depth"] == 0 and flat[0]["higher"] is None
        assert flat[0]["ratio_to_flat"] == 1.0
        assert {(r["depth"], r["higher"]) for r in cell if r["depth"]} == {
            (d, m) for d in (1, 2) for m in ("exact", "learned")
        }
        for r in cell:
            assert set(r) == KEYS
            assert 0 < r["mean_steps"] <= cfg["cap"] * n
            assert r["ratio_to_flat"] == pytest.approx(r["mean_steps"] / flat[0]["mean_steps"])
    saved = json.loads((tmp_path / "hierarchy_scaling.json").read_text())
    assert saved["results"]["rows"] == rows
    assert (tmp_path / "hierarchy_scaling.png").stat().st_size > 0


def test_thesis_sizes_and_rooms():
    assert thesis_sizes(200, 3, 4) == [66, 22, 7, 2]
    assert thesis_sizes(104, 3, 4) is None  # 104 // 81 = 1: no top layer of 2
    for s, n in ((2, 20), (5, 104), (10, 404)):
        lm = four_rooms_grid(s)
        assert lm.n_interior == n and len(set(lm.meta["tasks"].values())) == 4


def test_refined_ring_family_is_scale_invariant():
    # ring(3n) is ring(n) refined: the optimal desirability decays by the same factor between the same fractions
    # of the ring (to the discretisation), where the thesis family's decays by the same factor per step
    def profile(lm):
        q = lm.goal(lm.meta["tasks"]["Q2"])
        z = lm.solve(q)[: lm.n_interior]
        n = lm.n_interior
        return z[(np.array([0.05, 0.15, 0.3, 0.45]) * n).astype(int)]

    fine, coarse = profile(ring_of(600, "refined")), profile(ring_of(200, "refined"))
    np.testing.assert_allclose(np.diff(np.log(fine)), np.diff(np.log(coarse)), rtol=0.03)
    thesis = profile(ring_of(600, "thesis")) / profile(ring_of(200, "thesis"))
    assert thesis[0] < 1e-50  # the thesis family: three times the steps, the cube of the decay

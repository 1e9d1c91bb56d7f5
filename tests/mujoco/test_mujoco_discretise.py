import warnings

import numpy as np
import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp.mujoco.cache import cache_dir
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.grid import Grid, GridSettings
from hlmdp.mujoco.sampling import DriftWarning


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path))
    return tmp_path


@pytest.fixture(scope="module")
def tiny():
    return build_graph(TINY, tiny_settings(), name="tiny", cache=False, nthread=1)


def test_graph_is_a_shadow_boundary_lmdp_with_stochastic_rows(tiny):
    lm = tiny.lmdp
    assert lm.has_shadow_boundaries
    assert tiny.n == 25 - 3 and lm.n_boundary == tiny.n
    np.testing.assert_allclose(np.asarray(lm.P.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(tiny.counts.sum(axis=1)).ravel(), 16)
    # shadow exit alpha / (1 + alpha) on every interior row (appendix A.1)
    np.testing.assert_allclose(lm.P_IB.diagonal(), 0.1 / 1.1)
    # the blocked cells are x-column 2, y-rows 1..3 and none of them is a state
    assert not tiny.free[2, 1:4].any() and tiny.free[2, 0] and tiny.free[2, 4]
    coords = {tuple(c) for c in lm.coords.tolist()}
    assert (2, 2) not in coords and (0, 0) in coords


def test_samples_are_consistent_with_counts(tiny):
    S = tiny.samples
    assert len(S["cell"]) == tiny.n * 16
    np.testing.assert_array_equal(tiny.locate(S["start"]), S["cell"])
    np.testing.assert_array_equal(tiny.locate(S["end"]), S["next"])
    lo, hi = tiny.group(S["cell"][:5], S["next"][:5])
    np.testing.assert_array_equal(hi - lo, np.asarray(tiny.counts[S["cell"][:5], S["next"][:5]]).ravel())
    # starts keep the mass radius away from walls
    x = S["start"]
    assert np.all(np.abs(x) <= 0.06 - 0.0105 + 1e-12)
    assert not np.any((np.abs(x[:, 0]) < 0.012 + 0.0105 - 1e-12) & (np.abs(x[:, 1]) < 0.036 - 1e-12))


def test_report_and_brake_leave_little_drift(tiny):
    r = tiny.report
    assert r["cells"] == 22 and r["blocked_cells"] == 3
    assert r["drift_max_cells"] < 0.1
    assert 1 <= r["successors_mean"] <= r["successors_max"] <= 22
    assert 0 < r["self_loop_share"] < 1
    assert r["landings_in_walls"] == 0 and r["unreached"] == 0  # the mass never enters the wall box


def test_without_brake_the_drift_check_warns():
    with pytest.warns(DriftWarning, match="drifts"):
        build_graph(TINY, tiny_settings(brake=0, samples=2), name="tiny", cache=False, nthread=1)


def test_same_seed_same_graph_other_seed_other_samples():
    a = build_graph(TINY, tiny_settings(samples=8), name="tiny", cache=False, nthread=2)
    b = build_graph(TINY, tiny_settings(samples=8), name="tiny", cache=False, nthread=1)
    c = build_graph(TINY, tiny_settings(samples=8, seed=1), name="tiny", cache=False, nthread=1)
    assert (a.counts != b.counts).nnz == 0
    for k in a.samples:
        np.testing.assert_array_equal(a.samples[k], b.samples[k])
    assert not np.array_equal(a.samples["ctrl"], c.samples["ctrl"])


def test_cache_round_trip_and_corruption_rebuild(cache):
    s = tiny_settings(samples=8)
    a = build_graph(TINY, s, name="tiny", nthread=1)
    assert not a.from_cache
    files = list(cache_dir().glob("tiny-*.npz"))
    assert len(files) == 1 and str(cache) in str(files[0])
    b = build_graph(TINY, s, name="tiny", nthread=1)
    assert b.from_cache and b.key == a.key
    assert (a.counts != b.counts).nnz == 0
    np.testing.assert_array_equal(a.samples["ctrl"], b.samples["ctrl"])
    np.testing.assert_allclose(a.lmdp.P.toarray(), b.lmdp.P.toarray())
    # a truncated (corrupt) file is rebuilt, not trusted, and rewritten
    files[0].write_bytes(files[0].read_bytes()[:100])
    with pytest.warns(UserWarning, match="unusable"):
        c = build_graph(TINY, s, name="tiny", nthread=1)
    assert not c.from_cache and (a.counts != c.counts).nnz == 0
    assert build_graph(TINY, s, name="tiny", nthread=1).from_cache
    # other settings or another model give another key (a stale cache is never picked up)
    d = build_graph(TINY, tiny_settings(samples=8, hold=9), name="tiny", nthread=1)
    e = build_graph(TINY.replace('damping="3"', 'damping="3.5"'), s, name="tiny", nthread=1)
    assert len({a.key, d.key, e.key}) == 3 and not d.from_cache and not e.from_cache
    # comments and formatting do not change the compiled model, so not the key
    f = build_graph(TINY.replace("<worldbody>", "<!-- c -->\n  <worldbody>"), s, name="tiny", nthread=1)
    assert f.key == a.key and f.from_cache


def test_cache_with_tampered_counts_is_rebuilt(cache):
    s = tiny_settings(samples=4)
    build_graph(TINY, s, name="tiny", nthread=1)
    (path,) = cache_dir().glob("tiny-*.npz")
    with np.load(path) as f:
        arrays = dict(f)
    arrays["counts_val"] = arrays["counts_val"] + 1
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.warns(UserWarning, match="unusable.*sum to the number of samples"):
        g = build_graph(TINY, s, name="tiny", nthread=1)
    assert not g.from_cache


def test_wall_landings_remap_to_the_nearest_free_cell(tiny):
    # (0.005, 0.0) is inside the middle wall (cell x=2, y=2), nearest free face is x-cell 3
    cell, in_wall, outside = tiny.space.locate(np.array([[0.005, 0.0], [-0.005, 0.001], [0.1, 0.0]]))
    assert in_wall.tolist() == [True, True, False] and outside.tolist() == [False, False, True]
    assert tiny.lmdp.coords[cell[0]].tolist() == [3, 2]
    assert tiny.lmdp.coords[cell[1]].tolist() == [1, 2]
    assert tiny.lmdp.coords[cell[2]].tolist() == [4, 2]


def test_grid_wraps_unlimited_hinges():
    g = Grid(GridSettings(cells=(4, 2), lo=(-np.pi, -1), hi=(np.pi, 1), wrap=(True, False)))
    m, out = g.multi(np.array([[np.pi + 0.1, 0.5], [-np.pi - 0.1, -0.5], [0.0, 1.5]]))
    assert m.tolist() == [[0, 1], [3, 0], [2, 1]] and out.tolist() == [False, False, True]
    np.testing.assert_allclose(g.delta(np.array([[3.1, 0]]), np.array([[-3.1, 0]])), [[6.2 - 2 * np.pi, 0]])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"cells": (5,)}, "one entry per dimension"),
        ({"cells": (5, 0)}, "cells must all be >= 1"),
        ({"lo": (0.1, -0.06)}, "dimension 0: need finite lo < hi"),
        ({"hold": 0}, "hold must be an integer >= 1"),
        ({"brake": -1}, "brake must be an integer >= 0"),
        ({"samples": 2.5}, "samples must be an integer"),
        ({"alpha": 0}, "alpha must be > 0"),
        ({"cost": -1}, "cost must be >= 0"),
        ({"margin": 0.02}, "margin must be in"),
    ],
)
def test_bad_settings_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        tiny_settings(**kw)


def test_bad_models_raise():
    with pytest.raises(ValueError, match="could not compile"):
        build_graph("<mujoco><worldbody><body><geom/></body></worldbody>", tiny_settings(), cache=False)
    with pytest.raises(ValueError, match=r"malformed|could not compile"):
        build_graph("<mujoco><worldbody>", tiny_settings(), cache=False)
    with pytest.raises(ValueError, match="grid has 3 dimensions but the model has nq=2"):
        build_graph(TINY, tiny_settings(cells=(5, 5, 2), lo=(-0.06,) * 3, hi=(0.06,) * 3), cache=False)
    no_range = TINY.replace('ctrlrange="-1 1" ctrllimited="true"', 'ctrllimited="false"')
    with pytest.raises(ValueError, match="actuator 0 has no control range; set ctrlrange"):
        build_graph(no_range, tiny_settings(), cache=False)
    with pytest.raises(TypeError, match="settings must be"):
        build_graph(TINY, {"cells": (5, 5)}, cache=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        everywhere = TINY.replace('size=".012 .036 .02"', 'size=".2 .2 .02"')
        with pytest.raises(ValueError, match="every cell of the grid is blocked"):
            build_graph(everywhere, tiny_settings(), cache=False)


def test_scene_overrides_are_checked():
    from hlmdp.mujoco.scenes import scene

    s = scene("reacher2").settings(samples=8)
    assert s.samples == 8 and s.wrap == (True, False) and s.cells == (24, 24)
    with pytest.raises(ValueError, match=r"unknown discretisation setting\(s\) \['smaples'\]"):
        scene("reacher2").settings(smaples=8)

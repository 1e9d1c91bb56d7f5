"""Warped grids (GridSettings.warp): cells denser about a focus, the same grid arithmetic through two maps."""

import numpy as np
import pytest
from mujoco_models import PENDULUM

from hlmdp.mujoco.cache import cache_key
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.grid import Grid, GridSettings


def warped(**kw):
    base = dict(
        cells=(25, 16), lo=(-np.pi, -8.0), hi=(np.pi, 10.0), wrap=(True, False), hold=3, brake=0,
        samples=8, phase=True, chunk=64, warp=(2.0, 1.5), focus=(0.0, 1.0),
    )  # fmt: skip
    return GridSettings(**(base | kw))


def test_coord_and_point_are_inverse_and_edges_follow_the_rule():
    g = Grid(warped())
    x = np.random.default_rng(0).uniform(g.lo, g.hi, size=(500, 2))
    np.testing.assert_allclose(g.point(g.coord(x)), x, atol=1e-12)
    for k, (c, gk, f) in enumerate(zip(g.cells, g.warp, g.focus, strict=True)):
        e = g.edges(k)
        assert e[0] == pytest.approx(g.lo[k]) and e[-1] == pytest.approx(g.hi[k])
        t = g.coord(np.stack([e, e], axis=1))[:, k]  # a wrapping dimension's hi is its lo again
        np.testing.assert_allclose(t, np.arange(c + 1) % (c if g.wrap[k] else c + 1), atol=1e-9)
        u = np.linspace(-1, 1, c + 1)  # the documented rule
        s = np.sign(u) * np.abs(u) ** gk
        np.testing.assert_allclose(e, f + np.where(s >= 0, g.hi[k] - f, f - g.lo[k]) * s, atol=1e-12)
        w = np.diff(e)
        assert np.all(w > 0) and w.min() < (g.hi[k] - g.lo[k]) / c < w.max()  # denser at the focus
        assert w[g.multi(g.focus[None])[0][0, k]] == pytest.approx(w.min())  # the narrowest cell holds it


def test_cells_of_points_match_the_edges_and_wrap():
    g = Grid(warped())
    rng = np.random.default_rng(1)
    x = rng.uniform([-3 * np.pi, -8.0], [3 * np.pi, 10.0], size=(2000, 2))
    multi, outside = g.multi(x)
    folded = np.mod(x[:, 0] + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_array_equal(multi[:, 0], np.searchsorted(g.edges(0), folded, side="right") - 1)
    np.testing.assert_array_equal(multi[:, 1], np.searchsorted(g.edges(1), x[:, 1], side="right") - 1)
    assert not outside.any()
    assert g.multi(np.array([[0.0, 10.5], [0.0, -9.0]]))[1].all()  # beyond a velocity bound: outside


def test_unwarped_settings_keep_their_cache_key_and_warps_enter_it():
    plain = warped(warp=None, focus=None)
    assert "warp" not in plain.as_dict() and "focus" not in plain.as_dict()
    keys = {
        cache_key(PENDULUM, s) for s in (plain, warped(), warped(warp=(2.0, 1.2)), warped(focus=(0.0, 0.5)))
    }
    assert len(keys) == 4


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(warp=(0.5, 1.5)), "exponents must be finite and >= 1"),
        (dict(warp=(2.0,)), "one entry per dimension"),
        (dict(focus=(0.0, 10.0)), "must lie inside"),
        (dict(warp=None), "give warp too"),
    ],
)
def test_bad_warps(kw, match):
    with pytest.raises(ValueError, match=match):
        warped(**kw)


def test_warped_graph_starts_in_their_cells_and_interpolation_hits_the_nodes():
    g = build_graph(PENDULUM, warped(), name="tiny_warped", cache=False, nthread=1)
    S = g.samples
    first = np.repeat(np.arange(g.n), g.settings.samples)  # cell-major starts
    np.testing.assert_array_equal(g.locate(S["start"]), first)
    lo, hi = g.space.box_lo, g.space.box_hi
    assert np.all(hi - lo > 0) and np.ptp((hi - lo)[:, 1]) > 0.5  # cells of different widths
    np.testing.assert_array_equal(g.locate(S["end"]), S["next"])
    log_z = np.random.default_rng(2).normal(size=g.n)
    np.testing.assert_allclose(g.interpolated_log_z(log_z, g.centres), log_z, atol=1e-9)

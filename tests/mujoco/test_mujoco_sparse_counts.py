"""Sparse, chunked counts: the same graph, bit for bit, as one global COO build of all the samples."""

import hashlib

import mujoco
import numpy as np
import pytest
import scipy.sparse as sp
from mujoco_models import TINY, tiny_settings

from hlmdp.mujoco.cache import FORMAT_VERSION, cache_key, cache_path, load_graph
from hlmdp.mujoco.cells import CellSpace, cell_space
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.graph import assemble, count_part, sample_and_count
from hlmdp.mujoco.mjcf import compile_xml
from hlmdp.mujoco.sampling import chunks, sample_chunk

# SHA-256 of the tiny graph (samples=8, chunk=4, seed 0) built by the global-COO builder before the
# counts were accumulated per chunk: CSR counts and P (indptr, indices, data) and the five sample arrays.
GLOBAL_COO_DIGEST = "ff1cb6478a63a4a62dd71e342b3492f6d9018b7d92e2ae724b6babe930691ad3"
GLOBAL_COO_MUJOCO = "4.0.1"  # physics of another MuJoCo version differs in the last bits


def settings():
    return tiny_settings(samples=8, chunk=4)


def digest(g) -> str:
    c, P = g.counts.tocsr(), g.lmdp.P.tocsr()
    arrays = {"c_indptr": c.indptr, "c_indices": c.indices, "c_data": c.data}
    arrays |= {"P_indptr": P.indptr, "P_indices": P.indices, "P_data": P.data}
    arrays |= {f"s_{k}": v for k, v in g.samples.items()}
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(str(arrays[k].dtype).encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def global_coo(parts, s, space):
    """The previous builder: concatenate every chunk, one COO matrix of all samples, one global sort."""
    n, M = space.n, s.samples
    end = np.concatenate([p["end"] for p in parts])
    ctrl = np.concatenate([p["ctrl"] for p in parts])
    cell = np.repeat(np.arange(n), M)
    nxt, _, _ = space.locate(end)
    counts = sp.csr_matrix((np.ones(n * M), (cell, nxt)), shape=(n, n))
    counts.sum_duplicates()
    order = np.lexsort((nxt, cell))
    return counts, {"cell": cell[order].astype(np.int32), "next": nxt[order].astype(np.int32)}, ctrl[order]


def assert_same_csr(a, b):
    for k in ("indptr", "indices", "data"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype, k
        np.testing.assert_array_equal(x, y)


@pytest.mark.skipif(mujoco.__version__ != GLOBAL_COO_MUJOCO, reason="digest recorded with MuJoCo 4.0.1")
def test_sparse_builder_reproduces_the_recorded_global_coo_graph():
    g = build_graph(TINY, settings(), name="tiny", cache=False, nthread=1)
    assert digest(g) == GLOBAL_COO_DIGEST
    assert g.report["cells"] == 22 and g.report["successors_max"] == 7 and g.report["chunks"] == 6
    assert g.report["self_loop_share"] == 0.19886363636363635  # the recorded report, to the last bit


def test_sparse_builder_equals_one_global_coo_build():
    s = settings()
    lay = cell_space(TINY, s)
    parts = [sample_chunk(c) for c in chunks(TINY, s, len(lay.box_lo), nthread=1)]
    counts, order, ctrl = global_coo(parts, s, lay)
    for given in (parts, [sample_and_count(c) for c in chunks(TINY, s, len(lay.box_lo), nthread=1)]):
        g = assemble(given, space=lay, xml=TINY, name="tiny", key="k")
        assert_same_csr(g.counts, counts)
        np.testing.assert_array_equal(g.samples["cell"], order["cell"])
        np.testing.assert_array_equal(g.samples["next"], order["next"])
        np.testing.assert_array_equal(g.samples["ctrl"], ctrl)


def test_a_counted_part_holds_only_its_own_cells():
    s = settings()
    lay = cell_space(TINY, s)
    c = chunks(TINY, s, len(lay.box_lo), nthread=1)[1]  # cells 4..7
    part = sample_and_count(c)
    assert set(np.unique(part["cell"])) == {4, 5, 6, 7} and set(np.unique(part["rows"])) == {4, 5, 6, 7}
    assert part["vals"].sum() == 4 * 8 and np.all(np.diff(part["rows"] * 22 + part["cols"]) > 0)
    assert count_part(part, first=4, space=lay) is part  # already counted
    with pytest.raises(ValueError, match=r"does not fit cells \[20, 22\) x 8"):
        count_part(sample_chunk(c), first=20, space=lay)
    with pytest.raises(ValueError, match="the parts cover 4 cells, the grid has 22"):
        assemble([part], space=lay, xml=TINY, name="tiny", key="k")


def test_cache_written_by_the_sparse_builder_loads_the_same_graph(tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path))
    s = settings()
    a = build_graph(TINY, s, name="tiny", nthread=1)
    key = cache_key(TINY, s)
    b = load_graph(cache_path("tiny", key), key, CellSpace(compile_xml(TINY), s), TINY, "tiny")
    assert FORMAT_VERSION == 1  # the arrays are the same as before, so the format and old caches stay valid
    assert b.from_cache and digest(a) == digest(b)

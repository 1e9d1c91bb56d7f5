"""A policy build compiles each distinct MJCF model once and builds one grid, cold and warm (cached graph)."""

import collections

import mujoco
import pytest

import hlmdp  # noqa: F401 - registers the ids
import hlmdp.mujoco.grid as grid_module
from hlmdp.policies import MuJoCoLMDPPolicy


@pytest.fixture
def calls(monkeypatch):
    """Counts of ``MjModel.from_xml_string``, ``MjSpec.compile`` and ``Grid.__init__`` calls."""
    n = collections.Counter()

    def counting(name, fn):
        def wrapped(*args, **kw):
            n[name] += 1
            return fn(*args, **kw)

        return wrapped

    monkeypatch.setattr(mujoco.MjModel, "from_xml_string", counting("xml", mujoco.MjModel.from_xml_string))
    monkeypatch.setattr(mujoco.MjSpec, "compile", counting("spec", mujoco.MjSpec.compile))
    monkeypatch.setattr(grid_module.Grid, "__init__", counting("grid", grid_module.Grid.__init__))
    return n


def test_dm_control_policy_compiles_each_model_once(tmp_path, monkeypatch, calls):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path))
    for cold in (True, False):
        calls.clear()
        pol = MuJoCoLMDPPolicy.for_env("hlmdp/DMC-reacher-easy-v0")
        assert pol.graph.from_cache is not cold
        # two distinct models: the env's physics (dm_control compiles it) and the graph's sampling model
        # (compiled once, for the model and the cache key together); one grid of cells
        assert dict(calls) == {"xml": 1, "spec": 1, "grid": 1}, ("cold" if cold else "warm", dict(calls))
        assert pol.model is pol.graph.model is pol.graph.space.model
        pol.close()

"""Fixtures shared by the MuJoCo tests."""

import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp.mujoco.discretise import build_graph


@pytest.fixture(scope="session")
def tiny_graph():
    """The tiny point-mass graph at 32 samples per cell (built once per session; never written to)."""
    return build_graph(TINY, tiny_settings(samples=32), name="tiny", cache=False, nthread=1)

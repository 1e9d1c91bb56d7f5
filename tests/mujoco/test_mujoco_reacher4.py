"""The four-link reacher: a 4-D joint grid, its kinematics, and a coarse graph that brakes to rest."""

import mujoco
import numpy as np
import pytest

from hlmdp.mujoco.discretise import discretise
from hlmdp.mujoco.sampling import DRIFT_TOL
from hlmdp.mujoco.scenes import fingertip, load_model, scene
from hlmdp.solvers import UnderflowError


def test_reacher4_is_a_four_link_planar_chain_of_the_reachers_reach():
    s = scene("reacher4")
    m = load_model("reacher4", render=False)
    assert m.nq == m.nv == m.nu == 4 and s.cells == (16, 16, 16, 16)
    assert s.wrap == (True, False, False, False) and set(s.tasks) == {"target", "target_b"}
    np.testing.assert_allclose(np.degrees(m.jnt_range[1:]), [[-150, 150]] * 3)
    assert fingertip(m, np.zeros((1, 4)))[0] == pytest.approx([0.22, 0.0])  # reach as dm_control's reacher
    d = mujoco.MjData(m)
    q = np.random.default_rng(0).uniform(-2.5, 2.5, size=(10, 4))
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")
    for qi, tip in zip(q, fingertip(m, q), strict=True):
        d.qpos[:] = qi
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(tip, d.xpos[b, :2], atol=1e-12)


def test_reacher4_coarse_graph_brakes_to_rest_and_reaches_the_target():
    g = discretise("reacher4", cache=False, nthread=1, cells=(4, 4, 4, 4), samples=4)
    assert g.n == 256 and g.report["drift_max_cells"] < DRIFT_TOL
    rows = np.asarray(g.counts.sum(axis=1)).ravel()
    assert np.all(rows == 4)
    q = g.region_goal(scene("reacher4").tasks["target"])
    # On this coarse graph z underflows float64 at a few far cells (the solver says so): solve in log space.
    with pytest.raises(UnderflowError, match="log_solve"):
        g.lmdp.solve(q)
    log_z = g.lmdp.log_solve(q)
    z = np.exp(log_z)
    assert g.lmdp.residual(log_z, q, log=True) < 1e-8
    assert (z[: g.n] > 1e-300).mean() > 0.5  # most cells reach the target

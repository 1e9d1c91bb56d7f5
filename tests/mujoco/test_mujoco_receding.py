"""The receding executor, interpolated log z, the local PD controller, replay's local draw, target's
verified look-ahead and planning on log z, on the tiny point-mass scene."""

import mujoco
import numpy as np
import pytest

from hlmdp.desirability import Desirability
from hlmdp.mujoco.control import JacobianPD
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import ExecutorOptions, choose_controls, receding_candidates
from hlmdp.mujoco.scenes import BoxRegion, DiscRegion
from hlmdp.mujoco.simulator import Simulator

GOAL = BoxRegion((0.036, 0.036), (0.06, 0.06), "top-right cell")


@pytest.fixture(scope="module")
def setup(tiny_graph):
    g = tiny_graph
    task = g.solve(GOAL)
    starts = random_starts(g, 12, exclude=GOAL, seed=3)
    return g, task, starts


def test_interpolated_log_z_meets_cell_values_and_interpolates(setup):
    g, task, _ = setup
    with np.errstate(divide="ignore"):
        lz = np.log(task.z)
    c = g.centres
    np.testing.assert_allclose(g.interpolated_log_z(lz, c), lz[: g.n], atol=1e-12)
    # halfway between two free neighbours along x: the mean of their log z
    i, j = next((i, j) for i in range(g.n) for j in range(g.n) if np.allclose(c[j] - c[i], [0.024, 0]))
    mid = (c[i] + c[j]) / 2
    assert g.interpolated_log_z(lz, mid[None])[0] == pytest.approx((lz[i] + lz[j]) / 2)
    # beyond the outer centres the value clamps; blocked cells take the lowest finite value
    far = c[i] + np.array([-1.0, 0.0])
    assert np.isfinite(g.interpolated_log_z(lz, far[None])[0])


def test_receding_takes_the_best_interpolated_landing(setup):
    g, z, starts = setup
    with Simulator(g.model, nthread=1) as sim:
        states = sim.states_at(starts, np.full((len(starts), 2), 0.05))  # moving states
        receding = ExecutorOptions("receding", n_candidates=5)
        ctrl, intended = choose_controls(g, z, states, receding, rng=np.random.default_rng(4), sim=sim)
        assert np.all(intended == -1)
        cand = receding_candidates(g.model.actuator_ctrlrange, 5, np.random.default_rng(4), len(starts))
        assert cand.shape == (len(starts), 9 + 5, 2)
        C = cand.shape[1]
        fk = sim.macro(np.repeat(states, C, 0), cand.reshape(-1, 2), 10, 15)
        with np.errstate(divide="ignore"):
            score = g.interpolated_log_z(np.log(z.z), fk[:, sim.qpos]).reshape(len(starts), C)
        np.testing.assert_array_equal(ctrl, cand[np.arange(len(starts)), score.argmax(axis=1)])
    m = execute(g, z, GOAL, starts, "receding", seed=0).metrics()
    assert m["success"] == 1.0


def test_local_replay_draws_recorded_samples_near_the_state(setup):
    g, z, starts = setup
    S = g.samples
    with Simulator(g.model, nthread=1) as sim:
        states = sim.states_at(starts)
        s = g.locate(starts)
        one = ExecutorOptions("replay", neighbours=1)
        ctrl, intended = choose_controls(g, z, states, one, rng=np.random.default_rng(0))
        for j in range(len(s)):
            a, b = g.cell_start[s[j]], g.cell_start[s[j] + 1]
            i = a + np.argmin(np.linalg.norm(S["start"][a:b] - starts[j], axis=1))  # k = 1: the nearest
            np.testing.assert_array_equal(ctrl[j], S["ctrl"][i])
            assert intended[j] == S["next"][i]
        ctrl, intended = choose_controls(
            g, z, states, ExecutorOptions("replay"), rng=np.random.default_rng(0)
        )
        for j in range(len(s)):  # k = 16: a recorded control of the cell whose landing is the intent
            lo, hi = g.group(s[j : j + 1], intended[j : j + 1])
            assert any(np.array_equal(ctrl[j], c) for c in S["ctrl"][lo[0] : hi[0]])
    with pytest.raises(ValueError, match="neighbours must be an integer >= 1"):
        ExecutorOptions("replay", neighbours=0)


def test_verified_target_stays_in_the_graph(setup):
    g, z, starts = setup
    counts = g.counts.tocsr()
    with Simulator(g.model, nthread=1) as sim:
        states = sim.states_at(starts)
        target = ExecutorOptions("target")
        ctrl, _ = choose_controls(g, z, states, target, rng=np.random.default_rng(0), sim=sim)
        land = g.locate(sim.macro(states, ctrl, 10, 15)[:, sim.qpos])
        assert np.all(np.asarray(counts[g.locate(starts), land]).ravel() > 0)
        with pytest.raises(ValueError, match="verify=True needs a Simulator"):
            choose_controls(g, z, states, target, rng=np.random.default_rng(0))
        with pytest.raises(TypeError, match="verify must be a bool"):
            ExecutorOptions("target", verify=1)
    m = execute(g, z, GOAL, starts, "target", seed=0).metrics()
    assert m["in_graph"] == 1.0 and m["success"] == 1.0


@pytest.mark.parametrize("executor", ["greedy", "resample", "target", "replay", "receding"])
def test_log_z_plans_like_z(setup, executor):
    g, z, starts = setup
    with np.errstate(divide="ignore"):
        lz = np.log(z.z)
    a = execute(g, z, GOAL, starts, executor, seed=5, max_steps=30)
    b = execute(g, Desirability.from_log_z(g.lmdp, lz), GOAL, starts, executor, seed=5, max_steps=30)
    if executor in ("greedy", "receding"):  # the same ranking: identical episodes
        np.testing.assert_array_equal(a.to_cell, b.to_cell)
    assert b.metrics()["success"] >= 0.9
    # z that underflows to 0 beyond float64 still plans when given in log space (shift by -1000)
    c = execute(g, Desirability.from_log_z(g.lmdp, lz - 1000.0), GOAL, starts, executor, seed=5, max_steps=30)
    if executor in ("greedy", "receding"):
        np.testing.assert_array_equal(a.to_cell, c.to_cell)
    with pytest.raises(ValueError, match="log_z has NaN"):
        execute(g, Desirability.from_log_z(g.lmdp, np.full_like(lz, np.nan)), GOAL, starts, executor)


def test_local_hold_converges_and_stays(setup):
    g, _, _ = setup
    hold = JacobianPD(g.model, "mass", kp=4.0, kd=0.4, near=0.08)
    d = mujoco.MjData(g.model)
    d.qpos[:] = (-0.045, 0.03)  # left of the middle wall, as the target
    target = np.array([-0.03, -0.02])
    assert hold.active(d.qpos, target)
    for _ in range(300):
        d.ctrl[:] = hold.control(d.qpos.copy(), d.qvel.copy(), target)
        mujoco.mj_step(g.model, d)
    assert np.linalg.norm(d.qpos - target) < 2e-3
    assert np.abs(hold.control(target, np.zeros(2), target)).max() < 1e-12  # no buzzing at the target
    assert not hold.active(np.array([-0.06, 0.06]), target)
    with pytest.raises(ValueError, match="no body 'arm'"):
        JacobianPD(g.model, "arm", kp=1.0, kd=0.1, near=0.05)
    with pytest.raises(ValueError, match="near must be > 0"):
        JacobianPD(g.model, "mass", kp=1.0, kd=0.1, near=0.0)


def test_disc_region_finds_the_cell_of_a_small_disc(setup):
    g, _, _ = setup
    disc = DiscRegion((0.029, 0.044), 0.002)  # inside one cell, containing none of its corners
    cells = g.region_cells(disc)
    assert cells.tolist() == g.locate(np.array([[0.029, 0.044]])).tolist()
    assert disc.contains(g.model, np.array([[0.0295, 0.044], [0.0, 0.0]])).tolist() == [True, False]

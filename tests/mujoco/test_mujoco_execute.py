import numpy as np
import pytest

from hlmdp.desirability import Desirability
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import EXECUTORS, ExecutorOptions, _sample_rows, choose_controls
from hlmdp.mujoco.scenes import BoxRegion
from hlmdp.mujoco.simulator import Simulator

GOAL = BoxRegion((0.036, 0.036), (0.06, 0.06), "top-right cell")


def opts(executor, K=16, **kw):
    return ExecutorOptions(executor, n_candidates=K, **kw)


@pytest.fixture(scope="module")
def setup(tiny_graph):
    g = tiny_graph
    cells = g.region_cells(GOAL)
    task = g.solve(GOAL)
    starts = random_starts(g, 12, exclude=GOAL, seed=3)
    return g, cells, task, starts


def test_region_cells_and_starts(setup):
    g, cells, _, starts = setup
    assert g.lmdp.coords[cells].tolist() == [[4, 4]]
    assert not GOAL.contains(g.model, starts).any()
    assert np.all(g.free.ravel()[g.flat[g.locate(starts)]])


@pytest.mark.parametrize("executor", ["resample", "greedy", "target", "replay"])
def test_executors_reach_the_goal_on_a_tiny_scene(setup, executor):
    g, _, z, starts = setup
    ep = execute(g, z, GOAL, starts, opts(executor, 8), max_steps=60, seed=0, nthread=1)
    m = ep.metrics()
    assert m["success"] >= 0.9, m
    # success is judged on the true state: every successful episode ends inside the region
    assert m["in_graph"] >= 0.9
    if executor in ("target", "replay"):
        assert m["fidelity"] is not None and m["fidelity"] >= 0.5
    else:
        assert m["fidelity"] is None
    assert m["seconds"] == pytest.approx(m["steps"] * 25 * 0.02)


def test_greedy_beats_random(setup):
    g, cells, z, starts = setup
    greedy = execute(g, z, GOAL, starts, opts("greedy", 8), max_steps=60, seed=0, nthread=1).metrics()
    rand = execute(g, None, GOAL, starts, "random", max_steps=60, seed=0, nthread=1).metrics()
    assert greedy["success"] >= rand["success"]
    steps_rand = rand["steps"] if rand["steps"] is not None else np.inf
    assert greedy["steps"] < steps_rand
    pred_u = g.predicted_steps(z, cells, g.locate(starts))
    pred_p = g.predicted_steps(None, cells, g.locate(starts))
    assert np.all(pred_u > 0) and np.all(pred_u < pred_p)


def test_recorded_trajectories_end_in_the_goal(setup):
    g, _, z, starts = setup
    ep = execute(g, z, GOAL, starts, opts("greedy", 8), max_steps=60, record=2, seed=0, nthread=1)
    assert len(ep.trajectories) == 2
    for i, tr in enumerate(ep.trajectories):
        assert tr.shape == (ep.steps[i] * 25 + 1, 2)
        np.testing.assert_allclose(tr[0], starts[i])
        assert GOAL.contains(g.model, tr[-1:])[0] == ep.success[i]


def test_execution_is_deterministic_under_a_seed(setup):
    g, _, z, starts = setup
    for ex in EXECUTORS:
        a = execute(g, z, GOAL, starts, opts(ex, 4), max_steps=10, seed=5, nthread=2)
        b = execute(g, z, GOAL, starts, opts(ex, 4), max_steps=10, seed=5, nthread=1)
        np.testing.assert_array_equal(a.to_cell, b.to_cell)
        np.testing.assert_array_equal(a.steps, b.steps)


def test_sample_rows_follows_the_row_distribution():
    import scipy.sparse as sp

    U = sp.csr_matrix(np.array([[0.2, 0.8, 0.0], [0.0, 0.0, 1.0], [0.5, 0.25, 0.25]]))
    rng = np.random.default_rng(0)
    rows = np.repeat([0, 1, 2], 20000)
    cols = _sample_rows(U, rows, rng)
    freq = np.array([np.bincount(cols[rows == r], minlength=3) / 20000 for r in range(3)])
    np.testing.assert_allclose(freq, U.toarray(), atol=0.01)


def test_bad_arguments_raise(setup):
    g, _, z, starts = setup
    with pytest.raises(ValueError, match="unknown executor 'fast'"):
        execute(g, z, GOAL, starts, "fast")
    with pytest.raises(ValueError, match="needs the task's desirability z"):
        execute(g, None, GOAL, starts, "greedy")
    with pytest.raises(ValueError, match=r"z must have shape \(n_states=44,\)"):
        execute(g, Desirability.from_z(g.lmdp, z.z[:10]), GOAL, starts, "target")
    with pytest.raises(ValueError, match=r"starts must have shape \(E, nq=2\)"):
        execute(g, z, GOAL, np.zeros((3, 3)), "target")
    with pytest.raises(ValueError, match="n_candidates must be an integer >= 1"):
        execute(g, z, GOAL, starts, opts("resample", 0))
    with pytest.raises(ValueError, match="covers no free cell"):
        g.region_cells(BoxRegion((1.0, 1.0), (2.0, 2.0)))


def test_choose_controls_decisions(setup):
    g, _, task, starts = setup
    z = task.z
    cr = g.model.actuator_ctrlrange
    counts = g.counts.tocsr()
    with Simulator(g.model, nthread=1) as sim:
        states = sim.states_at(starts)
        s = g.locate(starts)
        # target / replay without their default look-ahead check and local draw: the stored pair's control
        kw = {"verify": False, "neighbours": None}
        for ex in EXECUTORS:
            ctrl, intended = choose_controls(
                g, task, states, opts(ex, 8, **kw), rng=np.random.default_rng(1), sim=sim
            )
            again, _ = choose_controls(
                g, task, states, opts(ex, 8, **kw), rng=np.random.default_rng(1), sim=sim
            )
            np.testing.assert_array_equal(ctrl, again)
            assert ctrl.shape == (len(starts), 2) and intended.shape == (len(starts),)
            assert np.all((ctrl >= cr[:, 0]) & (ctrl <= cr[:, 1]))
            if ex in ("target", "replay"):
                # the intended cell is a sampled successor, and the control one recorded for s -> intended
                assert np.all(np.asarray(counts[s, intended]).ravel() > 0)
                lo, hi = g.group(s, intended)
                for j in range(len(s)):
                    assert any(np.array_equal(ctrl[j], c) for c in g.samples["ctrl"][lo[j] : hi[j]])
            else:
                assert np.all(intended == -1)
        # greedy: the chosen control lands in a cell at least as desirable as any other well-sampled
        # successor among the same K looked-ahead samples (the K draws are the first rng draws)
        K = 8
        ctrl, _ = choose_controls(g, task, states, opts("greedy", K), rng=np.random.default_rng(2), sim=sim)
        ck = np.random.default_rng(2).uniform(cr[:, 0], cr[:, 1], size=(len(s), K, 2))
        land = g.locate(sim.macro(np.repeat(states, K, 0), ck.reshape(-1, 2), 10, 15)[:, sim.qpos])
        land = land.reshape(len(s), K)
        got = g.locate(sim.macro(states, ctrl, 10, 15)[:, sim.qpos])
        for j in range(len(s)):
            good = np.asarray(counts[np.repeat(s[j], K), land[j]]).ravel() >= 2
            best = z[land[j][good]].max() if good.any() else z[land[j]].max()
            assert z[got[j]] == best
        # the task's cached controlled dynamics give the same draws as a fresh task's
        fresh = g.solve(GOAL)
        assert task.interior_controlled is task.interior_controlled  # computed once per task
        replay = opts("replay", neighbours=None)
        a = choose_controls(g, task, states, replay, rng=np.random.default_rng(3))
        b = choose_controls(g, fresh, states, replay, rng=np.random.default_rng(3))
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        with pytest.raises(ValueError, match="needs a Simulator"):
            choose_controls(g, task, states, opts("greedy"), rng=np.random.default_rng(0))
        with pytest.raises(ValueError, match="needs the task's desirability z"):
            choose_controls(g, None, states, opts("target"), rng=np.random.default_rng(0))
        with pytest.raises(ValueError, match="states must have shape"):
            choose_controls(g, task, starts, opts("target"), rng=np.random.default_rng(0))
        # a desirability is over all states: an interior-only z is refused where the task is made
        with pytest.raises(ValueError, match=r"z must have shape \(n_states=44,\), got \(22,\)"):
            Desirability.from_z(g.lmdp, z[: g.n])
        with pytest.raises(ValueError, match="unknown executor"):
            opts("teleport")
        with pytest.raises(TypeError, match="options must be ExecutorOptions"):
            choose_controls(g, task, states, "greedy", rng=np.random.default_rng(0), sim=sim)


@pytest.mark.parametrize("executor", ["greedy", "resample", "target", "replay", "receding"])
def test_policy_and_execute_make_the_same_choice(setup, executor):
    from hlmdp.policies import MuJoCoLMDPPolicy

    g, _, task, starts = setup
    pol = MuJoCoLMDPPolicy(g, region=GOAL, macro=True, executor=opts(executor, 8), seed=7)
    rng = np.random.default_rng(7)
    with Simulator(g.model, nthread=1) as sim:
        for x in starts[:4]:
            state = sim.states_at(x[None])
            state[:, sim.qvel] = (0.01, -0.02)  # a moving state: the policy reads qvel from the observation
            want, _ = choose_controls(g, task, state, opts(executor, 8), rng=rng, sim=sim)
            got = pol.act(np.concatenate([x, (0.01, -0.02)]))
            np.testing.assert_array_equal(got, want[0].astype(np.float32))


def test_executor_registry_and_shared_validation(setup):
    from hlmdp.domains import DOMAINS
    from hlmdp.mujoco.executors import EXECUTOR_REGISTRY, PLANNING_EXECUTORS, check_task, get_executor

    g, _, task, _ = setup
    assert EXECUTORS == tuple(EXECUTOR_REGISTRY)
    assert EXECUTORS == ("resample", "greedy", "target", "replay", "receding", "random")
    assert PLANNING_EXECUTORS == EXECUTORS[:-1]
    assert get_executor("greedy").lookahead and get_executor("replay").draws_cell
    with pytest.raises(ValueError, match="unknown executor 'random'; choose one of resample, greedy"):
        get_executor("random", planning=True)
    assert check_task(g, get_executor("random"), None) is None
    assert check_task(g, get_executor("target"), task) is task
    other = DOMAINS["four_rooms"]()  # a task of another LMDP does not fit the graph
    elsewhere = Desirability.from_z(other, other.solve(other.goal([0])))
    with pytest.raises(ValueError, match=r"z must have shape \(n_states=44,\), got \(\d+,\)"):
        check_task(g, get_executor("greedy"), elsewhere)
    with pytest.raises(TypeError, match=r"must be a hlmdp\.desirability\.Desirability"):
        check_task(g, get_executor("greedy"), task.z)


def test_simulator_states_at_a_velocity(setup):
    g, _, _, starts = setup
    with Simulator(g.model, nthread=1) as sim:
        s = sim.states_at(starts[:2], np.full((2, 2), 0.5))
        np.testing.assert_array_equal(s[:, sim.qpos], starts[:2])
        np.testing.assert_array_equal(s[:, sim.qvel], 0.5)
        assert np.all(sim.states_at(starts[:2])[:, sim.qvel] == 0)

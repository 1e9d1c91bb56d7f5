"""Phase-space cell graphs: cells over (qpos, qvel), moving starts, no brake; the average-cost task on them."""

import numpy as np
import pytest
import scipy.sparse as sp
from mujoco_models import PENDULUM

from hlmdp.mujoco.cache import cache_key
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.simulator import Simulator
from hlmdp.solvers import average_cost


def pendulum_settings(**kw):
    base = dict(
        cells=(24, 16), lo=(-np.pi, -10.0), hi=(np.pi, 10.0), wrap=(True, False), hold=3, brake=0,
        samples=16, phase=True, chunk=64,
    )  # fmt: skip
    return GridSettings(**(base | kw))


@pytest.fixture(scope="module")
def pendulum():
    return build_graph(PENDULUM, pendulum_settings(), name="tiny_pendulum", cache=False, nthread=1)


def test_samples_are_the_simulated_macro_steps_from_moving_starts(pendulum):
    g, S = pendulum, pendulum.samples
    assert g.n == 24 * 16 and S["start"].shape[1] == 2 and S["end"].shape[1] == 2
    np.testing.assert_array_equal(np.asarray(g.counts.sum(axis=1)).ravel(), 16)
    assert np.ptp(S["start"][:, 1]) > 15  # starts move: velocities across the whole range
    pick = np.arange(0, len(S["ctrl"]), 97)
    with Simulator(g.model, nthread=1) as sim:  # the stored landing is hold steps of the stored control
        fin = sim.macro(sim.states_at(S["start"][pick, :1], S["start"][pick, 1:]), S["ctrl"][pick], 3, 0)
    np.testing.assert_array_equal(
        np.concatenate([fin[:, sim.qpos], fin[:, sim.qvel]], axis=1), S["end"][pick]
    )
    np.testing.assert_array_equal(g.locate(S["end"][pick]), S["next"][pick])
    # the landing's cell follows the velocity: theta moves by about omega * hold * dt
    moved = g.grid.delta(S["end"][:, :1], S["start"][:, :1])[:, 0]
    assert np.corrcoef(moved, S["start"][:, 1])[0, 1] > 0.9


def test_average_cost_plans_the_swing_up(pendulum):
    g = pendulum
    theta, omega = g.centres[:, 0], g.centres[:, 1]
    cost = (1 - np.cos(theta)) / 2  # 0 upright, 1 hanging (a test cost; the suite's reward is the env's)
    P = (g.counts / g.settings.samples).tocsr()
    sol = average_cost(P, cost, lam=0.3)
    up = (np.abs(theta) < 0.3) & (np.abs(omega) < 1.5)
    assert sol.log_z[up].mean() > sol.log_z[~up].mean()
    U = P.multiply(np.exp(sol.log_z)[None, :]).tocsr()
    U = sp.diags(1 / np.asarray(U.sum(axis=1)).ravel()) @ U

    def stationary_cost(T):
        x = np.full(g.n, 1 / g.n)
        for _ in range(3000):
            x = T.T @ x
        return float(x @ cost)

    passive = stationary_cost(P)
    assert stationary_cost(U) < 0.5 * passive  # the controlled chain spends its time near the top
    assert sol.average_cost < passive


def test_rest_state_settings_keep_their_cache_key():
    rest = GridSettings(cells=(4, 4), lo=(0, 0), hi=(1, 1))
    assert "phase" not in rest.as_dict()  # the key of every graph built before phase-space graphs existed
    assert rest.as_dict() == GridSettings(cells=(4, 4), lo=(0, 0), hi=(1, 1), phase=False).as_dict()
    assert cache_key(PENDULUM, pendulum_settings()) != cache_key(
        PENDULUM, pendulum_settings(phase=False, cells=(24,), lo=(-np.pi,), hi=(np.pi,), wrap=(True,))
    )


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"brake": 5}, "brake must be 0"),
        ({"cells": (24, 16, 3), "lo": (0, 0, 0), "hi": (1, 1, 1), "wrap": (True, False, False)}, "even"),
        ({"wrap": (True, True)}, "velocity"),
        ({"phase": "yes"}, "phase must be a bool"),
    ],
)
def test_bad_phase_settings(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        pendulum_settings(**kw)


def test_phase_grid_must_match_the_model():
    bad = pendulum_settings(cells=(4, 4, 4, 4), lo=(0,) * 4, hi=(1,) * 4, wrap=(False,) * 4)
    with pytest.raises(ValueError, match="qvel entry"):
        build_graph(PENDULUM, bad, name="bad", cache=False)


def test_receding_executor_scores_phase_space_landings(pendulum):
    from hlmdp.desirability import Desirability
    from hlmdp.mujoco.executors import ExecutorOptions, choose_controls

    g = pendulum
    cost = (1 - np.cos(g.centres[:, 0])) / 2
    task = Desirability.from_average_cost(g.lmdp, cost, lam=0.3, passive=(g.counts / 16).tocsr())
    with Simulator(g.model, nthread=1) as sim:
        # just past upright and falling right: the executor pushes back (negative torque)
        state = sim.states_at(np.array([[0.15]]), np.array([[1.0]]))
        ctrl, _ = choose_controls(
            g, task, state, ExecutorOptions.of("receding"), rng=np.random.default_rng(0), sim=sim
        )
    assert ctrl[0, 0] < 0


def test_phase_policy_on_dm_control_pendulum():
    import gymnasium as gym

    from hlmdp.baselines import episode_returns
    from hlmdp.policies import PhaseLMDPPolicy, RandomPolicy

    env = gym.make("hlmdp/DMC-pendulum-swingup-v0", terminate_on_success=False)
    u = env.unwrapped
    env.reset(seed=3)
    q0 = np.array(u.physics.data.qpos)
    r = u.rewards_at(np.array([[0.0], [np.pi], [0.1]]))
    np.testing.assert_array_equal(r, [1.0, 0.0, 1.0])  # the suite's 8-degree upright bound
    np.testing.assert_array_equal(u.physics.data.qpos, q0)  # the episode is untouched
    with pytest.raises(ValueError, match="qpos must be finite with shape"):
        u.rewards_at(np.zeros((2, 3)))
    overrides = {"cells": (60, 40), "samples": 8}  # a tiny graph: the test checks the wiring, not the score
    pol = PhaseLMDPPolicy.for_env(env, seed=0, graph_overrides=overrides)
    assert pol.graph.settings.phase and pol.task.average_cost is not None
    res = episode_returns(env, pol, [5, 6], max_steps=400)
    rand = episode_returns(env, RandomPolicy(env.action_space), [5, 6], max_steps=400)
    assert res["returns"].mean() > rand["returns"].mean() + 30  # it swings up within 6 s; random does not
    assert pol.decisions == 2 * -(-400 // 3)
    with pytest.raises(ValueError, match="obs_layout='hlmdp'"):
        PhaseLMDPPolicy.for_env("hlmdp/FourRooms-v0")
    with pytest.raises(ValueError, match="pass the env you step"):
        PhaseLMDPPolicy.for_env("hlmdp/DMC-reacher-easy-v0")
    env.close()


def test_swing_up_ids_get_their_phase_policy(monkeypatch, tmp_path):
    """A swing-up's task description is a PhaseTask of the suite's reward; the one policy entry points
    (lmdp_policy, MuJoCoLMDPPolicy.for_env) hand it the phase-space policy, an owned env kept for its reward."""
    import gymnasium as gym

    from hlmdp.envs.descriptions import PhaseTask
    from hlmdp.policies import MuJoCoLMDPPolicy, PhaseLMDPPolicy, Policy, lmdp_policy

    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path))
    env = gym.make("hlmdp/DMC-pendulum-swingup-v0")
    task = env.unwrapped.task_description()
    assert isinstance(task, PhaseTask) and task.scene == "dmc_pendulum" and not task.target_in_obs
    reward = task.reward()
    np.testing.assert_array_equal(reward(np.array([[0.0], [np.pi]])), [1.0, 0.0])
    reward.close()
    reacher = gym.make("hlmdp/DMC-reacher-easy-v0").unwrapped
    assert reacher.phase_task_description().target_in_obs  # reacher: phase space on request only
    assert not isinstance(reacher.task_description(), PhaseTask)
    reacher.close()
    tiny = {"cells": (12, 10), "samples": 2}
    for build in (lmdp_policy, MuJoCoLMDPPolicy.for_env):
        pol = build("hlmdp/DMC-pendulum-swingup-v0", seed=0, graph_overrides=tiny)
        assert isinstance(pol, PhaseLMDPPolicy) and isinstance(pol, Policy)
        assert pol.graph.settings.cells == (12, 10) and pol.lam == task.lam
        obs, _ = env.reset(seed=1)
        assert pol.act(obs).shape == (1,)
        pol.close()
    with pytest.raises(ValueError, match="takes no executor"):
        MuJoCoLMDPPolicy.for_env("hlmdp/DMC-pendulum-swingup-v0", executor="greedy")
    with pytest.raises(ValueError, match="lam must be a positive number"):
        PhaseLMDPPolicy.for_env(env, lam=0.0, graph_overrides=tiny)
    env.close()


@pytest.mark.parametrize("name", ["dmc_reacher_phase", "dmc_cartpole"])
def test_phase_grid_holds_states_pressed_into_a_soft_joint_limit(name):
    """A joint limit is soft: full control into it holds the joint beyond its range. A state beyond the
    outer cell centre takes the edge cell's log z (clamped interpolation), so a grid ending at the range
    let a reacher pressed into its elbow limit score as well as a target next to the limit."""
    import mujoco

    from hlmdp.mujoco.grid import Grid
    from hlmdp.mujoco.scenes import SCENES, load_model

    s = SCENES[name].discretisation
    grid = Grid(s)
    outer = grid.point(np.stack([np.full(grid.d, 0.5), np.array(s.cells) - 0.5]))  # the outer centres
    m = load_model(name)
    d = mujoco.MjData(m)
    for a in range(m.nu):
        j = int(m.actuator_trnid[a, 0])
        if not m.jnt_limited[j]:
            continue
        k = int(m.jnt_qposadr[j])
        for side in (0, 1):  # full control towards the lower, then the upper limit, from the limit at rest
            mujoco.mj_resetData(m, d)
            d.qpos[k], d.ctrl[a] = m.jnt_range[j, side], m.actuator_ctrlrange[a, side]
            pressed = []
            for _ in range(300):
                mujoco.mj_step(m, d)
                pressed.append(d.qpos[k])
            assert outer[0, k] < min(pressed) and max(pressed) < outer[1, k], (name, k, side)


class _VelocityReward:
    """A reward linear in the velocity: the cell centres' multilinear interpolation is exact for it."""

    def __call__(self, qpos, qvel=None, ctrl=None):
        v = np.zeros(len(qpos)) if qvel is None else np.asarray(qvel)[:, 0]
        return 0.5 + 0.09 * v

    def close(self):
        pass


def test_exact_landing_cost_agrees_with_interpolated_cells_where_interpolation_is_exact(pendulum):
    """exact_cost scores a landing by interpolated log (P z) = log z + cost / lam and its own cost: for a
    reward the interpolation reproduces, that is the interpolated log z, decision for decision."""
    from hlmdp.envs.descriptions import PhaseTask
    from hlmdp.policies import PhaseLMDPPolicy

    task = PhaseTask("dmc_pendulum", _VelocityReward, 0.25)
    pols = [PhaseLMDPPolicy(pendulum, task, exact_cost=e, seed=0) for e in (True, False)]
    assert pols[0].control_term is False and pols[0].exact_cost and not pols[1].exact_cost
    x = np.random.default_rng(1).uniform([-np.pi, -3.0], [np.pi, 3.0], size=(40, 2))
    for q, v in zip(x[:, :1], x[:, 1:], strict=True):
        (c0, s0), (c1, s1) = (p.landing_scores(q, v) for p in pols)
        np.testing.assert_array_equal(c0, c1)  # the same stream draws the same candidates
        np.testing.assert_allclose(s0, s1, rtol=0, atol=1e-9)
        assert np.ptp(s0) > 0.1  # the candidates differ
    acts = [[p.act(o) for o in x for _ in range(p.hold)][:: p.hold] for p in pols]
    np.testing.assert_array_equal(acts[0], acts[1])
    with pytest.raises(TypeError, match="exact_cost must be a bool"):
        PhaseLMDPPolicy(pendulum, task, exact_cost="yes")

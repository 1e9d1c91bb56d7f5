"""Hostile inputs to the MuJoCo pipeline: each ends as a clear error naming the input, before any work.

Classes: floats where integers are meant, NaN / inf where a finite number is meant, empty arrays, sizes
beyond the machine (refused up front with the estimate), grids too fine for the start margin."""

import numpy as np
import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp.desirability import Desirability
from hlmdp.mujoco import budget
from hlmdp.mujoco.budget import BudgetError, check_execution_budget, check_graph_budget
from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.execute import execute, random_starts
from hlmdp.mujoco.executors import ExecutorOptions, choose_controls
from hlmdp.mujoco.scenes import BoxRegion
from hlmdp.mujoco.simulator import Simulator

GOAL = BoxRegion((0.036, 0.036), (0.06, 0.06), "top-right cell")


@pytest.fixture(scope="module")
def setup(tiny_graph):
    g = tiny_graph
    return g, g.solve(GOAL), random_starts(g, 4, exclude=GOAL, seed=3)


# ------------------------------------------------------------------------------ integers, not floats
@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"cells": (2.7, 3.2)}, r"cells must be a non-empty sequence of integers .* got \(2\.7, 3\.2\)"),
        ({"cells": (True, 5)}, r"cells must be a non-empty sequence of integers"),
        ({"cells": ()}, r"cells must be a non-empty sequence of integers"),
        ({"cells": (5.0, 5)}, r"cells must be a non-empty sequence of integers"),
        ({"wrap": (1, 7)}, r"wrap must be a sequence of bools"),
    ],
)
def test_grid_settings_refuse_non_integers_for_cells(kw, match):
    with pytest.raises(TypeError, match=match):
        tiny_settings(**kw)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"seed": 1.7}, r"seed must be an integer >= 0, got 1\.7"),
        ({"seed": -1}, r"seed must be an integer >= 0, got -1"),
        ({"margin": float("nan")}, r"margin must be a finite number, got nan"),
        ({"alpha": float("inf")}, r"alpha must be a finite number, got inf"),
        ({"cost": float("nan")}, r"cost must be a finite number, got nan"),
        ({"margin": -0.001}, r"margin must be >= 0"),
    ],
)
def test_grid_settings_refuse_bad_numbers(kw, match):
    with pytest.raises(ValueError, match=match):
        tiny_settings(**kw)


def test_a_grid_too_fine_for_the_margin_names_the_most_cells_allowed():
    # tiny: 0.12 wide, margin 0.0105 -> a cell must be wider than 0.021: at most 5 cells per dimension
    with pytest.raises(
        ValueError, match=r"cells=\(6, 6\) is too fine .* at most \(5, 5\) cells per dimension"
    ):
        tiny_settings(cells=(6, 6))
    assert tiny_settings(cells=(5, 5)).cells == (5, 5)  # the largest allowed is allowed


# ------------------------------------------------------------------------------ sizes, refused up front
@pytest.mark.parametrize(
    "kw", [{"cells": (100_000, 100_000)}, {"samples": 10**9}, {"cells": (4 * 10**21, 5)}]
)
def test_a_graph_beyond_the_machine_is_refused_before_any_array(kw):
    with pytest.raises(BudgetError, match=r"tiny: a graph of .* needs at least .* of memory.*; use fewer"):
        build_graph(TINY, tiny_settings(**kw, margin=0.0), name="tiny", cache=False, nthread=1)


def test_a_graph_that_takes_too_long_is_refused_with_the_estimate(monkeypatch):
    monkeypatch.setattr(budget, "MAX_BUILD_S", 1e-6)
    with pytest.raises(
        BudgetError,
        match=r"takes at least .* to simulate \(.* physics steps .*\), more than .* allowed; use fewer",
    ):
        build_graph(TINY, tiny_settings(samples=4), name="tiny", cache=False, nthread=1)
    monkeypatch.setattr(budget, "available_memory", lambda: 1000)
    with pytest.raises(BudgetError, match=r"more than the 1e\+03 B available"):
        check_graph_budget(tiny_settings(), 2, 2, name="tiny")
    with pytest.raises(BudgetError, match=r"10 episodes x 8 look-ahead controls .* more than the 1e\+03 B"):
        check_execution_budget(10, 8, 10, 2)


def test_execute_refuses_a_batch_beyond_the_machine(setup, monkeypatch):
    g, task, starts = setup
    monkeypatch.setattr(budget, "available_memory", lambda: 1000)
    with pytest.raises(BudgetError, match=r"4 episodes x 16 look-ahead controls"):
        execute(g, task, GOAL, starts, "greedy", max_steps=2)


# ------------------------------------------------------------------------------ NaN, inf, empty
@pytest.mark.parametrize(
    ("starts", "err", "match"),
    [
        (np.full((3, 2), np.nan), ValueError, r"starts must be finite, got \[nan, nan\] at row 0"),
        ([[0.0, 0.0], [np.inf, 0.0]], ValueError, r"starts must be finite, got \[inf, 0\.0\] at row 1"),
        (np.zeros((0, 2)), ValueError, r"starts must have shape \(E, nq=2\) with E >= 1, got \(0, 2\)"),
        ([[5.0, 5.0]], ValueError, r"starts must lie inside the grid .* got \[5\.0, 5\.0\] at row 0"),
        ([["a", "b"]], TypeError, r"starts must be an \(E, nq=2\) array of numbers"),
    ],
)
def test_execute_refuses_bad_starts(setup, starts, err, match):
    g, task, _ = setup
    with pytest.raises(err, match=match):
        execute(g, task, GOAL, starts, "greedy", max_steps=2)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"max_steps": 2.5}, r"max_steps must be an integer >= 1, got 2\.5"),
        ({"record": 1.5}, r"record must be an integer >= 0, got 1\.5"),
    ],
)
def test_execute_refuses_floats_for_counts(setup, kw, match):
    g, task, starts = setup
    with pytest.raises(ValueError, match=match):
        execute(g, task, GOAL, starts, "greedy", **{"max_steps": 2, **kw})


def test_execute_refuses_a_float_seed_and_random_starts_a_float_count(setup):
    g, task, starts = setup
    with pytest.raises(TypeError, match="seed must be an int"):
        execute(g, task, GOAL, starts, "greedy", max_steps=2, seed=1.7)
    with pytest.raises(ValueError, match=r"n must be an integer >= 1, got 2\.5"):
        random_starts(g, 2.5)
    with pytest.raises(ValueError, match=r"n must be an integer >= 1, got 0"):
        random_starts(g, 0)


def test_desirability_refuses_nan_and_plus_infinity(setup):
    g, task, _ = setup
    lz = task.log_z.copy()
    lz[3] = np.inf
    with pytest.raises(ValueError, match=r"log_z must be a number or -inf \(z = 0\), got inf at state 3"):
        Desirability.from_log_z(g.lmdp, lz)
    z = task.z.copy()
    z[5] = np.nan
    with pytest.raises(ValueError, match=r"z must be finite and >= 0, got nan at state 5"):
        Desirability.from_z(g.lmdp, z)
    z[5] = np.inf
    with pytest.raises(ValueError, match=r"z must be finite and >= 0, got inf at state 5"):
        Desirability.from_z(g.lmdp, z)
    with pytest.raises(ValueError, match=r"z is 0 \(log_z = -inf\) at every state: no state reaches"):
        Desirability.from_log_z(g.lmdp, np.full_like(lz, -np.inf))
    # -inf is z = 0 where no goal is reachable: allowed
    lz = task.log_z.copy()
    lz[0] = -np.inf
    assert Desirability.from_log_z(g.lmdp, lz).log_z[0] == -np.inf


def test_choose_controls_and_the_policy_refuse_nan_states(setup):
    from hlmdp.policies import MuJoCoLMDPPolicy

    g, task, starts = setup
    with Simulator(g.model, nthread=1) as sim:
        states = sim.states_at(starts)
        states[2, 1] = np.nan
        with pytest.raises(ValueError, match=r"states must be finite, got NaN or inf in state 2"):
            choose_controls(g, task, states, ExecutorOptions("greedy"), rng=np.random.default_rng(0), sim=sim)
    pol = MuJoCoLMDPPolicy(g, region=GOAL, seed=0)
    for bad in ([np.nan, 0, 0, 0], [0, 0, np.inf, 0], [0, -np.inf, 0, 0]):
        with pytest.raises(ValueError, match=r"observation must be finite, got \["):
            pol.act(np.array(bad))
    assert pol.decisions == 0  # nothing was decided from a bad observation
    with pytest.raises(ValueError, match=r"radius must be a finite number > 0, got inf"):
        MuJoCoLMDPPolicy(g, reacher=True, radius=np.inf)
    with pytest.raises(ValueError, match=r"radius must be a finite number > 0, got nan"):
        MuJoCoLMDPPolicy(g, reacher=True, radius=np.nan)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_locate_refuses_a_position_no_cell_holds(tiny_graph, bad):
    q = np.zeros((3, tiny_graph.model.nq))
    q[1, 0] = bad
    with pytest.raises(ValueError, match=r"qpos must be finite: row 1 is"):
        tiny_graph.locate(q)
    assert tiny_graph.locate(q[[0, 2]]).shape == (2,)  # finite rows still located

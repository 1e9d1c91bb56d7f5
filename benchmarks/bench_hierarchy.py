"""Hierarchy benchmarks: higher-layer construction (sparse LU vs dense inverse) and the online agent's step cost.

Rows (``python -m benchmarks --only hierarchy``):

* ``higher_layer <domain> k=<k>``: :func:`hlmdp.hierarchy.higher_layer` (one sparse LU of ``I - P_II``,
  ``n_boundary + k`` right-hand sides) against the same formula with a dense ``numpy.linalg.inv`` of
  ``I - P_II`` in the same process. Ratio = dense time / sparse time.
* ``online MLMDP agent-steps/s``: :class:`hlmdp.agents.online.OnlineMLMDP` (four rooms, k = 12, 10 runs,
  TL task, default options) against the flat :class:`hlmdp.agents.ZLearning` with the same runs and seed.
  Ratio = online rate / flat rate (the price of consulting the library; < 1).
* ``step <agent> R=<R> vs flat`` / ``vs today``: time per agent step (total training time over transitions
  taken) of the ``fig6_4_continue`` agents (ring of 200, task Q1, continuing episodes, cap 1000), ``R`` runs
  batched, against flat z-learning on the same runs and seed (ratio = flat / agent: at least 0.5 means at
  most 2x flat's cost per step) and against today's agent, the frozen copy of the first release's
  :mod:`benchmarks.frozen_online` (ratio = today / new: the speed-up). Each agent is timed ``repeats``
  times in turn with the others (median), so load drifts affect them alike. The note gives the same ratio
  per tick (one batched step of the active runs): the hierarchies finish sooner, so fewer runs share a tick.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from benchmarks import frozen_online
from hlmdp.agents import ZLearning
from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import city, four_rooms, ring
from hlmdp.hierarchy import Hierarchy, augment, higher_layer


def _dense_higher_layer(lm, P_IT):
    aug = augment(lm, P_IT)
    n_i, n_b = lm.n_interior, lm.n_boundary
    P = aug.P.toarray()
    G = np.linalg.inv(np.eye(n_i) - P[:n_i, :n_i])
    A = P[:n_i, n_i + n_b :].T @ G @ P[:n_i, n_i:]  # columns [B | T]
    A = np.hstack([A[:, n_b:], A[:, :n_b]])  # to the higher layer's order [T | B]
    return A / A.sum(axis=1, keepdims=True)


def _rate(agent, q, epochs, max_steps):
    agent.set_task(q)
    t0 = time.perf_counter()
    c = agent.train(epochs, max_steps)
    dt = time.perf_counter() - t0
    # agent-steps: transitions actually taken (a goal episode ends early; others run to the cap or a non-goal exit)
    return float(np.minimum(c.steps, max_steps).sum()) / dt


def _timed_steps(agent, epochs: int, max_steps: int) -> float:
    """Seconds per agent step (transition) of ``agent`` over its next ``epochs`` epochs."""
    return _timed(agent, epochs, max_steps)[0]


def _timed(agent, epochs: int, max_steps: int) -> tuple[float, float]:
    """Seconds per agent step and per tick (one batched ``_step`` over the active runs) of ``agent`` over its
    next ``epochs`` epochs: an agent whose runs finish sooner has fewer active runs per tick, so its cost per
    step is its cost per tick over fewer steps."""
    ticks = [0]
    step = agent._step

    def counted(*args):
        ticks[0] += 1
        return step(*args)

    agent._step = counted
    steps0, t0 = agent.agent_steps, time.perf_counter()
    agent.train(epochs, max_steps)
    dt = time.perf_counter() - t0
    del agent._step
    return dt / (agent.agent_steps - steps0), dt / ticks[0]


def _clone(agent):
    """A copy of ``agent`` with its own estimates and random streams; the LMDP and the layer arrays shared."""
    shared = [
        agent.lm,
        getattr(agent, "hierarchy", None),
        *getattr(agent, "_ups", []),
        *getattr(agent, "_libs", []),
    ]
    return copy.deepcopy(agent, memo={id(x): x for x in shared if x is not None})


def _as_today(agent: OnlineMLMDP, q) -> frozen_online.OnlineMLMDP:
    """Today's agent in ``agent``'s state (estimates, epoch, random streams): both then take the same steps."""
    o = agent._opt
    f = frozen_online.OnlineMLMDP(agent.lm, agent.runs, agent.hierarchy, seed=0, nongoal=agent.nongoal,
                                  higher=o.higher, weighting=o.weighting, fit=o.fit, read=o.read,
                                  consult=o.consult)  # fmt: skip
    f.set_task(q)
    f.z, f.epoch, f.agent_steps = agent.z.copy(), agent.epoch.copy(), agent.agent_steps
    f.q_hat, f.q_T, f.w, f.z_hl = np.array(agent.q_hat), agent.q_T.copy(), agent.w.copy(), agent.z_hl.copy()
    f.consults, f.z_up = agent.consults.copy(), [z.copy() for z in agent.z_up]
    f.rng.bit_generator.state = agent.rng.bit_generator.state
    f._rng_hl.bit_generator.state = agent._rng_hl.bit_generator.state
    return f


def step_cost_rows(quick: bool = False, repeats: int = 3) -> list[dict]:
    """Per-step cost of the hierarchical agents vs flat and vs today's agent (module docstring).

    Two windows of ``epochs`` epochs of task Q1: from the task's start (most exits still unknown, so most
    boundary entries reveal one and change the caches) and after ``warm`` epochs (learned with the new
    agent; today's agent is then given the same state). ``repeats`` timings each, interleaved; medians.
    """
    n, specs, cap = (40, [(12,), (12, 4)], 300) if quick else (200, [(66,), (66, 22), (66, 22, 7)], 1000)
    lm = ring(n)
    deep = Hierarchy.build(lm, list(specs[-1]))
    hier = {s: Hierarchy(deep.layers[: len(s) + 1], deep.libraries[: len(s)]) for s in specs}
    q = lm.goal(lm.meta["tasks"]["Q1"])
    rows = []
    for R, epochs, warm in ((4, 2, 2),) if quick else ((10, 3, 10), (100, 2, 5)):
        agents = {"flat": ZLearning(lm, R, seed=0, nongoal="continue")}
        for s, h in hier.items():
            for mode in ("exact", "learned"):
                agents[(s, mode)] = OnlineMLMDP(lm, R, h, seed=0, nongoal="continue", higher=mode)
        for a in agents.values():
            a.set_task(q)
        start = {key: _clone(a) for key, a in agents.items()}
        for a in agents.values():
            a.train(warm, cap)
        times: dict = {}
        for _ in range(repeats):
            for key in agents:
                for window, base in (("start", start[key]), ("warm", agents[key])):
                    kinds = [("new", base)] + ([("today", base)] if key != "flat" else [])
                    for kind, src in kinds:
                        a = _clone(src) if kind == "new" else _as_today(src, q)
                        per_step, per_tick = _timed(a, epochs, cap)
                        times.setdefault((key, window, kind), []).append(per_step)
                        times.setdefault((key, window, kind, "tick"), []).append(per_tick)
        med = {k: float(np.median(v)) for k, v in times.items()}
        for s in hier:
            for mode in ("exact", "learned"):
                for window in ("start", "warm"):
                    new, today = med[((s, mode), window, "new")], med[((s, mode), window, "today")]
                    flat = med[("flat", window, "new")]
                    name = f"step L{'-'.join(map(str, s))} {mode} R={R} {window}"
                    when = "from task start" if window == "start" else f"after {warm} epochs"
                    note = f"ring {n}, Q1, continuing, cap {cap}, {epochs} epochs {when}, median of {repeats}"
                    tick = med[("flat", window, "new", "tick")] / med[((s, mode), window, "new", "tick")]
                    rows.append({"name": f"{name} vs flat", "value": 1e6 * new, "unit": "us/step",
                                 "baseline": 1e6 * flat, "ratio": flat / new,
                                 "note": note + f"; target ratio >= 0.5 (at most 2x flat); per tick {tick:.2f}"})  # fmt: skip
                    rows.append({"name": f"{name} vs today", "value": 1e6 * new, "unit": "us/step",
                                 "baseline": 1e6 * today, "ratio": today / new,
                                 "note": "baseline: today's agent (benchmarks/frozen_online.py)"})  # fmt: skip
    return rows


def run(quick: bool = False) -> list[dict]:
    rows = []
    domains = [("four_rooms", four_rooms(), 12)] + ([] if quick else [("city", city(), 60)])
    for name, lm, k in domains:
        D = np.random.default_rng(0).random((lm.n_interior, k))
        higher_layer(lm, D)  # warm-up
        t0 = time.perf_counter()
        hi = higher_layer(lm, D)
        t_sparse = time.perf_counter() - t0
        t0 = time.perf_counter()
        ref = _dense_higher_layer(lm, D)
        t_dense = time.perf_counter() - t0
        err = float(np.abs(hi.P[:k].toarray() - ref).max())
        rows.append(
            {
                "name": f"higher_layer {name} k={k}",
                "value": t_sparse,
                "unit": "s",
                "baseline": t_dense,
                "ratio": t_dense / t_sparse,
                "note": f"dense-inverse baseline; max |P difference| {err:.1e}",
            }
        )
    lm = four_rooms()
    h = Hierarchy.build(lm, [12])
    q = lm.goal(lm.meta["corners"]["TL"])
    epochs = 5 if quick else 30
    flat = _rate(ZLearning(lm, 10, seed=0), q, epochs, 100)
    online = _rate(OnlineMLMDP(lm, 10, h, seed=0), q, epochs, 100)
    rows.append(
        {
            "name": "online MLMDP agent-steps/s",
            "value": online,
            "unit": "steps/s",
            "baseline": flat,
            "ratio": online / flat,
            "note": "four rooms k=12, 10 runs; baseline = flat ZLearning, same runs and seed",
        }
    )
    return rows + step_cost_rows(quick, repeats=1 if quick else 3)

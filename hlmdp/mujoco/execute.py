"""Carrying graph plans out in the simulator, from the true continuous state (SPEC section 8).

Every executor advances many episodes at once: each macro-step is one batched ``mujoco.rollout`` call over
the active episodes (``hold`` steps of a chosen control, then ``brake`` zero steps, as in the graph). The
current cell is always read off the true simulator state, and success is judged on the true state
(``region.contains``), never on cells.

Executors (``executor=``):

* ``"resample"``: sample ``K`` uniformly random controls from the current true state (one batched rollout
  of ``E * K``), then pick one with probability proportional to ``z`` of its landing cell. The simulator is
  deterministic, so the chosen rollout *is* the executed macro-step. No intended cell (fidelity ``None``).
* ``"greedy"``: as ``resample``, but take the sample whose landing cell has the highest ``z`` among
  *well-sampled* successors of the current cell (``counts[s, s'] >= min_count`` in the graph); ranking by
  the single most likely next cell under ``u`` would mostly pick the self-loop and get stuck. Falls back to
  all samples when none lands in a well-sampled successor.
* ``"target"``: draw the next cell ``c'`` from ``u(.|s)`` (its interior part, renormalised), then apply the
  stored control from ``s -> c'`` whose recorded displacement, added to the true position, ends nearest the
  centre of ``c'``. Intended cell ``c'``.
* ``"replay"``: draw ``c'`` from ``u(.|s)`` likewise, then replay the stored ``s -> c'`` control whose
  recorded start is nearest the true position. Intended cell ``c'``. Unlike ``target`` it cannot correct
  for the offset between the true position and the recorded start (the landing moves with it), so its
  fidelity is bounded by how densely the pair ``s -> c'`` was sampled: on ``point_mass_four_rooms`` 0.66 /
  0.72 / 0.77 at 64 / 128 / 256 samples per cell (nearest recorded start a median 0.17 cell away at 128).
  Every recorded start is at rest, so adding velocity to the distance would not change the choice.
* ``"random"``: a uniformly random control each macro-step (the passive dynamics; the baseline).

Metrics (:meth:`Episodes.metrics`): success rate; macro-steps and simulated seconds to the goal (means over
the successful episodes); target fidelity (share of macro-steps landing in the intended cell, ``None`` where
there is none); the share of executed cell transitions ``s -> s'`` already in the graph (``counts > 0``).
:func:`predicted_steps` gives the graph's expected macro-steps to the goal cells from given cells.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from hlmdp.mujoco.discretise import CellGraph, Simulator
from hlmdp.solvers import controlled, hitting_times
from hlmdp.utils import as_generator, progress

__all__ = [
    "EXECUTORS",
    "Episodes",
    "choose_controls",
    "execute",
    "interior_controlled",
    "predicted_steps",
    "random_starts",
]

EXECUTORS = ("resample", "greedy", "target", "replay", "random")


@dataclass
class Episodes:
    """Outcome of a batch of executed episodes.

    Attributes:
        executor: the executor's name.
        success: ``(E,)`` bool, the true state reached the goal region within ``max_steps``.
        steps: ``(E,)`` macro-steps taken (to the goal, or ``max_steps``).
        seconds: ``(E,)`` simulated seconds taken.
        from_cell, to_cell, intended: ``(T,)`` per executed macro-step (over all episodes): the true cell
            before and after, and the intended cell (-1 when the executor has none).
        episode: ``(T,)`` episode of each executed macro-step.
        in_graph: ``(T,)`` bool, ``counts[from, to] > 0``.
        trajectories: for the first ``record`` episodes, ``(steps * (hold + brake) + 1, nq)`` true ``qpos``.
        starts: ``(E, nq)`` start positions.
        final: ``(E, nq)`` true positions at the end of each episode.
    """

    executor: str
    success: np.ndarray
    steps: np.ndarray
    seconds: np.ndarray
    from_cell: np.ndarray
    to_cell: np.ndarray
    intended: np.ndarray
    episode: np.ndarray
    in_graph: np.ndarray
    starts: np.ndarray
    final: np.ndarray
    trajectories: list[np.ndarray] = field(default_factory=list)

    def metrics(self) -> dict[str, Any]:
        """``success``, ``steps``, ``seconds`` (means over successes, None if none), ``fidelity``, ``in_graph``."""
        ok = self.success
        has = self.intended >= 0
        return {
            "success": float(ok.mean()),
            "steps": float(self.steps[ok].mean()) if ok.any() else None,
            "seconds": float(self.seconds[ok].mean()) if ok.any() else None,
            "fidelity": float((self.to_cell[has] == self.intended[has]).mean()) if has.any() else None,
            "in_graph": float(self.in_graph.mean()) if len(self.in_graph) else None,
            "episodes": len(ok),
            "transitions": len(self.from_cell),
        }


def _sample_rows(U: sp.csr_matrix, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One column per row ``rows`` drawn from the (non-empty) CSR rows of ``U`` (vectorised)."""
    a, b = U.indptr[rows], U.indptr[rows + 1]
    cum = np.cumsum(U.data)
    base = np.where(a > 0, cum[np.maximum(a - 1, 0)], 0.0)
    r = base + rng.random(len(rows)) * (cum[b - 1] - base)
    pos = np.clip(np.searchsorted(cum, r, side="right"), a, b - 1)
    return U.indices[pos]


def interior_controlled(graph: CellGraph, z: np.ndarray) -> sp.csr_matrix:
    """``(n, n)`` CSR ``u(.|s)`` of ``z`` restricted to interior successors and renormalised.

    Rows where ``u`` puts no mass on an interior cell (e.g. a goal cell whose only desirable successor is
    its own shadow) fall back to the passive row ``P_II``. This is the chain the ``target`` and ``replay``
    executors draw their intended next cells from.
    """
    n = graph.n
    U = controlled(graph.lmdp.P, z)[:n, :n].tocsr()
    s = np.asarray(U.sum(axis=1)).ravel()
    P = graph.lmdp.P_II
    empty = s <= 0
    if empty.any():  # e.g. a goal cell whose only desirable successor is its own shadow
        U = (U + sp.diags(empty.astype(np.float64)) @ P).tocsr()
        s = np.asarray(U.sum(axis=1)).ravel()
    return (sp.diags(1.0 / s) @ U).tocsr()


def _pick_in_groups(lo: np.ndarray, hi: np.ndarray, score) -> np.ndarray:
    """Per row, the sample index in ``[lo, hi)`` minimising ``score(idx) -> (A, G)`` (vectorised)."""
    G = int((hi - lo).max())
    idx = lo[:, None] + np.arange(G)[None]
    valid = idx < hi[:, None]
    idx = np.where(valid, idx, lo[:, None])
    sc = np.where(valid, score(idx), np.inf)
    return idx[np.arange(len(lo)), np.argmin(sc, axis=1)]


def _check_int(name: str, v: Any, least: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {v!r}")


def choose_controls(
    graph: CellGraph,
    z: np.ndarray | None,
    states: np.ndarray,
    executor: str = "greedy",
    *,
    rng: np.random.Generator,
    sim: Simulator | None = None,
    K: int = 16,
    min_count: int = 2,
    U: sp.csr_matrix | None = None,
    counts: sp.csr_matrix | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One batched control decision of an executor from ``A`` true simulator states.

    This is the decision rule shared by :func:`execute` (many episodes in the simulator) and
    :class:`hlmdp.policies.MuJoCoLMDPPolicy` (one episode, acting from an observation); see the module
    docstring for the executors. The current cell of each state is read off its ``qpos``.

    Args:
        graph: the :class:`~hlmdp.mujoco.discretise.CellGraph`.
        z: ``(n_states,)`` desirability of the task (``resample`` / ``greedy`` also take its interior part
            ``(n,)``); unused by ``"random"``, and by ``"target"`` / ``"replay"`` when ``U`` is given.
        states: ``(A, nstate)`` MuJoCo ``mjSTATE_FULLPHYSICS`` states ``[time, qpos, qvel, ...]``.
        executor: one of :data:`EXECUTORS`.
        rng: the random stream (sampled controls, cell draws, proportional choice). Advanced in the same
            order as :func:`execute` always did, so a seeded run gives the same numbers.
        sim: the :class:`~hlmdp.mujoco.discretise.Simulator` that looks ``K`` controls one macro-step ahead
            (needed by ``"resample"`` / ``"greedy"`` only).
        K: sampled controls per state (``resample`` / ``greedy``).
        min_count: graph count for a successor to be "well sampled" (``greedy``).
        U: ``(n, n)`` :func:`interior_controlled` of ``z``, to reuse across calls (``target`` / ``replay``).
        counts: ``(n, n)`` CSR graph counts (default ``graph.counts``), to reuse across calls (``greedy``).

    Returns:
        ``ctrl`` ``(A, nu)`` controls to hold for the macro-step, and ``intended`` ``(A,)`` the intended
        next cell (-1 for executors without one).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    import mujoco

    model = graph.model
    states = np.asarray(states, dtype=np.float64)
    nq = graph.grid.d
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    if states.ndim != 2 or states.shape[1] != nstate:
        raise ValueError(
            f"states must have shape (A, nstate={nstate}) ([time, qpos(nq={nq}), qvel, ...]), got {states.shape}"
        )
    _check_int("K", K, 1)
    _check_int("min_count", min_count, 1)
    n = graph.n
    needs_z = executor in ("resample", "greedy") or (executor in ("target", "replay") and U is None)
    if needs_z:
        if z is None:
            raise ValueError(f"executor {executor!r} needs the task's desirability z")
        z = np.asarray(z, dtype=np.float64)
        shapes = [(graph.lmdp.n_states,)] + ([(n,)] if executor in ("resample", "greedy") else [])
        if z.shape not in shapes:
            raise ValueError(f"z must have shape {' or '.join(map(str, shapes))}, got {z.shape}")
    A = len(states)
    cr = model.actuator_ctrlrange
    x = states[:, 1 : 1 + nq]  # the mjSTATE_FULLPHYSICS layout: [time, qpos, qvel, ...]
    intended = -np.ones(A, dtype=np.int64)
    if executor == "random":
        return rng.uniform(cr[:, 0], cr[:, 1], size=(A, model.nu)), intended
    s = graph.locate(x)
    if executor in ("resample", "greedy"):
        if sim is None:
            raise ValueError(f"executor {executor!r} needs a Simulator (sim=) to look ahead")
        zi = z[:n]
        ck = rng.uniform(cr[:, 0], cr[:, 1], size=(A, K, model.nu))
        # Deterministic physics: the chosen look-ahead rollout is exactly the macro-step then executed.
        fk = sim.macro(
            np.repeat(states, K, axis=0), ck.reshape(A * K, -1), graph.settings.hold, graph.settings.brake
        )
        land = graph.locate(fk[:, sim.qpos]).reshape(A, K)
        w = zi[land]
        if executor == "resample":
            tot = w.sum(axis=1, keepdims=True)
            p = np.where(tot > 0, w / np.where(tot > 0, tot, 1), 1.0 / K)
            choice = (rng.random((A, 1)) > np.cumsum(p, axis=1)).sum(axis=1).clip(0, K - 1)
        else:
            counts = graph.counts.tocsr() if counts is None else counts
            c = np.asarray(counts[np.repeat(s, K), land.ravel()]).reshape(A, K)
            good = c >= min_count
            rank = np.where(good | ~good.any(axis=1, keepdims=True), w, -np.inf)
            choice = np.argmax(rank, axis=1)
        return ck[np.arange(A), choice], intended
    U = interior_controlled(graph, z) if U is None else U
    S = graph.samples
    c_next = _sample_rows(U, s, rng)
    lo, hi = graph.group(s, c_next)
    if executor == "target":
        goal = graph.centres[c_next]
        disp = graph.grid.delta(S["end"], S["start"])

        def score(idx):
            land = x[:, None, :] + disp[idx]
            return np.linalg.norm(graph.grid.delta(land, goal[:, None, :]) / graph.grid.width, axis=2)

    else:

        def score(idx):
            return np.linalg.norm(graph.grid.delta(S["start"][idx], x[:, None, :]) / graph.grid.width, axis=2)

    return np.array(S["ctrl"][_pick_in_groups(lo, hi, score)], dtype=np.float64), c_next


def random_starts(
    graph: CellGraph, n: int, *, exclude: Any = None, seed: int | np.random.Generator | None = None
) -> np.ndarray:
    """``(n, nq)`` uniformly random true start positions in free cells (cells of ``exclude`` region left out).

    Points keep ``settings.margin`` from every cell face, so no start touches a wall.
    """
    rng = as_generator(seed)
    ok = np.ones(graph.n, dtype=bool)
    if exclude is not None:
        ok[graph.region_cells(exclude)] = False
    cells = rng.choice(np.flatnonzero(ok), size=n)
    m = graph.settings.margin
    lo = graph.grid.cell_lo(graph.grid.unflat(graph.flat[cells])) + m
    return lo + rng.random((n, graph.grid.d)) * (graph.grid.width - 2 * m)


def execute(
    graph: CellGraph,
    z: np.ndarray | None,
    region: Any,
    starts: np.ndarray,
    executor: str = "greedy",
    *,
    K: int = 16,
    max_steps: int = 100,
    min_count: int = 2,
    record: int = 0,
    seed: int | np.random.Generator | None = None,
    nthread: int | None = None,
    quiet: bool | None = None,
) -> Episodes:
    """Run ``E`` episodes of one executor in the simulator, all in parallel.

    Args:
        graph: the :class:`~hlmdp.mujoco.discretise.CellGraph`.
        z: ``(n_states,)`` desirability of the task (``graph.lmdp.solve(q_B)``); unused by ``"random"``.
        region: the goal region (``contains(model, qpos)`` judges success on the true state).
        starts: ``(E, nq)`` true start positions (at rest).
        executor: one of :data:`EXECUTORS`.
        K: sampled controls per macro-step (``resample`` / ``greedy``).
        max_steps: macro-step limit per episode.
        min_count: graph count for a successor to be "well sampled" (``greedy``).
        record: keep the full true ``qpos`` trajectory of the first ``record`` episodes (for videos).
        seed: seed of the controls and cell draws.
        nthread: rollout threads.
        quiet: silence the progress bar.

    Returns:
        :class:`Episodes`.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    model = graph.model
    starts = np.array(starts, dtype=np.float64, ndmin=2)
    if starts.shape[1] != model.nq:
        raise ValueError(f"starts must have shape (E, nq={model.nq}), got {starts.shape}")
    for name, v, least in (
        ("K", K, 1),
        ("max_steps", max_steps, 1),
        ("min_count", min_count, 1),
        ("record", record, 0),
    ):
        _check_int(name, v, least)
    if executor != "random":
        if z is None:
            raise ValueError(f"executor {executor!r} needs the task's desirability z")
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (graph.lmdp.n_states,):
            raise ValueError(f"z must have shape (n_states={graph.lmdp.n_states},), got {z.shape}")
    rng = as_generator(seed)
    st = graph.settings
    hold, brake = st.hold, st.brake
    dt_macro = (hold + brake) * model.opt.timestep
    U = interior_controlled(graph, z) if executor in ("target", "replay") else None
    counts = graph.counts.tocsr()

    E = len(starts)
    success = region.contains(model, starts).astype(bool)
    done = success.copy()
    steps = np.zeros(E, dtype=np.int64)
    log_from, log_to, log_int, log_ep = [], [], [], []
    rec = min(record, E)
    trajs: list[list[np.ndarray]] = [[starts[i][None]] for i in range(rec)]

    with Simulator(model, nthread=nthread) as sim:
        state = sim.states_at(starts)
        for _ in progress(range(max_steps), desc=executor, quiet=quiet):
            act = np.flatnonzero(~done)
            if act.size == 0:
                break
            s = graph.locate(state[act, sim.qpos])
            ctrl, intended = choose_controls(
                graph, z, state[act], executor, sim=sim, rng=rng, K=K, min_count=min_count, U=U,
                counts=counts,
            )  # fmt: skip
            # The executed macro-step (for resample/greedy this repeats the chosen, deterministic rollout).
            want = act < rec
            if want.any():
                new, traj = sim.macro(state[act], ctrl, hold, brake, trajectory=True)
                for j in np.flatnonzero(want):
                    trajs[act[j]].append(traj[j, :, sim.qpos])
            else:
                new = sim.macro(state[act], ctrl, hold, brake)
            xn = new[:, sim.qpos]
            s_next = graph.locate(xn)
            log_from.append(s)
            log_to.append(s_next)
            log_int.append(intended)
            log_ep.append(act)
            state[act] = new
            steps[act] += 1
            hit = region.contains(model, xn)
            success[act] |= hit
            done[act] |= hit

    f = np.concatenate(log_from) if log_from else np.zeros(0, np.int64)
    t = np.concatenate(log_to) if log_to else np.zeros(0, np.int64)
    in_graph = np.asarray(counts[f, t]).ravel() > 0 if len(f) else np.zeros(0, bool)
    return Episodes(
        executor=executor,
        success=success,
        steps=steps,
        seconds=steps * dt_macro,
        from_cell=f,
        to_cell=t,
        intended=np.concatenate(log_int) if log_int else np.zeros(0, np.int64),
        episode=np.concatenate(log_ep) if log_ep else np.zeros(0, np.int64),
        in_graph=in_graph,
        starts=starts,
        final=state[:, sim.qpos].copy(),
        trajectories=[np.concatenate(tr) for tr in trajs],
    )


def predicted_steps(
    graph: CellGraph, z: np.ndarray | None, goal_cells: np.ndarray, from_cells: np.ndarray
) -> np.ndarray:
    """The graph's expected macro-steps to first enter ``goal_cells`` from each of ``from_cells``.

    Under the controlled dynamics ``u`` of ``z`` (interior part, renormalised), or under the passive
    ``P_II = counts / samples`` when ``z`` is None (the random baseline). Goal cells give 0.
    """
    n = graph.n
    goal = np.zeros(n, dtype=bool)
    goal[np.asarray(goal_cells)] = True
    D = interior_controlled(graph, z) if z is not None else (graph.counts / graph.settings.samples).tocsr()
    order = np.concatenate([np.flatnonzero(~goal), np.flatnonzero(goal)])
    Dp = D[order][:, order]
    t_ng = hitting_times(Dp, int((~goal).sum()))
    t = np.zeros(n)
    t[order[: len(t_ng)]] = t_ng
    return t[np.asarray(from_cells)]

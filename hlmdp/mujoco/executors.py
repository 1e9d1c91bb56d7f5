"""Executors: the decision rules that turn a task's desirability on the cell graph into controls.

An executor chooses, from ``A`` true simulator states at once, the control to hold for the next macro-step
(``hold`` steps of the control, then ``brake`` zero steps, as in the graph). The current cell is always
read off the true state. Executors are registered in :data:`EXECUTOR_REGISTRY`, each a small decision rule
of one :class:`Decision` (the graph, the task, the states, the random stream), chosen and configured by one
frozen :class:`ExecutorOptions` that is validated once, where it is made. :func:`choose_controls` is the
decision shared by the batch loop (:func:`hlmdp.mujoco.execute.execute`) and
:class:`hlmdp.policies.MuJoCoLMDPPolicy`:

* ``"resample"``: sample ``n_candidates`` uniformly random controls from the current true state (one
  batched rollout of ``A * n_candidates``), then pick one with probability proportional to ``z`` of its
  landing cell. The simulator is deterministic, so the chosen rollout *is* the executed macro-step. No
  intended cell (fidelity ``None``).
* ``"greedy"``: as ``resample``, but take the sample whose landing cell has the highest ``z`` among
  *well-sampled* successors of the current cell (``counts[s, s'] >= min_count`` in the graph); ranking by
  the single most likely next cell under ``u`` would mostly pick the self-loop and get stuck. Falls back to
  all samples when none lands in a well-sampled successor.
* ``"target"``: draw the next cell ``c'`` from ``u(.|s)`` (its interior part, renormalised), then choose
  among stored controls by where they land relative to the centre of ``c'``. Intended cell ``c'``.
  ``verify=True`` (default): simulate *every* stored control of the cell ``s`` from the true state (one
  batched rollout, as ``greedy`` simulates its candidates), keep those landing in a successor the graph
  has seen (``counts[s, s'] > 0``) and apply the one landing nearest the centre of ``c'``, so the executed
  transitions stay inside the graph the plan was made on (on ``reacher3`` at 24^3 the share of executed
  transitions in the graph goes from 0.69 to 1.00). ``verify=False``: no look-ahead, the stored ``s -> c'``
  control whose recorded displacement, added to the true position, ends nearest the centre of ``c'``.
* ``"replay"``: replay a stored control of the current cell from its recorded samples (no look-ahead).
  ``neighbours=k`` (default 16): take the ``k`` samples of the cell whose recorded start is nearest the
  true position and draw one with probability proportional to ``z`` of its recorded landing cell; the
  intended cell is that landing. The ``k`` nearest samples estimate the passive distribution conditioned
  on the true position, so this draws from the optimal control ``u(c'|x) ∝ p(c'|x) z(c')`` (Eqn 2.13)
  with the passive row taken near ``x`` rather than over the whole cell, and its prediction follows the
  true position (fidelity 0.83 at k = 16 on ``point_mass_four_rooms``; k = 1 is no longer a draw and
  stalls). ``neighbours=None``: draw ``c'`` from ``u(.|s)`` and replay the stored ``s -> c'`` control whose
  recorded start is nearest the true position; it cannot correct for the offset between the true position
  and the recorded start, so its fidelity is bounded by how densely the pair ``s -> c'`` was sampled
  (0.66 / 0.72 / 0.77 at 64 / 128 / 256 samples per cell). Every recorded start is at rest.
* ``"receding"``: the state-adaptive macro-step of a receding horizon. From the true (possibly moving)
  state, simulate the full graph macro-step (``hold`` steps of a control, then ``brake`` zero steps) for
  the ``3**nu`` controls of ``{lo, mid, hi}**nu`` (bang controls reach fastest) and ``n_candidates``
  uniformly random ones, and apply the one whose landing has the highest interpolated ``log z``
  (:meth:`hlmdp.mujoco.graph.CellGraph.interpolated_log_z`). The brake predicts where the effector would
  come to rest, which is the state the graph's cells describe, so ``z`` stays meaningful from a moving
  state. :class:`hlmdp.policies.MuJoCoLMDPPolicy` re-decides every ``hold`` steps and never brakes between
  decisions (``Executor.receding``); the batch loop runs it macro-step by macro-step like the others.
  Interpolating ``log z`` over cell centres matters: with the piecewise constant ``z`` the candidates tie
  wherever they land in one cell (e.g. clamped at a joint limit).
* ``"random"``: a uniformly random control each macro-step (the passive dynamics; the baseline).

The task is a :class:`hlmdp.desirability.Desirability`: the rules rank on its ``z`` when it has one and on
its ``log z`` otherwise (on large graphs ``z`` underflows float64 far from the goal, and a zero ``z``
would silently turn the plan into the passive dynamics); the executors that draw the next cell use its
cached interior controlled dynamics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np
import scipy.sparse as sp

from hlmdp.desirability import Desirability
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.simulator import Simulator
from hlmdp.utils import check_count

__all__ = [
    "EXECUTORS",
    "EXECUTOR_REGISTRY",
    "PLANNING_EXECUTORS",
    "Decision",
    "Executor",
    "ExecutorOptions",
    "check_task",
    "choose_controls",
    "get_executor",
    "receding_candidates",
]

Rule = Callable[["Decision"], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Executor:
    """A registered executor: a decision rule ``choose(Decision) -> (ctrl (A, nu), intended (A,))``.

    Attributes:
        name: registry name.
        choose: the rule; ``intended`` is the intended next cell, -1 where the executor has none.
        uses_z: plans on the task's desirability (False only for the random baseline).
        lookahead: simulates candidate controls one macro-step ahead (needs a simulator).
        draws_cell: draws the intended next cell from ``u(.|s)`` (the task's interior controlled dynamics).
        receding: a policy re-decides every ``hold`` steps from the moving state and never brakes.
    """

    name: str
    choose: Rule
    uses_z: bool = True
    lookahead: bool = False
    draws_cell: bool = False
    receding: bool = False


EXECUTOR_REGISTRY: dict[str, Executor] = {}


def get_executor(name: str, *, planning: bool = False) -> Executor:
    """The registered executor ``name`` (``planning=True``: one that plans on ``z``); ``ValueError`` lists them."""
    names = tuple(n for n, e in EXECUTOR_REGISTRY.items() if e.uses_z or not planning)
    if name not in names:
        raise ValueError(f"unknown executor {name!r}; choose one of {', '.join(names)}")
    return EXECUTOR_REGISTRY[name]


@dataclass(frozen=True)
class ExecutorOptions:
    """Which executor decides, and its settings; validated once, here.

    Attributes:
        executor: one of :data:`EXECUTORS`.
        n_candidates: sampled controls per decision (``resample``, ``greedy``; ``receding`` adds them to its
            ``3**nu`` grid).
        min_count: graph count of a well-sampled successor (``greedy``).
        neighbours: ``replay``: draw from the ``neighbours`` recorded samples of the cell nearest the true
            position (None: the nearest stored ``s -> c'`` control).
        verify: ``target``: simulate every stored control of the cell and keep in-graph landings (needs a
            simulator); False: predict landings from the recorded displacements.
    """

    executor: str = "greedy"
    n_candidates: int = 16
    min_count: int = 2
    neighbours: int | None = 16
    verify: bool = True

    def __post_init__(self) -> None:
        get_executor(self.executor)
        object.__setattr__(self, "n_candidates", check_count("n_candidates", self.n_candidates, 1))
        object.__setattr__(self, "min_count", check_count("min_count", self.min_count, 1))
        if self.neighbours is not None:
            object.__setattr__(self, "neighbours", check_count("neighbours", self.neighbours, 1))
        if not isinstance(self.verify, bool | np.bool_):
            raise TypeError(f"verify must be a bool, got {self.verify!r}")
        object.__setattr__(self, "verify", bool(self.verify))

    @classmethod
    def of(cls, executor: str | ExecutorOptions) -> ExecutorOptions:
        """``executor`` itself, or the options of the executor named ``executor`` (default settings)."""
        return executor if isinstance(executor, ExecutorOptions) else cls(executor)

    @property
    def rule(self) -> Executor:
        """The registered :class:`Executor`."""
        return EXECUTOR_REGISTRY[self.executor]


@dataclass
class Decision:
    """What an executor sees for one batched control decision from ``A`` true simulator states.

    Attributes:
        graph: the :class:`~hlmdp.mujoco.graph.CellGraph`.
        task: the task's :class:`~hlmdp.desirability.Desirability` (None for the random baseline).
        states: ``(A, nstate)`` ``mjSTATE_FULLPHYSICS`` states ``[time, qpos, qvel, ...]``.
        options: the :class:`ExecutorOptions`.
        rng: the random stream.
        sim: the :class:`~hlmdp.mujoco.simulator.Simulator` of the look-ahead executors.
    """

    graph: CellGraph
    task: Desirability | None
    states: np.ndarray
    options: ExecutorOptions
    rng: np.random.Generator
    sim: Simulator | None = None

    @property
    def A(self) -> int:
        return len(self.states)

    @property
    def ctrlrange(self) -> np.ndarray:
        return self.graph.model.actuator_ctrlrange

    @cached_property
    def x(self) -> np.ndarray:
        """``(A, nq)`` true positions (the ``mjSTATE_FULLPHYSICS`` layout: ``[time, qpos, qvel, ...]``)."""
        return self.states[:, 1 : 1 + self.graph.grid.d]

    @cached_property
    def cells(self) -> np.ndarray:
        """``(A,)`` current interior state of each true position."""
        return self.graph.locate(self.x)

    def no_intent(self) -> np.ndarray:
        return -np.ones(self.A, dtype=np.int64)

    def ranking(self) -> np.ndarray:
        """``(n,)`` what the interior states rank by: ``z``, or ``log z`` where the task has no ``z``."""
        n = self.graph.n
        return self.task.interior_log_z if self.task.z is None else self.task.z[:n]

    def macro(self, ctrl: np.ndarray) -> np.ndarray:
        """``(A, C, nq)`` landings of ``C`` controls ``(A, C, nu)`` per state, simulated one macro-step ahead."""
        A, C = ctrl.shape[:2]
        st = self.graph.settings
        fk = self.sim.macro(np.repeat(self.states, C, axis=0), ctrl.reshape(A * C, -1), st.hold, st.brake)
        return fk[:, self.sim.qpos].reshape(A, C, -1)


def _register(name: str, **flags: bool) -> Callable[[Rule], Rule]:
    def add(fn: Rule) -> Rule:
        EXECUTOR_REGISTRY[name] = Executor(name, fn, **flags)
        return fn

    return add


def _look_ahead(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """``K`` uniformly random controls ``(A, K, nu)`` per state and their landing cells ``(A, K)``.

    The physics is deterministic, so the chosen look-ahead rollout is exactly the macro-step then executed.
    """
    cr, K = d.ctrlrange, d.options.n_candidates
    ck = d.rng.uniform(cr[:, 0], cr[:, 1], size=(d.A, K, len(cr)))
    land = d.graph.locate(d.macro(ck).reshape(d.A * K, -1)).reshape(d.A, K)
    return ck, land


@_register("resample", lookahead=True)
def _resample(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """Pick one of the look-ahead samples with probability proportional to ``z`` of its landing cell."""
    ck, land = _look_ahead(d)
    K = d.options.n_candidates
    if d.task.z is not None:
        w = d.task.z[: d.graph.n][land]
    else:  # proportional to z, computed from log z relative to each row's best (no underflow)
        lw = d.task.interior_log_z[land]
        top = lw.max(axis=1, keepdims=True)
        w = np.where(np.isfinite(top), np.exp(lw - np.where(np.isfinite(top), top, 0.0)), 0.0)
    tot = w.sum(axis=1, keepdims=True)
    p = np.where(tot > 0, w / np.where(tot > 0, tot, 1), 1.0 / K)
    choice = (d.rng.random((d.A, 1)) > np.cumsum(p, axis=1)).sum(axis=1).clip(0, K - 1)
    return ck[np.arange(d.A), choice], d.no_intent()


@_register("greedy", lookahead=True)
def _greedy(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """Take the look-ahead sample landing in the highest-``z`` well-sampled successor (all if none is)."""
    ck, land = _look_ahead(d)
    K = d.options.n_candidates
    w = d.ranking()[land]  # z and log z rank alike
    c = np.asarray(d.graph.counts[np.repeat(d.cells, K), land.ravel()]).reshape(d.A, K)
    good = c >= d.options.min_count
    rank = np.where(good | ~good.any(axis=1, keepdims=True), w, -np.inf)
    return ck[np.arange(d.A), np.argmax(rank, axis=1)], d.no_intent()


def _draw_next(d: Decision) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The intended next cells ``c'`` ``(A,)`` drawn from ``u(.|s)`` and their ``[lo, hi)`` sample ranges."""
    c_next = _sample_rows(d.task.interior_controlled, d.cells, d.rng)
    lo, hi = d.graph.group(d.cells, c_next)
    return c_next, lo, hi


def _stored_control(
    d: Decision, lo: np.ndarray, hi: np.ndarray, score: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """``(A, nu)`` the stored control in each ``[lo, hi)`` minimising ``score(idx) -> (A, G)``."""
    return np.array(d.graph.samples["ctrl"][_pick_in_groups(lo, hi, score)], dtype=np.float64)


@_register("target", draws_cell=True)
def _target(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """The stored control landing nearest ``c'``: verified in the simulator (``verify``), or predicted from
    the recorded ``s -> c'`` displacements."""
    c_next, lo, hi = _draw_next(d)
    g, S, x = d.graph, d.graph.samples, d.x
    goal = g.centres[c_next]
    if d.options.verify:
        return _verified_target(d, goal), c_next
    disp = g.grid.delta(S["end"], S["start"])

    def score(idx: np.ndarray) -> np.ndarray:
        land = x[:, None, :] + disp[idx]
        return np.linalg.norm(g.grid.delta(land, goal[:, None, :]) / g.grid.width, axis=2)

    return _stored_control(d, lo, hi, score), c_next


def _cell_samples(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """``(A, G)`` indices of the stored samples of each state's cell and ``(A, G)`` which are valid."""
    a, b = d.graph.cell_start[d.cells], d.graph.cell_start[d.cells + 1]
    G = max(int((b - a).max()), 1)
    idx = a[:, None] + np.arange(G)[None]
    valid = idx < b[:, None]
    return np.where(valid, idx, np.minimum(a, len(d.graph.samples["ctrl"]) - 1)[:, None]), valid


def _verified_target(d: Decision, goal: np.ndarray) -> np.ndarray:
    """Every stored control of the cell simulated from the true state; the in-graph landing nearest ``goal``."""
    if d.sim is None:
        raise ValueError("executor 'target' with verify=True needs a Simulator (sim=); or verify=False")
    g = d.graph
    idx, valid = _cell_samples(d)
    A, G = idx.shape
    ctrl = np.asarray(g.samples["ctrl"], dtype=np.float64)[idx]
    q = d.macro(ctrl)
    land = g.locate(q.reshape(A * G, -1))
    seen = np.asarray(g.counts[np.repeat(d.cells, G), land]).reshape(A, G) > 0
    dist = np.linalg.norm(g.grid.delta(q, goal[:, None, :]) / g.grid.width, axis=2)
    # in-graph landings first (an offset larger than any distance on the grid), then the nearest
    score = np.where(valid, dist + np.where(seen, 0.0, 1e6), np.inf)
    return ctrl[np.arange(A), np.argmin(score, axis=1)]


@_register("replay", draws_cell=True)
def _replay(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """A stored control replayed from the recorded samples nearest the true position (see the module)."""
    if d.options.neighbours is not None:
        return _local_replay(d)
    c_next, lo, hi = _draw_next(d)
    g, S, x = d.graph, d.graph.samples, d.x

    def score(idx: np.ndarray) -> np.ndarray:
        return np.linalg.norm(g.grid.delta(S["start"][idx], x[:, None, :]) / g.grid.width, axis=2)

    return _stored_control(d, lo, hi, score), c_next


def _local_replay(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """Of the ``neighbours`` samples of the cell nearest the true position, one drawn ``∝ z(landing)``."""
    g, S = d.graph, d.graph.samples
    idx, valid = _cell_samples(d)
    dist = np.where(
        valid, np.linalg.norm(g.grid.delta(S["start"][idx], d.x[:, None, :]) / g.grid.width, axis=2), np.inf
    )
    k = min(int(d.options.neighbours), idx.shape[1])
    near = np.take_along_axis(idx, np.argsort(dist, axis=1, kind="stable")[:, :k], axis=1)
    ok = np.take_along_axis(valid, np.argsort(dist, axis=1, kind="stable")[:, :k], axis=1)
    lw = np.where(ok, d.task.interior_log_z[S["next"][near]], -np.inf)
    top = lw.max(axis=1, keepdims=True)
    w = np.where(np.isfinite(top), np.exp(lw - np.where(np.isfinite(top), top, 0.0)), ok.astype(np.float64))
    cum = np.cumsum(w, axis=1)
    pick = (d.rng.random((d.A, 1)) * cum[:, -1:] >= cum).sum(axis=1).clip(0, k - 1)
    i = near[np.arange(d.A), pick]
    return np.array(S["ctrl"][i], dtype=np.float64), np.asarray(S["next"][i], dtype=np.int64)


def receding_candidates(ctrlrange: np.ndarray, K: int, rng: np.random.Generator, A: int) -> np.ndarray:
    """``(A, 3**nu + K, nu)`` candidate controls of ``receding``: the ``{lo, mid, hi}**nu`` grid, then ``K``
    uniformly random controls per state."""
    cr = np.asarray(ctrlrange, dtype=np.float64)
    nu = len(cr)
    levels = np.array(np.meshgrid(*[[0.0, 0.5, 1.0]] * nu, indexing="ij")).reshape(nu, -1).T
    grid = cr[:, 0] + levels * (cr[:, 1] - cr[:, 0])
    rand = rng.uniform(cr[:, 0], cr[:, 1], size=(A, K, nu))
    return np.concatenate([np.broadcast_to(grid, (A, *grid.shape)), rand], axis=1)


@_register("receding", lookahead=True, receding=True)
def _receding(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """The candidate whose full macro-step landing has the highest interpolated ``log z``."""
    ck = receding_candidates(d.ctrlrange, d.options.n_candidates, d.rng, d.A)
    C = ck.shape[1]
    land = d.macro(ck).reshape(d.A * C, -1)
    score = d.graph.interpolated_log_z(d.task.interior_log_z, land).reshape(d.A, C)
    return ck[np.arange(d.A), np.argmax(score, axis=1)], d.no_intent()


@_register("random", uses_z=False)
def _random(d: Decision) -> tuple[np.ndarray, np.ndarray]:
    """A uniformly random control (the passive dynamics)."""
    cr = d.ctrlrange
    return d.rng.uniform(cr[:, 0], cr[:, 1], size=(d.A, len(cr))), d.no_intent()


EXECUTORS = tuple(EXECUTOR_REGISTRY)  # ("resample", "greedy", "target", "replay", "receding", "random")
PLANNING_EXECUTORS = tuple(n for n, e in EXECUTOR_REGISTRY.items() if e.uses_z)


def _sample_rows(U: sp.csr_matrix, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One column per row ``rows`` drawn from the (non-empty) CSR rows of ``U`` (vectorised)."""
    a, b = U.indptr[rows], U.indptr[rows + 1]
    cum = np.cumsum(U.data)
    base = np.where(a > 0, cum[np.maximum(a - 1, 0)], 0.0)
    r = base + rng.random(len(rows)) * (cum[b - 1] - base)
    pos = np.clip(np.searchsorted(cum, r, side="right"), a, b - 1)
    return U.indices[pos]


def _pick_in_groups(lo: np.ndarray, hi: np.ndarray, score: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Per row, the sample index in ``[lo, hi)`` minimising ``score(idx) -> (A, G)`` (vectorised)."""
    G = int((hi - lo).max())
    idx = lo[:, None] + np.arange(G)[None]
    valid = idx < hi[:, None]
    idx = np.where(valid, idx, lo[:, None])
    sc = np.where(valid, score(idx), np.inf)
    return idx[np.arange(len(lo)), np.argmin(sc, axis=1)]


def check_task(graph: CellGraph, executor: Executor, task: Desirability | None) -> Desirability | None:
    """``task`` if it fits ``graph`` and ``executor``: ``ValueError`` when a planning executor has no task or
    the task's desirability is over another number of states than the graph's LMDP."""
    if not executor.uses_z:
        return task
    if task is None:
        raise ValueError(f"executor {executor.name!r} needs the task's desirability z (graph.solve(region))")
    if not isinstance(task, Desirability):
        raise TypeError(
            f"the task must be a hlmdp.desirability.Desirability (graph.solve(region)), got {type(task).__name__}"
        )
    N = graph.lmdp.n_states
    if task.lmdp.n_states != N:
        raise ValueError(f"the task's z must have shape (n_states={N},), got ({task.lmdp.n_states},)")
    return task


def choose_controls(
    graph: CellGraph,
    task: Desirability | None,
    states: np.ndarray,
    options: ExecutorOptions,
    *,
    rng: np.random.Generator,
    sim: Simulator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One batched control decision of an executor from ``A`` true simulator states (see the module).

    Args:
        graph: the :class:`~hlmdp.mujoco.graph.CellGraph`.
        task: the task's :class:`~hlmdp.desirability.Desirability` (``graph.solve(region)``); None for
            ``"random"``.
        states: ``(A, nstate)`` MuJoCo ``mjSTATE_FULLPHYSICS`` states ``[time, qpos, qvel, ...]``.
        options: the :class:`ExecutorOptions` (which executor, and its settings).
        rng: the random stream (sampled controls, cell draws, proportional choice), advanced in a fixed
            order, so a seeded run gives the same numbers.
        sim: the :class:`~hlmdp.mujoco.simulator.Simulator` that looks candidates one macro-step ahead
            (``resample``, ``greedy``, ``receding``, and ``target`` with ``verify``).

    Returns:
        ``ctrl`` ``(A, nu)`` controls to hold for the macro-step, and ``intended`` ``(A,)`` the intended
        next cell (-1 for executors without one).
    """
    if not isinstance(options, ExecutorOptions):
        raise TypeError(f"options must be ExecutorOptions, got {type(options).__name__}")
    ex = options.rule
    states = np.asarray(states, dtype=np.float64)
    nstate = mujoco.mj_stateSize(graph.model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    if states.ndim != 2 or states.shape[1] != nstate:
        raise ValueError(
            f"states must have shape (A, nstate={nstate}) ([time, qpos(nq={graph.grid.d}), qvel, ...]), "
            f"got {states.shape}"
        )
    task = check_task(graph, ex, task)
    if ex.lookahead and sim is None:
        raise ValueError(f"executor {ex.name!r} needs a Simulator (sim=) to look ahead")
    return ex.choose(Decision(graph, task, states, options, rng, sim))

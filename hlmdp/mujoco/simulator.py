"""The simulator: batched open-loop macro-steps through ``mujoco.rollout``.

A *macro-step* is a control held for ``hold`` physics steps, then ``brake`` steps of zero control that
bring the velocity close to rest. The sampler, the executors and the policies all step the physics
through :class:`Simulator`, so the graph's transitions and the executed ones are the same computation.

Divergence: when the physics blows up (a timestep too large for the model, a huge actuator gear), MuJoCo
warns and resets the rollout's data, so the state returned looks valid but holds the reset pose. A reset
shows in the state's time, which then falls short of ``start + (hold + brake) * timestep``:
:meth:`Simulator.macro` records each such rollout in :attr:`Simulator.diverged`. MuJoCo's warnings are
captured while the rollouts run (no ``MUJOCO_LOG.TXT`` in the working folder) and kept in
:attr:`Simulator.mujoco_warnings`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import mujoco
import numpy as np
from mujoco import rollout

from hlmdp.utils import mujoco_threads

__all__ = ["CHUNK", "Simulator", "capture_mujoco_warnings", "is_instability"]

CHUNK = 8192  # rollouts per mujoco.rollout call (bounds the (chunk, nstep, nstate) output array)


@contextlib.contextmanager
def capture_mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warning messages in the yielded list instead of printing them and appending to
    ``MUJOCO_LOG.TXT`` in the working folder; the previous handler is restored on exit."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def is_instability(message: str) -> bool:
    """Whether a MuJoCo warning says the simulation diverged ("Nan, Inf or huge value in QACC ...")."""
    return "unstable" in message or "Nan, Inf or huge value" in message


class Simulator:
    """Batched open-loop macro-steps through ``mujoco.rollout`` on a persistent thread pool.

    Args:
        model: a ``mujoco.MjModel`` with hinge/slide joints only (``nq == nv``).
        nthread: rollout threads (default :func:`hlmdp.utils.mujoco_threads`: ``$HLMDP_THREADS``, which
            parallel workers set to 1, else ``min(2, os.cpu_count())``; 0 or 1 runs on the calling thread).

    States are MuJoCo ``mjSTATE_FULLPHYSICS`` vectors ``(E, nstate)`` = ``[time, qpos, qvel, ...]``.
    Use as a context manager (or call :meth:`close`) so the pool is shut down.
    """

    def __init__(self, model: mujoco.MjModel, *, nthread: int | None = None) -> None:
        self.model = model
        self.nthread = mujoco_threads() if nthread is None else int(nthread)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(model, self.spec)
        self.qpos = slice(1, 1 + model.nq)
        self.qvel = slice(1 + model.nq, 1 + model.nq + model.nv)
        self._data = [mujoco.MjData(model) for _ in range(max(1, self.nthread))]
        self._pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self.steps = 0  # physics steps simulated (for throughput reports)
        self.diverged = 0  # rollouts MuJoCo reset because the physics diverged
        self.mujoco_warnings: list[str] = []  # MuJoCo's warning messages (the first few)
        d = mujoco.MjData(model)
        mujoco.mj_resetData(model, d)
        self._base = np.empty(self.nstate)
        mujoco.mj_getState(model, d, self._base, self.spec)

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def states_at(self, qpos: np.ndarray, qvel: np.ndarray | None = None) -> np.ndarray:
        """``(E, nstate)`` states at ``qpos`` ``(E, nq)`` (time 0, everything else at reset).

        At rest unless ``qvel`` ``(E, nv)`` is given.
        """
        qpos = np.atleast_2d(qpos)
        s = np.tile(self._base, (len(qpos), 1))
        s[:, self.qpos] = qpos
        if qvel is not None:
            s[:, self.qvel] = qvel
        return s

    def macro(
        self, states: np.ndarray, ctrl: np.ndarray, hold: int, brake: int, *, trajectory: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Hold ``ctrl`` ``(E, nu)`` for ``hold`` steps from ``states`` ``(E, nstate)``, then ``brake`` zero steps.

        Returns:
            the final states ``(E, nstate)``; with ``trajectory=True`` also all ``(E, hold + brake, nstate)``.
        """
        if self._pool is None:
            raise RuntimeError("Simulator is closed")
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        ctrl = np.atleast_2d(np.asarray(ctrl, dtype=np.float64))
        E, T = len(states), hold + brake
        mask = (np.arange(T) < hold).astype(np.float64)
        final = np.empty_like(states)
        traj = np.empty((E, T, self.nstate)) if trajectory else None
        with capture_mujoco_warnings() as messages:
            for a in range(0, E, CHUNK):
                b = min(a + CHUNK, E)
                control = ctrl[a:b, None, :] * mask[None, :, None]
                out, _ = self._pool.rollout(self.model, self._data, states[a:b], control)
                final[a:b] = out[:, -1]
                if traj is not None:
                    traj[a:b] = out
        self.steps += E * T
        self.mujoco_warnings = (self.mujoco_warnings + messages)[:8]
        unstable = sum(is_instability(m) for m in messages)  # one per reset rollout (its data is fresh)
        self.diverged += max(self.count_diverged(states, final, T), unstable)
        return (final, traj) if trajectory else final

    def count_diverged(self, start: np.ndarray, final: np.ndarray, nstep: int) -> int:
        """Rollouts from ``start`` to ``final`` ``(E, nstate)`` over ``nstep`` steps that MuJoCo reset after
        their first step (the time fell short) or that hold non-finite values. (A reset in the first step
        leaves the time right: :meth:`macro` also counts MuJoCo's instability warnings.)"""
        dt = self.model.opt.timestep
        short = np.abs(final[:, 0] - (start[:, 0] + nstep * dt)) > 0.5 * dt
        return int(np.count_nonzero(short | ~np.isfinite(final).all(axis=1)))

"""The local controller near a target: Jacobian-transpose PD control of an effector's planar position.

The executors move between cells, one macro-step of a sampled control at a time, which leaves control noise
at the goal. Near a target a continuous controller does better: :class:`JacobianPD` pulls the effector
body onto the target with a PD law on its (x, y) position, whose control goes to zero at the target (it
converges and stays, without buzzing). :data:`PD_GAINS` holds its settings per arm kind.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["PD_GAINS", "JacobianPD", "PDGains"]


@dataclass(frozen=True)
class PDGains:
    """The settings of a :class:`JacobianPD` for one arm kind.

    Attributes:
        body: the effector body.
        kp: stiffness (generalised force per metre).
        kd: joint damping (generalised force per unit joint velocity).
        near: hand-off radius (metres): the controller takes over within it.
    """

    body: str
    kp: float
    kd: float
    near: float


# Reacher: a 0.1 m hand-off reaches targets half a cell wide. Point mass: 4 N/m and 0.4 N s/m on the
# 0.3 kg damped mass settle in well under a second.
PD_GAINS: dict[str, PDGains] = {
    "reacher": PDGains("finger", kp=8.0, kd=0.015, near=0.1),
    "point_mass": PDGains("pointmass", kp=4.0, kd=0.4, near=0.06),
}


class JacobianPD:
    """Jacobian-transpose PD control of an effector body's planar (x, y) position, towards a target.

    ``tau = J(q)^T kp (p* - p(q)) - kd qdot`` (a generalised force), mapped to controls through the
    actuators' transmission (``u = pinv(moment^T) tau``, the moment matrix of joint and fixed-tendon
    actuators is constant) and clipped to ``ctrlrange``. Its control goes to zero at the target, so it
    converges and stays, without the control noise a macro-step executor leaves there.

    Args:
        model: the ``mujoco.MjModel`` (the controller keeps its own ``MjData``).
        body: the effector body (``"finger"`` for reachers, the point mass's body).
        kp: stiffness (generalised force per metre).
        kd: joint damping (generalised force per unit joint velocity).
        near: hand-off radius: :meth:`active` when the effector is within ``near`` of the target.
    """

    def __init__(self, model: mujoco.MjModel, body: str, *, kp: float, kd: float, near: float) -> None:
        for name, v in (("kp", kp), ("kd", kd), ("near", near)):
            if not (np.isfinite(v) and v >= 0) or (name == "near" and v == 0):
                raise ValueError(f"{name} must be {'> 0' if name == 'near' else '>= 0'}, got {v!r}")
        self.model = model
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if self.body < 0:
            raise ValueError(f"model has no body {body!r}")
        self.kp, self.kd, self.near = float(kp), float(kd), float(near)
        self.data = mujoco.MjData(model)
        mujoco.mj_forward(model, self.data)
        moment = np.zeros((model.nu, model.nv))
        if hasattr(self.data, "moment_rownnz"):  # MuJoCo >= 3.1: sparse actuator moments
            mujoco.mju_sparse2dense(
                moment, self.data.actuator_moment, self.data.moment_rownnz, self.data.moment_rowadr,
                self.data.moment_colind,
            )  # fmt: skip
        else:
            moment[:] = np.asarray(self.data.actuator_moment).reshape(model.nu, model.nv)
        self.to_ctrl = np.linalg.pinv(moment.T)
        self.ctrlrange = np.array(model.actuator_ctrlrange, dtype=np.float64)
        self._jac = np.zeros((3, model.nv))

    @classmethod
    def of(cls, model: mujoco.MjModel, gains: PDGains) -> JacobianPD:
        """The controller with the settings ``gains`` (e.g. ``PD_GAINS["reacher"]``)."""
        return cls(model, gains.body, kp=gains.kp, kd=gains.kd, near=gains.near)

    def position(self, qpos: np.ndarray) -> np.ndarray:
        """``(2,)`` world (x, y) of the effector at ``qpos``."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return np.array(self.data.xpos[self.body, :2])

    def active(self, qpos: np.ndarray, target: np.ndarray) -> bool:
        """Whether the effector is within ``near`` of ``target``."""
        return bool(np.linalg.norm(self.position(qpos) - np.asarray(target)) <= self.near)

    def control(self, qpos: np.ndarray, qvel: np.ndarray, target: np.ndarray) -> np.ndarray:
        """``(nu,)`` the PD control at ``(qpos, qvel)`` towards ``target`` (x, y)."""
        p = self.position(qpos)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacBody(self.model, self.data, self._jac, None, self.body)
        tau = self._jac[:2].T @ (self.kp * (np.asarray(target, dtype=np.float64) - p)) - self.kd * qvel
        return np.clip(self.to_ctrl @ tau, self.ctrlrange[:, 0], self.ctrlrange[:, 1])

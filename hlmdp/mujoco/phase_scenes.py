"""dm_control's suite tasks on phase-space graphs: cells over ``(qpos, qvel)``, macro-steps that hold a
sampled control without braking (:attr:`hlmdp.mujoco.grid.GridSettings.phase`).

Registered into :data:`hlmdp.mujoco.scenes.SCENES` when :mod:`hlmdp.mujoco` is imported:

* ``dmc_pendulum``, ``dmc_cartpole``, ``dmc_acrobot``: the swing-ups (``pendulum-swingup``,
  ``cartpole-swingup``, ``acrobot-swingup``); the velocity bounds hold the swings the torque limits allow.
* ``dmc_reacher_phase``, ``dmc_point_mass_phase``: reacher and point_mass, whose average-cost task of the
  suite's reward reaches *and stays* from ``z`` alone (no local hold).

A landing beyond a velocity bound is clipped to the edge cell. Where the task needs resolution the cells
are warped about the task's focus (:attr:`hlmdp.mujoco.grid.GridSettings.warp`): the upright balance of a
swing-up, the fixed target of point_mass. Each comment gives the physics steps the graph samples
(``cells * samples * hold``). The graphs carry no task: the cost of a cell is the suite's reward there,
evaluated by the policy (:mod:`hlmdp.policies.phase`).
"""

from __future__ import annotations

import numpy as np

from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.scenes import DM_CONTROL_PREFIX, Scene, register

__all__: list[str] = []

# pendulum: 120 x 100 cells, 32 samples, hold 3: 1.15e6 physics steps.
register(
    Scene(
        name="dmc_pendulum",
        file=DM_CONTROL_PREFIX + "pendulum",
        discretisation=GridSettings(
            cells=(120, 100),
            lo=(-np.pi, -10.0),
            hi=(np.pi, 10.0),
            wrap=(True, False),
            hold=3,
            brake=0,
            samples=32,
            phase=True,
            chunk=256,
        ),
        tags=("pendulum", "phase", "dm_control"),
    )
)
# cartpole (x, theta, xdot, thetadot) and acrobot (shoulder, elbow and their velocities): 4-D, RK4.
# cartpole: the cells are dense about the upright balance at the centre, at rest (warp about the origin;
# theta = 0 is upright); the rail's limit at +-1.8 m is soft (full force holds the cart at 1.804 m), so the
# outer cell centres (+-1.83 m) lie beyond it, as for the reacher's elbow.
# 15 x 36 x 15 x 30 = 243,000 cells, 16 samples, hold 4: 1.56e7 physics steps.
register(
    Scene(
        name="dmc_cartpole",
        file=DM_CONTROL_PREFIX + "cartpole",
        discretisation=GridSettings(
            cells=(15, 36, 15, 30),
            lo=(-2.0, -np.pi, -4.0, -12.0),
            hi=(2.0, np.pi, 4.0, 12.0),
            wrap=(False, True, False, False),
            hold=4,
            brake=0,
            samples=16,
            phase=True,
            chunk=1024,
            warp=(1.3, 1.5, 1.5, 1.5),
        ),
        tags=("cartpole", "phase", "dm_control"),
    )
)
register(
    Scene(
        name="dmc_acrobot",
        file=DM_CONTROL_PREFIX + "acrobot",
        discretisation=GridSettings(
            cells=(24, 24, 12, 12),
            lo=(-np.pi, -np.pi, -10.0, -20.0),
            hi=(np.pi, np.pi, 10.0, 20.0),
            wrap=(True, True, False, False),
            hold=5,
            brake=0,
            samples=8,
            phase=True,
            chunk=1024,
        ),
        tags=("acrobot", "phase", "dm_control"),
    )
)


# reacher: the shoulder wraps; a bang-bang reach stays within |qvel| <= 7.3. The elbow's range is +-160 deg
# (2.7925 rad), but its limit is soft: torque into it holds the elbow at 2.88 rad, a swing into it reaches
# 2.96. So the elbow's outer cell centres lie beyond those (+-2.968 rad: 30 cells over +-3.07): with the
# grid ending at the limit, a state pressed into it took the log z of the edge cell's centre (2.69 rad,
# inside the reward of a target near the base) while its own fingertip missed the target, and the policy
# pressed on.
# 32 x 30 x 7 x 7 = 47,040 cells, 16 samples, hold 5: 3.76e6 physics steps.
register(
    Scene(
        name="dmc_reacher_phase",
        file=DM_CONTROL_PREFIX + "reacher",
        discretisation=GridSettings(
            cells=(32, 30, 7, 7),
            lo=(-np.pi, -3.07, -8.0, -8.0),
            hi=(np.pi, 3.07, 8.0, 8.0),
            wrap=(True, False, False, False),
            hold=5,
            brake=0,
            samples=16,
            phase=True,
            chunk=1024,
        ),
        tags=("reacher", "phase", "dm_control"),
    )
)
# point_mass: the mass's top speed under full control is about 0.1 m/s; cells dense about the fixed target
# at the origin. 24 x 24 x 9 x 9 = 46,656 cells, 16 samples, hold 5: 3.73e6 physics steps.
register(
    Scene(
        name="dmc_point_mass_phase",
        file=DM_CONTROL_PREFIX + "point_mass",
        discretisation=GridSettings(
            cells=(24, 24, 9, 9),
            lo=(-0.29, -0.29, -0.12, -0.12),
            hi=(0.29, 0.29, 0.12, 0.12),
            wrap=(False, False, False, False),
            hold=5,
            brake=0,
            samples=16,
            phase=True,
            chunk=1024,
            warp=(2.0, 2.0, 1.5, 1.5),
        ),
        tags=("point_mass", "phase", "dm_control"),
    )
)

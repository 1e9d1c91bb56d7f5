"""MuJoCo embedding: scenes, rollout-sampled LMDP graphs, execution, rendering.

Modules, in the order data flows: ``grid`` (settings, cells over ``qpos``), ``mjcf`` (XML loading and
compiling), ``cells`` (the cell space: a compiled model on its grid), ``scenes`` (the registry: MJCF +
regions + default settings), ``simulator`` (batched macro-steps), ``sampling`` (chunks of sampled
macro-steps), ``graph`` (the cell graph, an :class:`hlmdp.LMDP`), ``cache`` (graphs on disk),
``discretise`` (build or load a graph), ``control`` (the local PD controller near a target),
``executors`` (the registered decision rules), ``execute`` (the batch loop of episodes in the simulator),
``render``.

Example:
    >>> from hlmdp.mujoco import discretise, execute, random_starts, scene  # doctest: +SKIP
    >>> g = discretise("point_mass_four_rooms")  # sampled once, then cached
    >>> goal = scene("point_mass_four_rooms").tasks["corner"]
    >>> task = g.solve(goal)  # a Desirability: z (or log z where z underflows)
    >>> execute(g, task, goal, random_starts(g, 16, exclude=goal, seed=0), "greedy", seed=0).metrics()
"""

from hlmdp.mujoco.cells import CellSpace
from hlmdp.mujoco.discretise import build_graph, discretise
from hlmdp.mujoco.execute import Episodes, execute, random_starts
from hlmdp.mujoco.executors import EXECUTORS, ExecutorOptions
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.scenes import SCENES, BoxRegion, Region, Scene, TargetRegion, load_model, read_model, scene

__all__ = [
    "EXECUTORS",
    "SCENES",
    "BoxRegion",
    "CellGraph",
    "CellSpace",
    "Episodes",
    "ExecutorOptions",
    "GridSettings",
    "Region",
    "Scene",
    "TargetRegion",
    "build_graph",
    "discretise",
    "execute",
    "load_model",
    "random_starts",
    "read_model",
    "scene",
]

"""MuJoCo embedding (SPEC section 8): scenes, rollout-sampled LMDP graphs, execution, rendering, demo.

Data flows ``scenes`` (MJCF + regions) -> ``discretise`` (cell graph, an :class:`hlmdp.LMDP`) ->
``execute`` (controls chosen on the graph, carried out in the simulator) -> ``render`` -> ``demo``.
"""

from hlmdp.mujoco.scenes import SCENES, BoxRegion, Scene, TargetRegion, load_model, read_model, scene

__all__ = ["SCENES", "BoxRegion", "Scene", "TargetRegion", "load_model", "read_model", "scene"]

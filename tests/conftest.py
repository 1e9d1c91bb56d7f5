import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("HLMDP_QUIET", "1")

"""Small inline MJCF models shared by the tests/test_mujoco_*.py files."""

from hlmdp.mujoco.grid import GridSettings

# A point mass in a 5 x 5 grid of 0.024 cells over [-0.06, 0.06]^2; a wall box blocks cells x=2, y=1..3.
TINY = """
<mujoco model="tiny point mass">
  <option timestep="0.02"/>
  <default>
    <joint type="slide" damping="3"/>
    <motor gear=".72" ctrlrange="-1 1" ctrllimited="true"/>
    <geom contype="0" conaffinity="0" condim="1"/>
    <default class="wall"><geom type="box" contype="0" conaffinity="1"/></default>
  </default>
  <worldbody>
    <geom name="wall_w" class="wall" pos="-.07 0 .02" size=".01 .08 .02"/>
    <geom name="wall_e" class="wall" pos=".07 0 .02" size=".01 .08 .02"/>
    <geom name="wall_s" class="wall" pos="0 -.07 .02" size=".08 .01 .02"/>
    <geom name="wall_n" class="wall" pos="0 .07 .02" size=".08 .01 .02"/>
    <geom name="wall_mid" class="wall" pos="0 0 .02" size=".012 .036 .02"/>
    <body name="mass" pos="0 0 .01">
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <geom name="mass" type="sphere" size=".01" mass=".3" contype="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x"/>
    <motor joint="y"/>
  </actuator>
</mujoco>
"""


def tiny_settings(**kw):
    base = dict(
        cells=(5, 5),
        lo=(-0.06, -0.06),
        hi=(0.06, 0.06),
        hold=10,
        brake=15,
        samples=16,
        margin=0.0105,
        walls=True,
        seed=0,
    )
    base.update(kw)
    return GridSettings(**base)

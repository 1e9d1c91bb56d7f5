import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from mujoco_models import TINY, tiny_settings

from hlmdp.mujoco.discretise import build_graph
from hlmdp.mujoco.render import floor_heat_model, gl_available, heatmap_png, render_frames, write_video

GL_OK, GL_WHY = gl_available()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no GL backend could be loaded ({GL_WHY})")

# TINY with a top-down camera and an offscreen buffer.
CAM_XML = TINY.replace(
    "<worldbody>",
    '<visual><global offwidth="320" offheight="240"/></visual>\n  <worldbody>\n'
    '    <light pos="0 0 1"/><camera name="top" pos="0 0 .2"/>\n'
    '    <geom name="floor" type="plane" size=".1 .1 .01" rgba=".2 .2 .2 1"/>',
)


@pytest.fixture(scope="module")
def graph():
    return build_graph(TINY, tiny_settings(samples=4), name="tiny", cache=False, nthread=1)


@needs_gl
def test_frames_follow_the_mass(graph):
    from hlmdp.mujoco.mjcf import compile_xml

    m = compile_xml(CAM_XML)
    q = np.array([[-0.04, -0.04], [0.04, 0.04]])
    fr = render_frames(m, q, camera="top", width=160, height=120)
    assert fr.shape == (2, 120, 160, 3) and fr.dtype == np.uint8
    assert np.abs(fr[0].astype(int) - fr[1]).sum() > 0  # the mass moved in the picture
    with pytest.raises(ValueError, match=r"qpos must have shape \(T, nq=2\)"):
        render_frames(m, np.zeros((2, 3)), camera="top")
    with pytest.raises(ValueError, match="model has no camera 'fixed'"):
        render_frames(m, q)
    np.testing.assert_array_equal(render_frames(m, q[1:], camera=0, width=160, height=120)[0], fr[1])


@needs_gl
def test_floor_heat_colours_the_cells(graph):
    from hlmdp.mujoco.mjcf import compile_xml

    values = np.where(np.arange(graph.n) == 0, 1.0, 1e-6)  # cell (0, 0) bright, the rest dark
    m = floor_heat_model(CAM_XML, graph, values)
    (fr,) = render_frames(m, np.array([[0.04, 0.04]]), camera="top", width=160, height=120)
    plain = render_frames(
        compile_xml(CAM_XML), np.array([[0.04, 0.04]]), camera="top", width=160, height=120
    )[0]
    assert np.abs(fr.astype(int) - plain).mean() > 5
    # cell (0, 0) is bottom-left in the top-down view: brighter (viridis yellow) than the top-left
    h, w = fr.shape[:2]
    assert fr[int(0.8 * h), int(0.3 * w)].sum() > fr[int(0.2 * h), int(0.3 * w)].sum()


@needs_gl
def test_videos_round_trip(tmp_path):
    import imageio.v2 as imageio

    frames = np.random.default_rng(0).integers(0, 255, size=(6, 48, 64, 3), dtype=np.uint8)
    mp4 = write_video(frames, tmp_path / "a.mp4", fps=10)
    gif = write_video(frames, tmp_path / "a.gif", fps=10)
    assert len(imageio.mimread(gif)) == 6
    with imageio.get_reader(mp4) as r:
        assert r.get_meta_data()["size"] == (64, 48)
        assert sum(1 for _ in r) == 6
    with pytest.raises(ValueError, match=r"must end in \.mp4 or \.gif"):
        write_video(frames, tmp_path / "a.avi")
    with pytest.raises(ValueError, match="uint8"):
        write_video(frames.astype(float), tmp_path / "b.mp4")


def test_heatmap_png(tmp_path, graph):
    p = heatmap_png(graph, np.linspace(1e-4, 1, graph.n), tmp_path / "h.png", title="t")
    assert p.stat().st_size > 1000 and p.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match=r"values must have shape \(n=22,\)"):
        heatmap_png(graph, np.ones(3), tmp_path / "x.png")


@needs_gl
def test_no_exception_printed_at_interpreter_exit():
    code = textwrap.dedent(
        """
        import numpy as np
        from hlmdp.mujoco.render import render_frames
        from hlmdp.mujoco.scenes import load_model
        m = load_model("reacher2")
        render_frames(m, np.zeros((3, 2)), width=64, height=48)
        import dm_control.suite  # dm_control's own at-exit hooks must stay quiet too
        """
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Exception" not in r.stderr and "Traceback" not in r.stderr, r.stderr

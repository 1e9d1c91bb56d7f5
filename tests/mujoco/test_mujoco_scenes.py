import mujoco
import numpy as np
import pytest

from hlmdp.mujoco.mjcf import resolve_xml
from hlmdp.mujoco.scenes import (
    SCENES,
    BoxRegion,
    fingertip,
    load_model,
    read_model,
    scene,
)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_scene_compiles_and_sampling_model_drops_decoration(name):
    full = load_model(name)
    bare = load_model(name, render=False)
    assert "<include" not in read_model(name)
    assert full.nq == bare.nq == len(SCENES[name].cells)
    skybox = int(mujoco.mjtTexture.mjTEXTURE_SKYBOX)
    assert skybox in full.tex_type.tolist()
    assert skybox not in bare.tex_type.tolist()


def test_four_room_walls_lie_on_cell_faces():
    s = scene("point_mass_four_rooms")
    m = load_model(s.name, render=False)
    w = (np.array(s.hi) - np.array(s.lo)) / np.array(s.cells)
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        if not name.startswith("wall_") or name in ("wall_west", "wall_east", "wall_south", "wall_north"):
            continue
        for face in (m.geom_pos[g, :2] - m.geom_size[g, :2], m.geom_pos[g, :2] + m.geom_size[g, :2]):
            k = (face - np.array(s.lo)) / w
            np.testing.assert_allclose(k, np.round(k), atol=1e-9, err_msg=name)


def test_contacts_only_between_mass_and_walls():
    m = load_model("point_mass_four_rooms", render=False)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)]
    ct, ca = m.geom_contype, m.geom_conaffinity
    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            collide = bool(ct[a] & ca[b]) or bool(ct[b] & ca[a])
            pair = {names[a], names[b]}
            expect = "pointmass" in pair and any(n.startswith("wall") for n in pair)
            assert collide == expect, pair


@pytest.mark.parametrize("name", ["reacher2", "reacher3"])
def test_fingertip_matches_mujoco_kinematics(name):
    m = load_model(name, render=False)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    q = rng.uniform(-2.5, 2.5, size=(20, m.nq))
    tip = fingertip(m, q)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")
    for i in range(len(q)):
        d.qpos[:] = q[i]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(tip[i], d.xpos[b, :2], atol=1e-12)


def test_target_cells_on_corners_cover_every_cell_the_fingertip_can_reach_into():
    from hlmdp.mujoco.grid import Grid

    s = scene("reacher2")
    m = load_model(s.name, render=False)
    grid = Grid(s.settings())
    multi = grid.unflat(np.arange(grid.n_all))
    t = s.tasks["target"]
    by_corner = t.cell_mask(m, grid.corners(multi))
    rng = np.random.default_rng(1)
    pts = grid.cell_lo(multi)[:, None, :] + rng.random((grid.n_all, 40, 2)) * grid.width
    reach = t.contains(m, pts.reshape(-1, 2)).reshape(grid.n_all, 40).any(axis=1)
    by_centre = t.contains(m, grid.centre(multi))
    assert reach.any()
    assert np.all(by_corner[reach])  # no cell that can reach the target is missed
    assert np.all(by_corner[by_centre])
    assert by_corner.sum() > by_centre.sum()  # centres alone would miss cells


def test_box_region_cells_exclude_face_neighbours():
    r = BoxRegion((0.0, 0.0), (1.0, 1.0))
    corners = np.array(
        [[[0, 0], [0.5, 0], [0, 0.5], [0.5, 0.5]], [[1, 0], [1.5, 0], [1, 0.5], [1.5, 0.5]]], float
    )
    assert r.cell_mask(None, corners).tolist() == [True, False]
    assert r.contains(None, np.array([[0.5, 0.5], [1.2, 0.5]])).tolist() == [True, False]


def test_bad_names_and_xml_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown scene 'nope'"):
        read_model("nope")
    with pytest.raises(ValueError, match="unknown scene"):
        scene("nope")
    with pytest.raises(ValueError, match="malformed MJCF XML"):
        resolve_xml("<mujoco><worldbody></mujoco>", tmp_path)
    with pytest.raises(ValueError, match="root element must be <mujoco>"):
        resolve_xml("<robot/>", tmp_path)
    with pytest.raises(ValueError, match=r"included file .missing\.xml. not found"):
        resolve_xml('<mujoco><include file="missing.xml"/></mujoco>', tmp_path)
    with pytest.raises(ValueError, match="could not compile"):
        load_model("<mujoco><worldbody><geom type='sphere'/></worldbody></mujoco>")


def test_includes_resolve_relative_to_the_including_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.xml").write_text('<mujoco><include file="b.xml"/></mujoco>')
    (tmp_path / "sub" / "b.xml").write_text('<mujoco><option timestep="0.005"/></mujoco>')
    text = resolve_xml('<mujoco><include file="sub/a.xml"/><worldbody/></mujoco>', tmp_path)
    assert load_model(text).opt.timestep == 0.005

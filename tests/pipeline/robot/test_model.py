"""Robot descriptions and model loading: built-in Go2 (mesh and primitive looks), Menagerie's Go2, URDF, and
clear errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.robot.description import DESCRIPTIONS_DIR, DescriptionError, load_description
from pipeline.robot.go2 import MESH_DIR
from pipeline.robot.kinematics import mujoco_body_poses
from pipeline.robot.model import load_robot
from pipeline.robot.urdf import to_urdf
from tests.conftest import MENAGERIE_GO2, random_states


def test_go2_description_has_the_standard_layout(go2):
    d = go2.description
    assert d.joints[:3] == ("FL_hip_joint", "FL_thigh_joint", "FL_calf_joint")
    assert [j[:2] for j in d.joints[::3]] == ["FL", "FR", "RL", "RR"]
    np.testing.assert_allclose(go2.default_state(), [0, 0, 0.275, 1, 0, 0, 0, *[0.0, 0.9, -1.8] * 4])
    assert len(d.landmarks) >= 20
    kinds = {name.split("_", 1)[-1] for name in d.landmark_names}
    assert {"foot", "knee", "hip", "abduction"} <= kinds
    assert {"base_front", "base_back", "base_center", "head"} <= set(d.landmark_names)
    assert d.tracking.action_scale == 0.25 and len(d.kp) == 12 and len(d.kd) == 12


def test_builtin_go2_needs_no_file_outside_the_repo(go2):
    assert go2.description.model == "builtin:go2"
    m = go2.model
    assert m.nq == 19 and m.nu == 12
    assert m.body_subtreemass[go2.body_ids[0]] == pytest.approx(15.2, abs=0.3)  # the Go2 weighs ~15 kg
    np.testing.assert_allclose(go2.joint_limits[:3], [[-1.0472, 1.0472], [-1.5708, 3.4907], [-2.7227, -0.83776]])
    np.testing.assert_allclose(go2.joint_limits[7], [-0.5236, 4.5379])  # rear thigh
    assert "canonical" in [m.camera(i).name for i in range(m.ncam)]
    # Its look is the real robot's meshes, vendored with their licence and notice.
    assert go2.description.appearance == "mesh" and m.nmesh == 16
    assert {"LICENSE", "NOTICE"} <= {p.name for p in MESH_DIR.iterdir()}
    assert MESH_DIR.is_relative_to(Path(pipeline.__file__).parent)
    assert sum(p.stat().st_size for p in MESH_DIR.iterdir()) < 5e6


def _visual_meshes(robot) -> dict[tuple[str, str], np.ndarray]:
    """(body, mesh) → world bounding box (2, 3) of that visual mesh's vertices, in the default pose."""
    import mujoco

    m, data = robot.model, robot.new_data()
    mujoco.mj_forward(m, data)
    out = {}
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = m.geom_dataid[g]
        local = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        world = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        out[(m.body(m.geom_bodyid[g]).name, m.mesh(mesh).name)] = np.stack([world.min(0), world.max(0)])
    return out


def test_the_mesh_look_draws_menageries_meshes_where_menagerie_does(go2, menagerie_go2):
    ours, theirs = _visual_meshes(go2), _visual_meshes(menagerie_go2)
    assert sorted(ours) == sorted(theirs)
    for key, box in ours.items():  # ours are decimated further: the same extents within 2 mm
        np.testing.assert_allclose(box, theirs[key], atol=2e-3, err_msg=str(key))


def test_the_primitive_look_is_selectable_and_simulates_the_same(go2):
    primitive = load_robot("go2", appearance="primitive")
    assert primitive.model.nmesh == 0 and go2.with_appearance("primitive").model.nmesh == 0
    assert _collision_primitives(primitive) == _collision_primitives(go2)
    np.testing.assert_allclose(primitive.model.body_mass, go2.model.body_mass)
    np.testing.assert_allclose(primitive.model.body_inertia, go2.model.body_inertia)


def test_a_look_belongs_to_built_in_models(menagerie_go2, tmp_path):
    with pytest.raises(DescriptionError, match="renders its own meshes"):
        load_robot("go2", model_path=MENAGERIE_GO2, appearance="primitive")
    with pytest.raises(DescriptionError, match="renders its own meshes"):
        menagerie_go2.with_appearance("primitive")
    data = yaml.safe_load((DESCRIPTIONS_DIR / "go2.yaml").read_text()) | {"appearance": "cartoon"}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match="appearance"):
        load_description(path)


def test_default_pose_is_inside_limits_and_collision_free(go2):
    import mujoco

    data = go2.new_data()
    mujoco.mj_forward(go2.model, data)
    robot_geoms = set(range(go2.model.ngeom)) - {go2.model.geom("floor").id}
    self_contacts = [c for c in data.contact[: data.ncon] if c.geom1 in robot_geoms and c.geom2 in robot_geoms]
    assert not self_contacts
    lo, hi = go2.joint_limits.T
    assert ((go2.default_state()[7:] >= lo) & (go2.default_state()[7:] <= hi)).all()


def _collision_primitives(robot) -> list[tuple]:
    m = robot.model
    out = []
    for b in robot.body_ids:
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            if m.geom_contype[g] or m.geom_conaffinity[g]:
                out.append(
                    (m.body(b).name, int(m.geom_type[g]), *np.round(m.geom_size[g], 4), *np.round(m.geom_pos[g], 4))
                )
    return sorted(out)


def test_menagerie_go2_loads_with_the_same_description(menagerie_go2, go2):
    assert menagerie_go2.description.model == str(MENAGERIE_GO2.resolve())  # it names the model it is used with
    assert replace(menagerie_go2.description, model=go2.description.model) == go2.description
    assert menagerie_go2.model.nmesh > 0
    assert menagerie_go2.body_names == go2.body_names
    # The built-in model collides with exactly Menagerie's collision primitives.
    assert _collision_primitives(go2) == _collision_primitives(menagerie_go2)


def test_urdf_export_loads_back_with_identical_kinematics(go2, tmp_path):
    urdf = tmp_path / "go2.urdf"
    urdf.write_text(to_urdf(go2))
    loaded = load_robot("go2", model_path=urdf)
    states = random_states(go2, 50, seed=4)
    np.testing.assert_allclose(mujoco_body_poses(loaded, states)[0], mujoco_body_poses(go2, states)[0], atol=1e-9)
    np.testing.assert_allclose(loaded.joint_limits, go2.joint_limits, atol=1e-9)
    np.testing.assert_allclose(loaded.model.body_mass, go2.model.body_mass, rtol=1e-6)


def test_another_quadruped_loads_from_a_description_file(tmp_path):
    data = yaml.safe_load((DESCRIPTIONS_DIR / "go2.yaml").read_text())
    data.update(name="menagerie_go2", model=str(MENAGERIE_GO2))
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    robot = load_robot(path)
    assert robot.description.name == "menagerie_go2"
    assert robot.model.nmesh > 0


def test_state_to_qpos_follows_the_model_joint_order(go2):
    state = go2.default_state()
    state[7:] = np.arange(12) * 0.01
    qpos = go2.state_to_qpos(state)
    np.testing.assert_allclose(go2.qpos_to_state(qpos), state)
    assert qpos[go2.joint_qpos_adr[5]] == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"joints": ["FL_hip_joint"] * 12}, "unique"),
        ({"joints": ["a"] * 3}, "12 names"),
        ({"default_pose": {"root_height": 0.27, "joints": [0.0]}}, "12 values"),
        ({"landmarks": "feet"}, "invalid robot description"),
        ({"camera": {"lookat": [0, 0, 0], "distance": 1.0, "azimuth": 0, "elevation": 0, "fovy": 200}}, "fovy"),
    ],
)
def test_malformed_descriptions_fail_clearly(tmp_path, change, message):
    data = yaml.safe_load((DESCRIPTIONS_DIR / "go2.yaml").read_text()) | change
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match=message):
        load_description(path)


def test_description_naming_a_missing_joint_or_body_fails_clearly(tmp_path):
    data = yaml.safe_load((DESCRIPTIONS_DIR / "go2.yaml").read_text())
    data["joints"] = [*data["joints"][:11], "tail_joint"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match="tail_joint"):
        load_robot(path)
    data = yaml.safe_load((DESCRIPTIONS_DIR / "go2.yaml").read_text())
    data["landmarks"][0]["body"] = "nose"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match="nose"):
        load_robot(path)


def test_unknown_robot_and_missing_model_fail_clearly(tmp_path):
    with pytest.raises(DescriptionError, match="unknown robot"):
        load_description("spot")
    with pytest.raises(DescriptionError, match="does not exist"):
        load_robot("go2", model_path=tmp_path / "nope.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body name='base'></worldbody></mujoco>")
    with pytest.raises(DescriptionError, match="cannot load"):
        load_robot("go2", model_path=broken)

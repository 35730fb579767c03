"""The biped asset and its Newton model (CPU, small)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import newton
import numpy as np
import pytest
import warp as wp
from pxr import Sdf, Usd, UsdGeom, UsdPhysics

from warpbiped.robot import JOINT_NAMES, ROBOTS, ActuatorConfig, RobotConfig
from warpbiped.robot.model import add_biped, asset_path, build_model
from warpbiped.soil.ground import Ground

ROBOT = RobotConfig()
DT = 1.0e-3
"""Time step [s]."""


@pytest.fixture(scope="module")
def planar():
    return build_model(2, device="cpu", root="planar")


@pytest.fixture(scope="module")
def free():
    return build_model(1, device="cpu", root="free")


def box_corners(model: newton.Model, state: newton.State, shape: int) -> np.ndarray:
    """World positions [m] of the 8 corners of a box shape, shape ``(8, 3)``."""
    body_tf = wp.transform(*state.body_q.numpy()[model.shape_body.numpy()[shape]])
    world_tf = body_tf * wp.transform(*model.shape_transform.numpy()[shape])
    half = model.shape_scale.numpy()[shape]
    signs = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    return np.array([wp.transform_point(world_tf, wp.vec3(*(np.array(s) * half))) for s in signs])


@pytest.mark.parametrize("robot", ROBOTS)
def test_asset_is_up_to_date(tmp_path, robot):
    tool = Path(__file__).resolve().parents[1] / "tools" / "make_asset.py"
    subprocess.run([sys.executable, str(tool), str(tmp_path)], check=True, capture_output=True)
    assert (tmp_path / f"{robot}.usda").read_text() == asset_path(robot).read_text()


def test_stage_metadata():
    stage = Usd.Stage.Open(str(asset_path()))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdPhysics.GetStageKilogramsPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().HasAPI(UsdPhysics.ArticulationRootAPI)


def test_mass(planar):
    model = planar.model
    mass_per_world = np.bincount(model.body_world.numpy(), weights=model.body_mass.numpy())
    np.testing.assert_allclose(mass_per_world, [ROBOT.total_mass] * 2, rtol=1e-6)
    assert ROBOT.total_mass == pytest.approx(17.5)


def test_joints(planar):
    model, dofs = planar.model, planar.indices.joint_dofs[0]
    revolute = model.joint_type.numpy() == newton.JointType.REVOLUTE
    assert revolute.sum() == 2 * len(JOINT_NAMES)
    labels = [label.rsplit("/", 1)[-1] for label, r in zip(model.joint_label, revolute, strict=True) if r]
    assert sorted(labels[: len(JOINT_NAMES)]) == sorted(JOINT_NAMES)
    lower, upper = np.array(ROBOT.joint_limits_rad()).T
    np.testing.assert_allclose(model.joint_limit_lower.numpy()[dofs], lower, rtol=1e-6)
    np.testing.assert_allclose(model.joint_limit_upper.numpy()[dofs], upper, rtol=1e-6)
    np.testing.assert_allclose(model.joint_effort_limit.numpy()[dofs], ActuatorConfig().peak_torques())
    np.testing.assert_allclose(model.joint_limit_kd.numpy()[dofs], ROBOT.joint_stop_damping(), rtol=1e-6)
    np.testing.assert_allclose(model.joint_axis.numpy()[dofs], [[0.0, 1.0, 0.0]] * len(JOINT_NAMES))
    # Torque-driven: no drive gains, Newton's EFFORT mode; passive armature and damping from RobotConfig.
    assert (model.joint_target_mode.numpy()[dofs] == int(newton.JointTargetMode.EFFORT)).all()
    assert not model.joint_target_ke.numpy()[dofs].any() and not model.joint_target_kd.numpy()[dofs].any()
    np.testing.assert_allclose(model.joint_armature.numpy()[dofs], ROBOT.joint_armature)
    np.testing.assert_allclose(model.joint_damping.numpy()[dofs], ROBOT.joint_damping)


def test_neutral_pose(planar):
    model, idx = planar.model, planar.indices
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    for foot in idx.foot_shapes.ravel():
        corners = box_corners(model, state, foot)
        np.testing.assert_allclose(np.sort(corners[:, 2])[:4], 0.0, atol=1e-6)  # flat sole at z = 0
    lowest = min(box_corners(model, state, s)[:, 2].min() for s in idx.shapes.ravel())
    assert lowest == pytest.approx(0.0, abs=1e-6)
    body_q = state.body_q.numpy()
    np.testing.assert_allclose(body_q[idx.pelvis_body, 2], ROBOT.standing_hip_height, atol=1e-6)
    np.testing.assert_allclose(body_q[:, 3:], [[0.0, 0.0, 0.0, 1.0]] * model.body_count, atol=1e-7)


def test_adjacent_links_do_not_collide(planar):
    model = planar.model
    shape_of_body = {b: s for s, b in enumerate(model.shape_body.numpy()) if b >= 0}
    pairs = set(model.shape_collision_filter_pairs)
    parents, children = model.joint_parent.numpy(), model.joint_child.numpy()
    for p, c in zip(parents, children, strict=True):
        if p >= 0:
            assert tuple(sorted((shape_of_body[p], shape_of_body[c]))) in pairs


@pytest.mark.parametrize(("root", "dofs", "coords"), [("planar", 3, 3), ("free", 6, 7)])
def test_root_joint(planar, free, root, dofs, coords):
    biped = planar if root == "planar" else free
    idx = biped.indices
    assert biped.root == root
    assert idx.root_dofs.shape == (biped.num_worlds, dofs)
    assert idx.root_coords.shape == (biped.num_worlds, coords)
    assert biped.model.joint_dof_count == biped.num_worlds * (dofs + len(JOINT_NAMES))
    # Root coordinates are the pelvis pose in the world frame.
    height = biped.model.joint_q.numpy()[idx.root_coords[0, 1 if root == "planar" else 2]]
    assert height == pytest.approx(ROBOT.standing_hip_height)


def test_worlds_replicate(planar):
    model, idx = planar.model, planar.indices
    per_world = {
        "body": model.body_count // 2,
        "coord": model.joint_coord_count // 2,
        "dof": model.joint_dof_count // 2,
        "shape": model.shape_count // 2,
    }
    for name, kind in [
        ("pelvis_body", "body"),
        ("torso_body", "body"),
        ("foot_bodies", "body"),
        ("joint_coords", "coord"),
        ("joint_dofs", "dof"),
        ("root_coords", "coord"),
        ("root_dofs", "dof"),
        ("shapes", "shape"),
        ("foot_shapes", "shape"),
        ("soil_shapes", "shape"),
    ]:
        table = getattr(idx, name)
        assert table.shape[0] == 2
        np.testing.assert_array_equal(table[1] - table[0], per_world[kind], err_msg=name)
    assert idx.shapes.shape == (2, 8)
    body_world, shape_world = model.body_world.numpy(), model.shape_world.numpy()
    qd_start = list(model.joint_qd_start.numpy())
    for w in range(2):
        assert (body_world[idx.foot_bodies[w]] == w).all() and (shape_world[idx.shapes[w]] == w).all()
        assert model.body_label[idx.pelvis_body[w]].endswith("/pelvis")
        assert model.body_label[idx.torso_body[w]].endswith("/torso")
        assert [model.body_label[b].rsplit("/", 1)[-1] for b in idx.foot_bodies[w]] == ["left_foot", "right_foot"]
        soil_bodies = model.shape_body.numpy()[idx.soil_shapes[w]]
        names = [model.body_label[b].rsplit("/", 1)[-1] for b in soil_bodies]
        assert names == ["left_foot", "right_foot", "left_shank", "right_shank"]  # the feet first
        np.testing.assert_array_equal(model.shape_body.numpy()[idx.foot_shapes[w]], idx.foot_bodies[w])
        joints = [qd_start.index(d) for d in idx.joint_dofs[w]]
        assert [model.joint_label[j].rsplit("/", 1)[-1] for j in joints] == list(JOINT_NAMES)
        np.testing.assert_array_equal(model.joint_q_start.numpy()[joints], idx.joint_coords[w])


def write_broken(tmp_path: Path, edit) -> Path:
    """A copy of the asset edited by ``edit(stage)``."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.ImportFromString(asset_path().read_text())
    stage = Usd.Stage.Open(layer)
    edit(stage)
    out = tmp_path / "broken.usda"
    layer.Export(str(out))
    return out


def remove_articulation_root(stage):
    stage.GetPrimAtPath("/biped").RemoveAPI(UsdPhysics.ArticulationRootAPI)


def remove_foot(stage):
    stage.RemovePrim("/biped/left_foot")


def clear_body0(stage):
    UsdPhysics.Joint(stage.GetPrimAtPath("/biped/joints/left_knee")).GetBody0Rel().ClearTargets(True)


def remove_joint(stage):
    stage.RemovePrim("/biped/joints/right_ankle")


def add_joint(stage):
    joint = UsdPhysics.RevoluteJoint.Define(stage, "/biped/joints/extra")
    joint.CreateBody0Rel().SetTargets(["/biped/pelvis"])
    joint.CreateBody1Rel().SetTargets(["/biped/torso"])


def rename_joint(stage):
    layer = stage.GetRootLayer()
    assert Sdf.CopySpec(layer, "/biped/joints/left_hip", layer, "/biped/joints/hip")
    stage.RemovePrim("/biped/joints/left_hip")


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (remove_articulation_root, "no PhysicsArticulationRootAPI on /biped"),
        (remove_foot, r"articulation /biped lacks rigid bodies \['left_foot'\]"),
        (clear_body0, "joint /biped/joints/left_knee: physics:body0"),
        (remove_joint, "articulation /biped needs 7 revolute joints"),
        (add_joint, "'/biped/joints/extra'"),
        (rename_joint, r"lacks revolute joints \['left_hip'\], has \[.*'/biped/joints/hip'"),
    ],
)
def test_malformed_asset(tmp_path, edit, pattern):
    """Each broken asset raises a ValueError naming the offending prim."""
    path = write_broken(tmp_path, edit)
    with pytest.raises(ValueError, match=pattern):
        add_biped(newton.ModelBuilder(), path)


def test_missing_asset(tmp_path):
    path = tmp_path / "nope.usda"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        add_biped(newton.ModelBuilder(), path)


def step(model: newton.Model, solver, steps: int) -> newton.State:
    """Step ``model`` from its initial joint state with zero joint torques."""
    state_0, state_1, control = model.state(), model.state(), model.control()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state_0)
    for _ in range(steps):
        state_0.clear_forces()
        solver.step(state_0, state_1, control, None, DT)
        state_0, state_1 = state_1, state_0
    return state_0


def test_planar_root_both_solvers():
    """A planar biped thrown without ground moves alike under Featherstone and MuJoCo (Warp)."""
    root_velocity = (1.0, 0.5, 2.0)  # forward [m/s], up [m/s], pitch rate [rad/s]
    steps = 100
    final = {}
    for name in ("featherstone", "mujoco"):
        biped = build_model(1, device="cpu", root="planar")
        model, idx = biped.model, biped.indices
        qd = model.joint_qd.numpy()
        qd[idx.root_dofs[0]] = root_velocity
        model.joint_qd.assign(qd)
        if name == "mujoco":
            solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=False)
        else:
            solver = newton.solvers.SolverFeatherstone(model, angular_damping=0.0)
        final[name] = step(model, solver, steps).joint_q.numpy()[idx.root_coords[0]]
    np.testing.assert_allclose(final["featherstone"], final["mujoco"], atol=1e-3)
    # Torque-free, the body spins at a constant rate.
    assert final["mujoco"][2] == pytest.approx(root_velocity[2] * steps * DT, abs=1e-3)


def test_mujoco_stands_on_ground():
    """Two worlds on the rigid ground with zero torque stay finite and upright for 0.3 s."""
    biped = build_model(2, device="cpu", root="planar", ground=Ground(2, device="cpu", shared=True))
    solver = newton.solvers.SolverMuJoCo(biped.model, use_mujoco_cpu=False)
    state = step(biped.model, solver, 300)
    body_q = state.body_q.numpy()
    assert np.isfinite(body_q).all() and np.isfinite(state.body_qd.numpy()).all()
    np.testing.assert_allclose(body_q[biped.indices.pelvis_body, 2], ROBOT.standing_hip_height, atol=0.01)


def test_a_custom_robot_config_builds_the_robot_it_describes():
    """No mismatch between the simulated asset and the config the env takes torques, weight and IK from."""
    robot = RobotConfig(foot_mass=2.0, thigh_length=0.25)
    actuator = ActuatorConfig(tau_peak=(40.0, 80.0, 60.0, 40.0))
    biped = build_model(1, device="cpu", root="planar", robot=robot, actuator=actuator)
    model, ix = biped.model, biped.indices
    masses = model.body_mass.numpy()
    assert masses[ix.foot_bodies[0]] == pytest.approx([2.0, 2.0])
    assert masses.sum() == pytest.approx(robot.total_mass)
    knee = ix.joint_dofs[0, JOINT_NAMES.index("left_knee")]
    assert model.joint_effort_limit.numpy()[knee] == pytest.approx(60.0)
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    pelvis_z = state.body_q.numpy()[ix.pelvis_body[0], 2]
    assert pelvis_z == pytest.approx(robot.standing_hip_height, abs=1e-6)

"""Load the biped asset into Newton and build the many-world model.

The asset (``assets/<robot>.usda``, written by ``tools/make_asset.py``) holds the robot's torque-driven revolute
joints (7 for ``biped7``; 11 for ``biped11``, whose roll and pitch prims of one body pair Newton merges into a 2-DOF
D6 joint) but no root joint; :func:`add_biped` adds one:

* ``"planar"``: a D6 joint with linear axes x (forward) and z (up) and angular axis y (pitch), 3 DOF.
  Newton has no planar joint type; a D6 joint runs on both :class:`newton.solvers.SolverFeatherstone`
  and :class:`newton.solvers.SolverMuJoCo` (as two slide joints and a hinge).
* ``"free"``: a 6-DOF free joint.

Either way the root coordinates are the pelvis pose in the world frame: ``(x, z, pitch)`` [m, m, rad]
for the planar root, ``(x, y, z, qx, qy, qz, qw)`` for the free one. Zero joint angles are the neutral
pose (standing straight, flat feet, soles at z = 0).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
from pathlib import Path

import newton
import numpy as np
import warp as wp
from pxr import Sdf, Usd, UsdPhysics

from warpbiped.robot import GRAVITY, ActuatorConfig, RobotConfig
from warpbiped.robot.asset import make_stage
from warpbiped.soil.ground import Ground, add_rigid_ground

PELVIS = "pelvis"
TORSO = "torso"
FEET = ("left_foot", "right_foot")
SHANKS = ("left_shank", "right_shank")
UPPER_BODIES = (PELVIS, TORSO, "left_thigh", "right_thigh")
"""The bodies that must stay above the ground (a fall otherwise), in the order of
:meth:`~warpbiped.robot.RobotConfig.upper_body_sizes`."""
ROOTS = ("planar", "free")
GRAVITY_VECTOR = (0.0, 0.0, -GRAVITY)
"""[m/s²]"""


def _planar_root() -> dict:
    """The planar root joint (D6: slide x, slide z, hinge y) as :meth:`newton.ModelBuilder.add_joint` arguments."""
    axis = newton.ModelBuilder.JointDofConfig
    return {
        "joint_type": newton.JointType.D6,
        "linear_axes": [axis(axis=newton.Axis.X), axis(axis=newton.Axis.Z)],
        "angular_axes": [axis(axis=newton.Axis.Y)],
    }


def asset_path(robot: str = "biped7") -> Path:
    """Path of the packaged asset of the robot variant ``robot`` (:data:`~warpbiped.robot.ROBOTS`)."""
    return Path(str(importlib.resources.files("warpbiped.assets").joinpath(f"{robot}.usda")))


def _index_field(kind: str):
    return dataclasses.field(metadata={"kind": kind})


@dataclasses.dataclass(frozen=True)
class BipedIndices:
    """Indices of one biped's entities into the builder/model arrays.

    As returned by :func:`add_biped` the arrays index one robot; in :class:`BipedModel` every array
    gains a leading world axis (``(world, ...)``).
    """

    pelvis_body: np.ndarray = _index_field("body")
    """Body index of the pelvis (the root body), shape ``()``."""
    torso_body: np.ndarray = _index_field("body")
    """Body index of the torso, shape ``()``."""
    foot_bodies: np.ndarray = _index_field("body")
    """Body indices of the left and right foot, shape ``(2,)``."""
    upper_bodies: np.ndarray = _index_field("body")
    """Body indices of :data:`UPPER_BODIES` (pelvis, torso, thighs), shape ``(4,)``."""
    joint_coords: np.ndarray = _index_field("coord")
    """Indices into ``joint_q`` of the actuated joints in :attr:`RobotConfig.joints` order, shape ``(joint,)``."""
    joint_dofs: np.ndarray = _index_field("dof")
    """Indices into ``joint_qd``/``joint_f`` of the actuated joints in :attr:`RobotConfig.joints` order, shape
    ``(joint,)``."""
    root_coords: np.ndarray = _index_field("coord")
    """Indices into ``joint_q`` of the root joint, shape ``(3,)`` planar or ``(7,)`` free."""
    root_dofs: np.ndarray = _index_field("dof")
    """Indices into ``joint_qd``/``joint_f`` of the root joint, shape ``(3,)`` planar or ``(6,)`` free."""
    shapes: np.ndarray = _index_field("shape")
    """Collision shape indices of all the robot's bodies, shape ``(n_shapes,)``."""
    foot_shapes: np.ndarray = _index_field("shape")
    """Collision shape indices of the left and right foot, shape ``(2,)``."""
    soil_shapes: np.ndarray = _index_field("shape")
    """Collision shapes that meet the SCM soil, shape ``(4,)``: the feet, then the shanks (which reach into deep
    ruts). The bodies above them leave the ground only by falling, which ends the episode. The feet come first:
    a node under two windows belongs to the first, so each foot's block settles its own footprint."""

    def replicated(self, num_worlds: int, world: newton.ModelBuilder) -> BipedIndices:
        """The indices of ``num_worlds`` copies of the builder ``world``, each field shaped ``(world, ...)``."""
        counts = {
            "body": world.body_count,
            "coord": world.joint_coord_count,
            "dof": world.joint_dof_count,
            "shape": world.shape_count,
        }
        tables = {}
        for field in dataclasses.fields(self):
            local = getattr(self, field.name)
            offsets = np.arange(num_worlds) * counts[field.metadata["kind"]]
            tables[field.name] = local + offsets.reshape((num_worlds,) + (1,) * local.ndim)
        return BipedIndices(**tables)


@dataclasses.dataclass(frozen=True)
class BipedModel:
    """A finalized many-world biped model and its per-world index tables."""

    model: newton.Model
    root: str
    """``"planar"`` or ``"free"``."""
    indices: BipedIndices
    """Per-world indices, each array shaped ``(world, ...)``."""

    @property
    def num_worlds(self) -> int:
        return self.model.world_count


def _validate_stage(stage: Usd.Stage, path: Path, joint_names: tuple[str, ...]) -> None:
    """Check the structure :func:`add_biped` relies on.

    Raises:
        ValueError: naming the offending prim path.
    """
    prims = list(stage.Traverse())
    roots = [prim for prim in prims if prim.HasAPI(UsdPhysics.ArticulationRootAPI)]
    if not roots:
        default = stage.GetDefaultPrim()
        raise ValueError(f"{path}: no PhysicsArticulationRootAPI on {default.GetPath() if default else '/'} or below")
    root = str(roots[0].GetPath())
    bodies = {prim.GetPath(): prim.GetName() for prim in prims if prim.HasAPI(UsdPhysics.RigidBodyAPI)}
    missing_bodies = [name for name in (PELVIS, TORSO, *FEET) if name not in bodies.values()]
    if missing_bodies:
        raise ValueError(f"{path}: articulation {root} lacks rigid bodies {missing_bodies}")
    joints = [UsdPhysics.Joint(prim) for prim in prims if prim.IsA(UsdPhysics.Joint)]
    for joint in joints:
        for rel in (joint.GetBody0Rel(), joint.GetBody1Rel()):
            targets = rel.GetTargets()
            if len(targets) != 1 or targets[0] not in bodies:
                raise ValueError(f"{path}: joint {joint.GetPath()}: {rel.GetName()} must target one rigid body")
    revolute = [str(joint.GetPath()) for joint in joints if joint.GetPrim().IsA(UsdPhysics.RevoluteJoint)]
    if len(revolute) != len(joint_names):
        raise ValueError(f"{path}: articulation {root} needs {len(joint_names)} revolute joints, has {revolute}")
    missing_joints = sorted(set(joint_names) - {Sdf.Path(p).name for p in revolute})
    if missing_joints:
        raise ValueError(f"{path}: articulation {root} lacks revolute joints {missing_joints}, has {revolute}")


def _joint_ranges(builder: newton.ModelBuilder, joint: int) -> tuple[range, range]:
    """Index ranges of ``joint``'s coordinates in ``joint_q`` and DOFs in ``joint_qd``."""
    dofs, coords = newton.JointType(builder.joint_type[joint]).dof_count(sum(builder.joint_dof_dim[joint]))
    q0, qd0 = builder.joint_q_start[joint], builder.joint_qd_start[joint]
    return range(q0, q0 + coords), range(qd0, qd0 + dofs)


AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0)}


def _axis_offset(builder: newton.ModelBuilder, joint: int, axis: str) -> int:
    """Offset within ``joint``'s DOFs (and, its DOFs all angles, its coordinates) of its DOF about ``axis``: 0 for
    a revolute joint, the matching axis of a merged roll-and-pitch D6 joint."""
    _, dofs = _joint_ranges(builder, joint)
    axes = [tuple(builder.joint_axis[d]) for d in dofs]
    return next(i for i, a in enumerate(axes) if np.allclose(a, AXES[axis]))


def add_biped(
    builder: newton.ModelBuilder,
    path: str | Path | None = None,
    root: str = "planar",
    robot: RobotConfig = RobotConfig(),
    actuator: ActuatorConfig = ActuatorConfig(),
) -> BipedIndices:
    """Add one biped from a USD asset to ``builder`` with a planar or free root joint.

    Without ``path`` the biped is ``robot`` with ``actuator``'s torque limits: its variant's packaged
    asset (:func:`asset_path`) when the robot's other fields and the peak torques are the defaults, else a stage built
    from them in memory (:func:`warpbiped.robot.asset.make_stage`), so that masses, sizes, limits and torques always
    match the config the env reads.

    The actuated joints get ``robot``'s armature [kg·m²] and damping [N·m·s/rad], and joint stops of its
    stiffness with critical damping (:meth:`RobotConfig.joint_stop_damping`); the root joint has none of them.
    Shapes of bodies connected by a joint never collide with each other (the asset's joints leave
    ``physics:collisionEnabled`` false, so Newton filters each parent/child pair); other pairs of the robot's
    shapes do collide.

    Args:
        builder: The builder to add to.
        path: A USD asset file; then ``robot`` must describe it (only its armature, damping and joint stops are
            applied).
        root: ``"planar"`` (x, z, pitch; 3 DOF) or ``"free"`` (6 DOF).
        robot: The robot.
        actuator: The joint motors (their peak torques are the joints' effort limits).

    Returns:
        The robot's body, joint and shape indices in ``builder``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: ``root`` is unknown, or the asset is malformed (the message names the prim path).
    """
    if root not in ROOTS:
        raise ValueError(f"root must be one of {ROOTS}, got {root!r}")
    if builder.up_axis != newton.Axis.Z:
        raise ValueError(f"the biped needs a Z-up builder, got up axis {builder.up_axis}")
    if path is None and (robot != RobotConfig(name=robot.name) or actuator.tau_peak != ActuatorConfig().tau_peak):
        stage, path = make_stage(robot, actuator), Path(f"<stage built from {robot}, {actuator}>")
    else:
        path = Path(path) if path is not None else asset_path(robot.name)
        if not path.is_file():
            raise FileNotFoundError(f"biped asset not found: {path}")
        stage = Usd.Stage.Open(str(path))
    _validate_stage(stage, path, robot.joint_names)
    base = {"base_joint": _planar_root()} if root == "planar" else {"floating": True}
    result = builder.add_usd(stage, **base)

    bodies = {Sdf.Path(p).name: i for p, i in result["path_body_map"].items()}
    joints = {Sdf.Path(p).name: i for p, i in result["path_joint_map"].items()}
    pelvis = bodies[PELVIS]
    root_joint = builder.joint_child.index(pelvis)
    root_coords, root_dofs = _joint_ranges(builder, root_joint)
    if root == "planar":
        # Make the coordinates absolute: joint frame at the world origin, pelvis height in z.
        builder.joint_X_p[root_joint] = wp.transform_identity()
        builder.joint_q[root_coords[1]] = float(builder.body_q[pelvis].p[2])
    actuated = [joints[spec.name] for spec in robot.joints]
    offsets = [_axis_offset(builder, joint, spec.axis) for joint, spec in zip(actuated, robot.joints, strict=True)]
    coords = [builder.joint_q_start[j] + offset for j, offset in zip(actuated, offsets, strict=True)]
    dofs = [builder.joint_qd_start[j] + offset for j, offset in zip(actuated, offsets, strict=True)]
    for dof, stop_damping in zip(dofs, robot.joint_stop_damping(), strict=True):
        builder.joint_armature[dof] = robot.joint_armature
        builder.joint_damping[dof] = robot.joint_damping
        builder.joint_limit_ke[dof] = robot.joint_stop_stiffness
        builder.joint_limit_kd[dof] = stop_damping

    robot_bodies = set(bodies.values())
    shapes = [
        s
        for s in range(builder.shape_count)
        if builder.shape_body[s] in robot_bodies and builder.shape_flags[s] & newton.ShapeFlags.COLLIDE_SHAPES
    ]
    foot_bodies = [bodies[name] for name in FEET]
    return BipedIndices(
        pelvis_body=np.array(pelvis),
        torso_body=np.array(bodies[TORSO]),
        foot_bodies=np.array(foot_bodies),
        upper_bodies=np.array([bodies[name] for name in UPPER_BODIES]),
        joint_coords=np.array(coords),
        joint_dofs=np.array(dofs),
        root_coords=np.array(root_coords),
        root_dofs=np.array(root_dofs),
        shapes=np.array(shapes),
        foot_shapes=np.array([next(s for s in shapes if builder.shape_body[s] == b) for b in foot_bodies]),
        soil_shapes=np.array([s for name in FEET + SHANKS for s in shapes if builder.shape_body[s] == bodies[name]]),
    )


def build_model(
    num_worlds: int,
    device: wp.DeviceLike = None,
    root: str = "planar",
    ground: Ground | None = None,
    robot: RobotConfig = RobotConfig(),
    actuator: ActuatorConfig = ActuatorConfig(),
) -> BipedModel:
    """Build ``num_worlds`` independent bipeds in one finalized model.

    All worlds share one frame (no spacing) and never interact. Gravity is -9.81 m/s² along z.

    Args:
        num_worlds: Number of worlds, one biped each.
        device: Device of the model (default: Warp's default device).
        root: ``"planar"`` or ``"free"``, see :func:`add_biped`.
        ground: A shared :class:`~warpbiped.soil.ground.Ground` to add as rigid ground for all worlds (the
            "rigid" soil: a plane or a height field), or None for no ground shape (SCM soil).
        robot: The robot.
        actuator: The joint motors (their peak torques are the joints' effort limits).
    """
    world = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=GRAVITY_VECTOR)
    indices = add_biped(world, root=root, robot=robot, actuator=actuator)
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=GRAVITY_VECTOR)
    builder.replicate(world, num_worlds)
    if ground is not None:
        add_rigid_ground(builder, ground)
    return BipedModel(builder.finalize(device=device), root, indices.replicated(num_worlds, world))

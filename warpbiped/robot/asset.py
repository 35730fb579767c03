"""The biped as a UsdPhysics stage built from :class:`warpbiped.robot.RobotConfig`.

:func:`make_stage` builds it in memory: ``tools/make_asset.py`` writes each robot variant's default stage as the
packaged ``assets/<robot>.usda`` (``biped7.usda``, ``biped11.usda``), and
:func:`warpbiped.robot.model.add_biped` builds the stage of any other :class:`RobotConfig`, so that the simulated
robot is always the configured one.

Layout of the written stage (Z up, metres, kilograms):

* ``/biped``: an Xform with ``PhysicsArticulationRootAPI``. It carries no root joint: the loader
  (:func:`warpbiped.robot.model.add_biped`) adds the planar or free one.
* ``/biped/<body>``: one Xform per rigid body with ``PhysicsRigidBodyAPI`` and ``PhysicsMassAPI``
  (mass [kg], centre of mass at the body origin, diagonal box inertia [kg·m²]). Its origin is the
  box centre in the neutral pose: standing straight, flat feet, soles at z = 0. Its child
  ``collision`` is a unit ``Cube`` scaled to the box size with ``PhysicsCollisionAPI``.
* ``/biped/joints/<name>``: a ``PhysicsRevoluteJoint`` per joint of :attr:`RobotConfig.joints`, in that order,
  axis Y (pitch) or X (roll), limits in degrees, ``localPos0``/``localPos1`` at the joint location in the
  parent/child frame. A roll joint shares its pitch joint's bodies and location: Newton merges the two revolute
  prims of one body pair into one 2-DOF D6 joint, pitch first, then roll about the pitched forward axis (at the hip
  and at the ankle alike).
  The torque limit [N·m] is the ``maxForce`` of an angular ``PhysicsDriveAPI`` of type ``force``
  with zero stiffness and damping: Newton reads it as the joint effort limit and, the gains being
  zero, treats the joint as torque-driven (``JointTargetMode.EFFORT``); the drive adds no stiffness.

The output is deterministic: the same :class:`RobotConfig` always gives the same bytes.
"""

from __future__ import annotations

import dataclasses

from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from warpbiped.robot import ActuatorConfig, RobotConfig

ROOT = "/biped"


@dataclasses.dataclass(frozen=True)
class Body:
    """A box body in the neutral pose."""

    name: str
    mass: float
    """[kg]"""
    size: tuple[float, float, float]
    """Box size x, y, z [m]."""
    center: tuple[float, float, float]
    """Box centre in the world frame [m]; also the body origin."""


@dataclasses.dataclass(frozen=True)
class Joint:
    """A revolute joint about +y (pitch) or +x (roll) in the neutral pose."""

    name: str
    parent: str
    child: str
    position: tuple[float, float, float]
    """Joint location in the world frame [m]."""
    limit_deg: tuple[float, float]
    torque: float
    """Torque limit [N·m]."""
    axis: str
    """``y`` or ``x``."""


def rounded(values) -> tuple[float, ...]:
    """``values`` rounded to 12 decimals, so float noise (0.48000000000000004) stays out of the file."""
    return tuple(round(v, 12) for v in values)


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments [kg·m²] of a solid box of ``mass`` [kg] and ``size`` [m] about its centre."""
    x, y, z = size
    return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0, mass * (x * x + y * y) / 12.0)


def layout(robot: RobotConfig, actuator: ActuatorConfig) -> tuple[list[Body], list[Joint]]:
    """Bodies and joints of the neutral pose; joints in :attr:`RobotConfig.joints` order, each with its actuator's
    peak torque."""
    hip_z = robot.standing_hip_height
    knee_z = hip_z - robot.thigh_length
    ankle_z = robot.foot_size[2]
    leg = (robot.leg_thickness, robot.leg_thickness)
    torso_z = hip_z + 0.5 * robot.pelvis_size[2]
    bodies = [
        Body("pelvis", robot.pelvis_mass, robot.pelvis_size, (0.0, 0.0, hip_z)),
        Body("torso", robot.torso_mass, robot.torso_size, (0.0, 0.0, torso_z + 0.5 * robot.torso_size[2])),
    ]
    places = {("", "torso"): ("pelvis", "torso", (0.0, 0.0, torso_z))}  # (side, class) -> parent, child, position
    for side, sign in (("left", 1.0), ("right", -1.0)):
        y = 0.5 * sign * robot.hip_spacing
        thigh, shank, foot = f"{side}_thigh", f"{side}_shank", f"{side}_foot"
        bodies += [
            Body(thigh, robot.thigh_mass, (*leg, robot.thigh_length), (0.0, y, hip_z - 0.5 * robot.thigh_length)),
            Body(shank, robot.shank_mass, (*leg, robot.shank_length), (0.0, y, knee_z - 0.5 * robot.shank_length)),
            Body(foot, robot.foot_mass, robot.foot_size, (0.0, y, 0.5 * ankle_z)),
        ]
        places[side, "hip"] = ("pelvis", thigh, (0.0, y, hip_z))
        places[side, "knee"] = (thigh, shank, (0.0, y, knee_z))
        places[side, "ankle"] = (shank, foot, (0.0, y, ankle_z))
    joints = [
        Joint(spec.name, *places[spec.side, spec.joint_class], limit, torque, spec.axis)
        for spec, limit, torque in zip(
            robot.joints, robot.joint_limits_deg(), actuator.peak_torques(robot), strict=True
        )
    ]
    return bodies, joints


def define_body(stage: Usd.Stage, body: Body) -> None:
    """Author a rigid box body with its mass properties and collision cube."""
    xform = UsdGeom.Xform.Define(stage, f"{ROOT}/{body.name}")
    xform.AddTranslateOp().Set(Gf.Vec3d(*rounded(body.center)))
    prim = xform.GetPrim()
    UsdPhysics.RigidBodyAPI.Apply(prim)
    mass = UsdPhysics.MassAPI.Apply(prim)
    mass.CreateMassAttr(body.mass)
    mass.CreateCenterOfMassAttr(Gf.Vec3f(0.0))
    mass.CreateDiagonalInertiaAttr(Gf.Vec3f(*box_inertia(body.mass, body.size)))
    cube = UsdGeom.Cube.Define(stage, f"{ROOT}/{body.name}/collision")
    cube.CreateSizeAttr(1.0)
    cube.AddScaleOp().Set(Gf.Vec3f(*body.size))
    UsdPhysics.CollisionAPI.Apply(cube.GetPrim())


def define_joint(stage: Usd.Stage, joint: Joint, centers: dict[str, tuple[float, float, float]]) -> None:
    """Author a torque-driven revolute joint about its axis between two bodies."""

    def local_pos(body: str) -> Gf.Vec3f:
        return Gf.Vec3f(*rounded(p - c for p, c in zip(joint.position, centers[body], strict=True)))

    rev = UsdPhysics.RevoluteJoint.Define(stage, f"{ROOT}/joints/{joint.name}")
    rev.CreateBody0Rel().SetTargets([Sdf.Path(f"{ROOT}/{joint.parent}")])
    rev.CreateBody1Rel().SetTargets([Sdf.Path(f"{ROOT}/{joint.child}")])
    rev.CreateLocalPos0Attr(local_pos(joint.parent))
    rev.CreateLocalPos1Attr(local_pos(joint.child))
    rev.CreateLocalRot0Attr(Gf.Quatf(1.0))
    rev.CreateLocalRot1Attr(Gf.Quatf(1.0))
    rev.CreateAxisAttr(UsdPhysics.Tokens.y if joint.axis == "y" else UsdPhysics.Tokens.x)
    rev.CreateLowerLimitAttr(joint.limit_deg[0])
    rev.CreateUpperLimitAttr(joint.limit_deg[1])
    drive = UsdPhysics.DriveAPI.Apply(rev.GetPrim(), UsdPhysics.Tokens.angular)
    drive.CreateTypeAttr(UsdPhysics.Tokens.force)
    drive.CreateStiffnessAttr(0.0)
    drive.CreateDampingAttr(0.0)
    drive.CreateMaxForceAttr(joint.torque)


def make_stage(robot: RobotConfig, actuator: ActuatorConfig = ActuatorConfig()) -> Usd.Stage:
    """An in-memory stage holding the biped described by ``robot``, its joints' torque limits ``actuator``'s peak
    torques."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, ROOT).GetPrim()
    UsdPhysics.ArticulationRootAPI.Apply(root)
    stage.SetDefaultPrim(root)
    stage.GetRootLayer().documentation = "Generated by tools/make_asset.py from warpbiped.robot.RobotConfig."
    bodies, joints = layout(robot, actuator)
    for body in bodies:
        define_body(stage, body)
    UsdGeom.Scope.Define(stage, f"{ROOT}/joints")
    centers = {body.name: body.center for body in bodies}
    for joint in joints:
        define_joint(stage, joint, centers)
    return stage

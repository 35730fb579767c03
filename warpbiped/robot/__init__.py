"""The 7-link flat-foot biped: its numbers (one source for the asset, the gait and the env), and its robot variants.

Bodies (masses from the source study; geometry ours where the study is silent), all boxes:

========== ======= ============================================ ==============================
body       mass kg size x × y × z [m]                           parent joint
========== ======= ============================================ ==============================
pelvis     1.5     0.08 × 0.13 × 0.06 (y = hip joint spacing)   root (planar or free)
torso      4.0     0.10 × 0.15 × 0.23                           torso pitch, on top of pelvis
thigh ×2   2.5     0.05 × 0.05 × 0.23                           hip, at pelvis side y = ±0.065
shank ×2   2.5     0.05 × 0.05 × 0.23                           knee, at thigh bottom
foot ×2    1.0     0.09 × 0.06 × 0.02 (sole)                    ankle, at shank bottom = foot top
========== ======= ============================================ ==============================

Two robot variants (:data:`ROBOTS`, ``RobotConfig.name``) share these links and masses. ``biped7``'s joints are
all revolute about +y (the lateral axis). ``biped11`` adds a hip roll (pelvis to thigh) and an ankle roll (shank to
foot) to each leg, about +x (forward); each roll joint sits at its pitch joint, the two axes crossing, so no link is
added (in Newton the pair is one 2-DOF joint: pitch, then roll about the pitched forward axis).
Zero angles = standing straight with flat feet.

Sign: a positive angle about +y turns +z towards +x, so a positive hip angle swings the leg *backwards*
(foot to -x), a positive knee angle bends the knee (foot to -x relative to the thigh, the natural
direction), and a positive ankle angle turns +x towards -z: it lowers the toe. A sole is level when
``pelvis pitch + hip + knee + ankle = 0``. A positive roll angle about +x turns +z towards -y (and -z towards +y): a
positive hip roll swings the foot to +y (the left leg out, the right leg in), a positive ankle roll lowers the sole's
right edge.

The sub-package ``warpbiped.robot`` is the robot and its model: these numbers, :mod:`~warpbiped.robot.asset`
(its UsdPhysics stage), :mod:`~warpbiped.robot.model` (the stage in Newton, many worlds) and
:mod:`~warpbiped.robot.gait` (the reference gait).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

GRAVITY = 9.81
"""Standard gravity [m/s^2] (the model's, the bevameter's weights, body weights in observations)."""

MUJOCO_LIMIT_DMAX = 0.95
"""The impedance d_max of MuJoCo's joint limits (``solimp[1]``, Newton's default)."""

JOINT_CLASSES = ("torso", "hip", "knee", "ankle")
"""The joint classes: torso pitch, and per leg the hip, knee and ankle segments. A segment's roll joint belongs to
its class (the same motor class and PD gains as its pitch joint: :class:`ActuatorConfig`,
:meth:`~warpbiped.robot.gait.GaitConfig.gains`)."""


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """One actuated revolute joint."""

    name: str
    joint_class: str
    """Its class in :data:`JOINT_CLASSES`."""
    axis: str
    """``y`` (pitch, the lateral axis) or ``x`` (roll, the forward axis)."""
    side: str = ""
    """``left`` or ``right`` for a leg's joint, empty for the torso."""


def _leg(side: str, roll: bool) -> tuple[JointSpec, ...]:
    """A leg's joints from the pelvis down: (hip roll), hip, knee, ankle, (ankle roll)."""
    pitch = tuple(JointSpec(f"{side}_{c}", c, "y", side) for c in ("hip", "knee", "ankle"))
    if not roll:
        return pitch
    hip_roll, ankle_roll = (
        JointSpec(f"{side}_hip_roll", "hip", "x", side),
        JointSpec(f"{side}_ankle_roll", "ankle", "x", side),
    )
    return (hip_roll, *pitch, ankle_roll)


ROBOT_JOINTS = {
    name: (JointSpec("torso", "torso", "y"), *_leg("left", roll), *_leg("right", roll))
    for name, roll in (("biped7", False), ("biped11", True))
}
"""The actuated joints of each robot variant, in the order of actions and observations."""
ROBOTS = tuple(ROBOT_JOINTS)
"""The robot variants: ``biped7`` (the default, the study's robot) and ``biped11`` (with hip and ankle roll)."""
ROBOT_ROOTS = {"biped7": "planar", "biped11": "free"}
"""The default root joint of each robot (``EnvConfig.root``)."""

JOINT_NAMES = tuple(joint.name for joint in ROBOT_JOINTS["biped7"])
"""The 7 actuated joints of the default robot, ``biped7``, in the order of actions and observations."""


def check_robot_name(name: str) -> None:
    """Raise ValueError unless ``name`` is a robot of :data:`ROBOTS`."""
    if name not in ROBOTS:
        raise ValueError(f"robot={name!r}; choose one of {ROBOTS}")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Geometry, inertia and joints of the biped (SI units; joint limits in degrees)."""

    name: str = "biped7"
    """The robot variant (:data:`ROBOTS`): which joints it has (:data:`ROBOT_JOINTS`)."""
    pelvis_mass: float = 1.5
    torso_mass: float = 4.0
    thigh_mass: float = 2.5
    shank_mass: float = 2.5
    foot_mass: float = 1.0
    pelvis_size: tuple[float, float, float] = (0.08, 0.13, 0.06)
    torso_size: tuple[float, float, float] = (0.10, 0.15, 0.23)
    thigh_length: float = 0.23
    shank_length: float = 0.23
    leg_thickness: float = 0.05
    """Square cross-section of thigh and shank boxes [m]."""
    foot_size: tuple[float, float, float] = (0.09, 0.06, 0.02)
    """Sole length (x), width (y) and thickness (z) [m]; the ankle joint sits on the foot's top centre."""
    torso_limit_deg: tuple[float, float] = (-30.0, 30.0)
    """Torso pitch range [deg] (+ leans forward)."""
    hip_limit_deg: tuple[float, float] = (-100.0, 30.0)
    """Hip range [deg]: flexion (leg forward) to 100 deg, extension (leg back) to 30 deg, about a human's
    (120 / 30)."""
    knee_limit_deg: tuple[float, float] = (-5.0, 130.0)
    """Knee range [deg]: 5 deg of hyperextension to 130 deg of flexion (a human's: 0 to 140)."""
    ankle_limit_deg: tuple[float, float] = (-45.0, 45.0)
    """Ankle range [deg]: 45 deg of plantarflexion (toe down, +; a human's: 50) and of dorsiflexion (toe up, -;
    a human's: 20 to 30; the flat-foot reference gait needs 40)."""
    hip_roll_limit_deg: tuple[float, float] = (-30.0, 30.0)
    """Hip roll range [deg] (``biped11``): 30 deg of abduction and of adduction (a human's: 45 / 30)."""
    ankle_roll_limit_deg: tuple[float, float] = (-25.0, 25.0)
    """Ankle roll range [deg] (``biped11``): 25 deg of inversion and of eversion (a human's: 30 / 20)."""
    joint_stop_stiffness: float = 1.0e4
    """Stiffness k of the one-sided spring of each joint stop [N·m/rad]; its damping is critical for the inertia
    behind the stop (:meth:`joint_stop_damping`)."""
    joint_armature: float = 0.01
    """Rotor inertia added to each joint [kg·m²] (keeps the explicit step stiff-stable)."""
    joint_damping: float = 0.5
    """Passive viscous joint damping [N·m·s/rad]."""

    def __post_init__(self):
        check_robot_name(self.name)

    @property
    def joints(self) -> tuple[JointSpec, ...]:
        """The actuated joints (:data:`ROBOT_JOINTS` of ``name``), in the order of actions and observations."""
        return ROBOT_JOINTS[self.name]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(joint.name for joint in self.joints)

    @property
    def joint_classes(self) -> tuple[str, ...]:
        """The class (:data:`JOINT_CLASSES`) of each joint, in :attr:`joints` order."""
        return tuple(joint.joint_class for joint in self.joints)

    @property
    def has_roll(self) -> bool:
        """The robot has roll joints (``biped11``)."""
        return any(joint.axis == "x" for joint in self.joints)

    @property
    def hip_spacing(self) -> float:
        """Distance between the two hip joints [m] (the pelvis' y size)."""
        return self.pelvis_size[1]

    @property
    def total_mass(self) -> float:
        return self.pelvis_mass + self.torso_mass + 2.0 * (self.thigh_mass + self.shank_mass + self.foot_mass)

    @property
    def weight(self) -> float:
        """M g [N]."""
        return self.total_mass * GRAVITY

    @property
    def footprint_reach(self) -> float:
        """Farthest a sole's edge can be from the pelvis along x [m]: the stretched leg and half a sole."""
        return self.thigh_length + self.shank_length + 0.5 * self.foot_size[0]

    @property
    def footprint_side_reach(self) -> float:
        """Farthest a sole's edge can be from the pelvis across y [m]: half the hip spacing and half a sole's
        diagonal (a sole yawed any way)."""
        return 0.5 * self.hip_spacing + 0.5 * math.hypot(self.foot_size[0], self.foot_size[1])

    @property
    def standing_hip_height(self) -> float:
        """Height [m] of the hip joints above the soles when standing straight."""
        return self.thigh_length + self.shank_length + self.foot_size[2]

    def joint_limits_deg(self) -> list[tuple[float, float]]:
        """(lower, upper) of each joint in :attr:`joints` order [deg]."""
        limits = {
            ("torso", "y"): self.torso_limit_deg,
            ("hip", "y"): self.hip_limit_deg,
            ("knee", "y"): self.knee_limit_deg,
            ("ankle", "y"): self.ankle_limit_deg,
            ("hip", "x"): self.hip_roll_limit_deg,
            ("ankle", "x"): self.ankle_roll_limit_deg,
        }
        return [limits[joint.joint_class, joint.axis] for joint in self.joints]

    def upper_body_sizes(self) -> list[tuple[float, float, float]]:
        """Box sizes (x, y, z) [m] of the pelvis, torso and the two thighs (the bodies that must stay above the
        ground)."""
        thigh = (self.leg_thickness, self.leg_thickness, self.thigh_length)
        return [self.pelvis_size, self.torso_size, thigh, thigh]

    def joint_stop_inertia(self) -> list[float]:
        """Moment of inertia [kg·m²] about each joint's axis (in :attr:`joints` order) of the links it turns,
        straight and with the parent held: the torso about its pitch joint, the thigh, shank and foot about the hip,
        the shank and foot about the knee, the foot about the ankle (boxes, parallel-axis theorem: m (a² + c²) / 12
        + m d², a the box's size across the axis and the leg, c along the leg, d the offset along it), plus the
        rotor's ``joint_armature``. A roll joint (about x) sees the same boxes with their y sizes across."""

        def box(mass, size_across, size_z, offset_z):
            return mass * (size_across * size_across + size_z * size_z) / 12.0 + mass * offset_z * offset_z

        t, s, f = self.thigh_length, self.shank_length, self.foot_size
        leg = self.leg_thickness
        inertia = {}
        for axis, across in (("y", 0), ("x", 1)):  # a pitch joint turns the x sizes about y, a roll joint the y sizes
            foot_across = f[across]
            inertia["ankle", axis] = box(self.foot_mass, foot_across, f[2], 0.5 * f[2])
            inertia["knee", axis] = box(self.shank_mass, leg, s, 0.5 * s) + box(
                self.foot_mass, foot_across, f[2], s + 0.5 * f[2]
            )
            inertia["hip", axis] = (
                box(self.thigh_mass, leg, t, 0.5 * t)
                + box(self.shank_mass, leg, s, t + 0.5 * s)
                + box(self.foot_mass, foot_across, f[2], t + s + 0.5 * f[2])
            )
        inertia["torso", "y"] = box(self.torso_mass, self.torso_size[0], self.torso_size[2], 0.5 * self.torso_size[2])
        return [self.joint_armature + inertia[joint.joint_class, joint.axis] for joint in self.joints]

    def joint_stop_damping(self) -> list[float]:
        """Damping c = 2 sqrt(k I / (1 - d_max)) [N·m·s/rad] of each joint stop (k = ``joint_stop_stiffness``, I
        from :meth:`joint_stop_inertia`, d_max = :data:`MUJOCO_LIMIT_DMAX`): critical in MuJoCo's soft limit, so
        that a link driven into its stop does not rebound. (Newton hands MuJoCo the gains times invweight (1 -
        d_max), which lowers the damping ratio of 2 sqrt(k I) to sqrt(1 - d_max); on Featherstone's plain
        spring-damper stop the same c is over-damped, ratio 1 / sqrt(1 - d_max) = 4.5.)"""
        return [
            2.0 * math.sqrt(self.joint_stop_stiffness * inertia / (1.0 - MUJOCO_LIMIT_DMAX))
            for inertia in self.joint_stop_inertia()
        ]

    def joint_limits_rad(self) -> list[tuple[float, float]]:
        return [(math.radians(lo), math.radians(hi)) for lo, hi in self.joint_limits_deg()]


ACTUATOR_MODELS = ("dc_motor", "ideal")
"""``ActuatorConfig.model``: the DC-motor torque-speed envelope, or the box clip at the peak torque alone."""

MOTOR_CLASS_TORQUE = 88.0
"""Peak torque [N·m] of the default motor class: a 7520-class small-humanoid actuator (88 N·m, 32 rad/s no-load)."""
MOTOR_CLASS_SPEED = 32.0
"""No-load speed [rad/s] of the default motor class."""


def _geared(peak_torque: float) -> float:
    """No-load speed [rad/s] of the default motor class geared to ``peak_torque`` [N·m]: the motor's power stays,
    omega_0 = 32 rad/s x 88 N·m / tau_peak."""
    return round(MOTOR_CLASS_SPEED * MOTOR_CLASS_TORQUE / peak_torque, 1)


@dataclasses.dataclass(frozen=True)
class ActuatorConfig:
    """The joint motors: each joint's torque passes this envelope at the physics rate before it reaches Newton.

    ``dc_motor`` (the default): a DC motor of peak torque tau_peak and no-load speed omega_0. The command is clipped
    to +-tau_peak; while the joint drives (tau qd > 0) |tau| <= tau_peak (1 - |qd| / omega_0), zero at the no-load
    speed; while it brakes (tau qd < 0) the full tau_peak is available. As bounds:

        tau_max(qd) = clamp(tau_peak (1 - qd / omega_0), 0, tau_peak)
        tau_min(qd) = clamp(tau_peak (-1 - qd / omega_0), -tau_peak, 0)

    (Isaac Lab's ``DCMotor`` clip). ``ideal``: the box clip +-tau_peak at any speed (the study's robot).

    ``command_ramp`` T: a new control step's actions reach the joints over T seconds, linearly from the previous
    step's, a(t) = a_prev + min(1, (t + dt) / T) (a - a_prev) at the step's physics time t (dt the physics step),
    instead of as a step (T = 0, the zero-order hold). A policy's torque and target steps at the control rate ring
    a stiff, lightly damped soil contact; the ramp interpolates them, as a joint controller that runs faster than
    the policy interpolates its setpoints.

    Values per joint class (:data:`JOINT_CLASSES`: torso, hip, knee, ankle; ``biped11``'s hip and ankle roll joints
    have the motors of their segment's class, the hip's and the ankle's). The default is one motor class, a
    7520-class actuator of 88 N·m peak and 32 rad/s no-load speed, geared to each joint's peak torque (80 N·m at
    hip and knee, 40 N·m at torso and ankle): omega_0 = 32 x 88 / tau_peak, i.e. 35.2 and 70.4 rad/s. The
    rotor inertia is :attr:`RobotConfig.joint_armature`.
    """

    model: str = "dc_motor"
    """``dc_motor`` or ``ideal`` (:data:`ACTUATOR_MODELS`)."""
    tau_peak: tuple[float, float, float, float] = (40.0, 80.0, 80.0, 40.0)
    """Peak torque [N·m] of torso, hip, knee, ankle; a normalised torque action of 1 asks for it."""
    omega_0: tuple[float, float, float, float] = (_geared(40.0), _geared(80.0), _geared(80.0), _geared(40.0))
    """No-load speed [rad/s] of torso, hip, knee, ankle (unused by ``ideal``)."""
    command_ramp: float = 0.0
    """Time T [s] over which a control step's actions ramp from the previous step's; 0: held from the first physics
    step. At most ``EnvConfig.control_dt``."""

    def __post_init__(self):
        if self.model not in ACTUATOR_MODELS:
            raise ValueError(f"actuator model={self.model!r}; choose one of {ACTUATOR_MODELS}")
        if not (math.isfinite(self.command_ramp) and self.command_ramp >= 0.0):
            raise ValueError(f"actuator command_ramp={self.command_ramp!r} s must be finite and >= 0")
        for name in ("tau_peak", "omega_0"):
            values = tuple(getattr(self, name))
            if len(values) != len(JOINT_CLASSES):
                raise ValueError(f"actuator {name}={values!r} needs one value per joint class {JOINT_CLASSES}")
            for joint, value in zip(JOINT_CLASSES, values):
                if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                    raise ValueError(f"actuator {name} of the {joint}={value!r} must be finite and > 0")

    def ramp_weight(self, time: float, dt: float) -> float:
        """min(1, (time + dt) / T) of :attr:`command_ramp` T at a control step's physics time ``time`` [s] (1 for
        T = 0)."""
        return 1.0 if self.command_ramp == 0.0 else min(1.0, (time + dt) / self.command_ramp)

    def _per_joint(self, values, robot: RobotConfig) -> list[float]:
        """``values`` (one per joint class) of each of ``robot``'s joints, in its joint order."""
        by_class = dict(zip(JOINT_CLASSES, (float(v) for v in values), strict=True))
        return [by_class[joint_class] for joint_class in robot.joint_classes]

    def peak_torques(self, robot: RobotConfig = RobotConfig()) -> list[float]:
        """tau_peak of each of ``robot``'s joints, in its joint order [N·m]."""
        return self._per_joint(self.tau_peak, robot)

    def no_load_speeds(self, robot: RobotConfig = RobotConfig()) -> list[float]:
        """omega_0 of each of ``robot``'s joints, in its joint order [rad/s]; infinite for ``ideal``."""
        if self.model != "dc_motor":
            return [math.inf] * len(robot.joints)
        return self._per_joint(self.omega_0, robot)

    def torque_bounds(self, qd, robot: RobotConfig = RobotConfig()):
        """(tau_min, tau_max) [N·m] at joint rates ``qd`` [rad/s], numpy arrays shaped like ``qd (..., joint)``."""
        peak = np.asarray(self.peak_torques(robot))
        ratio = np.asarray(qd) / np.asarray(self.no_load_speeds(robot))
        return np.clip(peak * (-1.0 - ratio), -peak, 0.0), np.clip(peak * (1.0 - ratio), 0.0, peak)

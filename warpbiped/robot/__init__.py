"""The 7-link flat-foot biped: its numbers (one source for the asset, the gait and the env).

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

Every joint is revolute about +y (the lateral axis). Zero angles = standing straight with flat feet.
Sign: a positive angle about +y turns +z towards +x, so a positive hip angle swings the leg *backwards*
(foot to -x), a positive knee angle bends the knee (foot to -x relative to the thigh, the natural
direction), and a positive ankle angle turns +x towards -z: it lowers the toe. A sole is level when
``pelvis pitch + hip + knee + ankle = 0``.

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

JOINT_NAMES = ("torso", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")
"""The 7 actuated joints, in the order of actions and observations."""


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Geometry, inertia and actuation of the biped (SI units; joint limits in degrees)."""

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
    joint_stop_stiffness: float = 1.0e4
    """Stiffness k of the one-sided spring of each joint stop [N·m/rad]; its damping is critical for the inertia
    behind the stop (:meth:`joint_stop_damping`)."""
    joint_armature: float = 0.01
    """Rotor inertia added to each joint [kg·m²] (keeps the explicit step stiff-stable)."""
    joint_damping: float = 0.5
    """Passive viscous joint damping [N·m·s/rad]."""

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
        """(lower, upper) of each joint in :data:`JOINT_NAMES` order [deg]."""
        leg = [self.hip_limit_deg, self.knee_limit_deg, self.ankle_limit_deg]
        return [self.torso_limit_deg, *leg, *leg]

    def upper_body_sizes(self) -> list[tuple[float, float, float]]:
        """Box sizes (x, y, z) [m] of the pelvis, torso and the two thighs (the bodies that must stay above the
        ground)."""
        thigh = (self.leg_thickness, self.leg_thickness, self.thigh_length)
        return [self.pelvis_size, self.torso_size, thigh, thigh]

    def joint_stop_inertia(self) -> list[float]:
        """Moment of inertia [kg·m²] about each joint's axis (in :data:`JOINT_NAMES` order) of the links it
        turns, straight and with the parent held: the torso about its pitch joint, the thigh, shank and foot about
        the hip, the shank and foot about the knee, the foot about the ankle (boxes, parallel-axis theorem), plus
        the rotor's ``joint_armature``."""

        def box(mass, size_x, size_z, offset_z):
            return mass * (size_x * size_x + size_z * size_z) / 12.0 + mass * offset_z * offset_z

        t, s, f = self.thigh_length, self.shank_length, self.foot_size
        leg = self.leg_thickness
        foot = box(self.foot_mass, f[0], f[2], 0.5 * f[2])
        ankle = foot
        knee = box(self.shank_mass, leg, s, 0.5 * s) + box(self.foot_mass, f[0], f[2], s + 0.5 * f[2])
        hip = (
            box(self.thigh_mass, leg, t, 0.5 * t)
            + box(self.shank_mass, leg, s, t + 0.5 * s)
            + box(self.foot_mass, f[0], f[2], t + s + 0.5 * f[2])
        )
        torso = box(self.torso_mass, self.torso_size[0], self.torso_size[2], 0.5 * self.torso_size[2])
        return [self.joint_armature + inertia for inertia in (torso, hip, knee, ankle, hip, knee, ankle)]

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


JOINT_CLASSES = ("torso", "hip", "knee", "ankle")
"""The joint classes an :class:`ActuatorConfig` sizes: torso pitch, and per leg hip, knee, ankle."""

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

    Values per joint class (:data:`JOINT_CLASSES`: torso, hip, knee, ankle). The default is one motor class, a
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

    def __post_init__(self):
        if self.model not in ACTUATOR_MODELS:
            raise ValueError(f"actuator model={self.model!r}; choose one of {ACTUATOR_MODELS}")
        for name in ("tau_peak", "omega_0"):
            values = tuple(getattr(self, name))
            if len(values) != len(JOINT_CLASSES):
                raise ValueError(f"actuator {name}={values!r} needs one value per joint class {JOINT_CLASSES}")
            for joint, value in zip(JOINT_CLASSES, values):
                if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                    raise ValueError(f"actuator {name} of the {joint}={value!r} must be finite and > 0")

    def _per_joint(self, values) -> list[float]:
        torso, hip, knee, ankle = (float(v) for v in values)
        return [torso, hip, knee, ankle, hip, knee, ankle]

    def peak_torques(self) -> list[float]:
        """tau_peak of each joint in :data:`JOINT_NAMES` order [N·m]."""
        return self._per_joint(self.tau_peak)

    def no_load_speeds(self) -> list[float]:
        """omega_0 of each joint in :data:`JOINT_NAMES` order [rad/s]; infinite for ``ideal``."""
        return self._per_joint(self.omega_0) if self.model == "dc_motor" else [math.inf] * len(JOINT_NAMES)

    def torque_bounds(self, qd):
        """(tau_min, tau_max) [N·m] at joint rates ``qd`` [rad/s], numpy arrays shaped like ``qd (..., 7)``."""
        peak = np.asarray(self.peak_torques())
        ratio = np.asarray(qd) / np.asarray(self.no_load_speeds())
        return np.clip(peak * (-1.0 - ratio), -peak, 0.0), np.clip(peak * (1.0 - ratio), 0.0, peak)

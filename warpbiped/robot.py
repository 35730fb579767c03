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
"""

from __future__ import annotations

import dataclasses
import math

GRAVITY = 9.81
"""Standard gravity [m/s^2] (the model's, the bevameter's weights, body weights in observations)."""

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
    hip_limit_deg: tuple[float, float] = (-90.0, 60.0)
    knee_limit_deg: tuple[float, float] = (-5.0, 130.0)
    ankle_limit_deg: tuple[float, float] = (-45.0, 45.0)
    torso_torque: float = 40.0
    """Torque limit [N·m] of the torso pitch joint."""
    hip_torque: float = 80.0
    knee_torque: float = 80.0
    ankle_torque: float = 40.0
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

    def torque_limits(self) -> list[float]:
        """Torque limit of each joint in :data:`JOINT_NAMES` order [N·m]."""
        leg = [self.hip_torque, self.knee_torque, self.ankle_torque]
        return [self.torso_torque, *leg, *leg]

    def joint_limits_rad(self) -> list[tuple[float, float]]:
        return [(math.radians(lo), math.radians(hi)) for lo, hi in self.joint_limits_deg()]

"""Reference walking gait: a cycloidal ankle path turned into joint angles by inverse kinematics.

The env tracks it with a joint PD at the physics rate (``EnvConfig(reference="gait")`` with ``action="residual"``
or ``"position"``, gains from :class:`GaitConfig`), reading it from a table sampled once over one period
(:meth:`GaitReference.table`), with the balance feedback of the *Balance* fields of :class:`GaitConfig` (the
kernel is :func:`warpbiped.kernels.joint_control.joint_torques`).

Frames and timing (SI units, angles in rad, joints in :attr:`~warpbiped.robot.RobotConfig.joints` order):

* Leg kinematics live in the sagittal plane of one hip: ``x`` forward, ``z`` up, origin at the hip joint.
  A leg's pitch angles add up along the chain ``pelvis pitch → hip → knee → ankle`` (all about +y, see
  :mod:`warpbiped.robot`), so the sole is level when ``pitch + hip + knee + ankle = 0``.
* One gait cycle lasts ``2 T`` and holds two steps of duration ``T``. Each step starts with a double-support
  phase of ``double_support · T`` and ends with the swing of one leg, ``T_sw = (1 − double_support) · T``.
  ``t = 0`` starts a double support with the right foot ahead; the left leg swings first.
* The hips move forward at the constant speed ``v = S / (2 T)`` at the constant height ``hip_height`` with a
  level pelvis. A swing ankle follows :func:`cycloid` over the ground, so it travels ``S`` (the stride) and
  lifts ``H``; a stance ankle rests on the ground and moves backwards under the hip at ``v``, from ``E / 2``
  ahead to ``E / 2`` behind, ``E = v · (2 T − T_sw)``.
* The gait is sagittal: a robot's roll joints (``biped11``) have the reference 0, with no lateral weight shift
  (the frontal balance feedback moves them: the *Balance* ``roll_*`` and ``lateral_*`` fields).
* With ``follows_command`` the gait's clock runs at ``r = v_g / v`` of real time, ``v_g = max(v_cmd, min_speed)``:
  the cadence follows each world's commanded speed and the stride ``S`` stays, so the joint angles along a cycle are
  the same and their rates scale by ``r`` (:meth:`GaitConfig.clock_rate`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import torch

from warpbiped.robot import JOINT_CLASSES, RobotConfig

REACH_MARGIN = 1e-6
"""Distance [m] kept from the edges of a leg's workspace by :func:`leg_ik`."""

VELOCITY_STEP = 1e-3
"""Time step [s] of the central difference that gives the reference joint velocities."""


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    """One walking gait and the PD gains that track it (SI units; gains per joint class).

    The defaults walk at 0.5 m/s with the hips 3 cm below straight-leg standing. The ankle limit binds
    first: keeping the sole flat a third into the swing, the foot lifted and still behind the hip, takes the
    ankle to −40° (limit ±45°), which caps the step height; the longest leg reach is 12 mm short of full stretch.
    ``kp`` holds a stance leg's gravity torques (≈ 15 N·m) within a few degrees; ``kd`` damps each joint's link inertia
    near critically.

    The fields marked *Balance* are the reference controller's feedback on the gait
    (:func:`warpbiped.kernels.joint_control.balance_offsets`,
    :func:`~warpbiped.kernels.joint_control.stance_hip_torque`): the stance hip servoes the pelvis upright, the
    swing leg and torso targets are in the world frame, the swing foot lands further forward the faster the robot
    goes (Raibert), and lifts higher the deeper the stance foot sinks. On a robot with roll joints (``biped11``)
    the frontal plane has the same feedback (SIMBICON, Yin et al. 2007): the stance hip roll servoes the pelvis
    roll upright, the swing hip roll's target is in the world frame, and the swing foot lands further out the
    farther and faster the centre of mass moves sideways over the stance foot (the ``roll_*`` and ``lateral_*``
    fields; biped7 has no roll code).
    """

    step_length: float = 0.4
    """Distance S [m] a swing ankle travels over the ground in one swing (the stride, the cycloid's length)."""
    step_height: float = 0.04
    """Height H [m] a swing ankle lifts at mid-swing."""
    step_duration: float = 0.4
    """Duration T [s] of one step: a double support and one leg's swing; a gait cycle is two steps."""
    double_support: float = 0.2
    """Fraction [-] of each step with both feet on the ground."""
    hip_height: float = 0.45
    """Height [m] of the hip joints above the ground, below straight-leg standing so the knees stay bent."""
    torso_pitch: float = 0.0
    """Torso joint angle [rad]; 0 is upright over a level pelvis."""
    kp: tuple[float, float, float, float] = (150.0, 300.0, 300.0, 100.0)
    """Stiffness [N·m/rad] of the (torso, hip, knee, ankle) joints."""
    kd: tuple[float, float, float, float] = (6.0, 20.0, 12.0, 2.0)
    """Damping [N·m·s/rad] of the (torso, hip, knee, ankle) joints."""
    pitch_kp: float = 300.0
    """Balance: in single support the stance hip servoes the pelvis upright with this stiffness [N·m/rad]
    (0: it tracks the gait like the other joints)."""
    pitch_kd: float = 20.0
    """Balance: ... and this damping [N·m·s/rad]."""
    placement_kv: float = 0.3
    """Balance: forward offset of the swing foot's landing point per m/s of centre-of-mass speed error [s]."""
    swing_lift: float = 1.0
    """Balance: extra lift of the swing foot at mid-swing per m of the stance sole's depth below the ground [m/m]
    (on soil the swing foot starts in a rut as deep as the stance foot sinks)."""
    world_frame: float = 1.0
    """Balance: share of the pelvis pitch the swing leg and the torso compensate (1: their targets are in the
    world frame, 0: relative to the pelvis)."""
    roll_kp: float = 300.0
    """Balance, robots with roll joints: in single support the stance hip roll servoes the pelvis roll phi (heading
    frame) upright, tau = kp_r phi + kd_r phi_dot - tau_swing hip roll, with this stiffness kp_r [N·m/rad]
    (0: it tracks the gait)."""
    roll_kd: float = 20.0
    """Balance, robots with roll joints: ... and this damping kd_r [N·m·s/rad]."""
    roll_world_frame: float = 1.0
    """Balance, robots with roll joints: share c_r of the pelvis roll phi the swing leg compensates (its hip roll
    target - c_r phi, the ankle roll's + c_r phi; 1: the swing leg's roll target is in the world frame)."""
    lateral_cd: float = 0.0
    """Balance, robots with roll joints (SIMBICON's coronal rule): the swing foot lands y_p = c_d d_y + c_v v_y
    further left (the swing hip roll target + w y_p / leg length over the swing, the ankle roll - that), d_y [m] the
    centre of mass's lateral offset from its nominal place half the hip spacing inside the stance foot, v_y [m/s]
    its lateral speed (heading frame); this is c_d [m/m] (default 0: the placement follows the lateral speed
    alone; the tuning is in the results)."""
    lateral_cv: float = 0.3
    """Balance, robots with roll joints: ... and this is c_v [s]: about 1 / omega = sqrt(z_c / g) of the robot's
    inverted pendulum (0.22 s), so that the foot lands near the capture point."""
    follows_command: bool = False
    """The cadence follows each world's commanded speed v_cmd: the gait's clock runs at ``v_g / v``,
    ``v_g = max(v_cmd, min_speed)``, with the stride kept (:meth:`clock_rate`); the joint-rate references, the
    foot placement's speed error and a reset's forward speed are those of v_g. False: the gait walks at ``v``."""
    min_speed: float = 0.25
    """With ``follows_command``: the slowest gait speed v_g [m/s]; a command below it walks the gait at this speed
    (a step of ``S / (2 min_speed)`` s), and the residual holds the robot back."""
    acceleration: float = 0.0
    """With ``follows_command``: the most v_g changes per second [m/s²]. v_g then moves towards
    ``max(v_cmd, min_speed)`` at this rate, and an episode starts at ``v_g = min_speed`` (the robot walks off
    slowly). 0: no limit; v_g is the command's at once, and an episode starts at it."""

    def __post_init__(self):
        if not (math.isfinite(self.acceleration) and self.acceleration >= 0.0):
            raise ValueError(f"gait acceleration={self.acceleration!r} must be finite and >= 0 (0: no limit)")
        for name in ("step_length", "step_height", "step_duration", "hip_height", "min_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"gait {name}={value!r} must be a positive number")
        if not 0.0 <= self.double_support < 1.0:
            raise ValueError(f"gait double_support={self.double_support!r} must be in [0, 1)")

    @property
    def period(self) -> float:
        """Duration [s] of one gait cycle, ``2 T``."""
        return 2.0 * self.step_duration

    @property
    def swing_duration(self) -> float:
        """Duration [s] of one leg's swing, ``T_sw = (1 − double_support) T``."""
        return (1.0 - self.double_support) * self.step_duration

    @property
    def speed(self) -> float:
        """Walking speed [m/s], ``v = S / (2 T)``."""
        return self.step_length / self.period

    @property
    def stance_excursion(self) -> float:
        """Distance E [m] a stance ankle moves backwards relative to the hip, ``v (2 T − T_sw)``."""
        return self.speed * (self.period - self.swing_duration)

    def clock_rate(self, command: float) -> float:
        """Rate r [-] of the gait clock under the commanded speed ``command`` [m/s]: ``max(command, min_speed) / v``
        with ``follows_command``, else 1 (the device's copy: :func:`warpbiped.kernels.joint_control.gait_rate`)."""
        return max(command, self.min_speed) / self.speed if self.follows_command else 1.0

    def gains(self, robot: RobotConfig = RobotConfig()) -> tuple[list[float], list[float]]:
        """(kp, kd) of each of ``robot``'s joints, in its joint order (a roll joint has its segment's gains)."""
        kp, kd = dict(zip(JOINT_CLASSES, self.kp, strict=True)), dict(zip(JOINT_CLASSES, self.kd, strict=True))
        return [kp[c] for c in robot.joint_classes], [kd[c] for c in robot.joint_classes]


def cycloid(u, length, height):
    """Ankle path of one swing at phase ``u`` in [0, 1]: ``(x, z)`` [m] over the ground from lift-off.

    ``x = S (u − sin(2π u) / (2π))``, ``z = H (1 − cos(2π u)) / 2``: it starts and ends at rest, ``x(1) = S``,
    and peaks at ``z(1/2) = H``. ``u`` is a float or a tensor.
    """
    sin, cos = (torch.sin, torch.cos) if isinstance(u, torch.Tensor) else (math.sin, math.cos)
    angle = 2.0 * math.pi * u
    return length * (u - sin(angle) / (2.0 * math.pi)), height * (1.0 - cos(angle)) / 2.0


def leg_fk(hip, knee, thigh, shank, pitch=0.0):
    """Ankle position ``(x, z)`` [m] relative to the hip of a leg at joint angles ``hip``, ``knee`` (tensors).

    With the thigh's pitch ``α = pitch + hip`` (``pitch``: the pelvis'):
    ``x = −l1 sin α − l2 sin(α + knee)``, ``z = −l1 cos α − l2 cos(α + knee)``.
    """
    thigh_pitch = pitch + hip
    shank_pitch = thigh_pitch + knee
    x = -thigh * torch.sin(thigh_pitch) - shank * torch.sin(shank_pitch)
    z = -thigh * torch.cos(thigh_pitch) - shank * torch.cos(shank_pitch)
    return x, z


def leg_ik(x, z, thigh, shank, pitch=0.0):
    """Joint angles ``(hip, knee, ankle)`` [rad] that put the ankle at ``(x, z)`` [m] relative to the hip, sole level.

    The knee bends forwards (``knee ≥ 0``); ``pitch`` is the pelvis' pitch [rad]. With ``d = |(x, z)|``:
    ``knee = acos((d² − l1² − l2²) / (2 l1 l2))``, the thigh's pitch
    ``α = atan2(−x, −z) − atan2(l2 sin knee, l1 + l2 cos knee)``, ``hip = α − pitch``, ``ankle = −(α + knee)``.

    A target out of reach is moved along its direction to the nearest distance in
    ``[|l1 − l2| + REACH_MARGIN, l1 + l2 − REACH_MARGIN]``, and one :class:`UserWarning` tells so for the whole
    call; the angles are always finite. The check reads the result back to the host: :class:`GaitReference`
    calls it once at construction, never per step.
    """
    x, z = torch.as_tensor(x), torch.as_tensor(z)
    low, high = _reach(thigh, shank)
    distance = torch.hypot(x, z)
    if bool(torch.any((distance < low) | (distance > high))):
        warnings.warn(
            f"leg IK target out of reach (ankle-hip distance outside [{low:.6g}, {high:.6g}] m): clamped",
            stacklevel=2,
        )
    return _leg_angles(x, z, thigh, shank, pitch)


def _reach(thigh, shank):
    """Nearest and farthest ankle-hip distance [m] :func:`leg_ik` keeps to."""
    return abs(thigh - shank) + REACH_MARGIN, thigh + shank - REACH_MARGIN


def _leg_angles(x, z, thigh, shank, pitch):
    """:func:`leg_ik` without the out-of-reach warning (no host sync)."""
    distance = torch.hypot(x, z).clamp(*_reach(thigh, shank))
    knee = torch.acos((distance**2 - thigh**2 - shank**2) / (2.0 * thigh * shank))
    thigh_pitch = torch.atan2(-x, -z) - torch.atan2(shank * torch.sin(knee), thigh + shank * torch.cos(knee))
    return thigh_pitch - pitch, knee, -(thigh_pitch + knee)


def _joint_vector(robot: RobotConfig, torso, hip, knee, ankle):
    """Place a torso angle ``(...)`` and per-leg pitch angles ``(..., 2)`` [left, right] into ``robot``'s joint
    vector ``(..., joint)``; its roll joints are 0."""
    pitch = {("", "torso"): torso}
    for leg, side in enumerate(("left", "right")):
        pitch |= {(side, "hip"): hip[..., leg], (side, "knee"): knee[..., leg], (side, "ankle"): ankle[..., leg]}
    zero = torch.zeros_like(torso)
    return torch.stack([pitch[j.side, j.joint_class] if j.axis == "y" else zero for j in robot.joints], dim=-1)


def standing_pose(crouch: float = 0.0, robot: RobotConfig | None = None) -> torch.Tensor:
    """Joint angles ``(joint,)`` [rad] of standing still, feet flat under the hips, torso upright.

    ``crouch`` [m] lowers the hips below straight-leg standing by bending the knees; 0 gives the zero pose.
    """
    robot = robot or RobotConfig()
    if crouch == 0.0:
        return torch.zeros(len(robot.joints))
    leg_length = robot.thigh_length + robot.shank_length
    ankle_z = torch.full((2,), crouch - leg_length)
    hip, knee, ankle = leg_ik(torch.zeros(2), ankle_z, robot.thigh_length, robot.shank_length)
    return _joint_vector(robot, torch.zeros(()), hip, knee, ankle)


class GaitReference:
    """Joint-angle and joint-velocity references ``(world, joint)`` of the walking gait at each world's own time
    ``t``."""

    def __init__(self, gait: GaitConfig | None = None, robot: RobotConfig | None = None):
        self.gait = gait or GaitConfig()
        self.robot = robot or RobotConfig()
        # Warns once here if any target of the cycle is out of the legs' reach.
        x, z = self.ankle_targets(torch.linspace(0.0, self.gait.period, 2001, dtype=torch.float64))
        leg_ik(x, z, self.robot.thigh_length, self.robot.shank_length)

    def ankle_targets(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Ankle positions ``(x, z)``, each ``(..., 2)`` [left, right], relative to the hips at times ``t`` [s].

        With ``s`` the time since the leg's lift-off (``t − double_support · T`` for the left leg, ``T`` later
        for the right), modulo ``2 T``:
        swing (``s < T_sw``): ``x = −E/2 + cycloid_x(s / T_sw) − v s``, ``z = −z0 + cycloid_z(s / T_sw)``;
        stance: ``x = E/2 − v (s − T_sw)``, ``z = −z0``; ``z0 = hip_height − foot thickness``.
        """
        g = self.gait
        since_lift_off = self._since_lift_off(t)
        swing_x, swing_z = cycloid(since_lift_off / g.swing_duration, g.step_length, g.step_height)
        ankle_depth = g.hip_height - self.robot.foot_size[2]
        half = g.stance_excursion / 2.0
        swinging = since_lift_off < g.swing_duration
        x = torch.where(
            swinging, swing_x - half - g.speed * since_lift_off, half - g.speed * (since_lift_off - g.swing_duration)
        )
        z = torch.where(swinging, swing_z, torch.zeros_like(swing_z)) - ankle_depth
        return x, z

    def _since_lift_off(self, t: torch.Tensor) -> torch.Tensor:
        """Time ``s`` [s] since each leg's last lift-off, ``(..., 2)`` [left, right], in [0, 2 T)."""
        g = self.gait
        lift_off = g.double_support * g.step_duration
        return torch.stack((t - lift_off, t - lift_off - g.step_duration), dim=-1).remainder(g.period)

    def swing_progress(self, t: torch.Tensor) -> torch.Tensor:
        """Each leg's swing phase ``u = s / T_sw`` in [0, 1) while it swings, −1 in stance, ``(..., 2)``."""
        u = self._since_lift_off(t) / self.gait.swing_duration
        return torch.where(u < 1.0, u, torch.full_like(u, -1.0))

    def positions(self, t: torch.Tensor) -> torch.Tensor:
        """Reference joint angles ``(..., joint)`` [rad] at times ``t`` ``(...)`` [s]: level pelvis, feet flat, roll
        joints at 0."""
        x, z = self.ankle_targets(t)
        hip, knee, ankle = _leg_angles(x, z, self.robot.thigh_length, self.robot.shank_length, 0.0)
        return _joint_vector(self.robot, torch.full_like(t, self.gait.torso_pitch), hip, knee, ankle)

    def table(self, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles and rates ``(samples, joint)`` and :meth:`swing_progress` ``(samples, 2)`` at
        ``t_i = i · period / samples``: the env's device table."""
        t = torch.arange(samples, dtype=torch.float64) * (self.gait.period / samples)
        return self.positions(t).numpy(), self.velocities(t).numpy(), self.swing_progress(t).numpy()

    def velocities(self, t: torch.Tensor) -> torch.Tensor:
        """Reference joint velocities ``(..., joint)`` [rad/s]: ``(q(t + h) − q(t − h)) / (2 h)``,
        ``h = VELOCITY_STEP``.

        ``t`` is first taken modulo the period, so the step ``h`` stays resolved in float32 at any time.
        """
        t = t.remainder(self.gait.period)
        return (self.positions(t + VELOCITY_STEP) - self.positions(t - VELOCITY_STEP)) / (2.0 * VELOCITY_STEP)

"""What every env kernel reads of a world: where its robot lives in Newton's arrays, its state, its episode
bookkeeping, the control step's buffers and the episode's rules (arrays ``(world, ...)``), and the robot's
:class:`JointLayout`, for which the joint-count dependent kernels are generated.

The env's kernels are split by job: :mod:`~warpbiped.kernels.terms` (measurements, observation and reward terms),
:mod:`~warpbiped.kernels.falls` (when a robot has fallen), :mod:`~warpbiped.kernels.joint_control` (actions and the
joint reference to joint torques) and :mod:`~warpbiped.kernels.env` (the episode kernels that compose them).
"""

import dataclasses
import functools

import warp as wp

from warpbiped.kernels.ground import GroundShapes
from warpbiped.kernels.scm import SoilGrid


@dataclasses.dataclass(frozen=True)
class JointLayout:
    """A robot's actuated joints as the kernels see them: how many, and where each leg's pitch joints (and roll
    joints, where it has them) sit in the joint vector. The joint-count dependent structs, functions and kernels are
    generated once per layout (each factory is cached on it, its kernels a module of their own), so a robot's
    kernels loop over its joints with compile-time bounds, and have roll code only where it has roll joints."""

    count: int
    """Actuated joints."""
    hip: int
    """Index of the left hip pitch joint; the right leg's joint is ``leg_stride`` further."""
    knee: int
    """Index of the left knee."""
    ankle: int
    """Index of the left ankle pitch joint."""
    leg_stride: int
    """Index offset from a left leg's joint to the right leg's same joint (the joints per leg)."""
    hip_roll: int = -1
    """Index of the left hip roll joint; -1: no roll joints (the frontal balance feedback is not compiled in)."""
    ankle_roll: int = -1
    """Index of the left ankle roll joint (-1 with ``hip_roll``)."""

    def __post_init__(self):
        if (self.hip_roll < 0) != (self.ankle_roll < 0):
            raise ValueError(f"joint layout hip_roll={self.hip_roll}, ankle_roll={self.ankle_roll}: both or neither")

    @property
    def has_roll(self) -> bool:
        """The legs have hip and ankle roll joints."""
        return self.hip_roll >= 0


@functools.cache
def joint_vector_type(count: int):
    """The Warp vector of one value per actuated joint, in the robot's joint order: ``wp.types.vector(length=count,
    dtype=float)``, one type per count."""
    return wp.types.vector(length=count, dtype=float)


@wp.struct
class RobotTables:
    """Where each world's robot lives in Newton's arrays."""

    bodies_per_world: int
    pelvis: wp.array(dtype=int)
    """Pelvis body, ``(world,)``."""
    torso: wp.array(dtype=int)
    """Torso body, ``(world,)``."""
    feet: wp.array2d(dtype=int)
    """Left and right foot bodies, ``(world, 2)``."""
    coords: wp.array2d(dtype=int)
    """``joint_q`` index of each actuated joint, ``(world, joint)``."""
    dofs: wp.array2d(dtype=int)
    """``joint_qd``/``joint_f`` index of each actuated joint, ``(world, joint)``."""
    coord_start: wp.array(dtype=int)
    """First ``joint_q`` index of each world, ``(world + 1,)``."""
    dof_start: wp.array(dtype=int)
    """First ``joint_qd`` index of each world, ``(world + 1,)``."""
    root_forward_dof: wp.array(dtype=int)
    """``joint_qd`` index of the root's forward (x) velocity, ``(world,)``."""
    upper_bodies: wp.array2d(dtype=int)
    """The bodies that must stay above the ground (pelvis, torso, thighs), ``(world, 4)``."""
    upper_half_extents: wp.array(dtype=wp.vec3)
    """Half extents [m] of the boxes of ``upper_bodies``, centred at the body origin, ``(4,)``."""
    body_mass: wp.array(dtype=float)
    body_com: wp.array(dtype=wp.vec3)
    sole_offset: float
    """Height of a foot body's origin above its sole [m]."""
    heel: wp.vec3
    """The heel, the lower edge at the back of a sole, in its foot body's frame [m]."""


@wp.struct
class RobotState:
    """Newton's state arrays of all worlds (``State.body_q`` ... ``State.joint_qd``)."""

    body_q: wp.array(dtype=wp.transform)
    body_qd: wp.array(dtype=wp.spatial_vector)
    joint_q: wp.array(dtype=float)
    joint_qd: wp.array(dtype=float)


@wp.struct
class Episodes:
    """Per-world episode bookkeeping, every array ``(world,)`` unless noted."""

    time: wp.array(dtype=float)
    """Time since the episode began [s]."""
    count: wp.array(dtype=int)
    """Episodes begun so far (seeds the reset draws and, through them, the commands)."""
    com_start: wp.array(dtype=wp.vec3)
    """Centre of mass at the episode's start [m]."""
    com_prev: wp.array(dtype=wp.vec3)
    """Centre of mass at the previous control step [m]."""
    return_so_far: wp.array(dtype=float)
    """Return so far."""
    length: wp.array(dtype=int)
    """Control steps so far."""
    last_return: wp.array(dtype=float)
    """Return of the last finished episode."""
    last_length: wp.array(dtype=int)
    """Length of the last finished episode [control steps]."""
    last_distance: wp.array(dtype=float)
    """Forward distance of the centre of mass over the last finished episode [m]."""
    gait_offset: wp.array(dtype=float)
    """The gait clock at the episode's start [s]."""
    gait_clock: wp.array(dtype=float)
    """The gait clock at the control step's start [s], modulo the gait's period; it advances by ``gait_rate`` s
    per s (:func:`~warpbiped.kernels.joint_control.gait_rate`)."""
    gait_rate: wp.array(dtype=float)
    """Rate of the gait clock over the control step [-]: 1, or v_g / v when the gait follows the command."""
    height_start: wp.array(dtype=float)
    """Centre-of-mass height above the undeformed ground under it at the episode's start [m]."""
    foot_force_seen: wp.array2d(dtype=float)
    """The observed soil normal force on each foot [N], ``(world, 2)``: the control steps' mean forces through the
    sensor filter (``EpisodeRules.foot_force_filter``); 0 at the episode's start."""


@wp.struct
class ControlBuffers:
    """What one control step applies and accumulates, per world."""

    applied: wp.array2d(dtype=float)
    """This control step's actions, clamped to [-1, 1], ``(world, joint)``."""
    previous: wp.array2d(dtype=float)
    """The previous control step's clamped actions (zero at an episode's start), ``(world, joint)``."""
    q_ref: wp.array2d(dtype=float)
    """Joint-angle reference of the last physics step [rad], ``(world, joint)``."""
    qd_ref: wp.array2d(dtype=float)
    """Joint-rate reference of the last physics step [rad/s], ``(world, joint)``."""
    foot_force: wp.array2d(dtype=float)
    """Mean soil normal force on each foot over the control step [N], ``(world, 2)``."""
    effort: wp.array(dtype=float)
    """Mean over the control step's physics steps of mean_k (tau_k / tau_max,k)^2, ``(world,)``."""
    foot_load: wp.array2d(dtype=float)
    """Soil normal force on each foot in the last physics step [N], ``(world, 2)``."""
    airborne: wp.array(dtype=float)
    """Share of the control step's physics steps in which neither foot was loaded (soil normal force at most
    ``FOOT_LOADED_FORCE`` on both) [-], ``(world,)``: the gait's airborne share, a flight in the gait literature's
    sense. On rigid ground, which has no soil forces, the control step's end writes the ``flight`` measurement
    there."""
    joint_power: wp.array2d(dtype=float)
    """Mean mechanical power |tau_k qd_k| of each joint over the control step [W], ``(world, joint)``."""
    joint_speed_peak: wp.array2d(dtype=float)
    """Largest |qd_k| of each joint over the control step's physics steps [rad/s], ``(world, joint)``."""
    envelope_share: wp.array(dtype=float)
    """Share of the control step's (physics step, joint) torques that the motor envelope cut or that sat on it,
    ``(world,)``."""
    clock_scale: wp.array(dtype=float)
    """Factor 1 + c a_c of the clock action on the gait clock's rate over the control step (1 without one),
    ``(world,)``."""
    heel_margin: wp.array(dtype=float)
    """The extrapolated centre of mass ahead of the rear heel at the control step's end, xi - x_heel [m]
    (:func:`~warpbiped.kernels.terms.measurement_funcs`' ``Measurements.heel_margin``), ``(world,)``."""


@wp.struct
class EpisodeRules:
    control_dt: float
    """[s]"""
    episode_seconds: float
    fall_height: float
    """Pelvis height above the undeformed ground under it under which the robot has fallen [m]; the robot has
    fallen too when a corner of the pelvis, torso or a thigh is below the local surface (:func:`local_surface`)."""
    fall_cos_tilt: float
    """cos of the torso tilt past which the robot has fallen."""
    fall_roll: float
    """Pelvis roll [rad] past which the robot has fallen (inf: no roll rule)."""
    ground: GroundShapes
    """The undeformed ground of every world."""
    soil: SoilGrid
    """The soil windows (unused on rigid ground)."""
    rigid_ground: int
    """1 on rigid ground (no soil forces: a foot is loaded when its sole touches the ground level)."""
    gait_period: float
    """Period of the gait clock [s] (the gait phase is 2 pi gait_clock / period)."""
    inverse_weight: float
    """1 / (M g) [1/N]: foot forces are observed in body weights."""
    foot_force_filter: float
    """Weight beta in (0, 1] of a control step's mean foot force in the observed one (1: unfiltered)."""
    columns: wp.array(dtype=int)
    """First observation column of each term of :data:`OBSERVATION_TERMS`, -1 where not observed, ``(terms,)``."""
    weights: wp.array(dtype=float)
    """Weight of each term of :data:`REWARD_TERMS`, ``(terms,)``."""


EPISODE_STREAMS = wp.constant(100003)
"""Offset between the random streams of consecutive worlds: world w's episode e draws from offset w * this + e."""


@wp.func
def centre_of_mass(tables: RobotTables, state: RobotState, world: int):
    """Robot centre of mass x_c = sum m_b x_b / M and its velocity v_c = sum m_b v_b / M, as (x_c, v_c)."""
    x = wp.vec3(0.0)
    v = wp.vec3(0.0)
    mass = float(0.0)
    for b in range(world * tables.bodies_per_world, (world + 1) * tables.bodies_per_world):
        m = tables.body_mass[b]
        x += m * wp.transform_point(state.body_q[b], tables.body_com[b])
        v += m * wp.spatial_top(state.body_qd[b])
        mass += m
    return wp.spatial_vector(x / mass, v / mass)


@wp.func
def body_axis(body_q: wp.array(dtype=wp.transform), body: int, axis: wp.vec3):
    """The body-frame ``axis`` of ``body`` in the world frame."""
    return wp.quat_rotate(wp.transform_get_rotation(body_q[body]), axis)


@wp.func
def torso_up(tables: RobotTables, body_q: wp.array(dtype=wp.transform), world: int):
    """The torso's up axis in the world frame."""
    return body_axis(body_q, tables.torso[world], wp.vec3(0.0, 0.0, 1.0))


@wp.func
def pelvis_up(tables: RobotTables, body_q: wp.array(dtype=wp.transform), world: int):
    """The pelvis' up axis in the world frame."""
    return body_axis(body_q, tables.pelvis[world], wp.vec3(0.0, 0.0, 1.0))


@wp.func
def pelvis_forward(tables: RobotTables, body_q: wp.array(dtype=wp.transform), world: int):
    """The pelvis' forward axis in the world frame."""
    return body_axis(body_q, tables.pelvis[world], wp.vec3(1.0, 0.0, 0.0))


@wp.func
def yaw_angle(forward: wp.vec3) -> float:
    """atan2(forward_y, forward_x) [rad]: the heading of a body whose forward axis is ``forward``, + turned left
    (towards +y) from the world's +x (the z-y-x Euler yaw)."""
    return wp.atan2(forward[1], forward[0])


@wp.func
def roll_angle(up: wp.vec3) -> float:
    """atan2(-up_y, up_z) [rad]: the roll about +x of a body whose up axis is ``up``, + leans right (towards -y)."""
    return wp.atan2(-up[1], up[2])


@wp.func
def episode_stream(seed: int, world: int, episode: int):
    """The random stream of ``world``'s episode ``episode`` (its reset draws)."""
    return wp.rand_init(seed, world * EPISODE_STREAMS + episode)

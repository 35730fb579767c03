"""Warp kernels of the batched biped environment: actions, observations, rewards, episode ends, resets.

Launch code: :mod:`warpbiped.env`. Every kernel runs one thread per world; arrays are ``(world, ...)``.

Observation and reward terms are declared once, in :data:`OBSERVATION_TERMS` and :data:`REWARD_TERMS`:
each names a term, its width and the ``wp.func`` that computes it from the world's :class:`Measurements`.
The kernels loop over these tables at code-generation time (``wp.static``), so the columns of the
observation, the reward weights and the names of :mod:`warpbiped.env` all follow from them.
"""

import dataclasses

import warp as wp

from warpbiped.kernels.actuator import Actuators, motor_torque
from warpbiped.kernels.earth_pressure import surface_level
from warpbiped.kernels.ground import GroundShapes, ground_level
from warpbiped.kernels.scm import SoilGrid
from warpbiped.robot import JOINT_NAMES

NUM_JOINTS = wp.constant(7)
vec7 = wp.types.vector(length=7, dtype=float)
"""One value per actuated joint, in :data:`~warpbiped.robot.JOINT_NAMES` order."""

REFERENCE_NONE = wp.constant(0)
"""No joint reference (q_ref = 0)."""
REFERENCE_STAND = wp.constant(1)
"""The standing pose."""
REFERENCE_GAIT = wp.constant(2)
"""The reference gait at each world's gait clock."""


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
    """``joint_q`` index of each actuated joint, ``(world, 7)``."""
    dofs: wp.array2d(dtype=int)
    """``joint_qd``/``joint_f`` index of each actuated joint, ``(world, 7)``."""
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
    """The gait clock at the episode's start [s]: the gait runs at ``time + gait_offset``."""
    height_start: wp.array(dtype=float)
    """Centre-of-mass height above the undeformed ground under it at the episode's start [m]."""


@wp.struct
class ControlBuffers:
    """What one control step applies and accumulates, per world."""

    applied: wp.array2d(dtype=float)
    """This control step's actions, clamped to [-1, 1], ``(world, 7)``."""
    previous: wp.array2d(dtype=float)
    """The previous control step's clamped actions (zero at an episode's start), ``(world, 7)``."""
    q_ref: wp.array2d(dtype=float)
    """Joint-angle reference of the last physics step [rad], ``(world, 7)``."""
    qd_ref: wp.array2d(dtype=float)
    """Joint-rate reference of the last physics step [rad/s], ``(world, 7)``."""
    foot_force: wp.array2d(dtype=float)
    """Mean soil normal force on each foot over the control step [N], ``(world, 2)``."""
    effort: wp.array(dtype=float)
    """Mean over the control step's physics steps of mean_k (tau_k / tau_max,k)^2, ``(world,)``."""
    foot_load: wp.array2d(dtype=float)
    """Soil normal force on each foot in the last physics step [N], ``(world, 2)``."""
    joint_power: wp.array2d(dtype=float)
    """Mean mechanical power |tau_k qd_k| of each joint over the control step [W], ``(world, 7)``."""
    joint_speed_peak: wp.array2d(dtype=float)
    """Largest |qd_k| of each joint over the control step's physics steps [rad/s], ``(world, 7)``."""
    envelope_share: wp.array(dtype=float)
    """Share of the control step's (physics step, joint) torques that the motor envelope cut or that sat on it,
    ``(world,)``."""


@wp.struct
class GaitTable:
    """The reference gait sampled at ``samples`` evenly spaced times over one period (linearly interpolated)."""

    q: wp.array2d(dtype=float)
    """Joint angles [rad], ``(sample, 7)``."""
    qd: wp.array2d(dtype=float)
    """Joint rates [rad/s], ``(sample, 7)``."""
    swing: wp.array2d(dtype=float)
    """Each leg's swing phase in [0, 1) while it swings, -1 in stance, ``(sample, 2)``."""
    period: float
    """[s]"""


@wp.struct
class Balance:
    """Feedback of the reference controller on the gait (all zero: the open-loop gait); see :func:`balance`."""

    pitch_kp: float
    """Stance-hip target offset per rad of pelvis pitch [rad/rad]."""
    pitch_kd: float
    """... per rad/s of pelvis pitch rate [rad s/rad]."""

    placement_kv: float
    """Swing-foot landing offset per m/s of centre-of-mass speed error [s]."""
    world_frame: float
    """Share of the pelvis pitch compensated by the swing leg and the torso."""
    swing_lift: float
    """Extra swing-foot lift per m of the stance sole's depth below the ground [m/m]."""
    ground: GroundShapes
    """The undeformed ground of every world."""
    link_length: float
    """Thigh (= shank) length [m]: a knee bend dk shortens the leg by l sin(knee / 2) dk."""
    sole_offset: float
    """Height of a foot body's origin above its sole [m]."""
    rigid_ground: int
    """1 on rigid ground: a foot is loaded when its sole is within ``FOOT_CONTACT_HEIGHT`` of the ground."""
    speed: float
    """The gait's walking speed [m/s]."""
    leg_length: float
    """Hip-to-ankle distance [m] that turns a foot offset into a hip angle."""


@wp.struct
class JointControl:
    """How actions and the joint reference make the joint torques (see :func:`joint_torques`)."""

    reference: int
    """``REFERENCE_NONE``, ``REFERENCE_STAND`` or ``REFERENCE_GAIT``."""
    stand: wp.array(dtype=float)
    """Standing pose [rad], ``(7,)``."""
    gait: GaitTable
    balance: Balance
    actuators: Actuators
    """The joint motors: their peak torques scale the actions, their envelope clips every torque."""
    kp: wp.array(dtype=float)
    """PD stiffness [N·m/rad], ``(7,)``; zero: no PD."""
    kd: wp.array(dtype=float)
    """PD damping [N·m·s/rad], ``(7,)``."""
    torque_scale: float
    """1 when actions are (residual) normalised torques, else 0."""
    angle_scale: float
    """Joint-angle offset per unit action [rad] when actions are position targets, else 0."""


@wp.struct
class ResetNoise:
    """What each reset draws, from one random stream per (seed, world, episode count)."""

    seed: int
    angle: float
    """Half-width of the uniform noise on the actuated joint angles [rad]."""
    rate: float
    """Half-width of the uniform noise on the actuated joint rates [rad/s]."""
    random_phase: int
    """1: the gait clock starts at a uniform time in [0, period)."""


@wp.struct
class Pushes:
    """Random pushes of the torso: ``count`` per episode, each a horizontal force of ``force`` [N] for
    ``duration`` [s]; push k starts at a uniform time in the k-th of ``count`` equal slots of
    [``earliest``, episode end)."""

    count: int
    force: float
    duration: float
    earliest: float
    slot: float
    """Length of one slot [s]."""
    planar: int
    """1: pushes along ±x (the planar root moves in x, z only); 0: in a uniform horizontal direction."""
    start: wp.array2d(dtype=float)
    """Start time of each push of the current episode [s], ``(world, count)``."""
    vector: wp.array2d(dtype=wp.vec3)
    """Force of each push [N], world frame, ``(world, count)``."""


@wp.struct
class Commands:
    """The commanded forward speed v_cmd of each world: uniform in [``low``, ``high``] at an episode's start and
    every ``resample_steps`` control steps after, each draw from the random stream of (seed, world, episode count,
    draw index) (:func:`command_speed`)."""

    seed: int
    low: float
    """[m/s]"""
    high: float
    """[m/s]"""
    resample_steps: int
    """Control steps between draws."""
    sigma: float
    """Width of the tracking term [m/s]: exp(-(v_x - v_cmd)^2 / sigma^2)."""
    speed: wp.array(dtype=float)
    """v_cmd of the coming control step (the observed one) [m/s], ``(world,)``."""
    error: wp.array(dtype=float)
    """v_x - v_cmd over the last control step [m/s], ``(world,)``."""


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
    ground: GroundShapes
    """The undeformed ground of every world."""
    soil: SoilGrid
    """The soil windows (unused on rigid ground)."""
    rigid_ground: int
    """1 on rigid ground (no soil forces: a foot is loaded when its sole touches the ground level)."""
    gait_period: float
    """Period of the gait clock [s] (the gait phase is 2 pi (time + gait_offset) / period)."""
    inverse_weight: float
    """1 / (M g) [1/N]: foot forces are observed in body weights."""
    columns: wp.array(dtype=int)
    """First observation column of each term of :data:`OBSERVATION_TERMS`, -1 where not observed, ``(terms,)``."""
    weights: wp.array(dtype=float)
    """Weight of each term of :data:`REWARD_TERMS`, ``(terms,)``."""


@wp.struct
class Measurements:
    """What the observation and reward terms read: one world after a control step (world frame, SI units)."""

    com: wp.vec3
    """Centre of mass x_c [m]."""
    com_velocity: wp.vec3
    """Centre-of-mass velocity v_c [m/s]."""
    com_start: wp.vec3
    """x_c at the episode's start [m]."""
    height: float
    """Centre-of-mass height above the undeformed ground under it, h = z_c - z0(x_c, y_c) [m]."""
    height_start: float
    """h at the episode's start [m]."""
    com_prev: wp.vec3
    """x_c one control step ago [m]."""
    torso_up: wp.vec3
    """The torso's up axis."""
    torso_pitch_rate: float
    """Torso angular velocity about +y [rad/s]."""
    q: vec7
    """Joint angles [rad]."""
    qd: vec7
    """Joint rates [rad/s]."""
    q_ref: vec7
    """Joint-angle reference [rad]."""
    action: vec7
    """This control step's clamped action."""
    previous_action: vec7
    """The previous control step's clamped action."""
    effort: float
    """Mean squared normalised joint torque over the control step."""
    foot_force: wp.vec2
    """Mean soil normal force on the left and right foot [N]."""
    foot_slip: float
    """sum over loaded feet of the squared horizontal foot speed [m²/s²]."""
    gait_phase: float
    """2 pi (time + gait_offset) / period [rad]."""
    power: float
    """Mean total mechanical power P = sum_k |tau_k qd_k| over the control step [W]."""
    flight: float
    """1 when neither foot is loaded (see :func:`measure`), else 0."""
    command: float
    """Commanded forward speed v_cmd over the control step [m/s]."""
    next_command: float
    """v_cmd of the coming control step [m/s] (the observed one)."""
    tracking_sigma: float
    """Width of the tracking term [m/s]."""
    control_dt: float
    inverse_weight: float


FOOT_LOADED_FORCE = wp.constant(1.0)
"""Soil normal force [N] above which a foot is loaded."""
FOOT_CONTACT_HEIGHT = wp.constant(0.005)
"""On rigid ground a foot is loaded while its sole is less than this [m] above the ground level."""
EPISODE_STREAMS = wp.constant(100003)
"""Offset between the random streams of consecutive worlds: world w's episode e draws from offset w * this + e."""
COMMAND_STREAM = wp.constant(0xC0DE)
"""Mixed into an episode's stream to derive the streams of its commands, apart from its reset draws."""
COT_SPEED_FLOOR = wp.constant(0.5)
"""Least speed [m/s] the ``power`` term divides by (a command near 0 would make it unbounded)."""


# ---------------------------------------------------------------- measurements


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
def torso_up(tables: RobotTables, body_q: wp.array(dtype=wp.transform), world: int):
    """The torso's up axis in the world frame."""
    return wp.quat_rotate(wp.transform_get_rotation(body_q[tables.torso[world]]), wp.vec3(0.0, 0.0, 1.0))


@wp.func
def joint_vector(values: wp.array2d(dtype=float), world: int):
    """Row ``world`` of a ``(world, 7)`` array as a :data:`vec7`."""
    v = vec7()
    for k in range(NUM_JOINTS):
        v[k] = values[world, k]
    return v


@wp.func
def episode_stream(seed: int, world: int, episode: int):
    """The random stream of ``world``'s episode ``episode`` (its reset draws)."""
    return wp.rand_init(seed, world * EPISODE_STREAMS + episode)


@wp.func
def command_speed(commands: Commands, world: int, episode: int, steps: int) -> float:
    """v_cmd [m/s] of ``world``'s episode ``episode`` after ``steps`` control steps: low + (high - low) u, u uniform
    in [0, 1) from the stream of draw i = steps // resample_steps, derived from the episode's stream."""
    rng = episode_stream(commands.seed, world, episode)
    rng = wp.rand_init(int(rng) ^ COMMAND_STREAM, steps // commands.resample_steps)
    return commands.low + (commands.high - commands.low) * wp.randf(rng)


@wp.func
def measure(
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    buffers: ControlBuffers,
    commands: Commands,
    world: int,
):
    """The :class:`Measurements` of one world. A foot is loaded when its mean soil normal force over the control
    step exceeds ``FOOT_LOADED_FORCE`` (on rigid ground: its sole is within ``FOOT_CONTACT_HEIGHT`` of the ground).
    The coming step's command is the draw after the episode's ``length`` control steps so far, from the stream of
    its reset draws (episode ``count - 1``)."""
    m = Measurements()
    com = centre_of_mass(tables, state, world)
    m.com = wp.spatial_top(com)
    m.com_velocity = wp.spatial_bottom(com)
    m.com_start = episodes.com_start[world]
    m.height = m.com[2] - ground_level(rules.ground, world, m.com[0], m.com[1])
    m.height_start = episodes.height_start[world]
    m.com_prev = episodes.com_prev[world]
    m.torso_up = torso_up(tables, state.body_q, world)
    m.torso_pitch_rate = wp.spatial_bottom(state.body_qd[tables.torso[world]])[1]
    q = vec7()
    qd = vec7()
    for k in range(NUM_JOINTS):
        q[k] = state.joint_q[tables.coords[world, k]]
        qd[k] = state.joint_qd[tables.dofs[world, k]]
    m.q = q
    m.qd = qd
    m.q_ref = joint_vector(buffers.q_ref, world)
    m.action = joint_vector(buffers.applied, world)
    m.previous_action = joint_vector(buffers.previous, world)
    m.effort = buffers.effort[world]
    m.foot_force = wp.vec2(buffers.foot_force[world, 0], buffers.foot_force[world, 1])
    slip = float(0.0)
    flight = float(1.0)
    for f in range(2):
        foot = tables.feet[world, f]
        p = wp.transform_get_translation(state.body_q[foot])
        sole = p[2] - tables.sole_offset - ground_level(rules.ground, world, p[0], p[1])
        loaded = m.foot_force[f] > FOOT_LOADED_FORCE or (rules.rigid_ground != 0 and sole < FOOT_CONTACT_HEIGHT)
        v = wp.spatial_top(state.body_qd[foot])
        if loaded:
            slip += v[0] * v[0] + v[1] * v[1]
            flight = 0.0
    m.foot_slip = slip
    m.flight = flight
    m.gait_phase = 2.0 * wp.pi * (episodes.time[world] + episodes.gait_offset[world]) / rules.gait_period
    power = float(0.0)
    for k in range(NUM_JOINTS):
        power += buffers.joint_power[world, k]
    m.power = power
    m.command = commands.speed[world]
    m.next_command = command_speed(commands, world, episodes.count[world] - 1, episodes.length[world])
    m.tracking_sigma = commands.sigma
    m.control_dt = rules.control_dt
    m.inverse_weight = rules.inverse_weight
    return m


# ---------------------------------------------------------------- observation terms: (m, entry k) -> value


@wp.func
def observe_com_offset(m: Measurements, k: int) -> float:
    """[y_c - y_c,0, h - h_0] [m]: lateral displacement, and the change of the height h above the local
    undeformed ground."""
    if k == 0:
        return m.com[1] - m.com_start[1]
    return m.height - m.height_start


@wp.func
def observe_q(m: Measurements, k: int) -> float:
    return m.q[k]


@wp.func
def observe_qd(m: Measurements, k: int) -> float:
    return m.qd[k]


@wp.func
def observe_com_velocity(m: Measurements, k: int) -> float:
    return m.com_velocity[k]


@wp.func
def observe_action(m: Measurements, k: int) -> float:
    return m.action[k]


@wp.func
def observe_torso_pitch(m: Measurements, k: int) -> float:
    """atan2(up_x, up_z) [rad]: positive leans forward."""
    return wp.atan2(m.torso_up[0], m.torso_up[2])


@wp.func
def observe_torso_pitch_rate(m: Measurements, k: int) -> float:
    return m.torso_pitch_rate


@wp.func
def observe_foot_force(m: Measurements, k: int) -> float:
    """Soil normal force / (M g)."""
    return m.foot_force[k] * m.inverse_weight


@wp.func
def observe_gait_phase(m: Measurements, k: int) -> float:
    """[sin, cos] of the gait phase."""
    if k == 0:
        return wp.sin(m.gait_phase)
    return wp.cos(m.gait_phase)


@wp.func
def observe_command(m: Measurements, k: int) -> float:
    return m.next_command


@dataclasses.dataclass(frozen=True)
class ObservationTerm:
    """One observation term: ``width`` consecutive columns named ``name_label`` (``name`` when width 1)."""

    name: str
    func: wp.Function
    """``(m: Measurements, k: int) -> float``: entry k of the term."""
    doc: str
    labels: tuple[str, ...] = ()

    @property
    def width(self) -> int:
        return max(len(self.labels), 1)

    def entry_names(self) -> list[str]:
        return [f"{self.name}_{label}" for label in self.labels] if self.labels else [self.name]


OBSERVATION_TERMS = (
    ObservationTerm(
        "com",
        observe_com_offset,
        "lateral centre-of-mass displacement and change of its height above the local ground since the episode's"
        " start [m]",
        ("y", "z"),
    ),
    ObservationTerm("q", observe_q, "joint angles [rad]", JOINT_NAMES),
    ObservationTerm("qd", observe_qd, "joint rates [rad/s]", JOINT_NAMES),
    ObservationTerm("com_v", observe_com_velocity, "centre-of-mass velocity [m/s]", ("x", "y", "z")),
    ObservationTerm("prev_action", observe_action, "the last clamped action", JOINT_NAMES),
    ObservationTerm("torso_pitch", observe_torso_pitch, "torso pitch from vertical [rad], + leans forward"),
    ObservationTerm("torso_pitch_rate", observe_torso_pitch_rate, "torso pitch rate [rad/s]"),
    ObservationTerm(
        "foot_force", observe_foot_force, "soil normal force on each foot [body weights]", ("left", "right")
    ),
    ObservationTerm(
        "gait_phase", observe_gait_phase, "sin and cos of the gait phase 2 pi (t + t_0) / period", ("sin", "cos")
    ),
    ObservationTerm("command", observe_command, "commanded forward speed of the coming control step [m/s]"),
)
"""Every observation term; an observation set (:data:`warpbiped.env.OBSERVATION_SETS`) picks some, in order."""


# ---------------------------------------------------------------- reward terms: m -> unweighted value


@wp.func
def forward_speed(m: Measurements) -> float:
    """v_x = (x_c - x_c,prev) / dt_control [m/s]: the centre of mass's forward speed over the control step."""
    return (m.com[0] - m.com_prev[0]) / m.control_dt


@wp.func
def reward_forward(m: Measurements) -> float:
    """v_x [m/s] (:func:`forward_speed`)."""
    return forward_speed(m)


@wp.func
def reward_lateral(m: Measurements) -> float:
    """-|y_c - y_c,0| [m]."""
    return -wp.abs(m.com[1] - m.com_start[1])


@wp.func
def reward_vertical(m: Measurements) -> float:
    """-|h - h_0| [m], h the centre-of-mass height above the local undeformed ground."""
    return -wp.abs(m.height - m.height_start)


@wp.func
def reward_alive(m: Measurements) -> float:
    return 1.0


@wp.func
def reward_torque(m: Measurements) -> float:
    """-mean over the control step of mean_k (tau_k / tau_max,k)^2."""
    return -m.effort


@wp.func
def reward_gait(m: Measurements) -> float:
    """-mean_k (q_k - q_ref,k)^2 [rad^2]."""
    e = m.q - m.q_ref
    return -wp.dot(e, e) / float(NUM_JOINTS)


@wp.func
def reward_action_rate(m: Measurements) -> float:
    """-mean_k (a_k - a_prev,k)^2."""
    e = m.action - m.previous_action
    return -wp.dot(e, e) / float(NUM_JOINTS)


@wp.func
def reward_foot_slip(m: Measurements) -> float:
    """-sum over loaded feet of |v_xy|^2 [m²/s²]."""
    return -m.foot_slip


@wp.func
def reward_orientation(m: Measurements) -> float:
    """-(up_x^2 + up_y^2) of the torso: -sin^2 of its tilt."""
    return -(m.torso_up[0] * m.torso_up[0] + m.torso_up[1] * m.torso_up[1])


@wp.func
def reward_tracking(m: Measurements) -> float:
    """exp(-(v_x - v_cmd)^2 / sigma^2), in (0, 1]."""
    e = forward_speed(m) - m.command
    return wp.exp(-e * e / (m.tracking_sigma * m.tracking_sigma))


@wp.func
def reward_power(m: Measurements) -> float:
    """-P / (M g max(|v_cmd|, ``COT_SPEED_FLOOR``)): the cost of transport the mean mechanical power
    P = sum_k |tau_k qd_k| over the control step would have at the commanded speed (penalty)."""
    return -m.power * m.inverse_weight / wp.max(wp.abs(m.command), COT_SPEED_FLOOR)


@wp.func
def reward_flight(m: Measurements) -> float:
    """-1 when neither foot is loaded over the control step, else 0."""
    return -m.flight


@dataclasses.dataclass(frozen=True)
class RewardTerm:
    """One reward term: ``weight * func(m)`` goes into the reward and ``info["reward_terms"][name]``."""

    name: str
    func: wp.Function
    """``(m: Measurements) -> float``, the unweighted term."""
    doc: str
    study_weight: float = 0.0
    """Its weight in the study's reward."""


REWARD_TERMS = (
    RewardTerm("forward", reward_forward, "per m/s of centre-of-mass forward speed", 1.0),
    RewardTerm("lateral", reward_lateral, "per m of lateral centre-of-mass displacement (penalty)", 1.0),
    RewardTerm(
        "vertical", reward_vertical, "per m of change of the centre-of-mass height above the ground (penalty)", 1.0
    ),
    RewardTerm("alive", reward_alive, "per control step survived"),
    RewardTerm("torque", reward_torque, "per unit mean squared normalised joint torque (penalty)"),
    RewardTerm("gait", reward_gait, "per rad² of mean squared deviation from the joint reference (penalty)"),
    RewardTerm("action_rate", reward_action_rate, "per unit mean squared action change (penalty)"),
    RewardTerm("foot_slip", reward_foot_slip, "per m²/s² of squared horizontal speed of loaded feet (penalty)"),
    RewardTerm("orientation", reward_orientation, "per unit sin² of the torso tilt (penalty)"),
    RewardTerm("tracking", reward_tracking, "per unit exp(-(v_x - v_cmd)² / sigma²), the commanded speed's tracking"),
    RewardTerm(
        "power", reward_power, f"per unit mean mechanical power / (M g max(|v_cmd|, {COT_SPEED_FLOOR} m/s)) (penalty)"
    ),
    RewardTerm("flight", reward_flight, "per control step with neither foot loaded (penalty)"),
)
"""Every reward term, in the order of ``EpisodeRules.weights`` and ``info["reward_terms"]``."""


@wp.func
def write_observation(m: Measurements, rules: EpisodeRules, world: int, obs: wp.array2d(dtype=float)):
    """obs[world, columns[t] + k] = term_t(m, k) for every observed term t (see :data:`OBSERVATION_TERMS`).

    Returns False when any entry is not finite (the row is then zeroed).
    """
    finite = bool(True)
    for t in range(wp.static(len(OBSERVATION_TERMS))):
        column = rules.columns[t]
        if column >= 0:
            for k in range(wp.static(OBSERVATION_TERMS[t].width)):
                value = wp.static(OBSERVATION_TERMS[t].func)(m, k)
                if not wp.isfinite(value):
                    finite = False
                obs[world, column + k] = value
    if not finite:
        for k in range(obs.shape[1]):
            obs[world, k] = 0.0
    return finite


@wp.func
def local_surface(rules: EpisodeRules, world: int, x: float, y: float) -> float:
    """The surface [m] at (x, y): the soil's current level at the nearest node (ruts included; the undeformed
    level z0 outside the soil window), or z0 on rigid ground."""
    if rules.rigid_ground != 0:
        return ground_level(rules.ground, world, x, y)
    return surface_level(rules.soil, rules.ground, world, x, y)


@wp.func
def upper_body_below_ground(tables: RobotTables, rules: EpisodeRules, state: RobotState, world: int) -> bool:
    """True when a corner of the box of the pelvis, torso or a thigh (``upper_bodies``) is below the local surface
    under it (:func:`local_surface`: a knee over its foot's rut may go below the undeformed level)."""
    for b in range(4):
        pose = state.body_q[tables.upper_bodies[world, b]]
        half = tables.upper_half_extents[b]
        for corner in range(8):
            sign = wp.vec3(
                float(2 * (corner & 1) - 1), float(2 * ((corner >> 1) & 1) - 1), float(2 * ((corner >> 2) & 1) - 1)
            )
            p = wp.transform_point(pose, wp.cw_mul(sign, half))
            if p[2] < local_surface(rules, world, p[0], p[1]):
                return True
    return False


# ---------------------------------------------------------------- kernels


@wp.kernel
def clamp_actions(actions: wp.array2d(dtype=float), buffers: ControlBuffers, bad_action: wp.array(dtype=wp.bool)):
    """a_prev <- a; a_k <- clamp(a_k, -1, 1); a non-finite a_k is zeroed and the world flagged."""
    world = wp.tid()
    bad = bool(False)
    for k in range(NUM_JOINTS):
        a = actions[world, k]
        if not wp.isfinite(a):
            a = 0.0
            bad = True
        buffers.previous[world, k] = buffers.applied[world, k]
        buffers.applied[world, k] = wp.clamp(a, -1.0, 1.0)
    bad_action[world] = bad


@wp.func
def gait_value(values: wp.array2d(dtype=float), gait: GaitTable, time: float, k: int) -> float:
    """Joint k of a :class:`GaitTable` column (``gait.q`` or ``gait.qd``) at gait time ``time`` [s], linearly
    interpolated between the samples (periodic)."""
    samples = values.shape[0]
    u = time / gait.period
    s = (u - wp.floor(u)) * float(samples)
    i = wp.min(int(s), samples - 1)
    f = s - float(i)
    return (1.0 - f) * values[i, k] + f * values[(i + 1) % samples, k]


@wp.func
def swing_progress(gait: GaitTable, time: float, leg: int) -> float:
    """Leg's swing phase in [0, 1) at gait time ``time`` (nearest sample), -1 in stance."""
    samples = gait.swing.shape[0]
    u = time / gait.period
    return gait.swing[int((u - wp.floor(u)) * float(samples) + 0.5) % samples, leg]


@wp.func
def pelvis_pitch(tables: RobotTables, state: RobotState, world: int) -> wp.vec2:
    """(theta, omega): the pelvis pitch atan2(up_x, up_z) [rad] (+ leans forward) and its rate [rad/s]."""
    pelvis = tables.pelvis[world]
    up = wp.quat_rotate(wp.transform_get_rotation(state.body_q[pelvis]), wp.vec3(0.0, 0.0, 1.0))
    return wp.vec2(wp.atan2(up[0], up[2]), wp.spatial_bottom(state.body_qd[pelvis])[1])


@wp.func
def balance_offsets(control: JointControl, tables: RobotTables, state: RobotState, world: int, time: float) -> vec7:
    """Joint-angle offsets [rad] of the balance feedback, with the pelvis pitch theta and the centre-of-mass speed
    error e = v_x - v_gait:

    * torso: -c theta (c = ``world_frame``: the torso's target is upright in the world);
    * swing leg, at swing phase u, w = (1 - cos(pi u)) / 2: hip - c theta - w k_v e / l, ankle - (that hip
      offset) (Raibert's foot placement: the foot lands k_v e further forward, the sole level);
    * swing leg: shortened by dl = k_z s (1 - cos(2 pi u)) / 2, s the other sole's depth below the ground,
      k_z = ``swing_lift`` (it clears the rim of its rut): knee + dk, hip - dk / 2, ankle - dk / 2 with
      dk = dl / (l sin(knee_ref / 2)) (two equal links: the ankle moves towards the hip, the sole stays level).
    """
    b = control.balance
    theta = pelvis_pitch(tables, state, world)[0]
    error = wp.spatial_bottom(centre_of_mass(tables, state, world))[0] - b.speed
    offset = vec7()
    offset[0] = -b.world_frame * theta
    for leg in range(2):
        u = swing_progress(control.gait, time, leg)
        if u >= 0.0:
            w = 0.5 * (1.0 - wp.cos(wp.pi * u))
            hip = -b.world_frame * theta - w * b.placement_kv * error / b.leg_length
            stance = wp.transform_get_translation(state.body_q[tables.feet[world, 1 - leg]])
            depth = ground_level(b.ground, world, stance[0], stance[1]) - (stance[2] - b.sole_offset)
            lift = b.swing_lift * wp.max(depth, 0.0) * 0.5 * (1.0 - wp.cos(2.0 * wp.pi * u))
            knee_ref = wp.max(reference_angle(control, time, 2 + 3 * leg), 0.3)
            bend = lift / (b.link_length * wp.sin(0.5 * knee_ref))
            offset[1 + 3 * leg] = hip - 0.5 * bend
            offset[2 + 3 * leg] = bend
            offset[3 + 3 * leg] = -(hip + 0.5 * bend)
    return offset


@wp.func
def foot_loaded(
    control: JointControl, tables: RobotTables, state: RobotState, buffers: ControlBuffers, world: int, foot: int
) -> bool:
    """The foot bears load: its soil normal force exceeds ``FOOT_LOADED_FORCE``, or on rigid ground its sole is
    within ``FOOT_CONTACT_HEIGHT`` of the ground."""
    b = control.balance
    if b.rigid_ground != 0:
        p = wp.transform_get_translation(state.body_q[tables.feet[world, foot]])
        return p[2] - b.sole_offset - ground_level(b.ground, world, p[0], p[1]) < FOOT_CONTACT_HEIGHT
    return buffers.foot_load[world, foot] > FOOT_LOADED_FORCE


@wp.func
def stance_hip_torque(
    control: JointControl, tables: RobotTables, state: RobotState, world: int, tau: vec7, swing_leg: int
) -> float:
    """Torque [N m] of the stance hip in single support that servoes the pelvis upright: the pelvis gets
    -kp theta - kd omega from the joints it carries, so tau_stance = kp theta + kd omega - tau_swing hip - tau_torso
    (each joint's torque acts -tau on its parent, the pelvis)."""
    b = control.balance
    pitch = pelvis_pitch(tables, state, world)
    return b.pitch_kp * pitch[0] + b.pitch_kd * pitch[1] - tau[1 + 3 * swing_leg] - tau[0]


@wp.func
def reference_angle(control: JointControl, time: float, k: int) -> float:
    """q_ref,k [rad] at gait time ``time``: 0, the standing pose, or the gait."""
    if control.reference == REFERENCE_GAIT:
        return gait_value(control.gait.q, control.gait, time, k)
    if control.reference == REFERENCE_STAND:
        return control.stand[k]
    return 0.0


@wp.kernel
def joint_torques(
    buffers: ControlBuffers,
    tables: RobotTables,
    control: JointControl,
    episodes: Episodes,
    substep_time: float,
    step_weight: float,
    state: RobotState,
    joint_f: wp.array(dtype=float),
):
    """Each physics step, at gait time t_g = time + substep_time + gait_offset:

    tau_cmd,k = clamp(kp_k (q_ref,k + s_q a_k - q_k) + kd_k (qd_ref,k - qd_k) + s_tau a_k tau_peak,k, +-tau_peak,k)
    tau_k = the motor envelope at qd_k applied to tau_cmd,k (:func:`~warpbiped.kernels.actuator.motor_torque`)

    with s_tau = ``torque_scale``, s_q = ``angle_scale`` (torque actions: kp = kd = 0, s_tau = 1; position: s_q =
    action scale; residual: s_tau = 1). With w = ``step_weight`` = 1 / substeps, over the control step:
    ``effort += w mean_k (tau_k / tau_peak,k)^2``, ``joint_power_k += w |tau_k qd_k|``, ``envelope_share += w
    mean_k on_envelope_k``, ``joint_speed_peak_k = max(joint_speed_peak_k, |qd_k|)``. The reference is stored in
    ``buffers.q_ref``, ``qd_ref``.
    """
    world = wp.tid()
    time = episodes.time[world] + substep_time + episodes.gait_offset[world]
    feedback = vec7()
    swing_leg = int(-1)  # the leg in swing while the other stands alone (single support)
    if control.reference == REFERENCE_GAIT:
        feedback = balance_offsets(control, tables, state, world, time)
        for leg in range(2):
            if swing_progress(control.gait, time, leg) >= 0.0:
                swing_leg = leg
    tau = vec7()
    for k in range(NUM_JOINTS):
        c = tables.coords[world, k]
        d = tables.dofs[world, k]
        limit = control.actuators.tau_peak[k]
        a = buffers.applied[world, k]
        q_ref = reference_angle(control, time, k) + feedback[k]
        qd_ref = float(0.0)
        if control.reference == REFERENCE_GAIT:
            qd_ref = gait_value(control.gait.qd, control.gait, time, k)
        pd = control.kp[k] * (q_ref + control.angle_scale * a - state.joint_q[c])
        pd += control.kd[k] * (qd_ref - state.joint_qd[d])
        tau[k] = wp.clamp(pd + control.torque_scale * a * limit, -limit, limit)
        buffers.q_ref[world, k] = q_ref
        buffers.qd_ref[world, k] = qd_ref
    if (
        swing_leg >= 0
        and control.balance.pitch_kp > 0.0
        and foot_loaded(control, tables, state, buffers, world, 1 - swing_leg)
    ):
        k = 4 - 3 * swing_leg  # the stance hip
        servo = stance_hip_torque(control, tables, state, world, tau, swing_leg)
        limit = control.actuators.tau_peak[k]
        tau[k] = wp.clamp(servo + control.torque_scale * buffers.applied[world, k] * limit, -limit, limit)
    effort = float(0.0)
    on_envelope = float(0.0)
    for k in range(NUM_JOINTS):
        d = tables.dofs[world, k]
        qd = state.joint_qd[d]
        motor = motor_torque(control.actuators, k, tau[k], qd)
        joint_f[d] = motor[0]
        normalised = motor[0] / control.actuators.tau_peak[k]
        effort += normalised * normalised
        on_envelope += motor[1]
        buffers.joint_power[world, k] += step_weight * wp.abs(motor[0] * qd)
        buffers.joint_speed_peak[world, k] = wp.max(buffers.joint_speed_peak[world, k], wp.abs(qd))
    buffers.effort[world] += step_weight * effort / float(NUM_JOINTS)
    buffers.envelope_share[world] += step_weight * on_envelope / float(NUM_JOINTS)


@wp.kernel
def accumulate_foot_forces(
    body_f: wp.array(dtype=wp.spatial_vector), tables: RobotTables, weight: float, buffers: ControlBuffers
):
    """foot_force[w, f] += weight * vertical soil force on foot f this physics step [N] (weight = 1 / substeps);
    foot_load[w, f] = that force."""
    world, foot = wp.tid()
    force = wp.spatial_top(body_f[tables.feet[world, foot]])[2]
    buffers.foot_force[world, foot] += weight * force
    buffers.foot_load[world, foot] = force


@wp.kernel
def finish_control_step(
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    buffers: ControlBuffers,
    commands: Commands,
    obs: wp.array2d(dtype=float),
    terms: wp.array2d(dtype=float),
    reward: wp.array(dtype=float),
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    nonfinite: wp.array(dtype=wp.bool),
):
    """Observation, weighted reward terms, and the episode's end, after the physics steps of one control step.

    terms[i] = w_i term_i(m) (see :data:`REWARD_TERMS`), reward = sum_i terms[i]; all zero when the observation
    is not finite. Terminated: pelvis below ``fall_height`` above the ground, torso tilted past the limit, a corner
    of the pelvis, torso or a thigh below the surface (:func:`upper_body_below_ground`), or a non-finite state
    (``nonfinite``). Truncated: the episode's time is up. The command of the coming step is stored in
    ``commands.speed`` (and observed), v_x - v_cmd of this one in ``commands.error``.
    """
    world = wp.tid()
    time = episodes.time[world] + rules.control_dt
    episodes.time[world] = time
    episodes.length[world] = episodes.length[world] + 1
    m = measure(tables, rules, episodes, state, buffers, commands, world)
    commands.speed[world] = m.next_command
    commands.error[world] = forward_speed(m) - m.command
    finite = write_observation(m, rules, world, obs)
    total = float(0.0)
    for i in range(wp.static(len(REWARD_TERMS))):
        term = rules.weights[i] * wp.static(REWARD_TERMS[i].func)(m)
        if not finite:
            term = 0.0
        terms[world, i] = term
        total += term
    reward[world] = total

    pelvis = wp.transform_get_translation(state.body_q[tables.pelvis[world]])
    pelvis_height = pelvis[2] - ground_level(rules.ground, world, pelvis[0], pelvis[1])
    fallen = pelvis_height < rules.fall_height or m.torso_up[2] < rules.fall_cos_tilt
    fallen = fallen or upper_body_below_ground(tables, rules, state, world)
    done = fallen or not finite
    terminated[world] = done
    truncated[world] = (not done) and time >= rules.episode_seconds - 0.5 * rules.control_dt
    nonfinite[world] = not finite
    episodes.com_prev[world] = m.com
    episodes.return_so_far[world] = episodes.return_so_far[world] + total
    if done or truncated[world]:
        episodes.last_return[world] = episodes.return_so_far[world]
        episodes.last_length[world] = episodes.length[world]
        episodes.last_distance[world] = m.com[0] - m.com_start[0]


@wp.kernel
def episode_ends(
    terminated: wp.array(dtype=wp.bool), truncated: wp.array(dtype=wp.bool), ended: wp.array(dtype=wp.bool)
):
    world = wp.tid()
    ended[world] = terminated[world] or truncated[world]


@wp.kernel
def reset_joints(
    ended: wp.array(dtype=wp.bool),
    tables: RobotTables,
    control: JointControl,
    noise: ResetNoise,
    pushes: Pushes,
    episodes: Episodes,
    initial_q: wp.array(dtype=float),
    joint_q: wp.array(dtype=float),
    joint_qd: wp.array(dtype=float),
    buffers: ControlBuffers,
):
    """Ended worlds, from the random stream of (seed, world, episode count), in this order:

    1. the gait clock's start ``gait_offset`` (uniform in [0, period) with ``random_phase``, else 0);
    2. q <- q_initial, the actuated joints at the reference pose of that start (the gait at ``gait_offset``, the
       standing pose, or q_initial) + uniform noise in +-``noise.angle`` [rad]; qd <- 0, with a gait its joint
       rates and the walking speed forward, + uniform noise in +-``noise.rate`` [rad/s] on the actuated joints;
       actions <- 0;
    3. the episode's pushes (see :class:`Pushes`).
    """
    world = wp.tid()
    if not ended[world]:
        return
    rng = episode_stream(noise.seed, world, episodes.count[world])
    offset = float(0.0)
    if noise.random_phase != 0:
        offset = control.gait.period * wp.randf(rng)
    episodes.gait_offset[world] = offset
    for c in range(tables.coord_start[world], tables.coord_start[world + 1]):
        joint_q[c] = initial_q[c]
    for d in range(tables.dof_start[world], tables.dof_start[world + 1]):
        joint_qd[d] = 0.0
    if control.reference == REFERENCE_GAIT:
        joint_qd[tables.root_forward_dof[world]] = control.balance.speed
    for k in range(NUM_JOINTS):
        c = tables.coords[world, k]
        rate = float(0.0)
        if control.reference != REFERENCE_NONE:
            joint_q[c] = reference_angle(control, offset, k)
        if control.reference == REFERENCE_GAIT:
            rate = gait_value(control.gait.qd, control.gait, offset, k)
        joint_q[c] += noise.angle * (2.0 * wp.randf(rng) - 1.0)
        joint_qd[tables.dofs[world, k]] = rate + noise.rate * (2.0 * wp.randf(rng) - 1.0)
        buffers.applied[world, k] = 0.0
        buffers.previous[world, k] = 0.0
    for p in range(pushes.count):
        pushes.start[world, p] = pushes.earliest + (float(p) + wp.randf(rng)) * pushes.slot
        direction = wp.vec3(1.0, 0.0, 0.0)
        if pushes.planar != 0:
            if wp.randf(rng) < 0.5:
                direction = wp.vec3(-1.0, 0.0, 0.0)
        else:
            angle = 2.0 * wp.pi * wp.randf(rng)
            direction = wp.vec3(wp.cos(angle), wp.sin(angle), 0.0)
        pushes.vector[world, p] = pushes.force * direction


@wp.kernel
def apply_pushes(
    tables: RobotTables,
    pushes: Pushes,
    episodes: Episodes,
    substep_time: float,
    body_f: wp.array(dtype=wp.spatial_vector),
):
    """body_f[torso] += the force of every push active at t = time + substep_time (start <= t < start + duration)."""
    world = wp.tid()
    t = episodes.time[world] + substep_time
    force = wp.vec3(0.0)
    for p in range(pushes.count):
        start = pushes.start[world, p]
        if t >= start and t < start + pushes.duration:
            force += pushes.vector[world, p]
    torso = tables.torso[world]
    body_f[torso] = body_f[torso] + wp.spatial_vector(force, wp.vec3(0.0))


@wp.kernel
def begin_episodes(
    ended: wp.array(dtype=wp.bool),
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    buffers: ControlBuffers,
    commands: Commands,
    obs: wp.array2d(dtype=float),
):
    """Ended (just reset) worlds: zero the episode counters, remember the start, draw the first command, write the
    first observation."""
    world = wp.tid()
    if not ended[world]:
        return
    com = wp.spatial_top(centre_of_mass(tables, state, world))
    episodes.com_start[world] = com
    episodes.com_prev[world] = com
    episodes.height_start[world] = com[2] - ground_level(rules.ground, world, com[0], com[1])
    episodes.time[world] = 0.0
    episodes.return_so_far[world] = 0.0
    episodes.length[world] = 0
    episodes.count[world] = episodes.count[world] + 1
    for foot in range(2):
        buffers.foot_force[world, foot] = 0.0
        buffers.foot_load[world, foot] = 0.0
    buffers.effort[world] = 0.0
    m = measure(tables, rules, episodes, state, buffers, commands, world)
    commands.speed[world] = m.next_command
    write_observation(m, rules, world, obs)


@wp.kernel
def stand_on_ground(
    ended: wp.array(dtype=wp.bool),
    ground: GroundShapes,
    root_x: wp.array(dtype=int),
    root_y: wp.array(dtype=int),
    root_z: wp.array(dtype=int),
    joint_q: wp.array(dtype=float),
):
    """Ended (just reset) worlds: z_root += z0(x_root, y_root), so the robot starts on the local ground (the
    initial pose stands on z = 0). ``root_y`` is -1 for a planar root (y = 0)."""
    world = wp.tid()
    if not ended[world]:
        return
    y = float(0.0)
    if root_y[world] >= 0:
        y = joint_q[root_y[world]]
    joint_q[root_z[world]] += ground_level(ground, world, joint_q[root_x[world]], y)

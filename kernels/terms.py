"""Measurements of a world after a control step, and the observation and reward terms computed from them.

Observation and reward terms are declared once, in :data:`OBSERVATION_TERMS` and :data:`REWARD_TERMS`: each names a
term, its width and the ``wp.func`` that computes it from the world's measurements (a ``Measurements`` struct).
The kernels loop over these tables at code-generation time (``wp.static``), so the columns of the observation, the
reward weights and the names of :mod:`warpbiped.env` all follow from them. The term functions are generic in the
``Measurements`` they read (``m: Any``): the struct and the functions that fill and write it depend on the robot's
joint count and are generated per :class:`~warpbiped.kernels.world_state.JointLayout` (:func:`measurement_funcs`).
"""

import dataclasses
import functools
from typing import Any

import warp as wp

from warpbiped.kernels.ground import ground_level
from warpbiped.kernels.world_state import (
    ControlBuffers,
    EpisodeRules,
    Episodes,
    JointLayout,
    RobotState,
    RobotTables,
    centre_of_mass,
    episode_stream,
    joint_vector_type,
    pelvis_forward,
    pelvis_up,
    roll_angle,
    torso_up,
    yaw_angle,
)
from warpbiped.robot import GRAVITY

FOOT_LOADED_FORCE = wp.constant(1.0)
"""Soil normal force [N] above which a foot is loaded."""
FOOT_CONTACT_HEIGHT = wp.constant(0.005)
"""On rigid ground a foot is loaded while its sole is less than this [m] above the ground level."""
STANCE_WEIGHT_SHARE = wp.constant(0.2)
"""A foot is in stance while its soil normal force (mean over the control step) exceeds this share of the robot's
weight (on rigid ground, which has no soil forces, while its sole is within ``FOOT_CONTACT_HEIGHT`` of the ground):
the ``flight`` reward term, and the gait measures' stances, flight share and duty factor."""
COMMAND_STREAM = wp.constant(0xC0DE)
"""Mixed into an episode's stream to derive the streams of its commands, apart from its reset draws."""
COT_SPEED_FLOOR = wp.constant(0.5)
"""Least speed [m/s] the ``power`` term divides by (a command near 0 would make it unbounded)."""
HEEL_CLEARANCE = wp.constant(0.03)
"""Distance [m] the ``heel_margin`` term asks the extrapolated centre of mass to keep ahead of the rear heel: a
third of the sole's length, less than the half a sole the robot keeps standing still."""
XCOM_MIN_HEIGHT = wp.constant(0.05)
"""Least pendulum length [m] of the extrapolated centre of mass (a robot on the ground would make omega_0
unbounded)."""
GRAVITY_ACCELERATION = wp.constant(GRAVITY)
"""g [m/s²]."""


@wp.struct
class Commands:
    """The commanded forward speed v_cmd of each world: uniform in its [``low``, ``high``] at an episode's start and
    every ``resample_steps`` control steps after, each draw from the random stream of (seed, world, episode count,
    draw index) (:func:`command_speed`)."""

    seed: int
    low: wp.array(dtype=float)
    """[m/s], ``(world,)``"""
    high: wp.array(dtype=float)
    """[m/s], ``(world,)``"""
    resample_steps: int
    """Control steps between draws."""
    sigma: float
    """Width of the tracking term [m/s]: exp(-(v_x - v_cmd)^2 / sigma^2)."""
    speed: wp.array(dtype=float)
    """v_cmd of the coming control step (the observed one) [m/s], ``(world,)``."""
    error: wp.array(dtype=float)
    """v_x - v_cmd over the last control step [m/s], ``(world,)``."""


@wp.func
def command_speed(commands: Commands, world: int, episode: int, steps: int) -> float:
    """v_cmd [m/s] of ``world``'s episode ``episode`` after ``steps`` control steps: low + (high - low) u, u uniform
    in [0, 1) from the stream of draw i = steps // resample_steps, derived from the episode's stream."""
    rng = episode_stream(commands.seed, world, episode)
    rng = wp.rand_init(int(rng) ^ COMMAND_STREAM, steps // commands.resample_steps)
    low = commands.low[world]
    return low + (commands.high[world] - low) * wp.randf(rng)


# ---------------------------------------------------------------- observation terms: (m, entry k) -> value


@wp.func
def observe_com_offset(m: Any, k: int) -> float:
    """[y_c - y_c,0, h - h_0] [m]: lateral displacement, and the change of the height h above the local
    undeformed ground."""
    if k == 0:
        return m.com[1] - m.com_start[1]
    return m.height - m.height_start


@wp.func
def observe_q(m: Any, k: int) -> float:
    return m.q[k]


@wp.func
def observe_qd(m: Any, k: int) -> float:
    return m.qd[k]


@wp.func
def observe_com_velocity(m: Any, k: int) -> float:
    return m.com_velocity[k]


@wp.func
def observe_action(m: Any, k: int) -> float:
    return m.action[k]


@wp.func
def observe_torso_pitch(m: Any, k: int) -> float:
    """atan2(up_x, up_z) [rad]: positive leans forward."""
    return wp.atan2(m.torso_up[0], m.torso_up[2])


@wp.func
def observe_torso_pitch_rate(m: Any, k: int) -> float:
    return m.torso_pitch_rate


@wp.func
def observe_pelvis_roll(m: Any, k: int) -> float:
    """:func:`~warpbiped.kernels.world_state.roll_angle` of the pelvis [rad], + leans right."""
    return roll_angle(m.pelvis_up)


@wp.func
def observe_pelvis_roll_rate(m: Any, k: int) -> float:
    return m.pelvis_roll_rate


@wp.func
def observe_pelvis_yaw(m: Any, k: int) -> float:
    """:func:`~warpbiped.kernels.world_state.yaw_angle` of the pelvis [rad], + turned left."""
    return yaw_angle(m.pelvis_forward)


@wp.func
def observe_pelvis_yaw_rate(m: Any, k: int) -> float:
    return m.pelvis_yaw_rate


@wp.func
def observe_foot_force(m: Any, k: int) -> float:
    """Observed soil normal force (through the sensor filter) / (M g)."""
    return m.foot_force_seen[k] * m.inverse_weight


@wp.func
def observe_gait_phase(m: Any, k: int) -> float:
    """[sin, cos] of the gait phase."""
    if k == 0:
        return wp.sin(m.gait_phase)
    return wp.cos(m.gait_phase)


@wp.func
def observe_command(m: Any, k: int) -> float:
    return m.next_command


@dataclasses.dataclass(frozen=True)
class ObservationTerm:
    """One observation term: ``width`` consecutive columns, entry k named ``name_label`` with the k-th label
    (``name`` when width 1). A ``per_joint`` term has one entry per actuated joint, labelled by the joint names."""

    name: str
    func: wp.Function
    """``(m: Any, k: int) -> float``: entry k of the term."""
    doc: str
    labels: tuple[str, ...] = ()
    per_joint: bool = False

    def width(self, joint_count: int) -> int:
        """Columns of the term for a robot of ``joint_count`` actuated joints."""
        return joint_count if self.per_joint else max(len(self.labels), 1)

    def entry_names(self, joint_names: tuple[str, ...]) -> list[str]:
        """The entries' names; the robot's ``joint_names`` label a ``per_joint`` term."""
        labels = joint_names if self.per_joint else self.labels
        return [f"{self.name}_{label}" for label in labels] if labels else [self.name]


OBSERVATION_TERMS = (
    ObservationTerm(
        "com",
        observe_com_offset,
        "lateral centre-of-mass displacement and change of its height above the local ground since the episode's"
        " start [m]",
        ("y", "z"),
    ),
    ObservationTerm("q", observe_q, "joint angles [rad]", per_joint=True),
    ObservationTerm("qd", observe_qd, "joint rates [rad/s]", per_joint=True),
    ObservationTerm("com_v", observe_com_velocity, "centre-of-mass velocity [m/s]", ("x", "y", "z")),
    ObservationTerm("prev_action", observe_action, "the last clamped action", per_joint=True),
    ObservationTerm("torso_pitch", observe_torso_pitch, "torso pitch from vertical [rad], + leans forward"),
    ObservationTerm("torso_pitch_rate", observe_torso_pitch_rate, "torso pitch rate [rad/s]"),
    ObservationTerm("pelvis_roll", observe_pelvis_roll, "pelvis (root) roll from vertical [rad], + leans right"),
    ObservationTerm("pelvis_roll_rate", observe_pelvis_roll_rate, "pelvis (root) roll rate [rad/s]"),
    ObservationTerm("pelvis_yaw", observe_pelvis_yaw, "pelvis (root) heading from the world's +x [rad], + turned left"),
    ObservationTerm("pelvis_yaw_rate", observe_pelvis_yaw_rate, "pelvis (root) yaw rate about the vertical [rad/s]"),
    ObservationTerm(
        "foot_force",
        observe_foot_force,
        "soil normal force on each foot, through the sensor filter `foot_force_filter` [body weights]",
        ("left", "right"),
    ),
    ObservationTerm(
        "gait_phase",
        observe_gait_phase,
        "sin and cos of the gait phase 2 pi t_g / period (t_g: the gait clock)",
        ("sin", "cos"),
    ),
    ObservationTerm("command", observe_command, "commanded forward speed of the coming control step [m/s]"),
)
"""Every observation term; an observation set (:data:`warpbiped.env.OBSERVATION_SETS`) picks some, in order."""


# ---------------------------------------------------------------- reward terms: m -> unweighted value


@wp.func
def forward_speed(m: Any) -> float:
    """v_x = (x_c - x_c,prev) / dt_control [m/s]: the centre of mass's forward speed over the control step."""
    return (m.com[0] - m.com_prev[0]) / m.control_dt


@wp.func
def reward_forward(m: Any) -> float:
    """v_x [m/s] (:func:`forward_speed`)."""
    return forward_speed(m)


@wp.func
def reward_lateral(m: Any) -> float:
    """-|y_c - y_c,0| [m]."""
    return -wp.abs(m.com[1] - m.com_start[1])


@wp.func
def reward_vertical(m: Any) -> float:
    """-|h - h_0| [m], h the centre-of-mass height above the local undeformed ground."""
    return -wp.abs(m.height - m.height_start)


@wp.func
def reward_alive(m: Any) -> float:
    return 1.0


@wp.func
def reward_torque(m: Any) -> float:
    """-mean over the control step of mean_k (tau_k / tau_max,k)^2."""
    return -m.effort


@wp.func
def reward_gait(m: Any) -> float:
    """-mean_k (q_k - q_ref,k)^2 [rad^2]."""
    e = m.q - m.q_ref
    return -wp.dot(e, e) / float(len(e))


@wp.func
def reward_action_rate(m: Any) -> float:
    """-mean_k (a_k - a_prev,k)^2."""
    e = m.action - m.previous_action
    return -wp.dot(e, e) / float(len(e))


@wp.func
def reward_foot_slip(m: Any) -> float:
    """-sum over loaded feet of |v_xy|^2 [m²/s²]."""
    return -m.foot_slip


@wp.func
def reward_orientation(m: Any) -> float:
    """-(up_x^2 + up_y^2) of the torso: -sin^2 of its tilt."""
    return -(m.torso_up[0] * m.torso_up[0] + m.torso_up[1] * m.torso_up[1])


@wp.func
def reward_roll(m: Any) -> float:
    """-phi^2 [rad^2], phi the pelvis roll (:func:`~warpbiped.kernels.world_state.roll_angle`)."""
    roll = roll_angle(m.pelvis_up)
    return -roll * roll


@wp.func
def reward_yaw(m: Any) -> float:
    """-psi^2 [rad^2], psi the pelvis heading (:func:`~warpbiped.kernels.world_state.yaw_angle`)."""
    yaw = yaw_angle(m.pelvis_forward)
    return -yaw * yaw


@wp.func
def reward_tracking(m: Any) -> float:
    """exp(-(v_x - v_cmd)^2 / sigma^2), in (0, 1]."""
    e = forward_speed(m) - m.command
    return wp.exp(-e * e / (m.tracking_sigma * m.tracking_sigma))


@wp.func
def reward_power(m: Any) -> float:
    """-P / (M g max(|v_cmd|, ``COT_SPEED_FLOOR``)): the cost of transport the mean mechanical power
    P = sum_k |tau_k qd_k| over the control step would have at the commanded speed (penalty)."""
    return -m.power * m.inverse_weight / wp.max(wp.abs(m.command), COT_SPEED_FLOOR)


@wp.func
def reward_flight(m: Any) -> float:
    """-1 when neither foot is in stance over the control step (``STANCE_WEIGHT_SHARE``), else 0."""
    return -m.flight


@wp.func
def reward_airborne(m: Any) -> float:
    """-(share of the control step's physics steps with neither sole loaded): a flight at the physics step's
    resolution, also the short bounces of a sole off a stiff soil within a control step (penalty)."""
    return -m.airborne


@wp.func
def reward_heel_margin(m: Any) -> float:
    """-max(0, d_0 - (xi - x_heel)) [m], d_0 = ``HEEL_CLEARANCE``: how far the extrapolated centre of mass
    xi = x_c + v_x / omega_0 (Hof; omega_0 = sqrt(g / l), l the centre of mass's height above the lower heel) comes
    closer than d_0 to the rear heel x_heel, or behind it, where only a step back stops a backward fall (penalty)."""
    return -wp.max(0.0, HEEL_CLEARANCE - m.heel_margin)


@dataclasses.dataclass(frozen=True)
class RewardTerm:
    """One reward term: ``weight * func(m)`` goes into the reward and ``info["reward_terms"][name]``."""

    name: str
    func: wp.Function
    """``(m: Any) -> float``, the unweighted term."""
    doc: str


REWARD_TERMS = (
    RewardTerm("forward", reward_forward, "per m/s of centre-of-mass forward speed"),
    RewardTerm("lateral", reward_lateral, "per m of lateral centre-of-mass displacement (penalty)"),
    RewardTerm("vertical", reward_vertical, "per m of change of the centre-of-mass height above the ground (penalty)"),
    RewardTerm("alive", reward_alive, "per control step survived"),
    RewardTerm("torque", reward_torque, "per unit mean squared normalised joint torque (penalty)"),
    RewardTerm("gait", reward_gait, "per rad² of mean squared deviation from the joint reference (penalty)"),
    RewardTerm("action_rate", reward_action_rate, "per unit mean squared action change (penalty)"),
    RewardTerm("foot_slip", reward_foot_slip, "per m²/s² of squared horizontal speed of loaded feet (penalty)"),
    RewardTerm("orientation", reward_orientation, "per unit sin² of the torso tilt (penalty)"),
    RewardTerm("roll", reward_roll, "per rad² of squared pelvis roll (penalty; a robot with roll joints)"),
    RewardTerm("yaw", reward_yaw, "per rad² of squared pelvis heading off +x (penalty; a robot with a free root)"),
    RewardTerm("tracking", reward_tracking, "per unit exp(-(v_x - v_cmd)² / sigma²), the commanded speed's tracking"),
    RewardTerm(
        "power", reward_power, f"per unit mean mechanical power / (M g max(|v_cmd|, {COT_SPEED_FLOOR} m/s)) (penalty)"
    ),
    RewardTerm("flight", reward_flight, "per control step with neither foot in stance (penalty)"),
    RewardTerm("airborne", reward_airborne, "per unit share of the physics steps with neither sole loaded (penalty)"),
    RewardTerm(
        "heel_margin",
        reward_heel_margin,
        f"per m the extrapolated centre of mass comes closer than {HEEL_CLEARANCE} m to the rear heel (penalty)",
    ),
)
"""Every reward term, in the order of ``EpisodeRules.weights`` and ``info["reward_terms"]``."""


# ---------------------------------------------------------------- generated per joint layout


@dataclasses.dataclass(frozen=True)
class MeasurementFuncs:
    """The :class:`Measurements` struct of one joint layout and the functions that fill and write it."""

    Measurements: type
    measure: wp.Function
    write_observation: wp.Function


@functools.cache
def measurement_funcs(layout: JointLayout) -> MeasurementFuncs:
    """The :class:`MeasurementFuncs` of a robot of ``layout`` (its joint vectors ``layout.count`` long)."""
    joints = layout.count
    JointVector = joint_vector_type(joints)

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
        pelvis_up: wp.vec3
        """The pelvis' up axis."""
        pelvis_roll_rate: float
        """Pelvis angular velocity about +x [rad/s]."""
        pelvis_forward: wp.vec3
        """The pelvis' forward axis."""
        pelvis_yaw_rate: float
        """Pelvis angular velocity about +z [rad/s]."""
        q: JointVector
        """Joint angles [rad]."""
        qd: JointVector
        """Joint rates [rad/s]."""
        q_ref: JointVector
        """Joint-angle reference [rad]."""
        action: JointVector
        """This control step's clamped action."""
        previous_action: JointVector
        """The previous control step's clamped action."""
        effort: float
        """Mean squared normalised joint torque over the control step."""
        foot_force: wp.vec2
        """Mean soil normal force on the left and right foot [N]."""
        foot_force_seen: wp.vec2
        """The observed soil normal force on each foot, through the sensor filter [N]."""
        foot_slip: float
        """sum over loaded feet of the squared horizontal foot speed [m²/s²]."""
        gait_phase: float
        """2 pi gait_clock / period [rad]."""
        power: float
        """Mean total mechanical power P = sum_k |tau_k qd_k| over the control step [W]."""
        flight: float
        """1 when neither foot is in stance (see :func:`measure`), else 0."""
        airborne: float
        """Share of the control step's physics steps with neither sole loaded (``ControlBuffers.airborne``; on
        rigid ground ``flight``)."""
        heel_margin: float
        """xi - x_heel [m]: the extrapolated centre of mass xi = x_c + v_x / sqrt(g / l) ahead of the rear heel
        (the rearmost of the soles' back lower edges), l = max(z_c - z_heel,low, ``XCOM_MIN_HEIGHT``) the centre of
        mass's height above the lower heel."""
        command: float
        """Commanded forward speed v_cmd over the control step [m/s]."""
        next_command: float
        """v_cmd of the coming control step [m/s] (the observed one)."""
        tracking_sigma: float
        """Width of the tracking term [m/s]."""
        control_dt: float
        inverse_weight: float

    @wp.func
    def joint_vector(values: wp.array2d(dtype=float), world: int):
        """Row ``world`` of a ``(world, joint)`` array as a joint vector."""
        v = JointVector()
        for k in range(joints):
            v[k] = values[world, k]
        return v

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
        """The :class:`Measurements` of one world. A foot is loaded (its slip counts) when its mean soil normal
        force over the control step exceeds ``FOOT_LOADED_FORCE``, and in stance (no flight) when that force exceeds
        ``STANCE_WEIGHT_SHARE`` of the weight; on rigid ground both while its sole is within
        ``FOOT_CONTACT_HEIGHT`` of the ground. The coming step's command is the draw after the episode's ``length``
        control steps so far, from the stream of its reset draws (episode ``count - 1``)."""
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
        m.pelvis_up = pelvis_up(tables, state.body_q, world)
        pelvis_omega = wp.spatial_bottom(state.body_qd[tables.pelvis[world]])
        m.pelvis_roll_rate = pelvis_omega[0]
        m.pelvis_forward = pelvis_forward(tables, state.body_q, world)
        m.pelvis_yaw_rate = pelvis_omega[2]
        q = JointVector()
        qd = JointVector()
        for k in range(joints):
            q[k] = state.joint_q[tables.coords[world, k]]
            qd[k] = state.joint_qd[tables.dofs[world, k]]
        m.q = q
        m.qd = qd
        m.q_ref = joint_vector(buffers.q_ref, world)
        m.action = joint_vector(buffers.applied, world)
        m.previous_action = joint_vector(buffers.previous, world)
        m.effort = buffers.effort[world]
        m.foot_force = wp.vec2(buffers.foot_force[world, 0], buffers.foot_force[world, 1])
        m.foot_force_seen = wp.vec2(episodes.foot_force_seen[world, 0], episodes.foot_force_seen[world, 1])
        slip = float(0.0)
        flight = float(1.0)
        heel_x = float(wp.inf)
        heel_z = float(wp.inf)
        for f in range(2):
            foot = tables.feet[world, f]
            heel = wp.transform_point(state.body_q[foot], tables.heel)
            heel_x = wp.min(heel_x, heel[0])
            heel_z = wp.min(heel_z, heel[2])
            p = wp.transform_get_translation(state.body_q[foot])
            sole = p[2] - tables.sole_offset - ground_level(rules.ground, world, p[0], p[1])
            touching = rules.rigid_ground != 0 and sole < FOOT_CONTACT_HEIGHT
            v = wp.spatial_top(state.body_qd[foot])
            if m.foot_force[f] > FOOT_LOADED_FORCE or touching:
                slip += v[0] * v[0] + v[1] * v[1]
            if m.foot_force[f] * rules.inverse_weight > STANCE_WEIGHT_SHARE or touching:
                flight = 0.0
        m.foot_slip = slip
        m.flight = flight
        m.airborne = buffers.airborne[world]
        if rules.rigid_ground != 0:
            m.airborne = flight
        omega_0 = wp.sqrt(GRAVITY_ACCELERATION / wp.max(m.com[2] - heel_z, XCOM_MIN_HEIGHT))
        m.heel_margin = m.com[0] + m.com_velocity[0] / omega_0 - heel_x
        m.gait_phase = 2.0 * wp.pi * episodes.gait_clock[world] / rules.gait_period
        power = float(0.0)
        for k in range(joints):
            power += buffers.joint_power[world, k]
        m.power = power
        m.command = commands.speed[world]
        m.next_command = command_speed(commands, world, episodes.count[world] - 1, episodes.length[world])
        m.tracking_sigma = commands.sigma
        m.control_dt = rules.control_dt
        m.inverse_weight = rules.inverse_weight
        return m

    @wp.func
    def write_observation(m: Measurements, rules: EpisodeRules, world: int, obs: wp.array2d(dtype=float)):
        """obs[world, columns[t] + k] = term_t(m, k) for every observed term t (see :data:`OBSERVATION_TERMS`).

        Returns False when any entry is not finite (the row is then zeroed).
        """
        finite = bool(True)
        for t in range(wp.static(len(OBSERVATION_TERMS))):
            column = rules.columns[t]
            if column >= 0:
                for k in range(wp.static(OBSERVATION_TERMS[t].width(joints))):
                    value = wp.static(OBSERVATION_TERMS[t].func)(m, k)
                    if not wp.isfinite(value):
                        finite = False
                    obs[world, column + k] = value
        if not finite:
            for k in range(obs.shape[1]):
                obs[world, k] = 0.0
        return finite

    return MeasurementFuncs(Measurements, measure, write_observation)

"""Joint control: the policy's actions and the joint reference (standing pose or gait, with the reference
controller's balance feedback) to the motor torques of every physics step.

The kernels that hold a joint vector or index a leg's joints are generated per
:class:`~warpbiped.kernels.world_state.JointLayout` (:func:`joint_control_kernels`)."""

import dataclasses
import functools

import warp as wp

from warpbiped.kernels.actuator import Actuators, motor_torque
from warpbiped.kernels.ground import GroundShapes, ground_level
from warpbiped.kernels.terms import FOOT_CONTACT_HEIGHT, FOOT_LOADED_FORCE
from warpbiped.kernels.world_state import (
    ControlBuffers,
    Episodes,
    JointLayout,
    RobotState,
    RobotTables,
    centre_of_mass,
    joint_vector_type,
    pelvis_forward,
    pelvis_up,
)

REFERENCE_NONE = wp.constant(0)
"""No joint reference (q_ref = 0)."""
REFERENCE_STAND = wp.constant(1)
"""The standing pose."""
REFERENCE_GAIT = wp.constant(2)
"""The reference gait at each world's gait clock."""


@wp.struct
class GaitTable:
    """The reference gait sampled at ``samples`` evenly spaced times over one period (linearly interpolated)."""

    q: wp.array2d(dtype=float)
    """Joint angles [rad], ``(sample, joint)``."""
    qd: wp.array2d(dtype=float)
    """Joint rates [rad/s], ``(sample, joint)``."""
    swing: wp.array2d(dtype=float)
    """Each leg's swing phase in [0, 1) while it swings, -1 in stance, ``(sample, 2)``."""
    period: float
    """[s]"""
    speed: float
    """The gait's walking speed v = S / period [m/s] at clock rate 1."""
    follows_command: int
    """1: the clock's rate follows the command (:func:`gait_rate`); 0: it is 1."""
    min_speed: float
    """Slowest gait speed [m/s] when the rate follows the command."""
    acceleration: float
    """Most the gait speed changes per second [m/s²] when the rate follows the command; 0: no limit."""


@wp.func
def gait_rate(gait: GaitTable, command: float) -> float:
    """Rate r of the gait clock under the commanded speed ``command`` [m/s]: max(command, min_speed) / v when the gait
    follows the command, else 1 (:meth:`warpbiped.robot.gait.GaitConfig.clock_rate`)."""
    if gait.follows_command != 0:
        return wp.max(command, gait.min_speed) / gait.speed
    return 1.0


@wp.func
def start_gait_rate(gait: GaitTable, command: float) -> float:
    """Rate of the gait clock at an episode's start: min_speed / v under a limited acceleration, else
    :func:`gait_rate` of the episode's first ``command``."""
    if gait.follows_command != 0 and gait.acceleration > 0.0:
        return gait.min_speed / gait.speed
    return gait_rate(gait, command)


@wp.func
def next_gait_rate(gait: GaitTable, rate: float, command: float, dt: float) -> float:
    """The clock's rate after a control step of ``dt`` [s]: ``rate`` moved towards :func:`gait_rate` of ``command``
    by at most acceleration dt / v (no limit with acceleration 0)."""
    target = gait_rate(gait, command)
    if gait.acceleration > 0.0:
        most = gait.acceleration * dt / gait.speed
        return rate + wp.clamp(target - rate, -most, most)
    return target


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
    leg_length: float
    """Hip-to-ankle distance [m] that turns a foot offset into a hip angle."""
    roll_world_frame: float
    """Share of the pelvis roll compensated by the swing leg (robots with roll joints)."""
    roll_kp: float
    """Stance hip roll torque per rad of pelvis roll [N·m/rad] (robots with roll joints)."""
    roll_kd: float
    """... per rad/s of pelvis roll rate [N·m·s/rad]."""
    lateral_cd: float
    """Swing-foot lateral landing offset per m of the centre of mass's lateral offset from its nominal place over
    the stance foot [m/m]."""
    lateral_cv: float
    """... per m/s of the centre of mass's lateral speed [s]."""
    half_width: float
    """Nominal lateral distance [m] of the centre of mass from the stance foot (half the hip spacing)."""


@wp.struct
class JointControl:
    """How actions and the joint reference make the joint torques (see :func:`joint_torques`)."""

    reference: int
    """``REFERENCE_NONE``, ``REFERENCE_STAND`` or ``REFERENCE_GAIT``."""
    stand: wp.array(dtype=float)
    """Standing pose [rad], ``(joint,)``."""
    gait: GaitTable
    balance: Balance
    actuators: Actuators
    """The joint motors: their peak torques scale the actions, their envelope clips every torque."""
    kp: wp.array(dtype=float)
    """PD stiffness [N·m/rad], ``(joint,)``; zero: no PD."""
    kd: wp.array(dtype=float)
    """PD damping [N·m·s/rad], ``(joint,)``."""
    torque_scale: float
    """1 when actions are (residual) normalised torques, else 0."""
    angle_scale: float
    """Joint-angle offset per unit action [rad] when actions are position targets, else 0."""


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
    up = pelvis_up(tables, state.body_q, world)
    return wp.vec2(wp.atan2(up[0], up[2]), wp.spatial_bottom(state.body_qd[tables.pelvis[world]])[1])


@wp.func
def pelvis_heading(tables: RobotTables, state: RobotState, world: int) -> wp.vec3:
    """The heading h: the pelvis' forward axis on the ground plane, normalised (the frontal feedback's forward axis;
    its left axis is z x h = (-h_y, h_x, 0))."""
    forward = pelvis_forward(tables, state.body_q, world)
    return wp.normalize(wp.vec3(forward[0], forward[1], 0.0))


@wp.func
def pelvis_roll(tables: RobotTables, state: RobotState, world: int, heading: wp.vec3) -> wp.vec2:
    """(phi, omega): the pelvis roll in the heading frame, atan2(-up . left, up_z) [rad] (+ leans right, a turn about
    the heading h), and its rate omega_pelvis . h [rad/s]."""
    up = pelvis_up(tables, state.body_q, world)
    left = wp.vec3(-heading[1], heading[0], 0.0)
    omega = wp.spatial_bottom(state.body_qd[tables.pelvis[world]])
    return wp.vec2(wp.atan2(-wp.dot(up, left), up[2]), wp.dot(omega, heading))


@wp.func
def pelvis_servo(kp: float, kd: float, angle: wp.vec2) -> float:
    """kp angle + kd rate [N·m] for ``angle`` = (angle, rate) of the pelvis: the torque the joints a stance hip
    carries must sum to on it, minus theirs, to servo the pelvis upright (:func:`joint_control_kernels`)."""
    return kp * angle[0] + kd * angle[1]


@wp.func
def swing_hip_offset(world_frame: float, angle: float, placement: float) -> float:
    """Swing hip target offset [rad]: -c angle + placement, c = ``world_frame`` (the share of the pelvis ``angle``
    compensated: the target is that far in the world frame) and ``placement`` the foot-placement angle."""
    return -world_frame * angle + placement


@wp.func
def lateral_placement(
    balance: Balance,
    tables: RobotTables,
    state: RobotState,
    world: int,
    heading: wp.vec3,
    stance_leg: int,
    com: wp.spatial_vector,
) -> float:
    """The swing foot's lateral landing offset [m] (+ to the left) of the SIMBICON rule, c_d d_y + c_v v_y: with
    left = z x h (h the pelvis heading), the centre of mass's offset from its nominal place over the stance foot
    d_y = (x_c - p_stance) . left + s w (s = +1 for the left stance foot, -1 for the right, w = ``half_width``: the
    nominal place is w towards the other foot) and its lateral speed v_y = v_c . left; c_d = ``lateral_cd``,
    c_v = ``lateral_cv``; ``com`` = (x_c, v_c) (:func:`~warpbiped.kernels.world_state.centre_of_mass`)."""
    left = wp.vec3(-heading[1], heading[0], 0.0)
    stance = wp.transform_get_translation(state.body_q[tables.feet[world, stance_leg]])
    side = 1.0 - 2.0 * float(stance_leg)
    d = wp.dot(wp.spatial_top(com) - stance, left) + side * balance.half_width
    return balance.lateral_cd * d + balance.lateral_cv * wp.dot(wp.spatial_bottom(com), left)


@wp.func
def ramped_action(buffers: ControlBuffers, world: int, k: int, ramp_weight: float) -> float:
    """The action a_k reaching joint k: a_prev,k + w (a_k - a_prev,k), w = ``ramp_weight`` (1: a_k itself; see
    :attr:`~warpbiped.robot.ActuatorConfig.command_ramp`)."""
    previous = buffers.previous[world, k]
    return previous + ramp_weight * (buffers.applied[world, k] - previous)


@wp.func
def servo_torque(control: JointControl, k: int, servo: float, a: float) -> float:
    """A servo's torque on joint k with the residual action a: clamp(servo + s_tau a tau_peak,k, +-tau_peak,k)."""
    limit = control.actuators.tau_peak[k]
    return wp.clamp(servo + control.torque_scale * a * limit, -limit, limit)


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
def reference_angle(control: JointControl, time: float, k: int) -> float:
    """q_ref,k [rad] at gait time ``time``: 0, the standing pose, or the gait."""
    if control.reference == REFERENCE_GAIT:
        return gait_value(control.gait.q, control.gait, time, k)
    if control.reference == REFERENCE_STAND:
        return control.stand[k]
    return 0.0


@dataclasses.dataclass(frozen=True)
class JointControlKernels:
    """The joint-control kernels of one joint layout (:func:`joint_control_kernels`)."""

    clamp_actions: wp.Kernel
    joint_torques: wp.Kernel


@wp.func
def clock_rate_scale(a: float, reach: wp.vec2, reverse: wp.vec2):
    """The gait clock's rate over r for a clock action a in [-1, 1], with c_+, c_- = ``reach``
    (:attr:`~warpbiped.env.EnvConfig.clock_reach`) and the reverse band (w, rho) = ``reverse``
    (:attr:`~warpbiped.env.EnvConfig.clock_reverse`): 1 + c_+ a for a > 0; 1 + c_- a / (1 - w) for w - 1 <= a <= 0;
    below, linear from 1 - c_- at a = w - 1 to -rho at a = -1 (w = 0: 1 + c_- a throughout)."""
    if a > 0.0:
        return 1.0 + reach[0] * a
    knee = reverse[0] - 1.0
    if a >= knee:
        return 1.0 + reach[1] * a / (1.0 - reverse[0])
    floor = 1.0 - reach[1]
    return floor + (a - knee) / reverse[0] * (floor + reverse[1])


@functools.cache
def joint_control_kernels(layout: JointLayout) -> JointControlKernels:
    """The joint-control kernels of a robot of ``layout``: its joint vectors ``layout.count`` long, a leg's hip,
    knee and ankle pitch joints at ``layout.hip``, ``knee``, ``ankle`` (left) plus ``leg_stride`` (right); the
    torso is joint 0. With roll joints (``layout.hip_roll``, ``ankle_roll`` >= 0) the frontal-plane feedback is
    compiled in (the roll terms of :func:`balance_offsets` and the stance hip roll servo of :func:`joint_torques`);
    without, the kernels have no roll code at all."""
    joints = layout.count
    hip_joint, knee_joint, ankle_joint, leg_stride = layout.hip, layout.knee, layout.ankle, layout.leg_stride
    hip_roll_joint, ankle_roll_joint, has_roll = layout.hip_roll, layout.ankle_roll, layout.has_roll
    JointVector = joint_vector_type(joints)

    @wp.kernel(module="unique")
    def clamp_actions(
        actions: wp.array2d(dtype=float),
        clock_reach: wp.vec2,
        clock_reverse: wp.vec2,
        buffers: ControlBuffers,
        bad_action: wp.array(dtype=wp.bool),
    ):
        """Each action column clamped to [-1, 1] (a non-finite one is zeroed and the world flagged): for each joint k,
        a_prev <- a; a_k <- the clamped a_k; the clock action a_c, the column after the joints where there is one,
        gives ``clock_scale`` = :func:`clock_rate_scale` (a_c), else 1."""
        world = wp.tid()
        bad = bool(False)
        scale = float(1.0)
        for k in range(actions.shape[1]):
            a = actions[world, k]
            if not wp.isfinite(a):
                a = 0.0
                bad = True
            a = wp.clamp(a, -1.0, 1.0)
            if k < joints:
                buffers.previous[world, k] = buffers.applied[world, k]
                buffers.applied[world, k] = a
            else:
                scale = clock_rate_scale(a, clock_reach, clock_reverse)
        buffers.clock_scale[world] = scale
        bad_action[world] = bad

    @wp.func
    def balance_offsets(
        control: JointControl,
        tables: RobotTables,
        state: RobotState,
        world: int,
        time: float,
        rate: float,
        heading: wp.vec3,
        phi: float,
    ) -> JointVector:
        """Joint-angle offsets [rad] of the balance feedback, with the pelvis pitch theta and the centre-of-mass speed
        error e = v_x - r v_gait (r: the gait clock's ``rate``):

        * torso: -c theta (c = ``world_frame``: the torso's target is upright in the world);
        * swing leg, at swing phase u, w = (1 - cos(pi u)) / 2: hip - c theta - w k_v e / l, ankle - (that hip
          offset) (Raibert's foot placement: the foot lands k_v e further forward, the sole level);
        * swing leg: shortened by dl = k_z s (1 - cos(2 pi u)) / 2, s the other sole's depth below the ground,
          k_z = ``swing_lift`` (it clears the rim of its rut): knee + dk, hip - dk / 2, ankle - dk / 2 with
          dk = dl / (l sin(knee_ref / 2)) (two equal links: the ankle moves towards the hip, the sole stays level);
        * with roll joints, swing leg: hip roll - c_r phi + w y_p / l (c_r = ``roll_world_frame``), ankle roll -
          (that hip roll offset), phi the pelvis roll in the frame of the pelvis ``heading`` (:func:`pelvis_roll`,
          :func:`pelvis_heading`; unused without roll joints) and y_p the
          SIMBICON lateral placement c_d d_y + c_v v_y (:func:`lateral_placement`; a positive hip roll moves the
          foot to the left).
        """
        b = control.balance
        theta = pelvis_pitch(tables, state, world)[0]
        com = centre_of_mass(tables, state, world)
        error = wp.spatial_bottom(com)[0] - rate * control.gait.speed
        offset = JointVector()
        offset[0] = -b.world_frame * theta
        for leg in range(2):
            u = swing_progress(control.gait, time, leg)
            if u >= 0.0:
                w = 0.5 * (1.0 - wp.cos(wp.pi * u))
                hip = swing_hip_offset(b.world_frame, theta, -(w * b.placement_kv * error / b.leg_length))
                stance = wp.transform_get_translation(state.body_q[tables.feet[world, 1 - leg]])
                depth = ground_level(b.ground, world, stance[0], stance[1]) - (stance[2] - b.sole_offset)
                lift = b.swing_lift * wp.max(depth, 0.0) * 0.5 * (1.0 - wp.cos(2.0 * wp.pi * u))
                knee_ref = wp.max(reference_angle(control, time, knee_joint + leg_stride * leg), 0.3)
                bend = lift / (b.link_length * wp.sin(0.5 * knee_ref))
                offset[hip_joint + leg_stride * leg] = hip - 0.5 * bend
                offset[knee_joint + leg_stride * leg] = bend
                offset[ankle_joint + leg_stride * leg] = -(hip + 0.5 * bend)
                if wp.static(has_roll):
                    placement = lateral_placement(b, tables, state, world, heading, 1 - leg, com)
                    roll = swing_hip_offset(b.roll_world_frame, phi, w * placement / b.leg_length)
                    offset[hip_roll_joint + leg_stride * leg] = roll
                    offset[ankle_roll_joint + leg_stride * leg] = -roll
        return offset

    @wp.func
    def stance_hip_torque(
        control: JointControl, tables: RobotTables, state: RobotState, world: int, tau: JointVector, swing_leg: int
    ) -> float:
        """Torque [N m] of the stance hip in single support that servoes the pelvis upright: the pelvis gets
        -kp theta - kd omega from the joints it carries, so tau_stance = kp theta + kd omega - tau_swing hip - tau_torso
        (each joint's torque acts -tau on its parent, the pelvis)."""
        b = control.balance
        pitch = pelvis_pitch(tables, state, world)
        return pelvis_servo(b.pitch_kp, b.pitch_kd, pitch) - tau[hip_joint + leg_stride * swing_leg] - tau[0]

    @wp.func
    def stance_hip_roll_torque(control: JointControl, tau: JointVector, swing_leg: int, roll: wp.vec2) -> float:
        """Torque [N m] of the stance hip roll joint in single support that servoes the pelvis roll upright (the
        frontal twin of :func:`stance_hip_torque`): the pelvis gets -kp_r phi - kd_r omega from the hip roll joints,
        so tau_stance = kp_r phi + kd_r omega - tau_swing hip roll, with ``roll`` = (phi, omega) the pelvis roll and
        its rate in the heading frame (:func:`pelvis_roll`), kp_r = ``roll_kp``, kd_r = ``roll_kd``."""
        b = control.balance
        return pelvis_servo(b.roll_kp, b.roll_kd, roll) - tau[hip_roll_joint + leg_stride * swing_leg]

    @wp.kernel(module="unique")
    def joint_torques(
        buffers: ControlBuffers,
        tables: RobotTables,
        control: JointControl,
        episodes: Episodes,
        substep_time: float,
        step_weight: float,
        ramp_weight: float,
        state: RobotState,
        joint_f: wp.array(dtype=float),
    ):
        """Each physics step, at gait time t_g = gait_clock + r substep_time (r = ``gait_rate`` times the clock
        action's ``clock_scale``; the joint-rate reference is r qd_gait(t_g); the foot placement aims at
        ``gait_rate`` v_gait):

        tau_cmd,k = clamp(kp_k (q_ref,k + s_q a_k - q_k) + kd_k (qd_ref,k - qd_k) + s_tau a_k tau_peak,k, +-tau_peak,k)
        tau_k = the motor envelope at qd_k applied to tau_cmd,k (:func:`~warpbiped.kernels.actuator.motor_torque`)

        with s_tau = ``torque_scale``, s_q = ``angle_scale`` (torque actions: kp = kd = 0, s_tau = 1; position: s_q =
        action scale; residual: s_tau = 1) and a_k the action ramped by ``ramp_weight`` (:func:`ramped_action`).
        With w = ``step_weight`` = 1 / substeps, over the control step:
        ``effort += w mean_k (tau_k / tau_peak,k)^2``, ``joint_power_k += w |tau_k qd_k|``, ``envelope_share += w
        mean_k on_envelope_k``, ``joint_speed_peak_k = max(joint_speed_peak_k, |qd_k|)``. The reference is stored in
        ``buffers.q_ref``, ``qd_ref``.

        In single support (the gait swings one leg and the other's foot is loaded, :func:`foot_loaded`) the stance
        hip's tau_cmd is :func:`stance_hip_torque` (with ``pitch_kp`` > 0) and, with roll joints, the stance hip
        roll's :func:`stance_hip_roll_torque` (with ``roll_kp`` > 0), each plus s_tau a_k tau_peak,k and clamped
        (:func:`servo_torque`).
        """
        world = wp.tid()
        rate = episodes.gait_rate[world] * buffers.clock_scale[world]
        time = episodes.gait_clock[world] + rate * substep_time
        feedback = JointVector()
        swing_leg = int(-1)  # the leg in swing while the other stands alone (single support)
        heading = wp.vec3(1.0, 0.0, 0.0)  # the pelvis heading and roll (phi, omega) of the frontal feedback
        roll = wp.vec2(0.0)
        if control.reference == REFERENCE_GAIT:
            if wp.static(has_roll):
                heading = pelvis_heading(tables, state, world)
                roll = pelvis_roll(tables, state, world, heading)
            feedback = balance_offsets(control, tables, state, world, time, episodes.gait_rate[world], heading, roll[0])
            for leg in range(2):
                if swing_progress(control.gait, time, leg) >= 0.0:
                    swing_leg = leg
        tau = JointVector()
        action = JointVector()
        for k in range(joints):
            c = tables.coords[world, k]
            d = tables.dofs[world, k]
            limit = control.actuators.tau_peak[k]
            a = ramped_action(buffers, world, k, ramp_weight)
            action[k] = a
            q_ref = reference_angle(control, time, k) + feedback[k]
            qd_ref = float(0.0)
            if control.reference == REFERENCE_GAIT:
                qd_ref = rate * gait_value(control.gait.qd, control.gait, time, k)
            pd = control.kp[k] * (q_ref + control.angle_scale * a - state.joint_q[c])
            pd += control.kd[k] * (qd_ref - state.joint_qd[d])
            tau[k] = wp.clamp(pd + control.torque_scale * a * limit, -limit, limit)
            buffers.q_ref[world, k] = q_ref
            buffers.qd_ref[world, k] = qd_ref
        single = bool(False)  # single support: one leg swings, the other's foot bears load
        if swing_leg >= 0:
            single = foot_loaded(control, tables, state, buffers, world, 1 - swing_leg)
        if single and control.balance.pitch_kp > 0.0:
            k = hip_joint + leg_stride * (1 - swing_leg)  # the stance hip
            servo = stance_hip_torque(control, tables, state, world, tau, swing_leg)
            tau[k] = servo_torque(control, k, servo, action[k])
        if wp.static(has_roll):
            if single and control.balance.roll_kp > 0.0:
                k = hip_roll_joint + leg_stride * (1 - swing_leg)  # the stance hip roll
                servo = stance_hip_roll_torque(control, tau, swing_leg, roll)
                tau[k] = servo_torque(control, k, servo, action[k])
        effort = float(0.0)
        on_envelope = float(0.0)
        for k in range(joints):
            d = tables.dofs[world, k]
            qd = state.joint_qd[d]
            motor = motor_torque(control.actuators, k, tau[k], qd)
            joint_f[d] = motor[0]
            normalised = motor[0] / control.actuators.tau_peak[k]
            effort += normalised * normalised
            on_envelope += motor[1]
            buffers.joint_power[world, k] += step_weight * wp.abs(motor[0] * qd)
            buffers.joint_speed_peak[world, k] = wp.max(buffers.joint_speed_peak[world, k], wp.abs(qd))
        buffers.effort[world] += step_weight * effort / float(joints)
        buffers.envelope_share[world] += step_weight * on_envelope / float(joints)

    return JointControlKernels(clamp_actions, joint_torques)

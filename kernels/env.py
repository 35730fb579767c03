"""The episode kernels of the batched biped environment: the end of a control step (observation, reward, falls),
resets, pushes and the feet's soil forces.

Launch code: :mod:`warpbiped.env`. Every kernel runs one thread per world; arrays are ``(world, ...)``. What they
compose: :mod:`~warpbiped.kernels.world_state` (the structs), :mod:`~warpbiped.kernels.terms`,
:mod:`~warpbiped.kernels.falls` and :mod:`~warpbiped.kernels.joint_control`. The kernels that loop over the
actuated joints or measure a world are generated per :class:`~warpbiped.kernels.world_state.JointLayout`
(:func:`episode_kernels`).
"""

import dataclasses
import functools

import warp as wp

from warpbiped.kernels.falls import fallen
from warpbiped.kernels.ground import GroundShapes, ground_level
from warpbiped.kernels.joint_control import (
    REFERENCE_GAIT,
    REFERENCE_NONE,
    GaitTable,
    JointControl,
    gait_value,
    next_gait_rate,
    reference_angle,
    start_gait_rate,
)
from warpbiped.kernels.terms import (
    FOOT_LOADED_FORCE,
    REWARD_TERMS,
    Commands,
    command_speed,
    forward_speed,
    measurement_funcs,
)
from warpbiped.kernels.world_state import (
    ControlBuffers,
    EpisodeRules,
    Episodes,
    JointLayout,
    RobotState,
    RobotTables,
    centre_of_mass,
    episode_stream,
    pelvis_forward,
    pelvis_up,
    roll_angle,
    yaw_angle,
)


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
    """Random pushes of the robot: ``count`` per episode, each a horizontal force of ``force`` [N] for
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
    level: wp.array(dtype=float)
    """Each world's push level ℓ in [0, 1]: its pushes have the force ``force · ℓ``, ``(world,)``."""
    fall_window: float
    """A fall lowers the level only within this long after a push ends [s] (:func:`advance_push_levels`)."""
    curriculum_step: float
    """Change of the level per step of the curriculum (:func:`advance_push_levels`)."""
    per_push: int
    """1: the level rises after each push the robot came through; 0: after each episode that reached its limit."""
    spread: int
    """1: a push acts on every body b as m_b F / M (no moment about the centre of mass); 0: on the torso alone."""
    control_dt: float
    """Control step [s]: the episode time advances by it between two launches of :func:`advance_push_levels`."""


@wp.kernel
def accumulate_foot_forces(
    body_f: wp.array(dtype=wp.spatial_vector), tables: RobotTables, weight: float, buffers: ControlBuffers
):
    """foot_force[w, f] += weight F_f and foot_load[w, f] = F_f, F_f the vertical soil force on foot f this physics
    step [N] (weight = 1 / substeps); airborne[w] += weight when no foot is loaded, F_f <= ``FOOT_LOADED_FORCE``
    for both."""
    world = wp.tid()
    airborne = float(weight)
    for foot in range(2):
        force = wp.spatial_top(body_f[tables.feet[world, foot]])[2]
        buffers.foot_force[world, foot] += weight * force
        buffers.foot_load[world, foot] = force
        if force > FOOT_LOADED_FORCE:
            airborne = 0.0
    buffers.airborne[world] += airborne


@wp.kernel
def episode_ends(
    terminated: wp.array(dtype=wp.bool), truncated: wp.array(dtype=wp.bool), ended: wp.array(dtype=wp.bool)
):
    world = wp.tid()
    ended[world] = terminated[world] or truncated[world]


@wp.struct
class Assist:
    """A training aid on the pelvis (a frontal-plane robot's "training wheels"), scaled by each world's fade
    ``level`` ℓ: the torques -(1 - ℓ) (k_roll φ + d_roll φ̇) about +x and -(1 - ℓ) (k_yaw ψ + d_yaw ψ̇) about +z (φ
    the pelvis roll, ψ its heading) and the lateral force -(1 - ℓ) (k_y (y - y_0) + d_y v_y), y_0 the episode's
    starting centre of mass."""

    roll_stiffness: float
    """[N·m/rad]"""
    roll_damping: float
    """[N·m·s/rad]"""
    yaw_stiffness: float
    """[N·m/rad]"""
    yaw_damping: float
    """[N·m·s/rad]"""
    lateral_stiffness: float
    """[N/m]"""
    lateral_damping: float
    """[N·s/m]"""
    level: wp.array(dtype=float)
    """Each world's fade level ℓ in [0, 1] (1: no aid), ``(world,)``."""


@wp.func
def next_level(level: float, reached_limit: bool, fell: bool, step: float) -> float:
    """A curriculum level after an episode: clamp(level + step, 0, 1) if it reached its time limit, clamp(level -
    step, 0, 1) if it ended in a fall that counts, else unchanged."""
    if reached_limit:
        return wp.min(level + step, 1.0)
    if fell:
        return wp.max(level - step, 0.0)
    return level


@wp.kernel
def advance_curriculum_levels(
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    step: float,
    level: wp.array(dtype=float),
):
    """A curriculum's difficulty: level <- clamp(level + step, 0, 1) after an episode that reached its time limit,
    clamp(level - step, 0, 1) after a fall (:func:`next_level`)."""
    world = wp.tid()
    level[world] = next_level(level[world], truncated[world], terminated[world], step)


@wp.kernel
def advance_push_levels(
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    episodes: Episodes,
    pushes: Pushes,
):
    """The push curriculum, at the end of every control step (episode time t [s], the step (t - control_dt, t]), with
    s = ``curriculum_step``: level <- clamp(level - s, 0, 1) after a fall at t within a push's window, start_k <= t
    <= end_k = start_k + duration + fall_window (once however many windows hold t); a fall outside every window
    leaves it. What raises it is the rule's:

    * ``per_push`` 0: clamp(level + s, 0, 1) after an episode that reached its time limit (:func:`next_level`);
    * ``per_push`` 1: clamp(level + n s, 0, 1) with n the pushes the robot came through in the step, those whose
      window ends within it, t - control_dt < end_k <= t, and, when the episode reaches its time limit, those
      that have begun and whose window has not ended (start_k <= t < end_k); the next episode's pushes take the
      level its last push left."""
    world = wp.tid()
    t = episodes.time[world]
    level = pushes.level[world]
    pushed = bool(False)
    came_through = int(0)
    for k in range(pushes.count):
        start = pushes.start[world, k]
        end = start + pushes.duration + pushes.fall_window
        if terminated[world]:
            if start <= t and t <= end:
                pushed = True
        elif (t - pushes.control_dt < end and end <= t) or (truncated[world] and start <= t and t < end):
            came_through += 1
    if pushes.per_push == 0:
        level = next_level(level, truncated[world], pushed, pushes.curriculum_step)
    elif pushed:
        level = wp.max(level - pushes.curriculum_step, 0.0)
    else:
        level = wp.min(level + float(came_through) * pushes.curriculum_step, 1.0)
    pushes.level[world] = level


@wp.kernel
def apply_assist(
    tables: RobotTables,
    assist: Assist,
    episodes: Episodes,
    state: RobotState,
    body_f: wp.array(dtype=wp.spatial_vector),
):
    """body_f[pelvis] += the :class:`Assist` wrench (force at the centre of mass, world frame)."""
    world = wp.tid()
    share = 1.0 - assist.level[world]
    if share <= 0.0:
        return
    pelvis = tables.pelvis[world]
    omega = wp.spatial_bottom(state.body_qd[pelvis])
    v = wp.spatial_top(state.body_qd[pelvis])
    y = wp.transform_get_translation(state.body_q[pelvis])[1] - episodes.com_start[world][1]
    roll = roll_angle(pelvis_up(tables, state.body_q, world))
    yaw = yaw_angle(pelvis_forward(tables, state.body_q, world))
    torque = wp.vec3(
        -(assist.roll_stiffness * roll + assist.roll_damping * omega[0]),
        0.0,
        -(assist.yaw_stiffness * yaw + assist.yaw_damping * omega[2]),
    )
    force = wp.vec3(0.0, -(assist.lateral_stiffness * y + assist.lateral_damping * v[1]), 0.0)
    body_f[pelvis] = body_f[pelvis] + share * wp.spatial_vector(force, torque)


@wp.kernel
def apply_pushes(
    tables: RobotTables,
    pushes: Pushes,
    episodes: Episodes,
    substep_time: float,
    body_f: wp.array(dtype=wp.spatial_vector),
):
    """F = the sum of the forces of every push active at t = time + substep_time (start <= t < start + duration):
    body_f[torso] += F, or with ``pushes.spread`` body_f[b] += m_b F / M on each body b of the world (M = sum m_b),
    all at the bodies' centres of mass."""
    world = wp.tid()
    t = episodes.time[world] + substep_time
    force = wp.vec3(0.0)
    for p in range(pushes.count):
        start = pushes.start[world, p]
        if t >= start and t < start + pushes.duration:
            force += pushes.vector[world, p]
    if pushes.spread == 0:
        torso = tables.torso[world]
        body_f[torso] = body_f[torso] + wp.spatial_vector(force, wp.vec3(0.0))
        return
    first = world * tables.bodies_per_world
    mass = float(0.0)
    for b in range(first, first + tables.bodies_per_world):
        mass += tables.body_mass[b]
    for b in range(first, first + tables.bodies_per_world):
        body_f[b] = body_f[b] + wp.spatial_vector(force * (tables.body_mass[b] / mass), wp.vec3(0.0))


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


@dataclasses.dataclass(frozen=True)
class EpisodeKernels:
    """The episode kernels of one joint layout (:func:`episode_kernels`)."""

    finish_control_step: wp.Kernel
    reset_joints: wp.Kernel
    begin_episodes: wp.Kernel


@functools.cache
def episode_kernels(layout: JointLayout) -> EpisodeKernels:
    """The episode kernels of a robot of ``layout`` (``layout.count`` actuated joints; its measurements from
    :func:`~warpbiped.kernels.terms.measurement_funcs`)."""
    joints = layout.count
    funcs = measurement_funcs(layout)
    measure, write_observation = funcs.measure, funcs.write_observation

    @wp.kernel(module="unique")
    def finish_control_step(
        tables: RobotTables,
        rules: EpisodeRules,
        episodes: Episodes,
        state: RobotState,
        buffers: ControlBuffers,
        commands: Commands,
        gait: GaitTable,
        obs: wp.array2d(dtype=float),
        terms: wp.array2d(dtype=float),
        reward: wp.array(dtype=float),
        terminated: wp.array(dtype=wp.bool),
        truncated: wp.array(dtype=wp.bool),
        nonfinite: wp.array(dtype=wp.bool),
    ):
        """Observation, weighted reward terms, and the episode's end, after the physics steps of one control step.

        terms[i] = w_i term_i(m) (see :data:`~warpbiped.kernels.terms.REWARD_TERMS`), reward = sum_i terms[i]; all
        zero when the observation is not finite. Terminated: the robot has fallen
        (:func:`~warpbiped.kernels.falls.fallen`) or its state is not finite (``nonfinite``). Truncated: the episode's
        time is up. The command of the coming step is stored in ``commands.speed`` (and observed), v_x - v_cmd of this
        one in ``commands.error``, the extrapolated centre of mass's margin ahead of the rear heel in
        ``buffers.heel_margin``. The gait clock advances by r s control_dt (s: the clock action's ``clock_scale``,
        negative where it runs the gait backwards), wrapped into [0, period), and its rate r moves towards the coming
        command's (:func:`~warpbiped.kernels.joint_control.next_gait_rate`). The observed foot forces become
        beta F + (1 - beta) F_seen (beta: ``rules.foot_force_filter``).
        """
        world = wp.tid()
        time = episodes.time[world] + rules.control_dt
        episodes.time[world] = time
        episodes.length[world] = episodes.length[world] + 1
        clock = episodes.gait_clock[world] + episodes.gait_rate[world] * buffers.clock_scale[world] * rules.control_dt
        episodes.gait_clock[world] = clock - gait.period * wp.floor(clock / gait.period)
        beta = rules.foot_force_filter
        for foot in range(2):
            seen = episodes.foot_force_seen[world, foot]
            episodes.foot_force_seen[world, foot] = beta * buffers.foot_force[world, foot] + (1.0 - beta) * seen
        m = measure(tables, rules, episodes, state, buffers, commands, world)
        commands.speed[world] = m.next_command
        episodes.gait_rate[world] = next_gait_rate(gait, episodes.gait_rate[world], m.next_command, rules.control_dt)
        commands.error[world] = forward_speed(m) - m.command
        buffers.heel_margin[world] = m.heel_margin
        buffers.airborne[world] = m.airborne
        finite = write_observation(m, rules, world, obs)
        total = float(0.0)
        for i in range(wp.static(len(REWARD_TERMS))):
            term = rules.weights[i] * wp.static(REWARD_TERMS[i].func)(m)
            if not finite:
                term = 0.0
            terms[world, i] = term
            total += term
        reward[world] = total

        done = fallen(tables, rules, state, world) or not finite
        terminated[world] = done
        truncated[world] = (not done) and time >= rules.episode_seconds - 0.5 * rules.control_dt
        nonfinite[world] = not finite
        episodes.com_prev[world] = m.com
        episodes.return_so_far[world] = episodes.return_so_far[world] + total
        if done or truncated[world]:
            episodes.last_return[world] = episodes.return_so_far[world]
            episodes.last_length[world] = episodes.length[world]
            episodes.last_distance[world] = m.com[0] - m.com_start[0]

    @wp.kernel(module="unique")
    def reset_joints(
        ended: wp.array(dtype=wp.bool),
        tables: RobotTables,
        control: JointControl,
        commands: Commands,
        noise: ResetNoise,
        pushes: Pushes,
        episodes: Episodes,
        initial_q: wp.array(dtype=float),
        joint_q: wp.array(dtype=float),
        joint_qd: wp.array(dtype=float),
        buffers: ControlBuffers,
    ):
        """Ended worlds, from the random stream of (seed, world, episode count), in this order:

        1. the gait clock's start ``gait_offset`` (uniform in [0, period) with ``random_phase``, else 0), and its rate
           r under the episode's first command (:func:`~warpbiped.kernels.joint_control.start_gait_rate`);
        2. q <- q_initial, the actuated joints at the reference pose of that start (the gait at ``gait_offset``, the
           standing pose, or q_initial) + uniform noise in +-``noise.angle`` [rad]; qd <- 0, with a gait its joint
           rates r qd_gait and its walking speed r v forward, + uniform noise in +-``noise.rate`` [rad/s] on the
           actuated joints; actions <- 0;
        3. the episode's pushes (see :class:`Pushes`).
        """
        world = wp.tid()
        if not ended[world]:
            return
        rng = episode_stream(noise.seed, world, episodes.count[world])
        offset = float(0.0)
        if noise.random_phase != 0:
            offset = control.gait.period * wp.randf(rng)
        rate = start_gait_rate(control.gait, command_speed(commands, world, episodes.count[world], 0))
        episodes.gait_offset[world] = offset
        episodes.gait_clock[world] = offset
        episodes.gait_rate[world] = rate
        for c in range(tables.coord_start[world], tables.coord_start[world + 1]):
            joint_q[c] = initial_q[c]
        for d in range(tables.dof_start[world], tables.dof_start[world + 1]):
            joint_qd[d] = 0.0
        if control.reference == REFERENCE_GAIT:
            joint_qd[tables.root_forward_dof[world]] = rate * control.gait.speed
        for k in range(joints):
            c = tables.coords[world, k]
            joint_rate = float(0.0)
            if control.reference != REFERENCE_NONE:
                joint_q[c] = reference_angle(control, offset, k)
            if control.reference == REFERENCE_GAIT:
                joint_rate = rate * gait_value(control.gait.qd, control.gait, offset, k)
            joint_q[c] += noise.angle * (2.0 * wp.randf(rng) - 1.0)
            joint_qd[tables.dofs[world, k]] = joint_rate + noise.rate * (2.0 * wp.randf(rng) - 1.0)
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
            pushes.vector[world, p] = pushes.force * pushes.level[world] * direction

    @wp.kernel(module="unique")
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
            episodes.foot_force_seen[world, foot] = 0.0
        buffers.effort[world] = 0.0
        m = measure(tables, rules, episodes, state, buffers, commands, world)
        commands.speed[world] = m.next_command
        write_observation(m, rules, world, obs)

    return EpisodeKernels(finish_control_step, reset_joints, begin_episodes)

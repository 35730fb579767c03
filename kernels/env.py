"""Warp kernels of the batched biped environment: actions, observations, rewards, episode ends, resets.

Launch code: :mod:`warpbiped.env`. Every kernel runs one thread per world; arrays are ``(world, ...)``.
"""

import warp as wp

from warpbiped.kernels.ground import GroundShapes, ground_level

NUM_JOINTS = wp.constant(7)
NUM_TERMS = wp.constant(6)
"""Reward terms, in order: forward, lateral, vertical, alive, torque, gait."""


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
    torque_limit: wp.array(dtype=float)
    """[N·m], ``(7,)``."""
    body_mass: wp.array(dtype=float)
    body_com: wp.array(dtype=wp.vec3)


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
    """Episodes begun so far (seeds the reset noise)."""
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


@wp.struct
class EpisodeRules:
    control_dt: float
    """[s]"""
    episode_seconds: float
    fall_height: float
    """Pelvis height above the undeformed ground under it under which the robot has fallen [m]."""
    fall_cos_tilt: float
    """cos of the torso tilt past which the robot has fallen."""
    ground: GroundShapes
    """The undeformed ground of every world."""
    study_observation: int
    """1: the study's observation only; 0: add torso pitch, pitch rate and foot forces."""
    inverse_weight: float
    """1 / (M g) [1/N]: foot forces are observed in body weights."""
    weights: wp.array(dtype=float)
    """Reward weights, ``(NUM_TERMS,)``."""


@wp.kernel
def clamp_actions(actions: wp.array2d(dtype=float), applied: wp.array2d(dtype=float), bad_action: wp.array(dtype=wp.bool)):
    """a_k <- clamp(a_k, -1, 1) (normalised torques); a non-finite a_k is zeroed and the world flagged."""
    world = wp.tid()
    bad = bool(False)
    for k in range(NUM_JOINTS):
        a = actions[world, k]
        if not wp.isfinite(a):
            a = 0.0
            bad = True
        applied[world, k] = wp.clamp(a, -1.0, 1.0)
    bad_action[world] = bad


@wp.kernel
def joint_torques(
    applied: wp.array2d(dtype=float),
    tables: RobotTables,
    q_ref: wp.array2d(dtype=float),
    qd_ref: wp.array2d(dtype=float),
    kp: wp.array(dtype=float),
    kd: wp.array(dtype=float),
    state: RobotState,
    joint_f: wp.array(dtype=float),
):
    """Each physics step: tau_k = clamp(a_k tau_max,k + kp_k (q_ref,k - q_k) + kd_k (qd_ref,k - qd_k), +-tau_max,k).

    With zero gains this is the policy's torque; with gains, a joint PD at the physics rate plus a residual.
    """
    world = wp.tid()
    for k in range(NUM_JOINTS):
        c = tables.coords[world, k]
        d = tables.dofs[world, k]
        limit = tables.torque_limit[k]
        pd = kp[k] * (q_ref[world, k] - state.joint_q[c]) + kd[k] * (qd_ref[world, k] - state.joint_qd[d])
        joint_f[d] = wp.clamp(applied[world, k] * limit + pd, -limit, limit)


@wp.kernel
def accumulate_foot_forces(
    body_f: wp.array(dtype=wp.spatial_vector), tables: RobotTables, weight: float, foot_force: wp.array2d(dtype=float)
):
    """foot_force[w, f] += weight * vertical soil force on foot f this physics step [N] (weight = 1 / substeps)."""
    world, foot = wp.tid()
    foot_force[world, foot] += weight * wp.spatial_top(body_f[tables.feet[world, foot]])[2]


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
def write_observation(
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    applied: wp.array2d(dtype=float),
    foot_force: wp.array2d(dtype=float),
    world: int,
    com: wp.spatial_vector,
    obs: wp.array2d(dtype=float),
):
    """obs = [y_c - y_0, z_c - z_0, q (7), qd (7), v_c (3), previous action (7)]  (the study's 26)
    + [torso pitch, torso pitch rate, left and right foot normal force / (M g)]  (unless study-only).

    Returns False when any entry is not finite (the row is then zeroed).
    """
    x = wp.spatial_top(com)
    v = wp.spatial_bottom(com)
    start = episodes.com_start[world]
    obs[world, 0] = x[1] - start[1]
    obs[world, 1] = x[2] - start[2]
    for k in range(NUM_JOINTS):
        obs[world, 2 + k] = state.joint_q[tables.coords[world, k]]
        obs[world, 9 + k] = state.joint_qd[tables.dofs[world, k]]
        obs[world, 19 + k] = applied[world, k]
    obs[world, 16] = v[0]
    obs[world, 17] = v[1]
    obs[world, 18] = v[2]
    n = int(26)
    if rules.study_observation == 0:
        up = torso_up(tables, state.body_q, world)
        obs[world, 26] = wp.atan2(up[0], up[2])
        obs[world, 27] = wp.spatial_bottom(state.body_qd[tables.torso[world]])[1]
        obs[world, 28] = foot_force[world, 0] * rules.inverse_weight
        obs[world, 29] = foot_force[world, 1] * rules.inverse_weight
        n = 30
    finite = bool(True)
    for k in range(n):
        if not wp.isfinite(obs[world, k]):
            finite = False
    if not finite:
        for k in range(n):
            obs[world, k] = 0.0
    return finite


@wp.kernel
def finish_control_step(
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    applied: wp.array2d(dtype=float),
    foot_force: wp.array2d(dtype=float),
    q_ref: wp.array2d(dtype=float),
    obs: wp.array2d(dtype=float),
    terms: wp.array2d(dtype=float),
    reward: wp.array(dtype=float),
    terminated: wp.array(dtype=wp.bool),
    truncated: wp.array(dtype=wp.bool),
    nonfinite: wp.array(dtype=wp.bool),
):
    """Observation, weighted reward terms, and the episode's end, after the physics steps of one control step.

    forward  = (x_c - x_c,prev) / dt_control          [m/s]
    lateral  = -|y_c - y_c,0|                          [m]
    vertical = -|z_c - z_c,0|                          [m]
    alive    = 1
    torque   = -mean_k a_k^2                           (a = normalised torque)
    gait     = -mean_k (q_k - q_ref,k)^2              [rad^2]
    reward = sum_i w_i term_i. Terminated: pelvis below ``fall_height`` above the ground, torso tilted past
    the limit, or a non-finite state (``nonfinite``). Truncated: the episode's time is up.
    """
    world = wp.tid()
    com = centre_of_mass(tables, state, world)
    finite = write_observation(
        tables, rules, episodes, state, applied, foot_force, world, com, obs
    )
    x = wp.spatial_top(com)
    start = episodes.com_start[world]
    torque = float(0.0)
    tracking = float(0.0)
    for k in range(NUM_JOINTS):
        torque += applied[world, k] * applied[world, k]
        e = state.joint_q[tables.coords[world, k]] - q_ref[world, k]
        tracking += e * e
    raw = wp.vector(
        (x[0] - episodes.com_prev[world][0]) / rules.control_dt,
        -wp.abs(x[1] - start[1]),
        -wp.abs(x[2] - start[2]),
        1.0,
        -torque / float(NUM_JOINTS),
        -tracking / float(NUM_JOINTS),
        length=NUM_TERMS,
        dtype=float,
    )
    total = float(0.0)
    for i in range(NUM_TERMS):
        term = rules.weights[i] * raw[i]
        if not finite:
            term = 0.0
        terms[world, i] = term
        total += term
    reward[world] = total

    time = episodes.time[world] + rules.control_dt
    pelvis = wp.transform_get_translation(state.body_q[tables.pelvis[world]])
    pelvis_height = pelvis[2] - ground_level(rules.ground, world, pelvis[0], pelvis[1])
    fallen = pelvis_height < rules.fall_height or torso_up(tables, state.body_q, world)[2] < rules.fall_cos_tilt
    done = fallen or not finite
    terminated[world] = done
    truncated[world] = (not done) and time >= rules.episode_seconds - 0.5 * rules.control_dt
    nonfinite[world] = not finite
    episodes.time[world] = time
    episodes.com_prev[world] = x
    episodes.return_so_far[world] = episodes.return_so_far[world] + total
    episodes.length[world] = episodes.length[world] + 1
    if done or truncated[world]:
        episodes.last_return[world] = episodes.return_so_far[world]
        episodes.last_length[world] = episodes.length[world]
        episodes.last_distance[world] = x[0] - start[0]


@wp.kernel
def episode_ends(terminated: wp.array(dtype=wp.bool), truncated: wp.array(dtype=wp.bool), ended: wp.array(dtype=wp.bool)):
    world = wp.tid()
    ended[world] = terminated[world] or truncated[world]


@wp.kernel
def reset_joints(
    ended: wp.array(dtype=wp.bool),
    tables: RobotTables,
    episodes: Episodes,
    initial_q: wp.array(dtype=float),
    seed: int,
    angle_noise: float,
    joint_q: wp.array(dtype=float),
    joint_qd: wp.array(dtype=float),
    applied: wp.array2d(dtype=float),
):
    """Ended worlds: q <- q_initial (+ uniform noise in [-angle_noise, angle_noise] rad on actuated joints),
    qd <- 0, previous action <- 0. The noise is seeded by (seed, world, episode count): reproducible."""
    world = wp.tid()
    if not ended[world]:
        return
    for c in range(tables.coord_start[world], tables.coord_start[world + 1]):
        joint_q[c] = initial_q[c]
    for d in range(tables.dof_start[world], tables.dof_start[world + 1]):
        joint_qd[d] = 0.0
    rng = wp.rand_init(seed, world * 100003 + episodes.count[world])
    for k in range(NUM_JOINTS):
        joint_q[tables.coords[world, k]] += angle_noise * (2.0 * wp.randf(rng) - 1.0)
        applied[world, k] = 0.0


@wp.kernel
def begin_episodes(
    ended: wp.array(dtype=wp.bool),
    tables: RobotTables,
    rules: EpisodeRules,
    episodes: Episodes,
    state: RobotState,
    applied: wp.array2d(dtype=float),
    foot_force: wp.array2d(dtype=float),
    obs: wp.array2d(dtype=float),
):
    """Ended (just reset) worlds: zero the episode counters, remember the start, write the first observation."""
    world = wp.tid()
    if not ended[world]:
        return
    com = centre_of_mass(tables, state, world)
    episodes.com_start[world] = wp.spatial_top(com)
    episodes.com_prev[world] = wp.spatial_top(com)
    episodes.time[world] = 0.0
    episodes.return_so_far[world] = 0.0
    episodes.length[world] = 0
    episodes.count[world] = episodes.count[world] + 1
    foot_force[world, 0] = 0.0
    foot_force[world, 1] = 0.0
    write_observation(tables, rules, episodes, state, applied, foot_force, world, com, obs)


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

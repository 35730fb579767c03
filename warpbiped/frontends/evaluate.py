"""Evaluation of a walking controller: randomised episodes, one per world, their distribution, and plots.

:func:`evaluate` runs N episodes (one per world) of at most S seconds of one env and records every control
step: the centre-of-mass distance, both feet's soil normal force, sole depth and stance, each joint's power and
peak speed, the share of torques on the actuator envelope, the commanded speed and its error, the pushes, and
side-view snapshots of world 0. The episodes differ by the env's randomisation (reset noise, initial gait phase,
pushes, soils, grounds, commands: :class:`~warpbiped.env.EnvConfig`) and repeat under the same seed. It returns the
metrics (:func:`metrics`: distributions of distance and fall position, success rate, the gait measures and the
tracking error of :class:`EpisodeGait`) with one row per episode (:func:`episode_rows`), and draws into its
folder:

* ``foot_forces.png``: normal force on the left and on the right foot over time (world 0),
* ``sinkage.png``: depth of each sole below the undeformed ground over time (world 0),
* ``distances.png``: the episodes' distances, falls (at their x) apart from episodes that reached the limit,
* ``snapshots.png``: the walker seen from the side over the deformed soil profile (world 0).

A run evaluates one env per :class:`Condition` (soil x ground x commanded speed: :func:`conditions`).
:func:`write_report` writes ``metrics.json`` (the settings and each condition's metrics) and ``episodes.csv``. An
undefined number (a speed of an episode without a step, a cost of transport without forward motion) is ``null`` in
the JSON and empty in the CSV, never NaN.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.env.snapshot import Snapshot, rotate
from warpbiped.kernels.terms import FOOT_CONTACT_HEIGHT, STANCE_WEIGHT_SHARE
from warpbiped.paths import json_text
from warpbiped.robot import GRAVITY, ActuatorConfig, RobotConfig
from warpbiped.soil import RIGID
from warpbiped.soil.ground import GroundConfig, parse_ground
from warpbiped.train.algorithms import load_env_config

SNAPSHOTS = 8
"""Side-view snapshots in ``snapshots.png``, evenly spread over world 0's first episode."""

SUCCESS_DISTANCE = 25.0
"""Default distance [m] an episode must walk to count as a success."""


SOIL_COLUMNS = ("k_phi", "k_c", "n", "cohesion", "friction_deg", "janosi", "elastic")
"""Soil parameters written per episode to ``episodes.csv`` (empty on rigid ground)."""

FEET = ("left", "right")

TRACKING_SETTLE_S = 2.0
"""The tracking error leaves out each episode's first this many seconds [s] (:func:`tracking_rms`)."""
TRACKING_WINDOW_S = 1.0
"""... and averages v_x - v_cmd over windows of this length [s]."""

ACTION_AT_BOUND = 0.99
"""An applied action with |a| above this sits at its bound (the env clamps actions to [-1, 1])."""

RANDOM_GROUND = "random"
"""The ground of a :class:`Condition` drawn per world from ``EnvConfig.ground_ranges``."""


@dataclasses.dataclass(frozen=True)
class Condition:
    """One evaluated condition: a soil, and a ground and a commanded speed where given (else the env's own)."""

    soil: str
    ground: str | None = None
    """A :func:`~warpbiped.soil.ground.parse_ground` spec, or ``random`` (``ground_ranges`` enabled); None: the
    env's."""
    command: float | None = None
    """The commanded forward speed of every episode [m/s]; None: the env's commands (``EnvConfig.command``)."""

    @property
    def name(self) -> str:
        """``SOIL[/GROUND][/command=V]``: its key in ``metrics.json``, its table row and its plots' folder."""
        parts = [self.soil, self.ground, None if self.command is None else f"command={self.command:g}"]
        return "/".join(part for part in parts if part is not None)

    def env_config(self, base: EnvConfig) -> EnvConfig:
        """``base`` (a controller's env, :func:`controller_env_config`) with this soil, ground and command (a
        ValueError names a bad one)."""
        config = dataclasses.replace(base, soil=self.soil)
        if self.ground == RANDOM_GROUND:
            config = dataclasses.replace(config, ground_ranges=dataclasses.replace(base.ground_ranges, enabled=True))
        elif self.ground is not None:
            ranges = dataclasses.replace(base.ground_ranges, enabled=False)
            config = dataclasses.replace(config, ground=parse_ground(self.ground, base.seed), ground_ranges=ranges)
        if self.command is not None:
            command = dataclasses.replace(base.command, speed_range=(self.command, self.command))
            config = dataclasses.replace(config, command=command)
        return config


def conditions(
    soils: Sequence[str], grounds: Sequence[str] | None = None, commands: Sequence[float] | None = None
) -> list[Condition]:
    """Every (soil, ground, command) combination, soils outermost, commands innermost; no grounds or commands: the
    env's own."""
    return [
        Condition(soil, ground, command)
        for soil in soils
        for ground in grounds or [None]
        for command in commands or [None]
    ]


@dataclasses.dataclass
class Recording:
    """Per control step, per world (arrays ``(step, world, ...)``), until each world's first episode ends.

    ``alive`` is a prefix in every world: its episode's steps are the first ``alive[:, w].sum()``.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    foot_force_n: np.ndarray
    sole_depth_m: np.ndarray
    foot_loaded: np.ndarray
    """Whether each foot is in stance (:func:`feet_loaded`), ``(step, world, foot)``."""
    airborne_share: np.ndarray
    """Share of the control step's physics steps with neither sole loaded (``info["airborne_share"]``; on rigid
    ground, which has no soil forces, the env's 1 while both soles are more than ``FOOT_CONTACT_HEIGHT`` up at the
    step's end, else 0), ``(step, world)``."""
    foot_xy_m: np.ndarray
    """Horizontal position of each sole centre, ``(step, world, foot, 2)`` [m]."""
    foot_yaw_rad: np.ndarray
    """Heading of each sole about z (the yaw of :func:`pelvis_angles`), ``(step, world, foot)`` [rad]."""
    joint_power_w: np.ndarray
    """Mean |tau_k qd_k| of each joint over the control step's physics steps, ``(step, world, joint)`` [W]."""
    joint_speed_peak_rad_s: np.ndarray
    """Largest |qd_k| of each joint over the control step's physics steps, ``(step, world, joint)`` [rad/s]."""
    envelope_share: np.ndarray
    """Share of the control step's (physics step, joint) torques on the actuator envelope, ``(step, world)``."""
    action_bound_share: np.ndarray
    """Share of the control step's actions, as the env applies them (clamped to [-1, 1]), with |a| >
    ``ACTION_AT_BOUND``, ``(step, world)``."""
    command_m_s: np.ndarray
    """Commanded forward speed v_cmd in force over the control step, ``(step, world)`` [m/s]; NaN unless the env
    observes its command or the command is fixed (``eval --command``)."""
    command_error_m_s: np.ndarray
    """v_x - v_cmd over the control step (v_x the centre of mass's forward speed), ``(step, world)`` [m/s]; NaN
    unless the env observes its command or the command is fixed."""
    alive: np.ndarray
    """True while the world's first episode runs, ``(step, world)``; False at the step its state turned
    non-finite."""
    pelvis_roll_rad: np.ndarray
    """Pelvis roll (:func:`pelvis_angles`), ``(step, world)`` [rad]; at an episode's last step, which the env has
    already reset to the next episode's start, the step before's (likewise the yaw and drift)."""
    pelvis_yaw_rad: np.ndarray
    """Pelvis yaw (:func:`pelvis_angles`), ``(step, world)`` [rad]."""
    pelvis_drift_m: np.ndarray
    """Pelvis y since the episode's start (lateral drift), ``(step, world)`` [m]."""
    fell: np.ndarray
    """Whether each world's episode ended in a fall (a non-finite state included), ``(world,)``."""
    nonfinite: np.ndarray
    """Whether each world's episode ended because its state turned non-finite, ``(world,)``."""
    omega_0_rad_s: np.ndarray
    """No-load speed of each joint's motor, ``(joint,)`` [rad/s] (:func:`motor_no_load_speeds`)."""
    snapshots: list[dict]
    pushes: np.ndarray
    """Each world's pushes, ``(world, push, 4)``: start time [s] and force (x, y, z) [N]."""
    push_window_s: float
    """How long after a push's start a fall is the push's [s] (:attr:`PushConfig.window`)."""
    gait_offset_s: np.ndarray
    """Each world's initial gait clock [s], ``(world,)``."""
    grounds: list[GroundConfig]
    """Each world's ground."""
    joint_names: tuple[str, ...]
    """The robot's joints, in the order of the ``(..., joint)`` arrays."""
    free_root: bool
    """The robot has a free (6-DOF) root: its roll, yaw and lateral drift are measured (:func:`frontal_summary`)."""


CONTROLLERS = ("reference", "policy")
"""What drives the joints: the reference gait's joint PD alone, or a checkpoint's policy."""


def check_controller(controller: str, checkpoint: str | None) -> None:
    """A ``ValueError`` naming the value unless ``controller`` is one of :data:`CONTROLLERS` with a checkpoint given
    exactly when it is ``policy``."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r}; choose reference or policy")
    if controller == "reference" and checkpoint:
        raise ValueError(f"--checkpoint {checkpoint} is for --controller policy, not reference")
    if controller == "policy" and not checkpoint:
        raise ValueError("--controller policy needs --checkpoint FILE")


def reference_env_config(config: EnvConfig) -> EnvConfig:
    """The env of the ``reference`` controller: the gait's joint PD with zero residual torques."""
    return dataclasses.replace(config, action="residual", reference="gait")


def controller_env_config(controller: str, checkpoint: str | None) -> EnvConfig:
    """The env a controller (checked by :func:`check_controller`) was made for, as evaluations run it
    (:meth:`EnvConfig.for_evaluation`: no training curricula or aid): the checkpoint's for ``policy``, the reference
    gait's on the default env for ``reference``."""
    if controller == "policy":
        return load_env_config(checkpoint).for_evaluation()
    return reference_env_config(EnvConfig())


def feet_loaded(foot_force_n: np.ndarray, sole_height_m: np.ndarray, weight: float, rigid: bool) -> np.ndarray:
    """Which feet are in stance, shaped like ``foot_force_n``: soil normal force [N] above
    ``STANCE_WEIGHT_SHARE`` of ``weight`` [N]; on ``rigid`` ground (no soil forces) the sole's height above the
    ground level ``sole_height_m`` [m] below ``FOOT_CONTACT_HEIGHT`` (the env's rule)."""
    if rigid:
        return sole_height_m < FOOT_CONTACT_HEIGHT
    return foot_force_n > STANCE_WEIGHT_SHARE * weight


def motor_no_load_speeds(actuator: ActuatorConfig, robot: RobotConfig) -> list[float]:
    """omega_0 [rad/s] of each of ``robot``'s joint motors, in its joint order, also for the ``ideal`` model (which
    does not apply it: there the joint speeds are compared with what a DC motor would have to reach)."""
    return dataclasses.replace(actuator, model="dc_motor").no_load_speeds(robot)


def pelvis_angles(quaternion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(roll, yaw) [rad] of quaternions ``(..., 4)`` (x, y, z, w): roll = atan2(2 (w x + y z), 1 - 2 (x² + y²)),
    yaw = atan2(2 (w z + x y), 1 - 2 (y² + z²)) (the z-y-x Euler angles)."""
    x, y, z, w = np.moveaxis(quaternion, -1, 0)
    return np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), np.arctan2(
        2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)
    )


def record(
    env: BipedEnv,
    policy: Callable[[torch.Tensor], torch.Tensor],
    seconds: float,
    on_frame: Callable[[np.ndarray], None] | None = None,
) -> Recording:
    """The :class:`Recording` of an env of one block (:func:`record_blocks`)."""
    if len(env.blocks) != 1:
        raise ValueError(f"record takes an env of one block, not {len(env.blocks)}: use record_blocks")
    return record_blocks(env, policy, seconds, on_frame)[0]


def record_blocks(
    env: BipedEnv,
    policy: Callable[[torch.Tensor], torch.Tensor],
    seconds: float,
    on_frame: Callable[[np.ndarray], None] | None = None,
) -> list[Recording]:
    """Run every world's first episode (at most ``seconds``) under ``policy``; one :class:`Recording` per block of
    the env (``env.blocks``), its snapshots those of the block's first world.

    A world whose state turns non-finite ends its episode at the last finite step: its distance is the one
    before, and the step's readings are masked out. ``on_frame(active)``, if given, is called after the reset
    and after every control step with the worlds still in their first episode, ``(world,)`` bool (e.g.
    :meth:`UsdRecorder.record_frame <warpbiped.frontends.usd_export.UsdRecorder.record_frame>`).
    """
    n = env.num_worlds
    steps = int(round(seconds / env.control_dt))
    if steps < 1:
        raise ValueError(f"seconds={seconds!r} is shorter than one control step ({env.control_dt} s)")
    layout = env.layout
    rigid = env.config.soil == RIGID
    obs, info = env.reset()
    pushes = env.push_schedule()
    start = env.snapshot()
    gait_offset = start.gait_offset.copy()
    pelvis_y0 = start.body_q[layout.pelvis_body, 1].copy()  # (world,) [m]
    frontal = np.zeros((3, n))  # (roll, yaw, drift) of the pelvis at the last step before any reset
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    nonfinite = np.zeros(n, dtype=bool)
    distance = np.zeros(n)  # (world,) [m]
    if on_frame is not None:
        on_frame(alive.copy())
    readings = ("time_s", "distance_m", "foot_force_n", "sole_depth_m", "foot_loaded", "airborne_share")
    readings += ("foot_xy_m", "foot_yaw_rad")
    readings += ("joint_power_w", "joint_speed_peak_rad_s", "envelope_share", "action_bound_share", "command_m_s")
    readings += ("command_error_m_s",)
    readings += ("alive", "pelvis_roll_rad", "pelvis_yaw_rad", "pelvis_drift_m")
    rows = {key: [] for key in readings}
    firsts = range(0, n, env.block_worlds)  # each block's first world, whose snapshots its recording keeps
    snapshots = [[] for _ in firsts]
    for step in range(steps):
        rows["command_m_s"].append(info["command_m_s"].cpu().numpy().copy())  # the coming step's
        action = policy(obs)
        rows["action_bound_share"].append(
            (action.clamp(-1.0, 1.0).abs() > ACTION_AT_BOUND).float().mean(-1).cpu().numpy()
        )
        obs, _, terminated, truncated, info = env.step(action)
        ended = (terminated | truncated).cpu().numpy()
        blown_up = alive & info["nonfinite"].cpu().numpy()
        nonfinite |= blown_up
        fell |= alive & terminated.cpu().numpy()
        now = env.snapshot()
        # an ended world's distance is in info; a running one's from the env's centre-of-mass bookkeeping
        travel = now.com_travel
        distance = np.where(blown_up, distance, np.where(ended, info["episode_distance_m"].cpu().numpy(), travel))
        feet = now.body_q[layout.foot_bodies]  # (world, foot, 7)
        ground = now.ground_level(np.arange(n)[:, None], feet[..., 0], feet[..., 1])  # under each sole centre
        sole_height = feet[..., 2] - layout.sole_offset - ground  # (world, foot) [m]
        force = info["foot_force_n"].cpu().numpy().copy()  # (world, foot) [N]
        rows["time_s"].append((step + 1) * env.control_dt)
        rows["distance_m"].append(distance)
        rows["foot_force_n"].append(force)
        rows["sole_depth_m"].append(np.maximum(-sole_height, 0.0))
        rows["foot_loaded"].append(feet_loaded(force, sole_height, env.robot.weight, rigid))
        rows["airborne_share"].append(info["airborne_share"].cpu().numpy().copy())
        rows["foot_xy_m"].append(feet[..., :2].copy())
        rows["foot_yaw_rad"].append(pelvis_angles(feet[..., 3:])[1])
        for key in ("joint_power_w", "joint_speed_peak_rad_s", "envelope_share", "command_error_m_s"):
            rows[key].append(info[key].cpu().numpy().copy())
        rows["alive"].append(alive & ~blown_up)
        pelvis = now.body_q[layout.pelvis_body]  # (world, 7)
        frontal = np.where(ended, frontal, (*pelvis_angles(pelvis[:, 3:]), pelvis[:, 1] - pelvis_y0))
        for key, values in zip(("pelvis_roll_rad", "pelvis_yaw_rad", "pelvis_drift_m"), frontal, strict=True):
            rows[key].append(values)
        for block, world in enumerate(firsts):
            if alive[world] and not ended[world]:  # (an ended world already shows its next episode's start)
                snapshots[block].append(_side_view(now, (step + 1) * env.control_dt, world))
        if on_frame is not None:
            on_frame(alive & ~ended)
        alive &= ~ended
        if not alive.any():
            break
    recorded = {k: np.array(v) for k, v in rows.items()}
    tracked = [
        block.command.observed or block.command.speed_range[0] == block.command.speed_range[1] for block in env.blocks
    ]
    untracked = ~np.repeat(tracked, env.block_worlds)  # (world,): commands drawn, neither shown nor asked for
    for key in ("command_m_s", "command_error_m_s"):
        recorded[key][:, untracked] = np.nan
    omega_0 = np.array(motor_no_load_speeds(env.config.actuator, env.robot))
    recordings = []
    for block, shots in enumerate(snapshots):
        worlds = slice(block * env.block_worlds, (block + 1) * env.block_worlds)
        chosen = np.linspace(0, len(shots) - 1, min(SNAPSHOTS, len(shots))).round().astype(int)
        recordings.append(
            Recording(
                **{key: values if key == "time_s" else values[:, worlds] for key, values in recorded.items()},
                fell=fell[worlds],
                nonfinite=nonfinite[worlds],
                omega_0_rad_s=omega_0,
                snapshots=[shots[i] for i in chosen],
                pushes=pushes[worlds],
                push_window_s=env.config.pushes.window,
                gait_offset_s=gait_offset[worlds],
                grounds=list(env.ground.configs[worlds]),
                joint_names=env.robot.joint_names,
                free_root=env.config.root_joint == "free",
            )
        )
    return recordings


def _side_view(now: Snapshot, time_s: float, world: int = 0) -> dict:
    """``world`` from the side: each body's box outline in (x, z) and the ground profile under the left foot
    (the soil window's levels, or the rigid ground's shape)."""
    layout, body_q = now.layout, now.body_q
    outlines = []
    for s in layout.shapes[world]:
        p, q = body_q[layout.shape_body[s], :3], body_q[layout.shape_body[s], 3:]
        hx, _, hz = layout.shape_scale[s]
        corners = np.array([[-hx, 0, -hz], [hx, 0, -hz], [hx, 0, hz], [-hx, 0, hz], [-hx, 0, -hz]])
        outlines.append((rotate(q, corners) + p)[:, [0, 2]])
    foot = body_q[layout.foot_bodies[world, 0]]
    soil = now.soil(world)
    if soil is not None:
        row = int(np.argmin(np.abs(soil.ys - foot[1])))
        profile = (soil.xs, soil.nodes["level"][:, row].copy())
    else:
        xs = foot[0] + np.linspace(-1.0, 1.0, 201)
        profile = (xs, now.ground_level(world, xs, foot[1]))
    return {
        "time_s": time_s,
        "outlines": outlines,
        "profile": profile,
        "ground_z": float(now.ground_level(world, foot[0], foot[1])),
        "soil_window": soil is not None,
    }


def episode_distances(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Each episode's forward distance [m] at its end (fall or time limit) and its duration [s], ``(world,)``."""
    steps_alive = rec.alive.sum(axis=0)
    distance = np.array([rec.distance_m[max(k - 1, 0), w] for w, k in enumerate(steps_alive)])
    return distance, steps_alive * rec.time_s[0]


def completed_stances(rec: Recording):
    """(world, foot, first step, one past the last step) of each completed stance (``rec.foot_loaded``) in each
    world's first episode; a stance still on at the end of the recording is not counted."""
    loaded = rec.foot_loaded & rec.alive[..., None]  # (step, world, foot)
    edges = np.diff(loaded.astype(np.int8), axis=0, prepend=0, append=0)  # +1 at a stance's first step, -1 after
    for world, foot in np.ndindex(loaded.shape[1:]):
        starts = np.flatnonzero(edges[:, world, foot] == 1)
        ends = np.flatnonzero(edges[:, world, foot] == -1)
        for start, end in zip(starts, ends):
            if end < loaded.shape[0]:
                yield world, foot, start, end


def stance_slips(rec: Recording) -> list[np.ndarray]:
    """Per world, the horizontal distance [m] its sole centres moved during each of their completed stances
    (:func:`completed_stances`)."""
    slips = [[] for _ in range(rec.foot_loaded.shape[1])]
    for world, foot, start, end in completed_stances(rec):
        path = rec.foot_xy_m[:, world, foot]
        slips[world].append(np.linalg.norm(path[end - 1] - path[start]))
    return [np.array(world_slips) for world_slips in slips]


def stance_turns(rec: Recording) -> list[np.ndarray]:
    """Per world, the angle [rad] its soles turned about z over each of their completed stances
    (:func:`completed_stances`), |yaw_last - yaw_first| wrapped into [0, pi]: a biped without a yaw joint turns
    with its stance sole."""
    turns = [[] for _ in range(rec.foot_loaded.shape[1])]
    for world, foot, start, end in completed_stances(rec):
        yaw = rec.foot_yaw_rad[:, world, foot]
        turns[world].append(abs((yaw[end - 1] - yaw[start] + np.pi) % (2.0 * np.pi) - np.pi))
    return [np.array(world_turns) for world_turns in turns]


def steps_taken(rec: Recording) -> np.ndarray:
    """Per world, the steps of its first episode, ``(world,)``: its touchdowns (a foot's stance begun after the first
    control step) that alternate feet, i.e. each touchdown by the other foot than the one before. A foot that
    touches down twice in a row (the swing foot scuffing its rut before it lands, a stance broken by a dip of its
    load) makes one step."""
    loaded = rec.foot_loaded & rec.alive[..., None]  # (step, world, foot)
    touchdown = loaded[1:] & ~loaded[:-1]  # (step - 1, world, foot)
    steps = np.zeros(loaded.shape[1], dtype=int)
    for world in range(loaded.shape[1]):
        _, feet = np.nonzero(touchdown[:, world])  # each touchdown's foot, in time order
        steps[world] = np.count_nonzero(np.diff(feet, prepend=-1))
    return steps


def stance_summary(values: np.ndarray) -> dict:
    """Count, mean, median and 90th percentile of one value per stance (None without a stance)."""
    if values.size == 0:
        return {"stances": 0, "mean": None, "median": None, "p90": None}
    return {
        "stances": int(values.size),
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "p90": float(np.percentile(values, 90)),
    }


def pushes_applied(pushes: np.ndarray, duration: np.ndarray) -> list[np.ndarray]:
    """Per world, of its ``pushes`` ``(world, push, 4)`` (rows of start time [s] and force [N]), those that began
    before its episode ended (after ``duration`` [s], ``(world,)``)."""
    return [world_pushes[world_pushes[:, 0] < duration[w]] for w, world_pushes in enumerate(pushes)]


PUSH_DIRECTIONS = ("forwards", "backwards", "sideways")
"""The directions :func:`count_push_outcomes` tells apart: within 45° of +x, within 45° of −x, the rest."""


def push_direction(force_xy: np.ndarray) -> np.ndarray:
    """Index into :data:`PUSH_DIRECTIONS` of each horizontal push force ``(..., 2)`` [N]: forwards where
    f_x ≥ |f_y|, backwards where −f_x ≥ |f_y|, else sideways."""
    fx, fy = force_xy[..., 0], np.abs(force_xy[..., 1])
    return np.where(fx >= fy, 0, np.where(-fx >= fy, 1, 2))


def count_push_outcomes(pushes: np.ndarray, fell: np.ndarray, duration: np.ndarray, window_s: float) -> dict:
    """Per push direction (:data:`PUSH_DIRECTIONS`), of the ``pushes`` ``(world, push, 4)`` (start [s], force [N])
    that began before their episode ended (after ``duration`` [s], ``(world,)``, in a fall where ``fell``), how many
    felled the robot (the fall came within ``window_s`` of the push's start; a fall in two windows is the later
    push's) and how many it came through (still up ``window_s`` after the start). A push whose window the episode's
    time limit cut is in ``pushes`` but neither, so ``fell / (fell + came_through)`` is the share of the pushes
    that fell it, unbiased by the time limit. ``fell_later`` counts, of the pushes it came through, the last push
    before a fall that no window holds: a robot that falls slowly after a push, past ``window_s``."""
    counts = {name: {"pushes": 0, "fell": 0, "came_through": 0, "fell_later": 0} for name in PUSH_DIRECTIONS}
    for w, applied in enumerate(pushes_applied(pushes, duration)):
        windows_end = applied[:, 0] + window_s
        # felled: the push that fell the robot, the latest whose window holds the fall; later: where no window
        # holds it, the latest push before it
        felled = later = -1
        if fell[w] and applied.shape[0]:
            holding = np.flatnonzero(windows_end >= duration[w])
            if holding.size:
                felled = int(holding[np.argmax(applied[holding, 0])])
            else:
                later = int(np.argmax(applied[:, 0]))
        for k, direction in enumerate(push_direction(applied[:, 1:3])):
            outcome = counts[PUSH_DIRECTIONS[direction]]
            outcome["pushes"] += 1
            outcome["fell"] += int(k == felled)
            outcome["came_through"] += int(k != felled and windows_end[k] <= duration[w])
            outcome["fell_later"] += int(k == later)
    return counts


def _measure(per: str | None = None):
    """A field of :class:`EpisodeGait`, shaped ``(world,)``, or ``(world, per)`` with ``per`` "foot" or "joint"."""
    return dataclasses.field(metadata={"per": per})


@dataclasses.dataclass
class EpisodeGait:
    """The gait measures of each episode (world), ``(world,)`` or as marked ``(world, foot)`` / ``(world, joint)``;
    NaN where an episode has none (no step, no forward speed, no completed stance): :func:`distribution` and
    :func:`episode_rows` write those as null / empty. Means and maxima are over the episode's control steps."""

    speed_m_s: np.ndarray = _measure()
    """Forward speed: distance / duration [m/s]."""
    froude: np.ndarray = _measure()
    """Froude number v^2 / (g l), l = ``RobotConfig.standing_hip_height`` (thigh + shank + sole, 0.48 m)."""
    flight_share: np.ndarray = _measure()
    """Share of the control steps with neither foot in stance."""
    airborne_share: np.ndarray = _measure()
    """Share of the physics steps with neither sole loaded (:attr:`Recording.airborne_share`): a flight phase as
    the gait literature counts one, no foot on the ground."""
    duty_factor: np.ndarray = _measure("foot")
    """Share of the control steps with the foot in stance."""
    cadence_hz: np.ndarray = _measure()
    """Steps per second: the steps (:func:`steps_taken`) / duration [1/s]."""
    step_length_m: np.ndarray = _measure()
    """Forward distance per step: speed / cadence [m] (NaN without a touchdown)."""
    joint_speed_peak_rad_s: np.ndarray = _measure("joint")
    """Largest |qd_k| [rad/s]."""
    joint_speed_p95_rad_s: np.ndarray = _measure("joint")
    """95th percentile over the control steps of the step's largest |qd_k| [rad/s]."""
    joint_speed_peak_share: np.ndarray = _measure("joint")
    """Largest |qd_k| / omega_0,k."""
    speed_peak_share: np.ndarray = _measure()
    """max_k of the largest |qd_k| / omega_0,k: the joint closest to (or past) its no-load speed."""
    speed_p95_share: np.ndarray = _measure()
    """95th percentile over the control steps of max_k |qd_k| / omega_0,k."""
    joint_power_mean_w: np.ndarray = _measure("joint")
    """Mean |tau_k qd_k| [W]."""
    joint_power_peak_w: np.ndarray = _measure("joint")
    """Largest control-step mean of |tau_k qd_k| [W]."""
    power_mean_w: np.ndarray = _measure()
    """Mean of the total mechanical power P = sum_k |tau_k qd_k| [W]."""
    power_peak_w: np.ndarray = _measure()
    """Largest control-step mean of P [W]."""
    cost_of_transport: np.ndarray = _measure()
    """Mean P / (m g v), v the forward speed (NaN unless v > 0)."""
    envelope_share: np.ndarray = _measure()
    """Share of the (physics step, joint) torques on the actuator envelope."""
    action_bound_share: np.ndarray = _measure()
    """Share of the (control step, action) pairs with the applied action at its bound, |a| > ``ACTION_AT_BOUND``
    (0 for the reference controller, whose actions are 0)."""
    sinkage_mean_m: np.ndarray = _measure()
    """Mean depth of both soles below the undeformed ground [m]."""
    sinkage_peak_m: np.ndarray = _measure()
    """Largest depth of either sole below the undeformed ground [m]."""
    stance_slip_median_mm: np.ndarray = _measure()
    """Median slip of the completed stances of both feet (:func:`stance_slips`) [mm]."""
    stance_turn_median_deg: np.ndarray = _measure()
    """Median turn about z of the completed stances of both feet (:func:`stance_turns`) [deg]."""
    command_m_s: np.ndarray = _measure()
    """Mean commanded forward speed v_cmd [m/s]."""
    tracking_rms_m_s: np.ndarray = _measure()
    """Root mean square of the 1 s means of v_x - v_cmd after the first 2 s (:func:`tracking_rms`) [m/s]; NaN for
    an episode without a full second after them."""


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """numerator / denominator where the denominator is > 0, else NaN."""
    numerator, denominator = np.broadcast_arrays(numerator, denominator)
    return np.divide(numerator, denominator, out=np.full(numerator.shape, np.nan), where=denominator > 0)


def _over_episode(values: np.ndarray, alive: np.ndarray, reduce: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``reduce(values[:k, w])`` (over axis 0) of every world's ``k`` episode steps, ``(world, ...)``; NaN for an
    episode without a step."""
    out = np.full(values.shape[1:], np.nan)
    for world, steps in enumerate(alive.sum(axis=0)):
        if steps:
            out[world] = reduce(values[:steps, world])
    return out


def tracking_rms(error: np.ndarray, alive: np.ndarray, dt: float) -> np.ndarray:
    """Per episode (world), the root mean square over the ``TRACKING_WINDOW_S`` windows that follow its first
    ``TRACKING_SETTLE_S`` (whole windows within the episode) of each window's mean of ``error (step, world)``
    (v_x - v_cmd per control step of ``dt`` [s]; ``alive (step, world)`` marks the episode's steps, a prefix):
    sqrt(mean_j (mean_{steps of window j} e)^2) [m/s], ``(world,)``; NaN for an episode without a window."""
    window, settle = max(round(TRACKING_WINDOW_S / dt), 1), round(TRACKING_SETTLE_S / dt)
    out = np.full(error.shape[1], np.nan)
    for world, steps in enumerate(alive.sum(axis=0)):
        windows = (steps - settle) // window
        if windows > 0:
            means = error[settle : settle + windows * window, world].reshape(windows, window).mean(axis=1)
            out[world] = np.sqrt(np.mean(means**2))
    return out


def _mean(x):
    return x.mean(axis=0)


def _peak(x):
    return x.max(axis=0)


def _p95(x):
    return np.percentile(x, 95, axis=0)


def episode_gait(rec: Recording, robot: RobotConfig) -> EpisodeGait:
    """The :class:`EpisodeGait` of every episode of a :class:`Recording` of ``robot``."""
    alive = rec.alive
    distance, duration = episode_distances(rec)
    speed = _ratio(distance, duration)
    power = rec.joint_power_w.sum(axis=-1)  # (step, world) [W]
    speed_share = rec.joint_speed_peak_rad_s / rec.omega_0_rad_s  # (step, world, joint)
    joint_peak = _over_episode(rec.joint_speed_peak_rad_s, alive, _peak)
    power_mean = _over_episode(power, alive, _mean)
    slips, turns = stance_slips(rec), stance_turns(rec)
    cadence = _ratio(steps_taken(rec), duration)
    return EpisodeGait(
        speed_m_s=speed,
        froude=speed**2 / (GRAVITY * robot.standing_hip_height),
        flight_share=_over_episode(~rec.foot_loaded.any(axis=-1), alive, _mean),
        airborne_share=_over_episode(rec.airborne_share, alive, _mean),
        duty_factor=_over_episode(rec.foot_loaded, alive, _mean),
        cadence_hz=cadence,
        step_length_m=_ratio(speed, cadence),
        joint_speed_peak_rad_s=joint_peak,
        joint_speed_p95_rad_s=_over_episode(rec.joint_speed_peak_rad_s, alive, _p95),
        joint_speed_peak_share=joint_peak / rec.omega_0_rad_s,
        speed_peak_share=_over_episode(speed_share.max(axis=-1), alive, _peak),
        speed_p95_share=_over_episode(speed_share.max(axis=-1), alive, _p95),
        joint_power_mean_w=_over_episode(rec.joint_power_w, alive, _mean),
        joint_power_peak_w=_over_episode(rec.joint_power_w, alive, _peak),
        power_mean_w=power_mean,
        power_peak_w=_over_episode(power, alive, _peak),
        cost_of_transport=_ratio(power_mean, robot.weight * speed),
        envelope_share=_over_episode(rec.envelope_share, alive, _mean),
        action_bound_share=_over_episode(rec.action_bound_share, alive, _mean),
        sinkage_mean_m=_over_episode(rec.sole_depth_m.mean(axis=-1), alive, _mean),
        sinkage_peak_m=_over_episode(rec.sole_depth_m.max(axis=-1), alive, _peak),
        stance_slip_median_mm=np.array([1e3 * np.median(s) if s.size else np.nan for s in slips]),
        stance_turn_median_deg=np.array([np.degrees(np.median(t)) if t.size else np.nan for t in turns]),
        command_m_s=_over_episode(rec.command_m_s, alive, _mean),
        tracking_rms_m_s=tracking_rms(rec.command_error_m_s, alive, rec.time_s[0]),
    )


def distribution(values: np.ndarray) -> dict:
    """Over the episodes where ``values (world,)`` is defined (finite): their count and the mean, p10, median, p90
    and max (each None where no episode is)."""
    defined = values[np.isfinite(values)]
    if defined.size == 0:
        return {"episodes": 0, **dict.fromkeys(("mean", "p10", "median", "p90", "max"))}
    return {
        "episodes": int(defined.size),
        "mean": float(defined.mean()),
        "p10": float(np.percentile(defined, 10)),
        "median": float(np.median(defined)),
        "p90": float(np.percentile(defined, 90)),
        "max": float(defined.max()),
    }


def _gait_fields(per: str | None):
    return [f for f in dataclasses.fields(EpisodeGait) if f.metadata.get("per") == per]


def gait_summary(gait: EpisodeGait, omega_0_rad_s: np.ndarray, robot: RobotConfig) -> dict:
    """The ``gait`` block of :func:`metrics`: each measure's :func:`distribution` over the episodes, the feet's
    under ``duty_factor``, the joints' under ``joints`` (with their omega_0)."""
    joints = {
        name: {"omega_0_rad_s": float(omega_0_rad_s[k])}
        | {f.name.removeprefix("joint_"): distribution(getattr(gait, f.name)[:, k]) for f in _gait_fields("joint")}
        for k, name in enumerate(robot.joint_names)
    }
    feet = {
        f.name: {foot: distribution(getattr(gait, f.name)[:, i]) for i, foot in enumerate(FEET)}
        for f in _gait_fields("foot")
    }
    return {
        "leg_length_m": robot.standing_hip_height,
        "stance_weight_share": STANCE_WEIGHT_SHARE,
        **{f.name: distribution(getattr(gait, f.name)) for f in _gait_fields(None)},
        **feet,
        "joints": joints,
    }


def gait_columns(gait: EpisodeGait, world: int, joint_names: tuple[str, ...]) -> dict:
    """The ``episodes.csv`` columns of one episode's gait: ``measure``, ``measure_left`` / ``_right`` per foot,
    ``JOINT_measure`` per joint (``joint_`` dropped); empty where undefined."""
    columns = {f.name: getattr(gait, f.name)[world] for f in _gait_fields(None)}
    for f in _gait_fields("foot"):
        columns |= {f"{f.name}_{foot}": getattr(gait, f.name)[world, i] for i, foot in enumerate(FEET)}
    for f in _gait_fields("joint"):
        short = f.name.removeprefix("joint_")
        columns |= {f"{name}_{short}": getattr(gait, f.name)[world, k] for k, name in enumerate(joint_names)}
    return {name: float(value) if np.isfinite(value) else "" for name, value in columns.items()}


def frontal_excursions(rec: Recording) -> dict[str, np.ndarray]:
    """Each episode's frontal-plane excursions, ``(world,)`` (NaN for an episode without a step): the peak |roll|
    and |yaw| of the pelvis [deg] and the final |y| drift of the pelvis since the start [m]."""
    steps = rec.alive.sum(axis=0)
    final = np.array([abs(rec.pelvis_drift_m[k - 1, w]) if k else np.nan for w, k in enumerate(steps)])
    return {
        "roll_peak_deg": np.degrees(_over_episode(np.abs(rec.pelvis_roll_rad), rec.alive, _peak)),
        "yaw_peak_deg": np.degrees(_over_episode(np.abs(rec.pelvis_yaw_rad), rec.alive, _peak)),
        "lateral_drift_m": final,
    }


def frontal_summary(rec: Recording) -> dict:
    """The ``frontal`` block of :func:`metrics` (a free root only): the :func:`distribution` of each of
    :func:`frontal_excursions`."""
    return {name: distribution(values) for name, values in frontal_excursions(rec).items()}


def metrics(rec: Recording, robot: RobotConfig, success_distance: float = SUCCESS_DISTANCE) -> dict:
    """The evaluation's numbers, from a :class:`Recording` (the masks drop steps after a world's end).

    Success: an episode walked at least ``success_distance`` [m]. ``fall_x_m``: the forward distance at
    which each fall happened. ``nonfinite_resets``: episodes that ended because their state turned non-finite.
    """
    alive = rec.alive
    distance, duration = episode_distances(rec)
    gait = episode_gait(rec, robot)
    work = np.where(alive, rec.joint_power_w.sum(axis=-1), 0.0).sum(axis=0) * rec.time_s[0]
    moved = np.maximum(distance, 0.0).sum()
    force = np.where(alive[..., None], rec.foot_force_n, 0.0)
    depth = rec.sole_depth_m[alive]
    return {
        "episodes": int(alive.shape[1]),
        "distance_m": {
            "mean": float(distance.mean()),
            "std": float(distance.std()),
            "p10": float(np.percentile(distance, 10)),
            "median": float(np.median(distance)),
            "min": float(distance.min()),
            "max": float(distance.max()),
        },
        "success_distance_m": success_distance,
        "success_rate": float((distance >= success_distance).mean()),
        "fall_rate": float(rec.fell.mean()),
        "fall_x_m": [float(x) for x in distance[rec.fell]],
        "nonfinite_resets": int(rec.nonfinite.sum()),
        "stance_slip_mm": stance_summary(1e3 * np.concatenate(stance_slips(rec))),
        "stance_turn_deg": stance_summary(np.degrees(np.concatenate(stance_turns(rec)))),
        "mean_forward_speed_m_s": distribution(gait.speed_m_s)["mean"],
        # all episodes' absolute joint work (sum |tau qd| dt) over weight x forward distance; None if none went forward
        "cost_of_transport": float(work.sum() / (robot.weight * moved)) if moved > 0 else None,
        "sinkage_m": {"mean": float(depth.mean()), "peak": float(depth.max())} if depth.size else None,
        "peak_foot_force_n": {"left": float(force[..., 0].max()), "right": float(force[..., 1].max())},
        "duration_s": {"mean": float(duration.mean()), "min": float(duration.min())},
        "pushes": sum(len(p) for p in pushes_applied(rec.pushes, duration)),
        "push_outcomes": count_push_outcomes(rec.pushes, rec.fell, duration, rec.push_window_s),
        "gait": gait_summary(gait, rec.omega_0_rad_s, robot),
    } | ({"frontal": frontal_summary(rec)} if rec.free_root else {})


def ground_columns(ground: GroundConfig) -> dict:
    """The ``episodes.csv`` columns of one episode's ground: its kind, the slope [deg] of a slope, the
    root-mean-square height and typical wavelength [m] of a rough field; empty where they do not apply."""
    slope, rough = ground.kind == "slope", ground.kind == "rough"
    return {
        "ground": ground.kind,
        "slope_deg": ground.slope_deg if slope else "",
        "rough_amplitude_m": ground.amplitude if rough else "",
        "rough_wavelength_m": ground.wavelength if rough else "",
    }


def episode_rows(rec: Recording, env: BipedEnv, block: int = 0) -> list[dict]:
    """One row per episode (world of the env's ``block``, counted from the block's first) of ``episodes.csv``."""
    distance, duration = episode_distances(rec)
    gait = episode_gait(rec, env.robot)
    frontal = frontal_excursions(rec) if rec.free_root else {}
    first = block * env.block_worlds
    rows = []
    for w, world_pushes in enumerate(pushes_applied(rec.pushes, duration)):
        soil = env.soils[first + w] if env.soils is not None else None
        rows.append(
            {
                "soil": env.blocks[block].soil,
                "world": w,
                "seed": env.config.seed,
                "distance_m": float(distance[w]),
                "duration_s": float(duration[w]),
                "fell": bool(rec.fell[w]),
                "fall_x_m": float(distance[w]) if rec.fell[w] else "",
                "nonfinite": bool(rec.nonfinite[w]),
                "gait_offset_s": float(rec.gait_offset_s[w]),
                "pushes": len(world_pushes),
                "push_times_s": ";".join(f"{p[0]:.3f}" for p in world_pushes),
                "push_forces_n": ";".join(f"{p[1]:.1f} {p[2]:.1f} {p[3]:.1f}" for p in world_pushes),
                **gait_columns(gait, w, rec.joint_names),
                **{name: float(values[w]) if np.isfinite(values[w]) else "" for name, values in frontal.items()},
                **ground_columns(rec.grounds[w]),
                **{name: getattr(soil, name) if soil is not None else "" for name in SOIL_COLUMNS},
            }
        )
    return rows


def plot_distances(rec: Recording, path: Path, title: str):
    """Histogram of the episodes' distances, those that ended in a fall (at that x) stacked apart from those
    that reached the time limit."""
    import matplotlib.pyplot as plt

    distance, _ = episode_distances(rec)
    bins = np.linspace(min(0.0, distance.min()), max(distance.max(), 1e-3), 41)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.hist(
        [distance[~rec.fell], distance[rec.fell]],
        bins=bins,
        stacked=True,
        color=["tab:green", "tab:red"],
        label=[f"time limit ({(~rec.fell).sum()})", f"fell, at its x ({rec.fell.sum()})"],
    )
    ax.set_xlabel("distance walked [m]")
    ax.set_ylabel("episodes")
    ax.set_title(f"{title}: {len(distance)} episodes")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(rec: Recording, out: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = rec.alive[:, 0]
    t = rec.time_s[steps]
    for name, values, label in (
        ("foot_forces.png", rec.foot_force_n[steps, 0], "normal force [N]"),
        ("sinkage.png", 100.0 * rec.sole_depth_m[steps, 0], "sole depth below the undeformed ground [cm]"),
    ):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for foot, colour in ((0, "tab:blue"), (1, "tab:red")):
            ax.plot(t, values[:, foot], color=colour, label=("left", "right")[foot] + " foot")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    plot_distances(rec, out / "distances.png", title)

    shots = rec.snapshots
    if not shots:
        return
    fig, axes = plt.subplots(1, len(shots), figsize=(2.2 * len(shots), 3.4))
    for ax, shot in zip(np.atleast_1d(axes), shots):
        centre = np.mean([o[:, 0].mean() for o in shot["outlines"]])
        bottom = shot["ground_z"] - 0.25
        xs, level = shot["profile"]
        ax.fill_between(xs, level, bottom, color="peru", alpha=0.6, lw=0)
        for outline in shot["outlines"]:
            ax.plot(outline[:, 0], outline[:, 1], color="k", lw=1.2)
        ax.set_xlim(centre - 0.35, centre + 0.35)
        ax.set_ylim(bottom, bottom + 1.1)
        ax.set_aspect("equal")
        ax.set_title(f"t = {shot['time_s']:.1f} s", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
    np.atleast_1d(axes)[0].set_ylabel("z [m]")
    ground = "the deformed soil" if shots[0]["soil_window"] else "the rigid ground"
    fig.suptitle(f"{title}: side view over {ground} (world 0)")
    fig.tight_layout()
    fig.savefig(out / "snapshots.png", dpi=120)
    plt.close(fig)


def _cell(value: float | None, spec: str, scale: float = 1.0) -> str:
    """``value`` × ``scale`` formatted with ``spec``, or "-" for None."""
    return "-" if value is None else format(scale * value, spec)


def _pair(first: float | None, second: float | None, spec: str, scale: float = 1.0) -> str:
    """ "first / second", each as :func:`_cell` formats it."""
    return f"{_cell(first, spec, scale)} / {_cell(second, spec, scale)}"


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    """``header`` and ``rows`` in left-aligned columns."""
    rows = [header, *rows]
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    return "\n".join("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows)


def format_table(results: dict[str, dict]) -> str:
    """One row per condition (:attr:`Condition.name`): the distance distribution, success and fall rates, speed,
    cost of transport, sinkage; then :func:`format_gait_table`."""
    header = (
        "condition",
        "episodes",
        "distance mean ± std [m]",
        "p10 / min [m]",
        "success",
        "fall rate",
        "non-finite",
        "speed [m/s]",
        "CoT",
        "sinkage mean / peak [cm]",
        "peak force L / R [N]",
    )
    rows = []
    for name, r in results.items():
        d, sinkage = r["distance_m"], r["sinkage_m"] or {"mean": None, "peak": None}
        rows.append(
            (
                name,
                f"{r['episodes']}",
                f"{d['mean']:.2f} ± {d['std']:.2f}",
                f"{d['p10']:.2f} / {d['min']:.2f}",
                f"{r['success_rate']:.2f}",
                f"{r['fall_rate']:.2f}",
                f"{r['nonfinite_resets']}",
                _cell(r["mean_forward_speed_m_s"], ".3f"),
                _cell(r["cost_of_transport"], ".2f"),
                _pair(sinkage["mean"], sinkage["peak"], ".1f", 100),
                f"{r['peak_foot_force_n']['left']:.0f} / {r['peak_foot_force_n']['right']:.0f}",
            )
        )
    tables = [_table(header, rows), format_gait_table(results)]
    if any(r["pushes"] for r in results.values()):
        tables.append(format_push_table(results))
    return "\n\n".join(tables)


def format_push_table(results: dict[str, dict]) -> str:
    """One row per condition of its ``push_outcomes`` (:func:`count_push_outcomes`): per direction, the pushes that
    fell the robot and those it came through, of all that began, and of those it came through the ones it fell
    after later (past the window, before another push)."""
    header = ("pushes: fell / came through (of), fell later", *PUSH_DIRECTIONS)
    rows = []
    for name, r in results.items():
        outcomes = r["push_outcomes"].values()
        cells = [f"{o['fell']} / {o['came_through']} ({o['pushes']}), {o['fell_later']}" for o in outcomes]
        rows.append((name, *cells))
    return _table(header, rows)


def format_gait_table(results: dict[str, dict]) -> str:
    """One row per condition of the gait measures' medians over the episodes (peak joint speed: median / max, and
    the joint with the highest median), the commanded speed and the tracking error (median / p90)."""
    header = (
        "gait (medians)",
        "speed [m/s]",
        "Fr",
        "flight",
        "airborne",
        "duty L / R",
        "steps/s",
        "step [m]",
        "peak |qd|/ω0 median / max (joint)",
        "p95 |qd|/ω0",
        "power mean / peak [W]",
        "CoT",
        "on envelope",
        "at bounds",
        "v_cmd [m/s]",
        "tracking RMS median / p90 [m/s]",
    )
    rows = []
    for name, r in results.items():
        g = r["gait"]
        joint_medians = {name: j["speed_peak_share"]["median"] for name, j in g["joints"].items()}
        defined = [name for name, median in joint_medians.items() if median is not None]
        fastest = f" ({max(defined, key=joint_medians.get)})" if defined else ""
        peak = g["speed_peak_share"]
        rows.append(
            (
                name,
                _cell(g["speed_m_s"]["median"], ".3f"),
                _cell(g["froude"]["median"], ".3f"),
                _cell(g["flight_share"]["median"], ".2f"),
                _cell(g["airborne_share"]["median"], ".3f"),
                _pair(g["duty_factor"]["left"]["median"], g["duty_factor"]["right"]["median"], ".2f"),
                _cell(g["cadence_hz"]["median"], ".2f"),
                _cell(g["step_length_m"]["median"], ".3f"),
                _pair(peak["median"], peak["max"], ".2f") + fastest,
                _cell(g["speed_p95_share"]["median"], ".2f"),
                _pair(g["power_mean_w"]["median"], g["power_peak_w"]["median"], ".0f"),
                _cell(g["cost_of_transport"]["median"], ".2f"),
                _cell(g["envelope_share"]["median"], ".3f"),
                _cell(g["action_bound_share"]["median"], ".2f"),
                _cell(g["command_m_s"]["median"], ".2f"),
                _pair(g["tracking_rms_m_s"]["median"], g["tracking_rms_m_s"]["p90"], ".3f"),
            )
        )
    return _table(header, rows)


def evaluate(
    env: BipedEnv,
    policy,
    seconds: float,
    out_dir: str | Path,
    title: str,
    on_frame=None,
    success_distance: float = SUCCESS_DISTANCE,
) -> tuple[dict, list[dict]]:
    """Record, draw the plots into ``out_dir``; return the metrics and the :func:`episode_rows`.

    ``on_frame`` is passed to :func:`record`; the env has one block (else :func:`evaluate_blocks`).
    """
    if len(env.blocks) != 1:
        raise ValueError(f"evaluate takes an env of one block, not {len(env.blocks)}: use evaluate_blocks")
    return evaluate_blocks(env, policy, seconds, [out_dir], [title], on_frame, success_distance)[0]


def evaluate_blocks(
    env: BipedEnv,
    policy,
    seconds: float,
    out_dirs: Sequence[str | Path],
    titles: Sequence[str],
    on_frame=None,
    success_distance: float = SUCCESS_DISTANCE,
) -> list[tuple[dict, list[dict]]]:
    """:func:`evaluate` of each block of the env at once (:func:`record_blocks`): its plots into its ``out_dirs``
    entry, under its ``titles`` entry; per block, the metrics and the :func:`episode_rows`."""
    if not len(out_dirs) == len(titles) == len(env.blocks):
        raise ValueError(
            f"{len(env.blocks)} blocks need as many out_dirs and titles, got {len(out_dirs)}, {len(titles)}"
        )
    results = []
    for block, rec in enumerate(record_blocks(env, policy, seconds, on_frame)):
        out = Path(out_dirs[block])
        out.mkdir(parents=True, exist_ok=True)
        plot(rec, out, titles[block])
        results.append((metrics(rec, env.robot, success_distance), episode_rows(rec, env, block)))
    return results


def write_report(out_dir: str | Path, settings: dict, results: dict[str, dict], rows: Sequence[dict]):
    """``metrics.json`` (``settings`` and ``{"soils": results}``, one block per condition under its name: a soil's
    name alone without grounds or commands) and ``episodes.csv`` (``rows``) in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json_text({**settings, "soils": results}, indent=2))
    with open(out / "episodes.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def zero_policy(env: BipedEnv):
    """Zero actions (with ``action="residual"``, ``reference="gait"``: the reference walking controller)."""
    zeros = torch.zeros(env.num_worlds, env.action_dim, device=env.device)
    return lambda obs: zeros

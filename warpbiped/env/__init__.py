"""Batched biped environment: many Newton worlds, each a biped on its own SCM soil patch (or rigid ground).

Conventions follow Gymnasium's vector environments:

* ``reset(seed=None, mask=None) -> (obs, info)``, ``step(actions) -> (obs, reward, terminated, truncated, info)``,
  every value a torch tensor on the env's device shaped ``(world, ...)``;
* ``terminated``: the robot fell (pelvis too low, torso tilted too far, ``biped11``'s pelvis rolled too far) or its
  state turned non-finite;
  ``truncated``: the episode's time limit;
* **same-step autoreset**: a world whose episode ended in this step is reset inside the same step; the
  returned ``obs`` row is already the first observation of its next episode, and ``info["final_obs"]``
  holds the last observation of the ended one (equal to ``obs`` where nothing ended). Only that world's
  robot and soil patch are reset; the others go on untouched.

Observations, rewards and flags are zero-copy torch views of Warp arrays (``wp.to_torch``): the same
tensors are returned every step and overwritten in place by the next one — copy what you keep.

Actions are normalised torques in [-1, 1] per joint (times the peak torques of the env's
:class:`~warpbiped.robot.ActuatorConfig`), or joint targets (``EnvConfig.action``); every joint torque passes the
motor envelope (DC motor: less torque the faster a joint drives) at the physics rate, because Newton does not clamp
``control.joint_f``. **Non-finite actions are zeroed** (on the
device, without a host round trip) and flagged in ``info["bad_action"]``; a wrong shape raises.

**Blocks of worlds** (``BipedEnv(..., blocks=configs)``): the worlds split into equal, consecutive blocks, each with
its own soil, ground and command range and every other setting shared (:func:`check_blocks`), so that one env runs
several conditions of an evaluation at once.

One control step applies the actions and runs ``control_dt / physics_dt`` physics steps of: clear body
forces, SCM wrenches into ``state.body_f``, Newton solver step. On CUDA the whole control step, resets
included, is captured once as a CUDA graph and replayed.

The sub-package ``warpbiped.env`` is the environment: :class:`BipedEnv` and :class:`EnvConfig` here,
:mod:`~warpbiped.env.snapshot` (what the front-ends read of it), :mod:`~warpbiped.env.randomization` (per-world
soils and grounds) and :mod:`~warpbiped.env.memory` (whether a batch fits the device).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

import gymnasium as gym
import newton
import numpy as np
import torch
import warp as wp

from warpbiped.env.randomization import GroundRanges, SoilRanges, SoleLoad, draw_grounds, draw_soils
from warpbiped.env.snapshot import EnvLayout, Snapshot
from warpbiped.kernels import env as kernels
from warpbiped.kernels import joint_control, terms, world_state
from warpbiped.kernels.actuator import Actuators
from warpbiped.kernels.scm import SoilGrid, SoilNode
from warpbiped.robot import ROBOT_ROOTS, ActuatorConfig, RobotConfig, check_robot_name
from warpbiped.robot.gait import GaitConfig, GaitReference, standing_pose
from warpbiped.robot.model import build_model
from warpbiped.soil import RIGID, SoilParams, check_stability, soil_preset
from warpbiped.soil.ground import Ground, GroundConfig, ground_config
from warpbiped.soil.terrain import ContactShapes, Terrain, TerrainConfig, footprint_area

SOLVERS = ("mujoco", "featherstone")
ACTION_MODES = ("torque", "position", "residual")
REFERENCES = ("none", "stand", "gait")
GAIT_MODES = {
    "off": ("torque", "none"),
    "track": ("torque", "gait"),
    "residual": ("residual", "gait"),
    "stand": ("residual", "stand"),
}
"""``EnvConfig(gait=...)`` shorthands: (action, reference) of each."""
GAIT_TABLE_SAMPLES = 1000
"""Samples of the reference gait over one period in the device table (linearly interpolated)."""
CLOCK_ACTION_NAME = "gait_clock"
"""Name of the clock action's column, the last of the actions (``EnvConfig.clock_action``)."""
RIGID_CONTACTS_PER_WORLD = 128
"""MuJoCo contact capacity per world on rigid ground (its estimate, 48, overflows once the robot lies down)."""

OBSERVATION_SETS = {
    "study": ("com", "q", "qd", "com_v", "prev_action"),
    "extended": ("com", "q", "qd", "com_v", "prev_action", "torso_pitch", "torso_pitch_rate", "foot_force"),
}
"""Observation terms (:data:`warpbiped.kernels.terms.OBSERVATION_TERMS`) of each ``EnvConfig.observation``, in order:
``study`` is the study's 26 values, ``extended`` adds torso pitch, pitch rate and the feet's soil forces."""
ROBOT_OBSERVATIONS = {"biped7": (), "biped11": ("pelvis_roll", "pelvis_roll_rate", "pelvis_yaw", "pelvis_yaw_rate")}
"""Observation terms each robot appends to either set (after it, before the gait phase): ``biped11``, whose legs roll
the pelvis and whose free root turns, observes its roll, heading and their rates."""
ROBOT_FALL_ROLL_DEG = {"biped7": None, "biped11": 30.0}
"""Each robot's default ``EnvConfig.fall_roll_deg`` [deg]: ``biped11``'s pelvis falls past 30 deg of roll;
``biped7`` has no roll rule (its torso tilt rule holds)."""

REWARD_TERMS = tuple(term.name for term in terms.REWARD_TERMS)
"""Names of the reward terms, in the order of ``info["reward_terms"]``."""


STUDY_REWARD = {"forward": 1.0, "lateral": 1.0, "vertical": 1.0}
"""The study's reward, the default :class:`RewardWeights`: forward progress, with lateral and vertical displacement
penalised; every other term's weight is 0."""


def _reward_weights_class():
    """:class:`RewardWeights`, one float field per reward term of :data:`warpbiped.kernels.terms.REWARD_TERMS`,
    its default the term's weight in :data:`STUDY_REWARD`."""
    unknown = set(STUDY_REWARD) - set(REWARD_TERMS)
    if unknown:
        raise ValueError(f"STUDY_REWARD names no reward term {sorted(unknown)}; the terms: {REWARD_TERMS}")
    doc = "Weight of each reward term (defaults: the study's reward, :data:`STUDY_REWARD`).\n"
    doc += "reward = sum_i weight_i term_i; the terms (penalties are negative):\n\n"
    doc += "\n".join(f"* ``{t.name}``: {t.doc}" for t in terms.REWARD_TERMS)
    cls = dataclasses.make_dataclass(
        "RewardWeights",
        [(name, float, dataclasses.field(default=STUDY_REWARD.get(name, 0.0))) for name in REWARD_TERMS],
        frozen=True,
        namespace={"__doc__": doc, "values": lambda self: [getattr(self, name) for name in REWARD_TERMS]},
    )
    cls.__module__ = __name__
    return cls


RewardWeights = _reward_weights_class()

RANDOM_SOIL = "random"
"""``EnvConfig.soil`` that draws one soil per world from ``EnvConfig.soil_ranges``."""


PUSH_CURRICULUM_UNITS = ("episode", "push")
PUSH_POINTS = ("torso", "com")
"""What raises a world's push level (:attr:`PushConfig.curriculum_unit`)."""


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """Random horizontal pushes of the robot (after the soil wrenches): a force at the torso's centre of mass, or
    spread over the bodies in proportion to their masses (``point``).

    Each episode has ``count`` pushes of ``force`` [N] for ``duration`` [s]; push k starts at a uniform time
    in the k-th of ``count`` equal slots of [``earliest``, episode end), in a random direction: ±x with the
    planar root, uniform in the horizontal plane with the free one. Drawn at each reset on the device.

    With a ``curriculum_step`` s > 0 (training), each world's pushes have the force ``force · ℓ`` of its level
    ℓ in [0, 1], drawn at each reset: ℓ starts at 0, and a fall during a push or within ``fall_window`` after it
    moves it to ``clamp(ℓ − s, 0, 1)``, so a world meets full pushes once it survives the smaller ones, and its falls
    on hard ground do not hold the pushes back. What raises it is ``curriculum_unit``'s:

    * ``"episode"``: ``clamp(ℓ + s, 0, 1)`` after an episode that reached its time limit;
    * ``"push"``: ``clamp(ℓ + s, 0, 1)`` after each push the robot is still up ``fall_window`` after (or at the
      time limit, if that comes first): ``count`` rises per episode, and none is lost to a fall on the ground that
      ends an episode after its pushes.

    The levels move on the device after every control step (:func:`~warpbiped.kernels.env.advance_push_levels`).

    Evaluations run without it (:meth:`EnvConfig.for_evaluation`).
    """

    count: int = 0
    """Random horizontal pushes per episode."""
    force: float = 50.0
    """Push magnitude [N]."""
    duration: float = 0.2
    """Push duration [s]."""
    earliest: float = 1.0
    """No push starts before this time of the episode [s]."""
    curriculum_step: float = 0.0
    """Change of a world's push level per episode or push (``curriculum_unit``), in [0, 1]; 0: every push has the
    full ``force``."""
    fall_window: float = 1.0
    """With the curriculum: how long after a push ends a fall still counts against the push level [s]."""
    curriculum_unit: str = "episode"
    """With the curriculum: what raises a world's level, a survived ``"episode"`` or each survived ``"push"``."""
    point: str = "torso"
    """Where a push acts: ``"torso"``, a force F at the torso's centre of mass, which also turns the robot about its
    centre of mass (moment (x_torso - x_c) × F); ``"com"``, the force m_b F / M on each body b at its centre of mass,
    which moves the centre of mass alone, with no moment about it (every link's velocity changes alike, as where a
    simulator pushes by setting the base's velocity)."""

    @property
    def window(self) -> float:
        """How long after a push's start a fall is the push's [s]: ``duration + fall_window``."""
        return self.duration + self.fall_window

    def __post_init__(self):
        if not (isinstance(self.count, int) and self.count >= 0):
            raise ValueError(f"pushes count={self.count!r} must be a whole number >= 0")
        if not 0.0 <= self.curriculum_step <= 1.0:
            raise ValueError(f"pushes curriculum_step={self.curriculum_step!r} must be in [0, 1]")
        if self.point not in PUSH_POINTS:
            raise ValueError(f"pushes point={self.point!r} must be one of {', '.join(PUSH_POINTS)}")
        if self.curriculum_unit not in PUSH_CURRICULUM_UNITS:
            raise ValueError(
                f"pushes curriculum_unit={self.curriculum_unit!r} must be one of {', '.join(PUSH_CURRICULUM_UNITS)}"
            )
        for name, positive in (("force", False), ("duration", True), ("earliest", False), ("fall_window", False)):
            value = getattr(self, name)
            if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
                raise ValueError(f"pushes {name}={value!r} must be finite and {'> 0' if positive else '>= 0'}")


@dataclasses.dataclass(frozen=True)
class AssistConfig:
    """A training aid for the free root (:class:`~warpbiped.kernels.env.Assist`): a roll and a yaw torque and a
    lateral force on the pelvis, springs and dampers towards upright, heading +x and the starting lateral place,
    scaled by ``1 - ℓ``, each world's fade level ℓ in [0, 1]. ℓ starts at 0 (full aid) and after each episode moves to
    ``clamp(ℓ + fade_step, 0, 1)`` if the episode reached its time limit, ``clamp(ℓ − fade_step, 0, 1)`` if the
    robot fell (:func:`~warpbiped.kernels.env.advance_curriculum_levels`): a world loses the aid as it learns to
    stand without it. Evaluations run without it (:meth:`EnvConfig.for_evaluation`).

    The default springs hold the 17.5 kg robot's roll at twice its gravity's toppling stiffness (m g h ≈ 100 N·m/rad
    at h ≈ 0.6 m), its heading against the stance sole's yaw moments (a few N·m) within about 0.2 rad, and its
    sideways place within a few cm; the dampers are near critical for the robot's inertias.
    """

    enabled: bool = False
    """Apply the aid (False: none, the default)."""
    roll_stiffness: float = 200.0
    """[N·m/rad]"""
    roll_damping: float = 20.0
    """[N·m·s/rad]"""
    yaw_stiffness: float = 20.0
    """[N·m/rad]"""
    yaw_damping: float = 2.0
    """[N·m·s/rad]"""
    lateral_stiffness: float = 200.0
    """[N/m]"""
    lateral_damping: float = 50.0
    """[N·s/m]"""
    fade_step: float = 0.25
    """Change of a world's fade level per episode, in [0, 1]; 0: the aid stays full."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name != "enabled" and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"assist {field.name}={value!r} must be finite and >= 0")
        if self.fade_step > 1.0:
            raise ValueError(f"assist fade_step={self.fade_step!r} must be in [0, 1]")


MAX_COMMAND_SPEED = 3.0
"""Commanded speeds lie in [-this, this] [m/s]."""


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """The commanded forward speed v_cmd of each world (SI units): uniform in ``speed_range`` at each episode's
    start and every ``resample_s`` within it, drawn on the device from the random stream of (seed, world, episode
    count, draw index): reproducible. The ``tracking`` reward term compares the centre-of-mass speed with it, the
    ``power`` term divides by it; ``observed`` adds it to the observation."""

    observed: bool = False
    """Observe v_cmd of the coming control step (the ``command`` observation term, the last column)."""
    speed_range: tuple[float, float] = (0.0, 1.5)
    """(low, high) [m/s], within [-3, 3] (``MAX_COMMAND_SPEED``); low == high fixes the command."""
    resample_s: float = 4.0
    """Time between draws within an episode [s], rounded to whole control steps."""
    sigma: float = 0.5
    """Width of the ``tracking`` term exp(-(v_x - v_cmd)^2 / sigma^2) [m/s] (legged_gym's sigma^2 = 0.25)."""

    def __post_init__(self):
        low, high = pair = tuple(self.speed_range)
        if not (len(pair) == 2 and -MAX_COMMAND_SPEED <= low <= high <= MAX_COMMAND_SPEED):
            raise ValueError(
                f"command speed_range={pair!r} must be (low, high), low <= high, within "
                f"[-{MAX_COMMAND_SPEED:g}, {MAX_COMMAND_SPEED:g}] m/s"
            )
        for name in ("resample_s", "sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"command {name}={value!r} must be finite and > 0")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The task: soil, solver, rates, observation, reward and episode rules (SI units)."""

    soil: str = "soft"
    """Soil preset (``soft``, ``mid``, ``lete_sand``, ``soft_half_kphi``), a preset with some fields changed
    (``soft:k_phi=1e5,n=1.0``: :func:`~warpbiped.soil.soil_preset`), ``rigid`` (Newton's rigid ground, no SCM) or
    ``random`` (one soil per world drawn from ``soil_ranges`` with ``seed`` at construction)."""
    soil_ranges: SoilRanges = SoilRanges()
    """Ranges of the ``random`` soil's parameters."""
    robot: str = "biped7"
    """The robot variant (:data:`~warpbiped.robot.ROBOTS`): ``biped7`` (7 pitch joints, the study's) or ``biped11``
    (with hip and ankle roll)."""
    root: str | None = None
    """``planar`` (x, z, pitch) or ``free`` (6 DOF); None: the robot's default (:data:`~warpbiped.robot.ROBOT_ROOTS`:
    planar for ``biped7``, free for ``biped11``)."""
    solver: str = "mujoco"
    """``mujoco`` (MuJoCo Warp) or ``featherstone`` (docs/benchmarks.md, Solver choice: why it is the default)."""
    physics_dt: float = 1e-3
    """Physics step [s]; the soil's elastic stiffness limits the explicit SCM coupling to about this."""
    control_dt: float = 0.02
    """Control step [s] (50 Hz): actions are held for ``control_dt / physics_dt`` physics steps."""
    episode_seconds: float = 10.0
    """Time limit of an episode [s] (truncation)."""
    observation: str = "extended"
    """A key of :data:`OBSERVATION_SETS`: ``study`` (the study's 26 values) or ``extended`` (30)."""
    fall_height: float = 0.15
    """Pelvis height above the undeformed ground [m] under which the robot has fallen (standing straight it
    is 0.48 m; on one foot in ``soft`` soil about 0.48 - 0.19 m)."""
    fall_tilt_deg: float = 60.0
    """Torso tilt from vertical [deg] past which the robot has fallen."""
    fall_roll_deg: float | None = None
    """Pelvis roll [deg] past which the robot has fallen (a free root; the planar one cannot roll); None: the
    robot's default (:data:`ROBOT_FALL_ROLL_DEG`: 30 for ``biped11``, no roll rule for ``biped7``)."""
    reset_noise_rad: float = 0.05
    """Half-width of the uniform noise on the actuated joint angles at each reset [rad]."""
    reset_noise_rad_s: float = 0.5
    """Half-width of the uniform noise on the actuated joint rates at each reset [rad/s]."""
    random_phase: bool = True
    """Each episode's gait clock starts at a uniform time in [0, period) (with ``reference="gait"``).
    The reset draws are seeded by (``seed``, world, episode count): reproducible."""
    pushes: PushConfig = PushConfig()
    assist: AssistConfig = AssistConfig()
    """The training aid on the pelvis (off by default; for the free root)."""
    command: CommandConfig = CommandConfig()
    """The commanded forward speed (observed by the ``command`` task)."""
    action: str = "torque"
    """What actions a in [-1, 1] are (the joint PD has the ``gait_config`` gains and runs at the physics rate):

    * ``torque``: normalised joint torques, tau = a tau_max (the study's);
    * ``position``: joint-angle targets q_ref + ``action_scale`` a tracked by the joint PD (legged_gym's);
    * ``residual``: the joint PD tracks q_ref and the actions add a tau_max (zero actions: the reference
      controller).
    """
    reference: str = "none"
    """The joint reference q_ref: ``none`` (zero; ``torque`` actions only), ``stand`` (the standing pose) or
    ``gait`` (the reference gait at each world's gait clock; its phase is then observed). The reward's
    ``gait`` term compares q with it."""
    action_scale: float = 0.5
    """Joint-angle offset [rad] per unit ``position`` action."""
    clock_action: float = 0.0
    """With the ``gait`` reference: the reach of one more action, the last (``gait_clock``), on the gait clock. With
    it a_c in [-1, 1], the clock runs at r (1 + ``clock_action`` a_c) over the control step (for a_c < 0 as far as
    ``clock_slow_reach`` lets it), so that the policy can put a foot down sooner or later than the reference gait (a
    policy modulating its trajectory generator, Iscen et al. 2018); the foot placement still aims at the speed
    r v_gait. 0: no such action."""
    foot_force_filter: float = 1.0
    """The foot-force sensor's first-order filter: each control step the observed soil normal force on a foot
    becomes beta F + (1 - beta) F_seen, F the step's mean force, beta in (0, 1] this weight (a time constant of
    control_dt (1 - beta) / beta; 1: the step's mean itself). The stance and flight measures use F unfiltered."""
    clock_slow_reach: float = 0.0
    """With a clock action: the reach s of its slowing half, a_c < 0, in [0, 2): there the clock runs at r (1 + s a_c),
    s = max(``clock_action``, ``clock_slow_reach``) (0: as far as ``clock_action``). Past 1 the clock can run
    backwards (for a_c < -1/s), the reference gait played in reverse: a step back, at up to r (s - 1) < r. Slowing
    and reversing ask no motor for more speed than r does, so only ``clock_action`` counts in the cadence check
    (:func:`check_gait_speeds`)."""
    clock_reverse: tuple[float, float] = (0.0, 0.0)
    """With a clock action: the reverse band (w, rho), w in [0, 1), rho in [0, 1]. For w > 0 the slowing half's last
    w of the action runs the clock backwards: for a_c in [w - 1, 0] the clock runs at r (1 + s a_c / (1 - w)) (s the
    slowing reach above, at most 1 with a band, squeezed into the rest of the range), and from there linearly down
    to -rho r at a_c = -1, so that a policy can step back without giving up the breadth of its slowing. (0, 0): no
    band."""
    gait: dataclasses.InitVar[str | None] = None
    """Shorthand that sets (action, reference) (:data:`GAIT_MODES`): ``off`` (torque, none), ``track``
    (torque, gait), ``residual`` (residual, gait), ``stand`` (residual, stand). Not stored."""
    rewards: RewardWeights = RewardWeights()
    actuator: ActuatorConfig = ActuatorConfig()
    """The joint motors: peak torques, no-load speeds, ``dc_motor`` envelope or ``ideal`` box clip."""
    gait_config: GaitConfig = GaitConfig()
    terrain: TerrainConfig = TerrainConfig()
    """Each world's soil window (it follows the robot)."""
    ground: GroundConfig | tuple[GroundConfig, ...] = GroundConfig()
    """The undeformed ground: one shape for every world, or a tuple cycled over the worlds (a mixed batch;
    SCM soil only: ``rigid`` takes one shape)."""
    ground_ranges: GroundRanges = GroundRanges()
    """With ``enabled``: each world's ground drawn from these ranges with ``seed`` at construction, instead of
    ``ground`` (SCM soil only)."""
    seed: int = 0
    """Seed of every random draw of the env: the reset noise and gait phases, pushes, commands, and the ``random``
    soils and grounds."""

    def __post_init__(self, gait):
        check_robot_name(self.robot)
        if gait is not None:
            if gait not in GAIT_MODES:
                raise ValueError(f"env gait={gait!r}; choose one of {tuple(GAIT_MODES)}")
            object.__setattr__(self, "action", GAIT_MODES[gait][0])
            object.__setattr__(self, "reference", GAIT_MODES[gait][1])
        if self.soil not in (RIGID, RANDOM_SOIL):
            soil_preset(self.soil)  # raises on an unknown name, field or value
        object.__setattr__(self, "ground", ground_config(self.ground))
        if self.soil == RIGID and not isinstance(self.ground, GroundConfig):
            raise ValueError(f"rigid ground takes one ground shape for every world, got {len(self.ground)}")
        if self.soil == RIGID and self.ground_ranges.enabled:
            raise ValueError("rigid ground takes one ground shape for every world, not ground_ranges.enabled=True")
        if self.command.resample_s < self.control_dt:
            raise ValueError(
                f"env command.resample_s={self.command.resample_s!r} must be at least one control step "
                f"(control_dt={self.control_dt} s)"
            )
        for name in ("reset_noise_rad", "reset_noise_rad_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"env {name}={value!r} must be a noise amplitude >= 0")
        for name in ("physics_dt", "control_dt"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"env {name}={value!r} must be a finite time step > 0 [s]")
        steps = self.control_dt / self.physics_dt
        if not (steps >= 1 and abs(steps - round(steps)) < 1e-6):
            raise ValueError(f"control_dt={self.control_dt} must be a whole multiple of physics_dt={self.physics_dt}")
        if self.actuator.command_ramp > self.control_dt:
            raise ValueError(
                f"env actuator.command_ramp={self.actuator.command_ramp!r} s is longer than a control step "
                f"(control_dt={self.control_dt} s)"
            )
        if not (math.isfinite(self.episode_seconds) and self.episode_seconds >= self.control_dt):
            raise ValueError(
                f"env episode_seconds={self.episode_seconds!r} must be finite and at least one control step "
                f"(control_dt={self.control_dt} s)"
            )
        if not (math.isfinite(self.fall_height) and self.fall_height > 0.0):
            raise ValueError(f"env fall_height={self.fall_height!r} must be a finite height > 0 [m]")
        for name in ("fall_tilt_deg", "fall_roll_deg"):
            value = getattr(self, name)
            if value is not None and not (0.0 < value < 90.0):  # fall_roll_deg None: the robot's default
                raise ValueError(f"env {name}={value!r} must be in (0, 90) [deg]")
        for name, weight in zip(REWARD_TERMS, self.rewards.values()):
            if not (math.isfinite(weight) and abs(weight) <= float(np.finfo(np.float32).max)):
                raise ValueError(f"env rewards.{name}={weight!r} must be finite in float32, the kernels' precision")
        if not (isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool) and self.seed >= 0):
            raise ValueError(f"env seed={self.seed!r} must be a whole number >= 0")
        if self.pushes.count > 0 and self.pushes.earliest >= self.episode_seconds:
            raise ValueError(
                f"pushes earliest={self.pushes.earliest} s leaves no time in episodes of "
                f"episode_seconds={self.episode_seconds} s"
            )
        for name, value, allowed in (
            ("solver", self.solver, SOLVERS),
            ("observation", self.observation, tuple(OBSERVATION_SETS)),
            ("action", self.action, ACTION_MODES),
            ("reference", self.reference, REFERENCES),
            ("root", self.root, (None, "planar", "free")),
        ):
            if value not in allowed:
                raise ValueError(f"env {name}={value!r}; choose one of {allowed}")
        if self.action != "torque" and self.reference == "none":
            raise ValueError(f"env action={self.action!r} needs a reference (stand or gait), not reference='none'")
        if not (math.isfinite(self.action_scale) and self.action_scale > 0.0):
            raise ValueError(f"env action_scale={self.action_scale!r} must be a positive angle [rad]")
        if not (math.isfinite(self.clock_action) and 0.0 <= self.clock_action < 1.0):
            raise ValueError(f"env clock_action={self.clock_action!r} must be in [0, 1) (0: no clock action)")
        if self.clock_action > 0.0 and self.reference != "gait":
            raise ValueError(
                f"env clock_action={self.clock_action!r} needs the gait reference (its clock), not "
                f"reference={self.reference!r}"
            )
        if not (math.isfinite(self.foot_force_filter) and 0.0 < self.foot_force_filter <= 1.0):
            raise ValueError(f"env foot_force_filter={self.foot_force_filter!r} must be in (0, 1] (1: unfiltered)")
        if not (math.isfinite(self.clock_slow_reach) and 0.0 <= self.clock_slow_reach < 2.0):
            raise ValueError(f"env clock_slow_reach={self.clock_slow_reach!r} must be in [0, 2)")
        band, back = reverse = tuple(self.clock_reverse)
        if not (len(reverse) == 2 and 0.0 <= band < 1.0 and 0.0 <= back <= 1.0):
            raise ValueError(f"env clock_reverse={reverse!r} must be (w, rho) with w in [0, 1) and rho in [0, 1]")
        if back > 0.0 and band == 0.0:
            raise ValueError(f"env clock_reverse={reverse!r} reverses the clock in no band: w must be > 0")
        if band > 0.0 and (self.clock_action == 0.0 or self.clock_slow_reach > 1.0):
            raise ValueError(
                f"env clock_reverse={reverse!r} needs a clock action (clock_action > 0) that the slowing reach alone "
                f"does not reverse (clock_slow_reach <= 1), not clock_action={self.clock_action!r}, "
                f"clock_slow_reach={self.clock_slow_reach!r}"
            )
        if self.clock_slow_reach > 0.0 and self.clock_action == 0.0:
            raise ValueError(
                f"env clock_slow_reach={self.clock_slow_reach!r} needs a clock action (clock_action > 0), not "
                "clock_action=0"
            )

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    def for_evaluation(self) -> "EnvConfig":
        """This env as an evaluation runs it: every push at its full force (no push curriculum), no training aid."""
        pushes = dataclasses.replace(self.pushes, curriculum_step=0.0)
        return dataclasses.replace(self, pushes=pushes, assist=dataclasses.replace(self.assist, enabled=False))

    @property
    def root_joint(self) -> str:
        """The root joint: ``root``, or the robot's default (:data:`~warpbiped.robot.ROBOT_ROOTS`)."""
        return self.root or ROBOT_ROOTS[self.robot]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The robot's actuated joints, in the order of actions and observations (:attr:`RobotConfig.joint_names`)."""
        return RobotConfig(name=self.robot).joint_names

    @property
    def clock_reach(self) -> tuple[float, float]:
        """The clock action's reach (speeding, slowing): (``clock_action``, max(``clock_action``,
        ``clock_slow_reach``))."""
        return self.clock_action, max(self.clock_action, self.clock_slow_reach)

    @property
    def action_names(self) -> tuple[str, ...]:
        """The actions' columns: one per joint (:attr:`joint_names`), then ``gait_clock`` with a ``clock_action``."""
        return self.joint_names + ((CLOCK_ACTION_NAME,) if self.clock_action > 0.0 else ())

    @property
    def obs_dim(self) -> int:
        return sum(term.width(len(self.joint_names)) for term in observation_terms(self))


def observation_terms(config: EnvConfig) -> list[terms.ObservationTerm]:
    """The observed terms of ``config``, in column order: its observation set, the robot's own terms
    (:data:`ROBOT_OBSERVATIONS`), the gait phase whenever the gait clock drives the reference
    (``reference="gait"``), and the command when it is observed (``command.observed``)."""
    by_name = {term.name: term for term in terms.OBSERVATION_TERMS}
    names = OBSERVATION_SETS[config.observation] + ROBOT_OBSERVATIONS[config.robot]
    names += ("gait_phase",) if config.reference == "gait" else ()
    names += ("command",) if config.command.observed else ()
    return [by_name[name] for name in names]


def observation_names(config: EnvConfig) -> list[str]:
    """Name of each observation column, in order (``q_left_hip``, ``com_v_x``, ...)."""
    return [name for term in observation_terms(config) for name in term.entry_names(config.joint_names)]


def observation_columns(config: EnvConfig) -> list[int]:
    """First column of each term of :data:`warpbiped.kernels.terms.OBSERVATION_TERMS`, -1 where not observed."""
    first, column = {}, 0
    for term in observation_terms(config):
        first[term.name] = column
        column += term.width(len(config.joint_names))
    return [first.get(term.name, -1) for term in terms.OBSERVATION_TERMS]


def joint_layout(robot: RobotConfig) -> world_state.JointLayout:
    """The kernels' :class:`~warpbiped.kernels.world_state.JointLayout` of ``robot``: its joint count and where its
    left leg's pitch (and roll, -1 without) joints sit, the right leg's a leg's joints further."""
    names = robot.joint_names
    return world_state.JointLayout(
        count=len(names),
        hip=names.index("left_hip"),
        knee=names.index("left_knee"),
        ankle=names.index("left_ankle"),
        leg_stride=names.index("right_hip") - names.index("left_hip"),
        hip_roll=names.index("left_hip_roll") if "left_hip_roll" in names else -1,
        ankle_roll=names.index("left_ankle_roll") if "left_ankle_roll" in names else -1,
    )


def check_window(terrain: TerrainConfig, robot: RobotConfig) -> None:
    """Raise ValueError unless the soil window holds the robot's footprint reach around its pelvis: the
    reach along x (:attr:`RobotConfig.footprint_reach`) behind and ahead, across y half the width."""
    reach, side = robot.footprint_reach, robot.footprint_side_reach
    for name, value, needed in (
        ("length behind the robot (length * behind_fraction)", terrain.behind, reach),
        ("length ahead of the robot (length * (1 - behind_fraction))", terrain.ahead, reach),
        ("half width", 0.5 * terrain.width, side),
    ):
        if value < needed:
            raise ValueError(
                f"terrain window {name} = {value:.3g} m is smaller than the robot's footprint reach {needed:.3g} m "
                f"(terrain length={terrain.length}, width={terrain.width}, behind_fraction={terrain.behind_fraction})"
            )


def check_gait_speeds(config: EnvConfig, robot: RobotConfig) -> None:
    """Raise ValueError when a joint's no-load speed omega_0 is below the reference gait's own peak rate of that
    joint at its fastest: the clock rate of the highest command (:meth:`GaitConfig.clock_rate`) times the fastest
    clock action's 1 + ``clock_action``. Its motors could not move the robot along the reference. Nothing to check
    without the gait reference."""
    if config.reference != "gait":
        return
    gait, fastest = config.gait_config, config.command.speed_range[1]
    rate = gait.clock_rate(fastest) * (1.0 + config.clock_action)
    _, qd, _ = GaitReference(gait, robot).table(GAIT_TABLE_SAMPLES)
    peaks = rate * np.abs(qd).max(axis=0)
    for name, peak, omega_0 in zip(robot.joint_names, peaks, config.actuator.no_load_speeds(robot)):
        if omega_0 < peak:
            pace = f" at the command {fastest:g} m/s" if gait.follows_command else ""
            if config.clock_action > 0.0:
                pace += f" with the clock action's 1 + clock_action={config.clock_action:g}"
            raise ValueError(
                f"actuator omega_0 of the {name} joint = {omega_0:g} rad/s is below the reference gait's peak rate of"
                f" that joint{pace}, {peak:.3g} rad/s"
            )


def check_soil_step(model: newton.Model, shapes: np.ndarray, soil, soil_name: str, dt: float, spacing: float):
    """The explicit soil step's stability guard (:func:`warpbiped.soil.check_stability`) for the lightest body
    among ``shapes`` (one world's SCM shapes) pressing with its shapes' largest faces: warns above
    omega dt = 1, raises ValueError above the explicit limit."""
    body_of = model.shape_body.numpy()[shapes]
    mass = model.body_mass.numpy()
    lightest = int(body_of[np.argmin(mass[body_of])])
    types, scales = model.shape_type.numpy(), model.shape_scale.numpy()
    area = sum(footprint_area(int(types[s]), scales[s]) for s in shapes[body_of == lightest])
    name = model.body_label[lightest].rsplit("/", 1)[-1]
    check_stability(soil, float(mass[lightest]), area, dt, spacing, name, soil_name)


def no_soil(device) -> SoilGrid:
    """An empty soil grid, for the kernels that take one on rigid ground (and never read it there)."""
    grid = SoilGrid()
    grid.origin, grid.spacing = wp.vec2(0.0), 1.0
    grid.node = wp.zeros((1, 1, 1), dtype=SoilNode, device=device)  # (world, nx, ny), unused
    grid.start = wp.zeros(1, dtype=wp.vec2i, device=device)  # (world,), unused
    return grid


BLOCK_FIELDS = ("soil", "soil_ranges", "ground", "ground_ranges", "command.speed_range")
"""The settings in which the blocks of one env (:func:`check_blocks`) may differ."""


def check_blocks(config: EnvConfig, blocks: tuple[EnvConfig, ...], num_worlds: int) -> int:
    """The worlds per block of ``num_worlds`` split into ``blocks``: a ``ValueError`` names a block that differs from
    ``config`` outside :data:`BLOCK_FIELDS`, a rigid block among several (rigid ground is one shape for every world),
    or a world count that does not split evenly."""
    if not blocks or num_worlds % len(blocks):
        raise ValueError(f"num_worlds={num_worlds} does not split into {len(blocks)} equal blocks")
    for index, block in enumerate(blocks):
        shared = block
        for name in BLOCK_FIELDS:  # "outer" or "outer.inner": that field of ``block`` set to ``config``'s
            outer, _, inner = name.partition(".")
            value = getattr(config, outer)
            if inner:
                value = dataclasses.replace(getattr(shared, outer), **{inner: getattr(value, inner)})
            shared = dataclasses.replace(shared, **{outer: value})
        if shared != config:
            fields = [f.name for f in dataclasses.fields(config) if getattr(shared, f.name) != getattr(config, f.name)]
            raise ValueError(f"block {index} differs in {', '.join(fields)}; blocks may differ only in {BLOCK_FIELDS}")
        if block.soil == RIGID and len(blocks) > 1:
            raise ValueError(f"block {index} is on rigid ground; rigid ground takes one env to itself")
    return num_worlds // len(blocks)


def block_grounds(config: EnvConfig, num_worlds: int) -> tuple[GroundConfig, ...]:
    """The grounds of ``num_worlds`` worlds of ``config``: drawn from ``ground_ranges`` where enabled, else its
    ``ground``."""
    if config.ground_ranges.enabled:
        return draw_grounds(config.ground_ranges, num_worlds, config.seed)
    return (config.ground,) * num_worlds


def robot_state(state: newton.State) -> world_state.RobotState:
    """The Warp struct of a Newton state's body and joint arrays."""
    r = world_state.RobotState()
    r.body_q, r.body_qd, r.joint_q, r.joint_qd = state.body_q, state.body_qd, state.joint_q, state.joint_qd
    return r


class BipedEnv:
    """``num_worlds`` bipeds stepping in parallel on ``device`` (see the module docstring)."""

    def __init__(
        self,
        num_worlds: int,
        device=None,
        config: EnvConfig = EnvConfig(),
        robot: RobotConfig | None = None,
        blocks: tuple[EnvConfig, ...] | None = None,
    ):
        """``robot``: the robot's numbers, its variant ``config.robot`` (default: that variant's defaults).
        ``blocks``: the configs of equal, consecutive blocks of the worlds (:func:`check_blocks`; default: one block,
        ``config``)."""
        if num_worlds < 1:
            raise ValueError(f"num_worlds={num_worlds} must be at least 1")
        robot = robot or RobotConfig(name=config.robot)
        if robot.name != config.robot:
            raise ValueError(f"RobotConfig name={robot.name!r} is not the env's robot={config.robot!r}")
        self.config, self.robot, self.num_worlds = config, robot, num_worlds
        self.blocks = tuple(blocks) if blocks else (config,)
        """Each block's config; block b holds the worlds ``b * block_worlds`` to ``(b + 1) * block_worlds - 1``."""
        self.block_worlds = check_blocks(config, self.blocks, num_worlds)
        self.wp_device = wp.get_device(device)
        self.device = wp.device_to_torch(self.wp_device)
        self.control_dt = config.control_dt
        self.obs_dim, self.action_dim = config.obs_dim, len(config.action_names)
        layout = joint_layout(robot)
        self._joint_kernels = joint_control.joint_control_kernels(layout)
        self._episode_kernels = kernels.episode_kernels(layout)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_worlds)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_worlds)

        rigid = config.soil == RIGID
        # rigid: one shape for every world (Newton's static ground shape)
        grounds = [ground for block in self.blocks for ground in block_grounds(block, self.block_worlds)]
        self.ground = Ground(num_worlds, grounds, self.wp_device, shared=rigid)
        for block in self.blocks:
            check_gait_speeds(block, robot)
        biped = build_model(
            num_worlds,
            self.wp_device,
            root=config.root_joint,
            ground=self.ground if rigid else None,
            robot=robot,
            actuator=config.actuator,
        )
        self.model, self.indices = biped.model, biped.indices
        self.layout = EnvLayout.of(self.model, self.indices, sole_offset=robot.foot_size[2] / 2.0, has_soil=not rigid)
        """Where each world's robot lives in the model (read-only; see :mod:`warpbiped.env.snapshot`)."""
        self.version = 0
        """Control steps and resets so far: a :class:`~warpbiped.env.snapshot.Snapshot` of an older version is stale."""
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.control = self.model.control()
        self.initial_q = wp.clone(self.model.joint_q)
        self.solver, self.collision, self.contacts = self._make_solver(rigid)
        self.terrain = None
        self.soils = self._soils()
        if not rigid:
            check_window(config.terrain, robot)
            shapes = ContactShapes.from_model(self.model, self.indices.soil_shapes)
            stiffest = max(range(num_worlds), key=lambda w: self.soils[w].elastic)  # the explicit step's limit
            check_soil_step(
                self.model,
                self.indices.soil_shapes[0],
                self.soils[stiffest],
                self.blocks[stiffest // self.block_worlds].soil,
                config.physics_dt,
                config.terrain.spacing,
            )
            self.terrain = Terrain(
                num_worlds,
                shapes,
                self.soils,
                config.terrain,
                self.wp_device,
                ground=self.ground,
                anchor_bodies=self.indices.pelvis_body,
            )
        self._make_buffers()
        self.joint_control = self._make_joint_control()
        if config.reference == "gait":  # the gait keeps the hips at its height: soles on the ground
            q0 = self.initial_q.numpy()
            q0[self.indices.root_coords[:, 1 if config.root_joint == "planar" else 2]] = config.gait_config.hip_height
            self.initial_q.assign(q0)
        self._graph = None

    # ------------------------------------------------------------------ set-up

    def _make_solver(self, rigid: bool):
        if self.config.solver == "mujoco":
            capacity = {"nconmax": RIGID_CONTACTS_PER_WORLD, "njmax": 4 * RIGID_CONTACTS_PER_WORLD} if rigid else {}
            solver = newton.solvers.SolverMuJoCo(
                self.model, use_mujoco_cpu=False, use_mujoco_contacts=True, disable_contacts=not rigid, **capacity
            )
            return solver, None, None
        solver = newton.solvers.SolverFeatherstone(self.model)
        if not rigid:
            return solver, None, None
        collision = newton.CollisionPipeline(self.model)
        return solver, collision, collision.contacts()

    def _soils(self) -> list[SoilParams] | None:
        """Each world's soil, block by block (None on rigid ground)."""
        if self.config.soil == RIGID:
            return None
        soils, n = [], self.block_worlds
        for block in self.blocks:
            if block.soil == RANDOM_SOIL:
                soils += draw_soils(block.soil_ranges, n, block.seed, SoleLoad.of_robot(self.robot))
            else:
                soils += [soil_preset(block.soil)] * n
        return soils

    def _make_joint_control(self) -> joint_control.JointControl:
        c, d = self.config, self.wp_device
        control = joint_control.JointControl()
        control.reference = {
            "none": joint_control.REFERENCE_NONE,
            "stand": joint_control.REFERENCE_STAND,
            "gait": joint_control.REFERENCE_GAIT,
        }[c.reference]
        joints = len(self.robot.joints)
        control.stand = wp.array(standing_pose(robot=self.robot).numpy(), dtype=float, device=d)  # (joint,)
        table = joint_control.GaitTable()
        q, qd, swing = np.zeros((1, joints)), np.zeros((1, joints)), np.zeros((1, 2))  # unused without a gait reference
        if c.reference == "gait":
            q, qd, swing = GaitReference(c.gait_config, self.robot).table(GAIT_TABLE_SAMPLES)
        table.q = wp.array(q, dtype=float, device=d)  # (sample, joint)
        table.qd = wp.array(qd, dtype=float, device=d)  # (sample, joint)
        table.swing = wp.array(swing, dtype=float, device=d)  # (sample, 2)
        table.period, table.speed = c.gait_config.period, c.gait_config.speed
        table.follows_command, table.min_speed = int(c.gait_config.follows_command), c.gait_config.min_speed
        table.acceleration = c.gait_config.acceleration
        control.gait = table
        g, b = c.gait_config, joint_control.Balance()
        b.pitch_kp, b.pitch_kd, b.placement_kv, b.world_frame = g.pitch_kp, g.pitch_kd, g.placement_kv, g.world_frame
        b.swing_lift, b.ground = g.swing_lift, self.ground.shapes
        b.link_length = 0.5 * (self.robot.thigh_length + self.robot.shank_length)
        b.sole_offset = self.layout.sole_offset
        b.rigid_ground = int(c.soil == RIGID)
        b.leg_length = g.hip_height - self.robot.foot_size[2]
        b.roll_kp, b.roll_kd, b.lateral_cd, b.lateral_cv = g.roll_kp, g.roll_kd, g.lateral_cd, g.lateral_cv
        b.roll_world_frame, b.half_width = g.roll_world_frame, 0.5 * self.robot.hip_spacing
        control.balance = b
        kp, kd = c.gait_config.gains(self.robot) if c.action != "torque" else ([0.0] * joints, [0.0] * joints)
        a = Actuators()
        a.tau_peak = wp.array(c.actuator.peak_torques(self.robot), dtype=float, device=d)  # (joint,)
        inverse_omega_0 = [1.0 / w for w in c.actuator.no_load_speeds(self.robot)]
        a.inverse_omega_0 = wp.array(inverse_omega_0, dtype=float, device=d)  # (joint,)
        control.actuators = a
        control.kp = wp.array(kp, dtype=float, device=d)  # (joint,)
        control.kd = wp.array(kd, dtype=float, device=d)  # (joint,)
        control.torque_scale = 0.0 if c.action == "position" else 1.0
        control.angle_scale = c.action_scale if c.action == "position" else 0.0
        return control

    def _make_buffers(self):
        """The kernels' structs and the step's outputs, each from its builder below."""
        self.tables = self._robot_tables()
        self._root_x, self._root_y, self._root_z = self._root_coords()
        self.rules = self._episode_rules()
        self.episodes = self._episodes()
        self.noise = self._reset_noise()
        self.pushes = self._pushes()
        self.assist = self._assist()
        self.commands = self._commands()
        self.buffers = self._control_buffers()
        self._make_outputs()
        self.info = self._info()

    def _ints(self, values) -> wp.array:
        """``values`` as an int32 Warp array on the env's device, same shape."""
        return wp.array(np.asarray(values, dtype=np.int32), dtype=int, device=self.wp_device)

    def _zeros(self, *shape, dtype=float) -> wp.array:
        return wp.zeros(shape, dtype=dtype, device=self.wp_device)

    def _ones(self, *shape) -> wp.array:
        return wp.ones(shape, dtype=float, device=self.wp_device)

    def _robot_tables(self) -> world_state.RobotTables:
        """Where each world's robot lives in Newton's arrays (:class:`~warpbiped.kernels.world_state.RobotTables`)."""
        n, ix = self.num_worlds, self.indices
        t = world_state.RobotTables()
        t.bodies_per_world = self.model.body_count // n
        t.pelvis, t.torso = self._ints(ix.pelvis_body), self._ints(ix.torso_body)  # (world,)
        t.feet = self._ints(ix.foot_bodies)  # (world, 2)
        t.coords, t.dofs = self._ints(ix.joint_coords), self._ints(ix.joint_dofs)  # (world, joint)
        t.coord_start = self._ints(np.arange(n + 1) * (self.model.joint_coord_count // n))  # (world + 1,)
        t.dof_start = self._ints(np.arange(n + 1) * (self.model.joint_dof_count // n))  # (world + 1,)
        t.root_forward_dof = self._ints(ix.root_dofs[:, 0])  # (world,) planar (x, z, pitch), free (v, omega): x first
        t.upper_bodies = self._ints(ix.upper_bodies)  # (world, 4) pelvis, torso, thighs
        t.upper_half_extents = wp.array(  # (4,)
            [0.5 * np.asarray(size) for size in self.robot.upper_body_sizes()], dtype=wp.vec3, device=self.wp_device
        )
        t.body_mass, t.body_com = self.model.body_mass, self.model.body_com
        t.sole_offset = self.layout.sole_offset
        t.heel = wp.vec3(-0.5 * self.robot.foot_size[0], 0.0, -self.layout.sole_offset)  # the sole's back edge
        return t

    def _root_coords(self) -> tuple[wp.array, wp.array, wp.array]:
        """The root's x, y and z coordinates in ``joint_q``, each ``(world,)``; y is -1 for the planar root."""
        root = self.indices.root_coords  # (world, 3) planar (x, z, pitch) or (world, 7) free (x, y, z, quaternion)
        free = self.config.root_joint == "free"
        y = root[:, 1] if free else np.full(self.num_worlds, -1)
        return self._ints(root[:, 0]), self._ints(y), self._ints(root[:, 2 if free else 1])

    def _episode_rules(self) -> world_state.EpisodeRules:
        c = self.config
        r = world_state.EpisodeRules()
        r.control_dt, r.episode_seconds = c.control_dt, c.episode_seconds
        r.fall_height, r.fall_cos_tilt = c.fall_height, math.cos(math.radians(c.fall_tilt_deg))
        roll = c.fall_roll_deg if c.fall_roll_deg is not None else ROBOT_FALL_ROLL_DEG[c.robot]
        r.fall_roll = math.inf if roll is None else math.radians(roll)
        r.ground = self.ground.shapes
        r.soil = self.terrain.grid if self.terrain is not None else no_soil(self.wp_device)
        r.rigid_ground = int(c.soil == RIGID)
        r.gait_period = c.gait_config.period
        r.inverse_weight = 1.0 / self.robot.weight
        r.foot_force_filter = c.foot_force_filter
        r.columns = self._ints(observation_columns(c))  # (observation terms,)
        r.weights = wp.array(c.rewards.values(), dtype=float, device=self.wp_device)  # (reward terms,)
        return r

    def _episodes(self) -> world_state.Episodes:
        """Zeroed episode bookkeeping, every array ``(world,)``."""
        n = self.num_worlds
        e = world_state.Episodes()
        e.time, e.return_so_far, e.last_return, e.last_distance = (self._zeros(n) for _ in range(4))
        e.count, e.length, e.last_length = (self._zeros(n, dtype=int) for _ in range(3))
        e.com_start, e.com_prev = self._zeros(n, dtype=wp.vec3), self._zeros(n, dtype=wp.vec3)
        e.gait_offset, e.gait_clock, e.height_start = self._zeros(n), self._zeros(n), self._zeros(n)
        e.gait_rate = self._ones(n)
        e.foot_force_seen = self._zeros(n, 2)  # (world, foot) the observed soil normal force [N]
        return e

    def _reset_noise(self) -> kernels.ResetNoise:
        c = self.config
        noise = kernels.ResetNoise()
        noise.seed, noise.angle, noise.rate = c.seed, c.reset_noise_rad, c.reset_noise_rad_s
        noise.random_phase = int(c.random_phase and c.reference == "gait")
        return noise

    def _pushes(self) -> kernels.Pushes:
        c, n = self.config, self.num_worlds
        p = kernels.Pushes()
        p.count, p.force, p.duration, p.earliest = c.pushes.count, c.pushes.force, c.pushes.duration, c.pushes.earliest
        p.slot = (c.episode_seconds - c.pushes.earliest) / max(c.pushes.count, 1)
        p.planar = int(c.root_joint == "planar")
        p.start = self._zeros(n, max(c.pushes.count, 1))  # (world, push) [s]
        p.vector = self._zeros(n, max(c.pushes.count, 1), dtype=wp.vec3)  # (world, push) [N]
        p.level = wp.full(n, 0.0 if c.pushes.curriculum_step > 0.0 else 1.0, dtype=float, device=self.wp_device)
        p.fall_window = c.pushes.fall_window
        p.curriculum_step = c.pushes.curriculum_step
        p.per_push = int(c.pushes.curriculum_unit == "push")
        p.spread = int(c.pushes.point == "com")
        p.control_dt = c.control_dt
        return p  # p.level: (world,) [-]

    def _assist(self) -> kernels.Assist:
        c, a = self.config.assist, kernels.Assist()
        a.roll_stiffness, a.roll_damping = c.roll_stiffness, c.roll_damping
        a.yaw_stiffness, a.yaw_damping = c.yaw_stiffness, c.yaw_damping
        a.lateral_stiffness, a.lateral_damping = c.lateral_stiffness, c.lateral_damping
        a.level = wp.full(self.num_worlds, 0.0 if c.enabled else 1.0, dtype=float, device=self.wp_device)
        return a  # a.level: (world,) [-], 1 without the aid

    def _commands(self) -> terms.Commands:
        c, n = self.config, self.num_worlds
        k = terms.Commands()
        k.seed, k.sigma = c.seed, c.command.sigma
        ranges = np.repeat([block.command.speed_range for block in self.blocks], self.block_worlds, axis=0)
        k.low = wp.array(ranges[:, 0], dtype=float, device=self.wp_device)  # (world,) [m/s]
        k.high = wp.array(ranges[:, 1], dtype=float, device=self.wp_device)  # (world,) [m/s]
        k.resample_steps = int(round(c.command.resample_s / c.control_dt))
        k.speed = self._zeros(n)  # (world,) [m/s]
        k.error = self._zeros(n)  # (world,) [m/s]
        return k

    def _control_buffers(self) -> world_state.ControlBuffers:
        n, joints = self.num_worlds, len(self.robot.joints)
        b = world_state.ControlBuffers()
        b.applied, b.previous = self._zeros(n, joints), self._zeros(n, joints)  # (world, joint) clamped actions
        b.q_ref, b.qd_ref = self._zeros(n, joints), self._zeros(n, joints)  # (world, joint) PD/reward reference
        b.foot_force = self._zeros(n, 2)  # (world, foot) mean soil normal force over a control step [N]
        b.effort = self._zeros(n)  # (world,) mean squared normalised torque over a control step
        b.foot_load = self._zeros(n, 2)  # (world, foot) soil normal force of the last physics step [N]
        b.airborne = self._zeros(n)  # (world,) share of the control step's physics steps with neither foot loaded
        b.joint_power = self._zeros(n, joints)  # (world, joint) mean |tau qd| over a control step [W]
        b.joint_speed_peak = self._zeros(n, joints)  # (world, joint) largest |qd| over a control step [rad/s]
        b.envelope_share = self._zeros(n)  # (world,) share of torques on the motor envelope over a control step
        b.clock_scale = self._ones(n)  # (world,) the clock action's factor on the gait clock's rate
        b.heel_margin = self._zeros(n)  # (world,) xi - x_heel at the control step's end [m]
        return b

    def _make_outputs(self):
        """The actions in, and the observations, rewards and flags out, of a step; their torch views."""
        n = self.num_worlds
        self.actions = self._zeros(n, self.action_dim)  # (world, action) the policy's actions as given
        self.obs, self.final_obs = self._zeros(n, self.obs_dim), self._zeros(n, self.obs_dim)  # (world, obs)
        self.terms = self._zeros(n, len(REWARD_TERMS))  # (world, term)
        self.reward = self._zeros(n)
        flags = (self._zeros(n, dtype=wp.bool) for _ in range(5))
        self.terminated, self.truncated, self.nonfinite, self.bad_action, self.ended = flags
        self.actions_t, self.obs_t = wp.to_torch(self.actions), wp.to_torch(self.obs)

    def _info(self) -> dict:
        """The step's ``info``: zero-copy torch views of the env's arrays (see the module docstring)."""
        view, e, b, k = wp.to_torch, self.episodes, self.buffers, self.commands
        return {
            "final_obs": view(self.final_obs),
            "reward_terms": {name: view(self.terms)[:, i] for i, name in enumerate(REWARD_TERMS)},
            "episode_return": view(e.last_return),
            "episode_length": view(e.last_length),
            "episode_distance_m": view(e.last_distance),
            "episode_time_s": view(e.time),
            "foot_force_n": view(b.foot_force),
            "airborne_share": view(b.airborne),
            "joint_power_w": view(b.joint_power),
            "joint_speed_peak_rad_s": view(b.joint_speed_peak),
            "envelope_share": view(b.envelope_share),
            "heel_margin_m": view(b.heel_margin),
            **{name: view(level) for name, level in self.curriculum_levels.items()},
            "command_m_s": view(k.speed),
            "command_error_m_s": view(k.error),
            "nonfinite": view(self.nonfinite),
            "bad_action": view(self.bad_action),
            "nonfinite_resets": torch.zeros((), dtype=torch.int64, device=self.device),
        }

    # ------------------------------------------------------------------ the step

    def _physics_step(self, substep: int):
        s0, s1 = self.state_0, self.state_1
        wp.launch(
            self._joint_kernels.joint_torques,
            self.num_worlds,
            inputs=[
                self.buffers,
                self.tables,
                self.joint_control,
                self.episodes,
                substep * self.config.physics_dt,
                1.0 / self.config.substeps,
                self.config.actuator.ramp_weight(substep * self.config.physics_dt, self.config.physics_dt),
                robot_state(s0),
                self.control.joint_f,
            ],
            device=self.wp_device,
        )
        s0.clear_forces()
        if self.terrain is not None:
            self.terrain.step(s0.body_q, s0.body_qd, self.model.body_com, s0.body_f, self.config.physics_dt)
            wp.launch(
                kernels.accumulate_foot_forces,
                self.num_worlds,
                inputs=[s0.body_f, self.tables, 1.0 / self.config.substeps, self.buffers],
                device=self.wp_device,
            )
        if self.pushes.count > 0:
            wp.launch(
                kernels.apply_pushes,
                self.num_worlds,
                inputs=[self.tables, self.pushes, self.episodes, substep * self.config.physics_dt, s0.body_f],
                device=self.wp_device,
            )
        if self.config.assist.enabled:
            wp.launch(
                kernels.apply_assist,
                self.num_worlds,
                inputs=[self.tables, self.assist, self.episodes, robot_state(s0), s0.body_f],
                device=self.wp_device,
            )
        if self.collision is not None:
            self.collision.collide(s0, self.contacts)
        self.solver.step(s0, s1, self.control, self.contacts, self.config.physics_dt)
        self.state_0, self.state_1 = s1, s0

    def _reset_ended(self):
        """Reset the robot and soil of every world flagged in ``self.ended`` and write its first observation."""
        d, n = self.wp_device, self.num_worlds
        s = self.state_0
        wp.launch(
            self._episode_kernels.reset_joints,
            n,
            inputs=[
                self.ended,
                self.tables,
                self.joint_control,
                self.commands,
                self.noise,
                self.pushes,
                self.episodes,
                self.initial_q,
                s.joint_q,
                s.joint_qd,
                self.buffers,
            ],
            device=d,
        )
        wp.launch(
            kernels.stand_on_ground,
            n,
            inputs=[self.ended, self.ground.shapes, self._root_x, self._root_y, self._root_z, s.joint_q],
            device=d,
        )
        newton.eval_fk(self.model, s.joint_q, s.joint_qd, s, mask=self.ended)
        if self.terrain is not None:
            self.terrain.reset(self.ended, s.body_q)
        wp.launch(
            self._episode_kernels.begin_episodes,
            n,
            inputs=[self.ended, *self._episode_inputs(s), self.obs],
            device=d,
        )

    def _episode_inputs(self, state: newton.State) -> list:
        """The arguments ``begin_episodes`` and ``finish_control_step`` share, in their order."""
        return [self.tables, self.rules, self.episodes, robot_state(state), self.buffers, self.commands]

    def _control_step(self):
        """Everything of one control step after the actions are in ``self.actions``: capturable as a graph."""
        d, n = self.wp_device, self.num_worlds
        wp.launch(
            self._joint_kernels.clamp_actions,
            n,
            inputs=[
                self.actions,
                wp.vec2(*self.config.clock_reach),
                wp.vec2(*self.config.clock_reverse),
                self.buffers,
                self.bad_action,
            ],
            device=d,
        )
        if self.terrain is not None:
            self.terrain.follow(self.state_0.body_q)
        for buffer in ("foot_force", "airborne", "effort", "joint_power", "joint_speed_peak", "envelope_share"):
            getattr(self.buffers, buffer).zero_()
        for substep in range(self.config.substeps):
            self._physics_step(substep)
        if self.config.substeps % 2 == 1:  # keep the state buffers where a replayed graph expects them
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0
        s = self.state_0
        wp.launch(
            self._episode_kernels.finish_control_step,
            n,
            inputs=[*self._episode_inputs(s), self.joint_control.gait],
            outputs=[self.obs, self.terms, self.reward, self.terminated, self.truncated, self.nonfinite],
            device=d,
        )
        wp.copy(self.final_obs, self.obs)
        c = self.config
        if c.pushes.count > 0 and c.pushes.curriculum_step > 0.0:
            wp.launch(
                kernels.advance_push_levels,
                n,
                inputs=[self.terminated, self.truncated, self.episodes, self.pushes],
                device=d,
            )
        if c.assist.enabled and c.assist.fade_step > 0.0:
            wp.launch(
                kernels.advance_curriculum_levels,
                n,
                inputs=[self.terminated, self.truncated, c.assist.fade_step, self.assist.level],
                device=d,
            )
        wp.launch(kernels.episode_ends, n, inputs=[self.terminated, self.truncated, self.ended], device=d)
        self._reset_ended()

    def step(self, actions: torch.Tensor):
        """Apply ``actions (world, joint)`` in [-1, 1] for one control step; see the module docstring."""
        if tuple(actions.shape) != (self.num_worlds, self.action_dim):
            raise ValueError(
                f"actions must have shape ({self.num_worlds}, {self.action_dim}), got {tuple(actions.shape)}"
            )
        self.actions_t.copy_(actions)
        self.version += 1
        with self._ordered_streams():
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._control_step()
                if self.wp_device.is_cuda and wp.is_mempool_enabled(self.wp_device):
                    with wp.ScopedCapture(self.wp_device) as capture:  # records the next steps, runs nothing
                        self._control_step()
                    self._graph = capture.graph
        self.info["nonfinite_resets"] += wp.to_torch(self.nonfinite).sum()
        flags = wp.to_torch(self.terminated), wp.to_torch(self.truncated)
        return self.obs_t, wp.to_torch(self.reward), *flags, self.info

    def reset(self, seed: int | None = None, mask: torch.Tensor | None = None):
        """Reset all worlds, or those where ``mask (world,)`` is True; returns ``(obs, info)``.

        ``seed`` re-seeds the reset noise and the commands (episode counters restart, so the same seed gives the
        same run).
        """
        if seed is not None:
            self.config = dataclasses.replace(self.config, seed=seed)
            self.noise.seed = self.commands.seed = seed
            self.episodes.count.zero_()
            self._graph = None  # the seed is baked into a captured graph
        self.version += 1
        ended = wp.to_torch(self.ended)
        ended.copy_(torch.ones_like(ended) if mask is None else mask.to(device=self.device, dtype=torch.bool))
        with self._ordered_streams():
            self._reset_ended()
        return self.obs_t, self.info

    def snapshot(self) -> Snapshot:
        """A read-only host copy of the robots and the soil now (see :mod:`warpbiped.env.snapshot`)."""
        return Snapshot(self)

    def viewer_state(self) -> newton.State:
        """Newton's state of the current step, for a Newton viewer's ``log_state`` (it reads, never writes it)."""
        return self.state_0

    @property
    def curriculum_levels(self) -> dict[str, wp.array]:
        """Each curriculum's per-world levels ``(world,)`` by their ``info`` name: the pushes' and the aid's fade."""
        return {"push_level": self.pushes.level, "assist_level": self.assist.level}

    def curriculum_state(self) -> dict[str, torch.Tensor]:
        """What a training checkpoint keeps of the env, so that a resumed run goes on where it stopped: the
        curricula's levels ``push_level`` and ``assist_level``, ``(world,)`` each (copies)."""
        return {name: wp.to_torch(level).clone() for name, level in self.curriculum_levels.items()}

    def load_curriculum_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`curriculum_state` (before the first reset: the coming pushes take these levels); a level
        missing from ``state`` stays; a ValueError names a level array of another shape."""
        for name, target in self.curriculum_levels.items():
            if name not in state:
                continue
            level = torch.as_tensor(state[name], dtype=torch.float32)
            if tuple(level.shape) != (self.num_worlds,):
                raise ValueError(f"{name} of shape {tuple(level.shape)} does not fit {self.num_worlds} worlds")
            wp.to_torch(target).copy_(level)

    def set_command_range(self, low: float, high: float) -> None:
        """Command speeds in [``low``, ``high``] m/s from the next control step on, within the running episodes (a
        step of the command, e.g. 1.0 then 1.5 m/s): each draw keeps its uniform number u, v_cmd = low + (high - low)
        u, in every world. ``config.command.speed_range`` (and each block's) follows; a ValueError names a range outside
        ±MAX_COMMAND_SPEED."""
        command = dataclasses.replace(self.config.command, speed_range=(float(low), float(high)))  # validates
        self.config = dataclasses.replace(self.config, command=command)
        self.blocks = tuple(dataclasses.replace(block, command=command) for block in self.blocks)
        self.commands.low.fill_(command.speed_range[0])
        self.commands.high.fill_(command.speed_range[1])

    def push_schedule(self) -> np.ndarray:
        """The pushes of each world's current episode: ``(world, push, 4)`` rows of start time [s] and force
        (x, y, z) [N] (copied to the host)."""
        if self.pushes.count == 0:
            return np.zeros((self.num_worlds, 0, 4))
        return np.concatenate((self.pushes.start.numpy()[..., None], self.pushes.vector.numpy()), axis=-1)

    @contextlib.contextmanager
    def _ordered_streams(self):
        """On CUDA, Warp's stream waits for torch's current stream on entry, and torch's for Warp's on exit."""
        if not self.wp_device.is_cuda:
            yield
            return
        torch_stream = wp.stream_from_torch(torch.cuda.current_stream(self.device))
        warp_stream = wp.get_stream(self.wp_device)
        warp_stream.wait_stream(torch_stream)
        yield
        torch_stream.wait_stream(warp_stream)

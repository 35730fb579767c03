"""What one push does to a walking policy: each world walks at --command m/s on soft flat soil and is pushed once,
--force N for the push's duration, forwards or backwards (random), at a uniform time after --after s. Of the pushes
that began at least 1.5 s before their episode's end (a push later than that has no time to fell the robot), prints
per direction the falls, when they came after the push began, the slowest forward speed and the largest pelvis pitch
after it, the falls by the reference gait's step phase at the push's start (its double support, then each third of
the swing), and per action, over the control steps in the 0.4 s after the push: the mean action, the shares at which
the joint drives at its peak torque, at which the action is at its bound, and at which it is at its bound and the
joint's torque has the other sign (the reference's joint PD overrules the residual); a clock action has the first
and the third (CPU by default). ``--plot FILE`` draws, against the time since the push began, the medians of the forward
speed of the centre of mass, the pelvis pitch, the margin of the extrapolated centre of mass behind the rear heel,
and the number of worlds still up, for the backward pushes that fell the robot, those it walked through, and the
forward pushes.

    python benchmarks/push_response.py --checkpoint docs/results/runs/ppo_command_bound_seed0/checkpoint.pt \\
        --force 80 --worlds 64 --seconds 8 --after 3 --plot push_traces.png
    python benchmarks/push_response.py --checkpoint CHECKPOINT --set env.pushes.point=com   # at the centre of mass
"""

import argparse
import dataclasses
import warnings

import numpy as np
import torch
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.env.snapshot import rotate
from warpbiped.robot import RobotConfig
from warpbiped.train.algorithms import load_policy
from warpbiped.train.config import apply_overrides

TRACE_WINDOW = (-0.2, 1.5)
"""Time window [s] of the traces around each push's start."""

AT_LIMIT = 0.95
"""A joint is at its peak torque when |τ| ≥ this share of τ_peak, an action at its bound when |a| ≥ this."""

LIMIT_WINDOW_S = 0.4
"""The time [s] after a push's start over which the shares at the limits are counted."""

MEDIAN_WORLDS = 5
"""The plot draws a group's medians while at least this many of its worlds are up."""

SWING_THIRDS = 3
"""The swing of a step is split into this many equal parts for the falls by step phase."""

PHASE_LABELS = ("double support", *(f"swing {j + 1}/{SWING_THIRDS}" for j in range(SWING_THIRDS)))
"""The step phases' names, in the order of :func:`phase_edges`."""


def pelvis_pitch(env: BipedEnv, body_q: np.ndarray) -> np.ndarray:
    """Each world's pelvis pitch atan2(up_x, up_z) [deg] (+: leaning forward), ``(world,)``."""
    pose = body_q[env.layout.pelvis_body]  # (world, 7)
    up = rotate(pose[:, 3:], np.array([0.0, 0.0, 1.0]))
    return np.degrees(np.arctan2(up[:, 0], up[:, 2]))


@dataclasses.dataclass
class PushResponse:
    """What one push per world did, ``(world,)`` arrays unless said otherwise."""

    config: EnvConfig
    """The env the worlds walked in."""
    start: np.ndarray
    """The push's start [s]."""
    direction: np.ndarray
    """+1 forwards, -1 backwards."""
    fell_after: np.ndarray
    """The fall's time after the push's start [s] (NaN: no fall)."""
    slowest: np.ndarray
    """From the push's start to the fall or the end, the slowest forward speed [m/s] ..."""
    pitch_peak: np.ndarray
    """... and the pelvis pitch farthest from upright [deg], signed."""
    step_phase: np.ndarray
    """The reference gait's step phase when the push began, in [0, 1): 0 starts a step's double support, the swing
    runs from ``double_support`` to 1."""
    traces: dict[str, np.ndarray]
    """Each control step of each world, NaN from the step a world fell in on, ``(step, world)`` each: ``speed``, the
    centre of mass's forward speed over the step [m/s], and at the step's end ``margin``, the extrapolated centre
    of mass ξ ahead of the rear heel (``info["heel_margin_m"]``: < 0, ξ lies behind both feet and only a step back
    stops the fall) [m], and ``pitch``, the pelvis pitch [deg]; ``at_peak`` ``(step, world, joint)``, 1 where the
    step's last physics substep drove the joint at its peak torque (|τ| ≥ :data:`AT_LIMIT` τ_peak), else 0;
    ``at_bound`` ``(step, world, action)``, 1 where the step's action was at its bound (|a| ≥ :data:`AT_LIMIT`);
    ``overruled`` ``(step, world, joint)``, 1 where the joint's action was at its bound and its torque of the other
    sign, the joint PD outweighing the residual a τ_peak; and ``action`` ``(step, world, action)``, the action in
    [-1, 1]."""


def one_push_config(
    checkpoint: str, force: float, command: float, seconds: float, after: float, assignments=()
) -> EnvConfig:
    """The checkpoint's soft flat env (:func:`soft_flat_config`) with one push per world of ``force`` [N] at a
    uniform time after ``after`` [s] and no push curriculum, changed by ``assignments`` (``env.FIELD=VALUE``)."""
    config = soft_flat_config(checkpoint, command, seconds, seed=5)
    config = dataclasses.replace(
        config, pushes=dataclasses.replace(config.pushes, count=1, force=force, earliest=after, curriculum_step=0.0)
    )
    return apply_overrides({"env": config}, list(assignments))["env"]


def step_phase(env: BipedEnv) -> np.ndarray:
    """Each world's reference gait step phase at its gait clock, in [0, 1) (see :attr:`PushResponse.step_phase`),
    ``(world,)``."""
    step_duration = env.config.gait_config.step_duration
    return (env.episodes.gait_clock.numpy() % step_duration) / step_duration


def phase_at_push(phase: np.ndarray, start: np.ndarray, t: float, env: BipedEnv) -> np.ndarray:
    """``phase`` ``(world,)`` with :func:`step_phase` where the push (at ``start`` [s]) began within the control step
    that ended at ``t`` [s], taken at the clock that step ended at."""
    return np.where((t - env.control_dt < start) & (start <= t), step_phase(env), phase)


def counted_pushes(start: np.ndarray, seconds: float, dt: float) -> np.ndarray:
    """The pushes counted, ``(world,)``: those whose episode of ``seconds`` outlasts the push's start ``start`` [s]
    by the traces' window (and so by :data:`LIMIT_WINDOW_S`: the limit shares' steps are all recorded)."""
    return start + TRACE_WINDOW[1] <= seconds - dt


def push_response(
    checkpoint: str, force: float, command: float, worlds: int, seconds: float, after: float, device, assignments=()
) -> PushResponse:
    """Walk ``worlds`` worlds of :func:`one_push_config` with one push each, and record what it did."""
    config = one_push_config(checkpoint, force, command, seconds, after, assignments)
    env = BipedEnv(worlds, device, config)
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, info = env.reset()
    schedule = env.push_schedule()[:, 0]  # (world, 4): start [s], force (x, y, z) [N]
    start, direction = schedule[:, 0], np.sign(schedule[:, 1])
    walking = np.ones(worlds, dtype=bool)
    fell_after = np.full(worlds, np.nan)
    slowest = np.full(worlds, np.inf)
    pitch_peak = np.zeros(worlds)
    steps = round(seconds / env.control_dt) - 1  # the last step truncates every episode
    phase = np.zeros(worlds)
    traces = {name: np.full((steps, worlds), np.nan) for name in ("speed", "margin", "pitch")}
    peak = np.asarray(config.actuator.peak_torques(RobotConfig(name=config.robot)))  # (joint,) [N·m]
    for name, columns in (
        ("at_peak", len(peak)),
        ("overruled", len(peak)),
        ("at_bound", env.action_dim),
        ("action", env.action_dim),
    ):
        traces[name] = np.full((steps, worlds, columns), np.nan)
    for step in range(steps):
        with torch.no_grad():
            action = policy(obs).clamp(-1.0, 1.0)
            obs, _, terminated, _, info = env.step(action)
        fell = walking & terminated.cpu().numpy()
        up = walking & ~fell  # a world that fell in this step has been reset to its next episode's start
        action = action.cpu().numpy()  # (world, action)
        torque = env.control.joint_f.numpy()[env.indices.joint_dofs]  # (world, joint) [N·m]
        at_bound = np.abs(action) >= AT_LIMIT
        overruled = at_bound[:, : len(peak)] & (np.sign(torque) == -np.sign(action[:, : len(peak)]))
        speed = (info["command_error_m_s"] + info["command_m_s"]).cpu().numpy()  # v_x [m/s]
        pitch = pelvis_pitch(env, env.snapshot().body_q)
        for name, value in (
            ("speed", speed),
            ("margin", info["heel_margin_m"].cpu().numpy()),
            ("pitch", pitch),
            ("at_peak", np.abs(torque) >= AT_LIMIT * peak),
            ("at_bound", at_bound),
            ("overruled", overruled),
            ("action", action),
        ):
            traces[name][step] = np.where(up if np.ndim(value) == 1 else up[:, None], value, np.nan)
        t = (step + 1) * env.control_dt
        phase = phase_at_push(phase, start, t, env)
        pushed = walking & (t >= start)
        slowest = np.where(pushed, np.minimum(slowest, speed), slowest)
        pitch_peak = np.where(pushed & up & (np.abs(pitch) > np.abs(pitch_peak)), pitch, pitch_peak)
        fell_after = np.where(fell, t - start, fell_after)
        walking = up
    return PushResponse(config, start, direction, fell_after, slowest, pitch_peak, phase, traces)


def around_push(
    traces: dict[str, np.ndarray], start: np.ndarray, dt: float, extra: dict[str, np.ndarray] | None = None
) -> tuple[np.ndarray, dict]:
    """The traces ``speed``, ``margin`` and ``pitch`` (:attr:`PushResponse.traces`) and each ``extra`` ``(step,
    world)`` trace over :data:`TRACE_WINDOW` around each world's push start: times since the start [s] ``(k,)``, at
    the end of each control step, and per trace ``(k, world)``."""
    series = {name: traces[name] for name in ("speed", "margin", "pitch")} | (extra or {})
    lags = np.arange(round(TRACE_WINDOW[0] / dt), round(TRACE_WINDOW[1] / dt) + 1)
    rows = np.round(start / dt).astype(int)[None, :] + lags[:, None] - 1  # (k, world): the step ending at each lag
    inside = (rows >= 0) & (rows < len(traces["speed"]))
    columns = np.broadcast_to(np.arange(len(start)), rows.shape)
    aligned = {
        name: np.where(inside, values[np.clip(rows, 0, len(values) - 1), columns], np.nan)
        for name, values in series.items()
    }
    return lags * dt, aligned


def plot(times: np.ndarray, aligned: dict, groups: dict[str, np.ndarray], force: float, duration: float, path: str):
    """Per group of worlds, the median (and the quartiles, shaded) of each aligned trace against the time since the
    push began, while :data:`MEDIAN_WORLDS` of the group are up, and the number up; the push's duration shaded
    grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("speed", "centre of mass\nforward speed [m/s]"),
        ("pitch", "pelvis pitch [deg]\n(+ forwards)"),
        ("margin", "ξ − rear heel [m]\n(< 0: must step back)"),
    )
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(8, 9), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    up = {group: np.isfinite(aligned["speed"][:, mine]).sum(axis=1) for group, mine in groups.items()}  # (k,) each
    for (group, mine), color in zip(groups.items(), colors):
        if mine.any():
            axes[-1].plot(times, up[group], color=color)
    axes[-1].set_ylabel("worlds still up")
    axes[-1].grid(alpha=0.3)
    for (name, label), ax in zip(panels, axes):
        for (group, mine), color in zip(groups.items(), colors):
            if not mine.any():
                continue
            values = np.where(up[group][:, None] >= MEDIAN_WORLDS, aligned[name][:, mine], np.nan)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # lags after every world of the group fell
                low, median, high = np.nanpercentile(values, [25, 50, 75], axis=1)
            ax.plot(times, median, color=color, label=f"{group} ({int(mine.sum())})")
            ax.fill_between(times, low, high, color=color, alpha=0.15, lw=0)
        ax.axvspan(0.0, duration, color="0.85", lw=0)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"one push of {force:g} N (grey), medians and quartiles of the worlds still up")
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time since the push began [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def phase_edges(double_support: float) -> np.ndarray:
    """Edges of the step phases the falls are counted in: [0, double_support), then :data:`SWING_THIRDS` equal parts
    of [double_support, 1]."""
    return np.concatenate([[0.0], np.linspace(double_support, 1.0, SWING_THIRDS + 1)])


def falls_by_phase(step_phase: np.ndarray, fell: np.ndarray, mine: np.ndarray, double_support: float) -> str:
    """Per step phase, "PHASE k of n": of the n worlds of ``mine`` whose push began in that phase, k fell."""
    part = np.digitize(step_phase, phase_edges(double_support)[1:-1])  # (world,): 0 double support, then the swing
    return ", ".join(
        f"{label} {int((fell & mine & (part == k)).sum())} of {int((mine & (part == k)).sum())}"
        for k, label in enumerate(PHASE_LABELS)
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--force", type=float, default=80.0, help="push force [N] (default 80)")
    parser.add_argument("--command", type=float, default=1.0, help="commanded speed [m/s] (default 1.0)")
    parser.add_argument("--worlds", type=int, default=12)
    parser.add_argument("--seconds", type=float, default=8.0, help="episode length [s] (default 8)")
    parser.add_argument("--after", type=float, default=3.0, help="earliest push start [s] (default 3)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--plot", help="image file of the traces around the push (see above)")
    parser.add_argument("--set", action="append", default=[], metavar="env.FIELD=VALUE", help="change the env")
    args = parser.parse_args()
    if not 0.0 <= args.after < args.seconds - TRACE_WINDOW[1]:
        parser.error(
            f"--after {args.after!r} must be in [0, --seconds - {TRACE_WINDOW[1]:g} s = "
            f"{args.seconds - TRACE_WINDOW[1]:g} s): a push is counted once its episode outlasts it by "
            f"{TRACE_WINDOW[1]:g} s"
        )
    try:
        response = push_response(
            args.checkpoint, args.force, args.command, args.worlds, args.seconds, args.after, args.device, args.set
        )
    except (FileNotFoundError, ValueError) as error:  # a missing checkpoint, a bad --set
        parser.error(str(error))
    r, dt = response, response.config.control_dt
    counted = counted_pushes(r.start, args.seconds, dt)
    print(
        f"{int(counted.sum())} of {args.worlds} pushes began at least {TRACE_WINDOW[1]:g} s before their episode's "
        "end; the others are left out"
    )
    fell = np.isfinite(r.fell_after)
    for sign, name in ((-1.0, "backwards"), (1.0, "forwards")):
        mine = counted & (r.direction == sign)
        if not mine.any():
            continue
        times = r.fell_after[fell & mine]
        when = f", {times.min():.2f} to {times.max():.2f} s after it began" if times.size else ""
        print(
            f"{name}: {int(mine.sum())} pushed of {args.force:g} N, {times.size} fell{when}; slowest forward "
            f"speed {np.median(r.slowest[mine]):.2f} m/s (median), pelvis pitch peak "
            f"{np.median(r.pitch_peak[mine]):.0f} deg (median; + forwards)"
        )
        cells = falls_by_phase(r.step_phase, fell, mine, r.config.gait_config.double_support)
        print(f"  fell by the gait's step phase at the push's start: {cells}")
    groups = {
        "backwards, fell": counted & (r.direction < 0) & fell,
        "backwards, walked on": counted & (r.direction < 0) & ~fell,
        "forwards": counted & (r.direction > 0),
    }
    lags = np.arange(round(LIMIT_WINDOW_S / dt))
    summaries = (
        ("action", "mean action"),
        ("at_peak", "at peak torque"),
        ("at_bound", "action at its bound"),
        ("overruled", "action at its bound, overruled"),
    )
    for group, mine in groups.items():
        if not mine.any():
            continue
        rows = np.round(r.start[mine] / dt).astype(int)[:, None] + lags  # (world, lag): the steps after the push
        print(f"{group}: over the control steps in the {LIMIT_WINDOW_S:g} s after the push")
        for trace, label in summaries:
            means = np.nanmean(r.traces[trace][rows, np.flatnonzero(mine)[:, None]], axis=(0, 1))  # (column,)
            cells = ", ".join(f"{name} {value:.2f}" for name, value in zip(r.config.action_names, means))
            print(f"  {label}: {cells}")
    if args.plot:
        times, aligned = around_push(r.traces, r.start, dt)
        plot(times, aligned, groups, args.force, r.config.pushes.duration, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()

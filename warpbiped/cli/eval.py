"""``warpbiped eval``: randomised episodes of a controller on each condition, metrics, plots, and optionally a USD
file and a video of the run (:mod:`warpbiped.frontends.evaluate`).

The env's randomisation flags (seed, reset noise, gait phase, pushes) are shorthands of ``--set env.FIELD=VALUE``
(:data:`ENV_FLAGS`). Unless set, those fields take :class:`~warpbiped.env.EnvConfig`'s defaults, also for a
checkpoint trained with others, so that every controller meets the same episodes. Each condition's line of progress
(its episodes, wall time and fall rate) goes to stderr as it ends; the table to stdout at the end.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time

from warpbiped.cli.common import (
    EnvFlag,
    add_controller_arguments,
    add_env_flags,
    add_set_argument,
    check_env_flags,
    check_numbers,
    controller,
    default_device,
    env_flag_names,
    env_flag_overrides,
    naming_flags,
    soil_help,
)
from warpbiped.env import BipedEnv, EnvConfig, check_blocks, check_gait_speeds
from warpbiped.env.memory import check_env_fits
from warpbiped.frontends.evaluate import (
    Condition,
    conditions,
    controller_env_config,
    evaluate,
    evaluate_blocks,
    format_table,
    write_report,
    zero_policy,
)
from warpbiped.frontends.usd_export import UsdRecorder, check_usd_path, check_worlds
from warpbiped.frontends.video import VideoRecorder, check_video
from warpbiped.paths import check_output_folder
from warpbiped.robot import RobotConfig
from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import check_trained_robot
from warpbiped.train.config import apply_overrides

RATE_NOISE_PER_RAD = EnvConfig.reset_noise_rad_s / EnvConfig.reset_noise_rad
"""``--reset-noise`` given alone scales the rate noise with it by the defaults' ratio [1/s]."""
ENV_FLAGS = (
    EnvFlag("--seed", "seed", int, rule="non_negative"),
    EnvFlag("--reset-noise", "reset_noise_rad", float, rule="non_negative"),
    EnvFlag(
        "--reset-rate-noise",
        "reset_noise_rad_s",
        float,
        rule="non_negative",
        help_note=f"(with --reset-noise alone: {RATE_NOISE_PER_RAD:g} x that)",
    ),
    EnvFlag("--fixed-phase", "random_phase", switch=False),
    EnvFlag("--push", "pushes.count", int, rule="non_negative"),
    EnvFlag("--push-force", "pushes.force", float, rule="non_negative"),
    EnvFlag("--push-duration", "pushes.duration", float, rule="positive"),
    EnvFlag("--push-earliest", "pushes.earliest", float, rule="non_negative"),
    EnvFlag("--push-point", "pushes.point"),
)
"""The eval's shorthands of ``--set env.FIELD=VALUE``."""
EVALUATED_FIELDS = ("seed", "reset_noise_rad", "reset_noise_rad_s", "random_phase", "pushes")
"""The env fields every evaluation starts from at :class:`~warpbiped.env.EnvConfig`'s defaults."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_controller_arguments(parser)
    parser.add_argument(
        "--soil",
        nargs="+",
        default=["soft"],
        help=f"one or more soils, a row each: {soil_help()}, rigid, random (drawn per world; default soft)",
    )
    parser.add_argument(
        "--ground",
        nargs="+",
        metavar="GROUND",
        help="one or more grounds, rows each for every soil: flat, slope:DEG, rough:AMPLITUDE:WAVELENGTH (m), or "
        "random (one drawn per world from env.ground_ranges; SCM soil only) (default: the env's, flat for the "
        "reference)",
    )
    parser.add_argument(
        "--command",
        nargs="+",
        type=float,
        metavar="M_S",
        help="one or more commanded forward speeds [m/s] in [-3, 3], a row each for every soil and ground "
        "(default: the env's commands, env.command)",
    )
    parser.add_argument("--episodes", type=int, default=4, help="episodes per condition, one per world (default 4)")
    parser.add_argument(
        "--batch",
        action="store_true",
        help="run every condition at once, in one env of episodes x conditions worlds (not with rigid ground, --usd "
        "or --video), for the GPU, where a few hundred worlds leave it mostly idle; the episodes' random draws differ "
        "from one env per condition",
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="episode length [s] (default 20)")
    add_env_flags(parser, ENV_FLAGS)
    parser.add_argument(
        "--success-distance",
        type=float,
        default=25.0,
        help="distance [m] an episode must walk to count as a success (default 25)",
    )
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    parser.add_argument("--out", default="out/eval", help="folder for metrics.json, episodes.csv and SOIL/*.png")
    add_set_argument(parser, "env.actuator.model=ideal, env.terrain.earth_pressure=false")
    parser.add_argument("--usd", help="also write the run to this USD file (.usdc or .usd streamed, .usda; one soil)")
    parser.add_argument(
        "--worlds", type=_world_list, default=(0,), help="worlds to write to --usd, e.g. 0,3 (default 0)"
    )
    parser.add_argument(
        "--fps", type=float, help="--usd frames per second, a whole fraction of the 50 Hz control rate (default 50)"
    )
    parser.add_argument("--video", help="also write a video of world 0 to this file (.gif, or .mp4 with ffmpeg)")
    parser.add_argument(
        "--video-fps",
        type=float,
        default=25.0,
        help="--video frames per second, a whole fraction of the 50 Hz control rate (default 25)",
    )
    parser.add_argument(
        "--video-view", default="side", help="--video picture: side (default) or side+3d (adds a 3/4 view)"
    )


def _world_list(text: str) -> tuple[int, ...]:
    """``"0,3"`` -> ``(0, 3)``."""
    try:
        return tuple(int(w) for w in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of world indices") from None


def _check_outputs(args, evaluated: list[Condition]):
    """Every output path and the recorded worlds, before any env is built; the USD file's path (or None)."""
    if (args.usd or args.video) and len(evaluated) > 1:
        names = " ".join(condition.name for condition in evaluated)
        raise ValueError(f"--usd and --video record one condition (soil, ground, command), got {names}")
    if args.batch and (args.usd or args.video):
        raise ValueError("--batch runs the conditions together; --usd and --video record one condition alone")
    usd = None
    if args.usd:
        usd = check_usd_path(args.usd, "--usd")
        check_worlds(args.worlds, args.episodes)
    if args.video:
        check_video(args.video, args.video_view)
    check_output_folder(args.out, "--out")
    return usd


def _run_condition(args, chosen: str, condition: Condition, config: EnvConfig, device: str, policy, usd):
    """One condition: its env, its episodes and the recordings asked for; (result, rows, {file: frames})."""
    env = BipedEnv(args.episodes, device, config)
    policy = zero_policy(env) if chosen == "reference" else policy
    title = f"{chosen}, {condition.name}"
    recorders = {}
    if usd:
        recorders[usd] = UsdRecorder(usd, env, args.worlds, args.fps)
    if args.video:
        recorders[args.video] = VideoRecorder(args.video, env, args.video_fps, args.video_view, title=title)
    with contextlib.ExitStack() as files:  # the video is written first, then the USD file
        for recorder in recorders.values():
            files.enter_context(recorder)
        callbacks = [recorder.record_frame for recorder in recorders.values()]
        on_frame = (lambda *a: [callback(*a) for callback in callbacks]) if callbacks else None
        result, rows = evaluate(
            env, policy, args.seconds, f"{args.out}/{condition.name}", title, on_frame, args.success_distance
        )
    return result, rows, {path: recorder.frames for path, recorder in recorders.items()}


def _run_batch(args, chosen: str, evaluated: list[Condition], configs: list[EnvConfig], device: str, policy):
    """Every condition at once, a block of ``--episodes`` worlds each; [(result, rows)] per condition. Prints the
    batch's wall time (stderr)."""
    start = time.perf_counter()
    env = BipedEnv(args.episodes * len(configs), device, configs[0], blocks=tuple(configs))
    policy = zero_policy(env) if chosen == "reference" else policy
    out_dirs = [f"{args.out}/{condition.name}" for condition in evaluated]
    titles = [f"{chosen}, {condition.name}" for condition in evaluated]
    runs = evaluate_blocks(env, policy, args.seconds, out_dirs, titles, success_distance=args.success_distance)
    took = time.perf_counter() - start
    print(f"{len(configs)} conditions x {args.episodes} episodes at once in {took:.1f} s", file=sys.stderr, flush=True)
    return runs


def _runs(args, chosen: str, evaluated: list[Condition], configs: list[EnvConfig], device: str, policy, usd):
    """(result, rows, {file: frames}, how long it took) of each condition as it ends: one env per condition, or
    with ``--batch`` all in one (:func:`_run_batch`)."""
    if args.batch:
        for result, rows in _run_batch(args, chosen, evaluated, configs, device, policy):
            yield result, rows, {}, "the batch"
        return
    for condition, config in zip(evaluated, configs):
        start = time.perf_counter()
        result, rows, files = _run_condition(args, chosen, condition, config, device, policy, usd)
        yield result, rows, files, f"{time.perf_counter() - start:.1f} s"


def evaluated_env(args, base: EnvConfig) -> EnvConfig:
    """The env of every condition before its own changes: ``base`` (the controller's) with
    :data:`EVALUATED_FIELDS` at their defaults, the episode length ``--seconds``, then the flags' and ``--set``'s
    assignments."""
    defaults = {name: getattr(EnvConfig(), name) for name in EVALUATED_FIELDS}
    assignments = env_flag_overrides(args, ENV_FLAGS)
    if args.reset_noise is not None and args.reset_rate_noise is None:
        assignments.append(f"env.reset_noise_rad_s={RATE_NOISE_PER_RAD * args.reset_noise}")
    with naming_flags({"episode_seconds": "--seconds", **env_flag_names(ENV_FLAGS)}):
        base = dataclasses.replace(base, episode_seconds=args.seconds, **defaults)
        return apply_overrides({"env": base}, assignments + args.set)["env"]


def _settings(args, chosen: str, base: EnvConfig) -> dict:
    """The run's settings, as ``metrics.json`` records them."""
    return {
        "controller": chosen,
        "checkpoint": args.checkpoint,
        "episodes": args.episodes,
        "seconds": args.seconds,
        "seed": base.seed,
        "reset_noise_rad": base.reset_noise_rad,
        "reset_noise_rad_s": base.reset_noise_rad_s,
        "random_phase": base.random_phase,
        "pushes": dataclasses.asdict(base.pushes),
        "success_distance_m": args.success_distance,
        "grounds": args.ground,
        "commands_m_s": args.command,
        "set": args.set,
    }


def run(args) -> None:
    check_numbers(args, ("episodes", "seconds", "success_distance", "fps", "video_fps"))
    check_env_flags(args, ENV_FLAGS)
    evaluated = conditions(args.soil, args.ground, args.command)
    chosen = controller(args)
    usd = _check_outputs(args, evaluated)
    device = default_device(args.device)
    trained = controller_env_config(chosen, args.checkpoint)
    policy = load_policy(args.checkpoint, device) if chosen == "policy" else None
    base = evaluated_env(args, trained)
    if chosen == "policy":
        check_trained_robot(args.checkpoint, trained.robot, base.robot)
    with naming_flags({"ground": "--ground", "ground_ranges.enabled": "--ground random", "speed_range": "--command"}):
        configs = [condition.env_config(base) for condition in evaluated]  # all validated before any run
    if args.batch:
        check_blocks(configs[0], tuple(configs), args.episodes * len(configs))
    for config in configs:
        check_gait_speeds(config, RobotConfig(name=config.robot))
        check_env_fits(config, args.episodes * (len(configs) if args.batch else 1), device, "--episodes")
    results, rows, written = {}, [], {}
    runs = _runs(args, chosen, evaluated, configs, device, policy, usd)
    for number, (condition, (result, condition_rows, files, took)) in enumerate(zip(evaluated, runs), 1):
        print(
            f"[{number}/{len(evaluated)}] {condition.name}: {args.episodes} episodes of {args.seconds:g} s in"
            f" {took}, fall rate {result['fall_rate']:.2f}",
            file=sys.stderr,
            flush=True,
        )
        results[condition.name] = {"condition": dataclasses.asdict(condition), **result}
        rows += [{"condition": condition.name, **row} for row in condition_rows]
        written |= files
    write_report(args.out, _settings(args, chosen, base), results, rows)
    print(format_table(results))
    print(
        f"wrote {args.out}/metrics.json, episodes.csv and per condition foot_forces.png, sinkage.png, distances.png,"
        " snapshots.png"
    )
    for path, frames in written.items():
        print(f"wrote {path} ({frames} frames)")

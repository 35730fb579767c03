"""The ``warpbiped`` command line: ``train``, ``eval``, ``play``, ``export`` and ``bevameter``."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import signal
import sys

from warpbiped.paths import PLOT_SUFFIXES, check_output_file, check_output_folder, json_text

SOIL_OVERRIDES = {
    "kphi": "k_phi",
    "kc": "k_c",
    "n": "n",
    "cohesion": "cohesion",
    "friction": "friction_deg",
    "janosi": "janosi",
    "elastic": "elastic",
    "damping": "damping",
    "repose": "repose_deg",
    "gamma": "unit_weight",
}
"""The bevameter's short flags for the SoilParams fields they override (``--kphi 1e5`` sets ``k_phi``)."""


def _soil_help() -> str:
    """The soils every ``--soil`` takes, for its help: the presets' names and the changed-preset form."""
    from warpbiped.soil import SOIL_PRESETS

    return ", ".join(SOIL_PRESETS) + ", PRESET:FIELD=VALUE,... (a preset changed, e.g. soft:k_phi=1e5,n=1.0)"


def _add_bevameter(sub):
    from warpbiped.soil import SoilParams
    from warpbiped.terrain import SOIL_LAWS, TerrainConfig
    from warpbiped.values import field_docs

    parser = sub.add_parser("bevameter", help="virtual plate tests on the SCM soil (prints one JSON line)")
    tests = parser.add_subparsers(dest="test", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--soil", default="soft", help=f"{_soil_help()} (default soft)")
    docs = field_docs(SoilParams)
    for flag, field in SOIL_OVERRIDES.items():
        common.add_argument(f"--{flag}", type=float, help=f"override the preset's {field}: {docs[field]}")
    common.add_argument("--bulldozing", action="store_true", default=None, help=docs["bulldozing"])
    law_help = field_docs(TerrainConfig)["soil_law"]
    common.add_argument("--soil-law", choices=tuple(SOIL_LAWS), default=TerrainConfig.soil_law, help=law_help)
    common.add_argument("--plate", nargs=2, type=float, metavar=("LX", "LY"), required=True, help="plate size [m]")
    common.add_argument("--grid", type=float, default=0.01, help="node spacing [m] (default 0.01)")
    common.add_argument("--dt", type=float, default=1e-3, help="time step [s] (default 1e-3)")
    common.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's)")
    common.add_argument("--csv", help="write the time series to this CSV file")
    common.add_argument("--plot", help="write the test's curve to this PNG file")

    p = tests.add_parser("sinkage", parents=[common], help="push the plate in at a constant slow speed")
    p.add_argument("--speed", type=float, default=0.01, help="push speed [m/s] (default 0.01)")
    p.add_argument("--depth", type=float, default=0.1, help="final sinkage [m] (default 0.1)")
    p = tests.add_parser("load", parents=[common], help="ramp a weight slowly onto a free plate")
    p.add_argument("--mass", type=float, required=True, help="mass whose weight loads the plate [kg]")
    p.add_argument("--ramp", type=float, default=2.0, help="ramp time [s] (default 2)")
    earth_help = "add the passive earth pressure on the sunk plate's leading face (the formula is the sole's alone)"
    p = tests.add_parser("shear", parents=[common], help="drag the plate under a normal pressure")
    p.add_argument("--pressure", type=float, required=True, help="normal pressure [Pa]")
    p.add_argument("--speed", type=float, default=0.01, help="drag speed [m/s] (default 0.01)")
    p.add_argument("--distance", type=float, help="drag distance [m], at most LX (default LX)")
    p.add_argument("--earth-pressure", action="store_true", help=earth_help)
    p = tests.add_parser("hold", parents=[common], help="load a free plate, push it sideways (a fraction of its limit)")
    p.add_argument("--pressure", type=float, required=True, help="normal pressure of the plate's weight [Pa]")
    p.add_argument("--lateral", type=float, required=True, help="push along x, a fraction of the shear limit tau_max A")
    p.add_argument("--ramp", type=float, default=2.0, help="weight ramp time [s] (default 2)")
    p.add_argument("--push", type=float, default=0.5, help="push ramp time [s] (default 0.5)")
    p.add_argument("--hold", type=float, default=3.0, help="time the full push is held [s] (default 3)")
    p.add_argument("--travel", type=float, default=0.3, help="stop when the plate has slid this far [m] (default 0.3)")
    p.add_argument("--earth-pressure", action="store_true", help=earth_help)
    p = tests.add_parser(
        "drag", parents=[common], help="drag an upright plate (LX tall, LY wide) buried to a depth along its normal"
    )
    p.add_argument("--depth", type=float, required=True, help="depth of the plate's bottom edge [m], at most LX")
    p.add_argument("--speed", type=float, default=0.01, help="drag speed [m/s] (default 0.01)")
    p.add_argument("--distance", type=float, default=0.01, help="drag distance [m] (default 0.01)")
    parser.set_defaults(func=_run_bevameter)


def _run_bevameter(args):
    positive = (
        "plate",
        "grid",
        "dt",
        "speed",
        "depth",
        "mass",
        "ramp",
        "pressure",
        "distance",
        "push",
        "hold",
        "travel",
    )
    check_numbers(args, [name for name in positive if hasattr(args, name)], ("lateral",) if args.test == "hold" else ())
    from warpbiped import bevameter
    from warpbiped.soil import soil_preset

    overrides = {field: getattr(args, flag) for flag, field in SOIL_OVERRIDES.items()}
    soil = soil_preset(args.soil).replace(bulldozing=args.bulldozing, **overrides)
    csv = check_output_file(args.csv, "--csv", (".csv",)) if args.csv else None  # before any simulation
    plot = check_output_file(args.plot, "--plot", PLOT_SUFFIXES) if args.plot else None
    lx, ly = args.plate
    common = dict(spacing=args.grid, dt=args.dt, device=args.device, soil_law=args.soil_law)
    if args.test == "sinkage":
        result = bevameter.sinkage_test(soil, lx, ly, speed=args.speed, depth=args.depth, **common)
    elif args.test == "load":
        result = bevameter.load_test(soil, lx, ly, args.mass, ramp=args.ramp, soil_name=args.soil, **common)
    elif args.test == "shear":
        result = bevameter.shear_test(
            soil,
            lx,
            ly,
            args.pressure,
            speed=args.speed,
            distance=args.distance,
            earth_pressure=args.earth_pressure,
            **common,
        )
    elif args.test == "drag":
        result = bevameter.drag_test(soil, lx, ly, args.depth, speed=args.speed, distance=args.distance, **common)
    else:
        result = bevameter.hold_test(
            soil,
            lx,
            ly,
            args.pressure,
            args.lateral,
            ramp=args.ramp,
            push=args.push,
            hold=args.hold,
            travel=args.travel,
            soil_name=args.soil,
            earth_pressure=args.earth_pressure,
            **common,
        )
    if csv:
        result.write_csv(csv)
    if plot:
        result.plot(plot, f"bevameter {args.test}: {args.soil} soil, {lx} x {ly} m plate")
    result.summary["soil"] = args.soil
    print(json_text(result.summary))


CPU_TRAIN = {"num_worlds": 16, "total_steps": 16 * 400, "preset": "cpu"}
"""Defaults of ``warpbiped train`` on a machine without CUDA: a run of a few minutes on 2 cores."""
CUDA_TRAIN = {"num_worlds": 4096, "total_steps": 4096 * 15_000, "preset": "fast"}
"""Defaults of ``warpbiped train`` on CUDA."""


def _add_train(sub):
    from warpbiped.train.algorithms import ALGORITHMS
    from warpbiped.train.config import TASKS

    parser = sub.add_parser(
        "train", help="train a walking policy with DDPG, TD3 or PPO (short CPU run by default without CUDA)"
    )
    parser.add_argument(
        "--algo",
        choices=sorted(ALGORITHMS),
        help="algorithm (default: ppo with the fast preset, the CUDA default; ddpg with paper and cpu)",
    )
    parser.add_argument(
        "--device", default=None, help="cuda:0 when present, else cpu (under torchrun: cuda:LOCAL_RANK)"
    )
    parser.add_argument(
        "--num-worlds",
        type=int,
        help=f"parallel worlds per process (cpu {CPU_TRAIN['num_worlds']}, cuda {CUDA_TRAIN['num_worlds']})",
    )
    parser.add_argument(
        "--soil",
        default="soft",
        help=f"{_soil_help()}, rigid or random (drawn per world; default soft)",
    )
    parser.add_argument(
        "--task",
        choices=sorted(TASKS),
        default="study",
        help="the env's task, its changes applied before --set: study (the study's, the default) or command "
        "(commanded walking: a commanded forward speed observed and tracked; docs/training.md, Commanded walking)",
    )
    parser.add_argument(
        "--gait",
        choices=["off", "track", "residual"],
        help="reference gait: residual (its joint PD is the base, the policy adds torques; the "
        "default), track (reward term only) or off (the study's setup; the default with --preset "
        "paper)",
    )
    parser.add_argument(
        "--total-steps",
        type=int,
        help=f"transitions to collect over all processes, env steps x worlds (cpu "
        f"{CPU_TRAIN['total_steps']}, cuda {CUDA_TRAIN['total_steps']})",
    )
    parser.add_argument(
        "--preset",
        help="hyperparameters: paper, fast or cpu for ddpg/td3; fast or cpu for ppo "
        "(default cpu on the CPU, fast on CUDA)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="set any hyperparameter after the preset and the flags, e.g. algo.batch_size=1024, "
        "env.rewards.alive=1.0, train.checkpoint_every=1000 (sections: algo, env, train); repeatable",
    )
    parser.add_argument("--out", default="runs/default", help="run folder: checkpoints, logs (default runs/default)")
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the networks (default 0); each process and resumed session explores with its "
        "own stream drawn from it and its rank",
    )
    parser.add_argument(
        "--eval-worlds",
        type=int,
        help="evaluate during training on this many worlds of a separate env (default: no evaluation)",
    )
    parser.add_argument(
        "--eval-every-s", type=float, default=60.0, help="seconds of training between evaluations (default 60)"
    )
    parser.add_argument("--eval-seconds", type=float, default=30.0, help="evaluation episode length [s] (default 30)")
    parser.add_argument(
        "--eval-distance",
        type=float,
        default=25.0,
        help="distance an evaluation episode must walk to succeed [m] (default 25; not used when the command is "
        "observed, e.g. --task command: an episode succeeds by reaching its time limit, and the best checkpoint has "
        "the lowest speed-tracking error among the highest success rates)",
    )
    parser.set_defaults(func=_run_train)


def check_numbers(args, positive=(), non_negative=()) -> None:
    """The numeric flags named (as argparse attributes) that were given must be finite and positive, or
    non-negative: a ValueError naming the first that is not (exit status 2, before anything is written)."""
    for names, valid, rule in ((positive, lambda v: v > 0, "positive"), (non_negative, lambda v: v >= 0, ">= 0")):
        for name in names:
            values = getattr(args, name)
            for value in values if isinstance(values, (list, tuple)) else [values]:
                if value is not None and not (math.isfinite(value) and valid(value)):
                    raise ValueError(f"--{name.replace('_', '-')}={value} is invalid: must be {rule}")


def _check_train_args(args) -> None:
    """Every numeric train flag given must be positive (the seed non-negative)."""
    positive = ("num_worlds", "total_steps", "eval_worlds", "eval_every_s", "eval_seconds", "eval_distance")
    check_numbers(args, positive, ("seed",))


def _run_train(args) -> int:
    """Train; the exit status: 0, or 128 + the signal's number for a run a signal stopped (it wrote a
    checkpoint: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)."""
    from warpbiped.train import distributed

    _check_train_args(args)
    if distributed.launched_by_torchrun():
        device = distributed.init_from_environment(args.device)
    else:
        device = _default_device(args.device)
    try:
        summary = _train(args, device)
    finally:
        if distributed.world_size() > 1:
            distributed.barrier()
            import torch.distributed

            torch.distributed.destroy_process_group()
    if not summary["interrupted"]:
        return 0
    stopped_by = summary["signal"] or "SIGINT"  # a KeyboardInterrupt without a signal is Ctrl-C's
    if distributed.is_main():
        print(f"warpbiped: {stopped_by}: wrote {summary['checkpoint']}; continue with --resume", file=sys.stderr)
    return 128 + signal.Signals[stopped_by]


def _train(args, device) -> dict:
    """Build the configs (preset, flags, then --set), the env(s), and run the algorithm; its summary."""
    from warpbiped.env import BipedEnv, EnvConfig
    from warpbiped.memory import check_env_fits
    from warpbiped.train import distributed
    from warpbiped.train.algorithms import algorithm_module
    from warpbiped.train.config import TASKS, LoopConfig, apply_overrides

    defaults = CUDA_TRAIN if device.startswith("cuda") else CPU_TRAIN
    preset = args.preset or defaults["preset"]
    num_worlds = args.num_worlds or defaults["num_worlds"]
    # each preset's default algorithm: PPO for fast, DDPG for paper (the study's) and cpu
    module = algorithm_module(args.algo or ("ppo" if preset == "fast" else "ddpg"))
    gait = args.gait or ("off" if preset == "paper" else "residual")  # paper: the study's setup
    sections = {
        "algo": module.configure(args.algo, preset, num_worlds),
        "env": EnvConfig(soil=args.soil, gait=gait, seed=args.seed),
        "train": LoopConfig(total_transitions=args.total_steps or defaults["total_steps"], seed=args.seed),
    }
    sections = apply_overrides(sections, [*TASKS[args.task], *args.set])
    env_config = sections["env"]
    check_env_fits(env_config, num_worlds + (args.eval_worlds or 0), device, "--num-worlds (and --eval-worlds)")
    if distributed.is_main():
        check_output_folder(args.out, "--out")
    evaluator = None
    if args.eval_worlds and distributed.is_main():
        from warpbiped.train.evaluator import Evaluator

        with _naming_flags({"episode_seconds": "--eval-seconds"}):
            eval_config = dataclasses.replace(env_config, episode_seconds=args.eval_seconds)
        evaluator = Evaluator(
            BipedEnv(args.eval_worlds, device, eval_config),
            args.eval_seconds,
            args.eval_distance,
            tracking=env_config.command.observed,
        )
    env = BipedEnv(num_worlds, device, env_config)
    summary = module.train(
        env,
        sections["algo"],
        args.out,
        sections["train"],
        resume=args.resume,
        env_config=env_config,
        evaluator=evaluator,
        eval_every_s=args.eval_every_s,
    )
    if distributed.is_main():
        print(json_text(summary))
    return summary


@contextlib.contextmanager
def _naming_flags(flags: dict[str, str]):
    """A ValueError raised inside that names a config field (``field=value``) of ``flags`` (field -> the CLI flag
    that set it) is raised again led by the flag, so that the message says what to change on the command line."""
    try:
        yield
    except ValueError as error:
        named = [flag for field, flag in flags.items() if f"{field}=" in str(error)]
        if not named:
            raise
        raise ValueError(f"{', '.join(named)}: {error}") from error


def _add_eval(sub):
    parser = sub.add_parser("eval", help="run randomised episodes of a walking controller, write metrics and plots")
    parser.add_argument(
        "--controller",
        choices=["reference", "policy"],
        help="reference: the gait's joint PD (the default without --checkpoint); policy: a trained checkpoint "
        "(the default with --checkpoint)",
    )
    parser.add_argument("--checkpoint", help="checkpoint file of a trained policy (--controller policy)")
    parser.add_argument(
        "--soil",
        nargs="+",
        default=["soft"],
        help=f"one or more soils, a row each: {_soil_help()}, rigid, random (drawn per world; default soft)",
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
    parser.add_argument("--seconds", type=float, default=20.0, help="episode length [s] (default 20)")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the reset noise, phases, pushes, soils (default 0)"
    )
    parser.add_argument(
        "--reset-noise",
        type=float,
        default=0.05,
        metavar="RAD",
        help="uniform noise on the joint angles at reset, +-RAD (default 0.05)",
    )
    parser.add_argument(
        "--reset-rate-noise",
        type=float,
        metavar="RAD_S",
        help="uniform noise on the joint rates at reset, +-RAD_S [rad/s] (default 10 x --reset-noise)",
    )
    parser.add_argument("--fixed-phase", action="store_true", help="start every gait clock at 0 (default: random)")
    parser.add_argument(
        "--push", type=int, default=0, metavar="N", help="random horizontal pushes per episode (default 0)"
    )
    parser.add_argument("--push-force", type=float, default=50.0, help="push magnitude [N] (default 50)")
    parser.add_argument("--push-duration", type=float, default=0.2, help="push duration [s] (default 0.2)")
    parser.add_argument("--push-earliest", type=float, default=1.0, help="no push before this time [s] (default 1)")
    parser.add_argument(
        "--success-distance",
        type=float,
        default=25.0,
        help="distance [m] an episode must walk to count as a success (default 25)",
    )
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    parser.add_argument("--out", default="out/eval", help="folder for metrics.json, episodes.csv and SOIL/*.png")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="env.FIELD=VALUE",
        help="change the evaluated env after the flags, as train --set does, e.g. env.actuator.model=ideal, "
        "env.terrain.earth_pressure=false; repeatable",
    )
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
    parser.set_defaults(func=_run_eval)


def _world_list(text: str) -> tuple[int, ...]:
    """``"0,3"`` -> ``(0, 3)``."""
    try:
        return tuple(int(w) for w in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of world indices") from None


def _default_device(device):
    import warp as wp

    return device or ("cuda:0" if wp.is_cuda_available() else "cpu")


def _controller(args) -> str:
    """``--controller``, by default policy with a ``--checkpoint`` and reference without; a checkpoint given to
    the reference controller, or none to the policy, is refused."""
    controller = args.controller or ("policy" if args.checkpoint else "reference")
    if controller == "reference" and args.checkpoint:
        raise ValueError(f"--checkpoint {args.checkpoint} is for --controller policy, not reference")
    if controller == "policy" and not args.checkpoint:
        raise ValueError("--controller policy needs --checkpoint FILE")
    return controller


EVAL_FLAGS = {
    "episode_seconds": "--seconds",
    "seed": "--seed",
    "reset_noise_rad": "--reset-noise",
    "reset_noise_rad_s": "--reset-rate-noise",
    "count": "--push",
    "force": "--push-force",
    "duration": "--push-duration",
    "earliest": "--push-earliest",
}
"""The EnvConfig (and PushConfig) field each ``warpbiped eval`` flag sets."""


def _run_eval(args):
    import dataclasses

    from warpbiped.env import BipedEnv, EnvConfig, PushConfig
    from warpbiped.evaluate import (
        conditions,
        evaluate,
        format_table,
        reference_env_config,
        write_report,
        zero_policy,
    )
    from warpbiped.memory import check_env_fits
    from warpbiped.train.config import apply_overrides

    check_numbers(
        args,
        ("episodes", "seconds", "push_duration", "success_distance", "fps", "video_fps"),
        ("seed", "reset_noise", "reset_rate_noise", "push", "push_force", "push_earliest"),
    )
    evaluated = conditions(args.soil, args.ground, args.command)
    if (args.usd or args.video) and len(evaluated) > 1:
        names = " ".join(condition.name for condition in evaluated)
        raise ValueError(f"--usd and --video record one condition (soil, ground, command), got {names}")
    controller = _controller(args)
    usd = None  # every output is checked before the env is built
    if args.usd:
        from warpbiped.usd_export import UsdRecorder, check_usd_path, check_worlds

        usd = check_usd_path(args.usd, "--usd")
        check_worlds(args.worlds, args.episodes)
    if args.video:  # like --usd: a bad path or view fails before the env is built
        from warpbiped.video import VideoRecorder, check_video

        check_video(args.video, args.video_view)
    check_output_folder(args.out, "--out")
    device = _default_device(args.device)
    if controller == "reference":
        base = reference_env_config(EnvConfig())
    else:
        from warpbiped.train.algorithms import load_env_config, load_policy

        base = load_env_config(args.checkpoint)
        policy = load_policy(args.checkpoint, device)
    rate_noise = 10.0 * args.reset_noise if args.reset_rate_noise is None else args.reset_rate_noise
    with _naming_flags(EVAL_FLAGS):
        pushes = PushConfig(args.push, args.push_force, args.push_duration, args.push_earliest)
        base = dataclasses.replace(
            base,
            episode_seconds=args.seconds,
            seed=args.seed,
            reset_noise_rad=args.reset_noise,
            reset_noise_rad_s=rate_noise,
            random_phase=not args.fixed_phase,
            pushes=pushes,
        )
    base = apply_overrides({"env": base}, args.set)["env"]
    with _naming_flags({"ground": "--ground", "ground_ranges.enabled": "--ground random", "speed_range": "--command"}):
        configs = [condition.env_config(base) for condition in evaluated]  # all validated before any run
    for config in configs:
        check_env_fits(config, args.episodes, device, "--episodes")
    results, rows = {}, []
    for condition, config in zip(evaluated, configs):
        env = BipedEnv(args.episodes, device, config)
        if controller == "reference":
            policy = zero_policy(env)
        name = condition.name
        title = f"{controller}, {name}"
        film = VideoRecorder(args.video, env, args.video_fps, args.video_view, title=title) if args.video else None
        with (
            UsdRecorder(usd, env, args.worlds, args.fps) if usd else contextlib.nullcontext() as recorder,
            film or contextlib.nullcontext(),
        ):
            frame_callbacks = [r.record_frame for r in (recorder, film) if r is not None]
            result, condition_rows = evaluate(
                env,
                policy,
                args.seconds,
                f"{args.out}/{name}",
                title,
                _call_each(frame_callbacks),
                args.success_distance,
            )
        results[name] = {"condition": dataclasses.asdict(condition), **result}
        rows += [{"condition": name, **row} for row in condition_rows]
    settings = {
        "controller": controller,
        "checkpoint": args.checkpoint,
        "episodes": args.episodes,
        "seconds": args.seconds,
        "seed": args.seed,
        "reset_noise_rad": args.reset_noise,
        "reset_noise_rad_s": rate_noise,
        "random_phase": not args.fixed_phase,
        "pushes": dataclasses.asdict(pushes),
        "success_distance_m": args.success_distance,
        "grounds": args.ground,
        "commands_m_s": args.command,
        "set": args.set,
    }
    write_report(args.out, settings, results, rows)
    print(format_table(results))
    print(
        f"wrote {args.out}/metrics.json, episodes.csv and per condition foot_forces.png, sinkage.png, distances.png,"
        " snapshots.png"
    )
    if usd:
        print(f"wrote {usd} ({recorder.frames} frames)")
    if args.video:
        print(f"wrote {args.video} ({film.frames} frames)")


def _call_each(callbacks):
    """One callback that calls each of ``callbacks`` with its arguments, or None when there are none."""
    if not callbacks:
        return None
    return lambda *args: [callback(*args) for callback in callbacks]


def _add_play(sub):
    from warpbiped.play import VIEWERS

    parser = sub.add_parser("play", help="run a controller in real time in one of Newton's viewers, soil shown")
    parser.add_argument(
        "--controller",
        choices=["reference", "policy"],
        help="policy (a trained checkpoint; the default with --checkpoint) or reference (the default)",
    )
    parser.add_argument("--checkpoint", help="checkpoint file of a trained policy")
    parser.add_argument("--worlds", type=int, default=4, help="worlds, side by side (default 4)")
    parser.add_argument(
        "--soil", help=f"{_soil_help()}, rigid or random (default: the checkpoint's; soft for reference)"
    )
    parser.add_argument(
        "--viewer",
        choices=VIEWERS,
        help="gl (window), rerun, usd (file) or null (default: gl with a display, else rerun if installed, else usd)",
    )
    parser.add_argument("--out", default="out/play.usd", help="file of --viewer usd (default out/play.usd)")
    parser.add_argument(
        "--seconds",
        type=float,
        help="simulated time to play [s] (default: until the viewer closes; 10 for usd and null)",
    )
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    parser.set_defaults(func=_run_play)


def _run_play(args):
    from warpbiped.play import build_controller, check_viewer, default_viewer, make_viewer, play

    check_numbers(args, ("worlds", "seconds"))
    viewer = check_viewer(args.viewer or default_viewer())
    if viewer == "usd":  # checked before the env is built
        from warpbiped.usd_export import check_usd_path

        check_usd_path(args.out, "--out")
    seconds = 10.0 if args.seconds is None and viewer in ("usd", "null") else args.seconds
    controller = _controller(args)
    device = _default_device(args.device)
    env, policy = build_controller(controller, args.checkpoint, args.worlds, device, args.soil)
    steps = play(env, policy, make_viewer(viewer, args.out, fps=round(1.0 / env.control_dt)), seconds)
    print(f"played {steps * env.control_dt:.2f} s of {args.worlds} worlds ({controller}) in the {viewer} viewer")
    if viewer == "usd":
        print(f"wrote {args.out}")


def _add_export(sub):
    parser = sub.add_parser(
        "export",
        help="write a checkpoint's policy as ONNX (.onnx) or TorchScript (.pt), "
        "checked against the checkpoint (prints one JSON line)",
    )
    parser.add_argument("--checkpoint", required=True, help="checkpoint file of a trained policy")
    parser.add_argument("--out", required=True, help="policy.onnx or policy.pt")
    parser.set_defaults(func=_run_export)


def _run_export(args):
    from warpbiped.train.export import export

    print(json_text(export(args.checkpoint, args.out)))


def _add_curves(sub):
    from warpbiped.train.curves import X_AXES

    parser = sub.add_parser(
        "curves", help="draw learning curves of training runs: each seed and the seeds' mean ± std per group"
    )
    parser.add_argument(
        "--group",
        nargs="+",
        action="append",
        required=True,
        metavar=("LABEL", "RUN"),
        help="a label and its runs (run folders or metrics.jsonl files); repeat for each group",
    )
    parser.add_argument("--key", default="eval/success_rate", help="evaluation column (default eval/success_rate)")
    axes = ", ".join(f"{name} ({label})" for name, label in X_AXES.items())
    parser.add_argument("--x", default="wall_s", help=f"the x axis: {axes}; default wall_s")
    parser.add_argument("--title", default="", help="the plot's title")
    parser.add_argument("--out", required=True, help="image file (.png, .svg or .pdf)")
    parser.set_defaults(func=_run_curves)


def _run_curves(args):
    from pathlib import Path

    from warpbiped.train.curves import plot_curves

    groups = {}
    for label, *runs in args.group:
        if not runs:
            raise ValueError(f"--group {label}: give a label and at least one run")
        files = [Path(run) / "metrics.jsonl" if Path(run).is_dir() else Path(run) for run in runs]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise ValueError(f"--group {label}: no metrics file {', '.join(missing)}")
        groups[label] = files
    out = check_output_file(args.out, "--out", PLOT_SUFFIXES)
    plot_curves(groups, out, args.key, args.title, args.x)
    print(f"wrote {out}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="warpbiped", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_train(sub)
    _add_eval(sub)
    _add_play(sub)
    _add_export(sub)
    _add_curves(sub)
    _add_bevameter(sub)
    return parser


EXPECTED_ERRORS = (ValueError, OSError, FloatingPointError, OverflowError, MemoryError)
"""What bad input, missing or existing files, corrupt checkpoints, a run that blew up (NaN) and sizes too large
raise: ``warpbiped: error: ...`` and exit status 2, no traceback."""


def allocation_failure(error: BaseException) -> bool:
    """Whether ``error`` is an allocator's refusal: torch's (CUDA out of memory, or the CPU allocator) or Warp's."""
    text = str(error)
    return isinstance(error, RuntimeError) and (
        "out of memory" in text or "can't allocate memory" in text or text.startswith("Failed to allocate")
    )


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args) or 0
    except EXPECTED_ERRORS as error:
        message = str(error) or type(error).__name__
    except RuntimeError as error:
        if not allocation_failure(error):
            raise
        message = f"out of memory ({error}): use fewer worlds or smaller buffers"
    except KeyboardInterrupt:  # outside training, which checkpoints and returns on Ctrl-C itself
        print("warpbiped: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    print(f"warpbiped: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

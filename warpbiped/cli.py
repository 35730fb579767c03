"""The ``warpbiped`` command line: ``train``, ``eval`` and ``bevameter``."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

SOIL_OVERRIDES = {
    "kphi": ("k_phi", "frictional modulus k_phi [Pa/m^n]"),
    "kc": ("k_c", "cohesive modulus k_c [Pa/m^(n-1)]"),
    "n": ("n", "sinkage exponent n"),
    "cohesion": ("cohesion", "cohesion c [Pa]"),
    "friction": ("friction_deg", "friction angle phi [deg]"),
    "janosi": ("janosi", "Janosi shear modulus K [m]"),
    "elastic": ("elastic", "elastic stiffness K_e [Pa/m]"),
    "damping": ("damping", "damping R [Pa s/m]"),
}


def _add_bevameter(sub):
    parser = sub.add_parser("bevameter", help="virtual plate tests on the SCM soil (prints one JSON line)")
    tests = parser.add_subparsers(dest="test", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--soil", default="soft", help="soil preset: soft (default), mid, lete_sand")
    for flag, (_, text) in SOIL_OVERRIDES.items():
        common.add_argument(f"--{flag}", type=float, help=f"override the preset's {text}")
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
    p = tests.add_parser("shear", parents=[common], help="drag the plate under a normal pressure")
    p.add_argument("--pressure", type=float, required=True, help="normal pressure [Pa]")
    p.add_argument("--speed", type=float, default=0.01, help="drag speed [m/s] (default 0.01)")
    p.add_argument("--distance", type=float, help="drag distance [m], at most LX (default LX)")
    parser.set_defaults(func=_run_bevameter)


def _run_bevameter(args):
    from warpbiped import bevameter
    from warpbiped.soil import soil_preset

    soil = soil_preset(args.soil).replace(**{field: getattr(args, flag) for flag, (field, _) in SOIL_OVERRIDES.items()})
    lx, ly = args.plate
    common = dict(spacing=args.grid, dt=args.dt, device=args.device)
    if args.test == "sinkage":
        result = bevameter.sinkage_test(soil, lx, ly, speed=args.speed, depth=args.depth, **common)
    elif args.test == "load":
        result = bevameter.load_test(soil, lx, ly, args.mass, ramp=args.ramp, **common)
    else:
        result = bevameter.shear_test(soil, lx, ly, args.pressure, speed=args.speed, distance=args.distance, **common)
    if args.csv:
        result.write_csv(args.csv)
    if args.plot:
        result.plot(args.plot, f"bevameter {args.test}: {args.soil} soil, {lx} x {ly} m plate")
    result.summary["soil"] = args.soil
    print(json.dumps(result.summary))


CPU_TRAIN = {"num_worlds": 16, "total_steps": 16 * 400, "preset": "cpu"}
"""Defaults of ``warpbiped train`` on a machine without CUDA: a run of a few minutes on 2 cores."""
CUDA_TRAIN = {"num_worlds": 4096, "total_steps": 4096 * 15_000, "preset": "fast"}
"""Defaults of ``warpbiped train`` on CUDA."""


def _add_train(sub):
    parser = sub.add_parser("train", help="train a walking policy with DDPG (short CPU run by default without CUDA)")
    parser.add_argument("--device", default=None, help="cuda:0 when present, else cpu")
    parser.add_argument("--num-worlds", type=int, help=f"parallel worlds (cpu {CPU_TRAIN['num_worlds']}, cuda {CUDA_TRAIN['num_worlds']})")
    parser.add_argument("--soil", default="soft", help="soft (default), mid, lete_sand or rigid")
    parser.add_argument("--gait", choices=["off", "track", "residual"],
                        help="reference gait: residual (its joint PD is the base, the policy adds torques; the "
                        "default), track (reward term only) or off (the study's setup; the default with --preset paper)")
    parser.add_argument("--total-steps", type=int,
                        help=f"transitions to collect, env steps x worlds (cpu {CPU_TRAIN['total_steps']}, cuda {CUDA_TRAIN['total_steps']})")
    parser.add_argument("--preset", help="DDPG hyperparameters: paper, fast or cpu (cpu: cpu, cuda: fast)")
    parser.add_argument("--out", default="runs/default", help="run folder: checkpoints, logs (default runs/default)")
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=_run_train)


def _run_train(args):
    from warpbiped.env import BipedEnv, EnvConfig
    from warpbiped.train.ddpg import PRESETS, train

    device = _default_device(args.device)
    defaults = CUDA_TRAIN if device.startswith("cuda") else CPU_TRAIN
    preset = args.preset or defaults["preset"]
    if preset not in PRESETS:
        raise ValueError(f"--preset={preset!r}; choose one of {sorted(PRESETS)}")
    gait = args.gait or ("off" if preset == "paper" else "residual")  # paper: the study's setup
    env_config = EnvConfig(soil=args.soil, gait=gait, seed=args.seed)
    env = BipedEnv(args.num_worlds or defaults["num_worlds"], device, env_config)
    summary = train(
        env, PRESETS[preset](), args.out, args.total_steps or defaults["total_steps"], resume=args.resume,
        seed=args.seed, env_config=env_config,
    )
    print(json.dumps(summary))


def _add_eval(sub):
    parser = sub.add_parser("eval", help="run randomised episodes of a walking controller, write metrics and plots")
    parser.add_argument("--controller", choices=["reference", "policy"], default="reference",
                        help="reference: the gait's joint PD; policy: a trained checkpoint")
    parser.add_argument("--checkpoint", help="checkpoint file of a trained policy (--controller policy)")
    parser.add_argument("--soil", nargs="+", default=["soft"],
                        help="one or more soils, a row each: soft (default), mid, lete_sand, rigid, random")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per soil, one per world (default 4)")
    parser.add_argument("--seconds", type=float, default=20.0, help="episode length [s] (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the reset noise, phases, pushes, soils (default 0)")
    parser.add_argument("--reset-noise", type=float, default=0.05, metavar="RAD",
                        help="uniform noise on the joint angles at reset, +-RAD (default 0.05)")
    parser.add_argument("--reset-rate-noise", type=float, metavar="RAD_S",
                        help="uniform noise on the joint rates at reset, +-RAD_S [rad/s] (default 10 x --reset-noise)")
    parser.add_argument("--fixed-phase", action="store_true", help="start every gait clock at 0 (default: random)")
    parser.add_argument("--push", type=int, default=0, metavar="N", help="random horizontal pushes per episode (default 0)")
    parser.add_argument("--push-force", type=float, default=50.0, help="push magnitude [N] (default 50)")
    parser.add_argument("--push-duration", type=float, default=0.2, help="push duration [s] (default 0.2)")
    parser.add_argument("--push-earliest", type=float, default=1.0, help="no push before this time [s] (default 1)")
    parser.add_argument("--success-distance", type=float, default=25.0,
                        help="distance [m] an episode must walk to count as a success (default 25)")
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    parser.add_argument("--out", default="out/eval", help="folder for metrics.json, episodes.csv and SOIL/*.png")
    parser.add_argument("--usd", help="also write the run to this USD file (.usdc or .usd streamed, .usda; one soil)")
    parser.add_argument("--worlds", type=_world_list, default=(0,), help="worlds to write to --usd, e.g. 0,3 (default 0)")
    parser.add_argument("--fps", type=float, help="--usd frames per second, a whole fraction of the 50 Hz control rate (default 50)")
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


def _run_eval(args):
    import dataclasses

    from warpbiped.env import BipedEnv, EnvConfig, PushConfig
    from warpbiped.evaluate import evaluate, format_table, reference_env_config, write_report, zero_policy

    if args.episodes < 1 or args.seconds <= 0:
        raise ValueError(f"--episodes={args.episodes} and --seconds={args.seconds} must be positive")
    if args.usd and len(args.soil) > 1:
        raise ValueError(f"--usd records one soil, got --soil {' '.join(args.soil)}")
    usd = None
    if args.usd:  # checked before the env is built, so that a bad path fails before any simulation
        from warpbiped.usd_export import UsdRecorder, check_usd_path, check_worlds

        usd = check_usd_path(args.usd)
        check_worlds(args.worlds, args.episodes)
    device = _default_device(args.device)
    if args.controller == "reference":
        base = reference_env_config(EnvConfig())
    else:
        from warpbiped.train.ddpg import load_env_config, load_policy

        if not args.checkpoint:
            raise ValueError("--controller policy needs --checkpoint FILE")
        base = load_env_config(args.checkpoint)
        policy = load_policy(args.checkpoint, device)
    rate_noise = 10.0 * args.reset_noise if args.reset_rate_noise is None else args.reset_rate_noise
    pushes = PushConfig(args.push, args.push_force, args.push_duration, args.push_earliest)
    base = dataclasses.replace(base, episode_seconds=args.seconds, seed=args.seed, reset_noise_rad=args.reset_noise,
                               reset_noise_rad_s=rate_noise, random_phase=not args.fixed_phase, pushes=pushes)
    configs = {soil: dataclasses.replace(base, soil=soil) for soil in args.soil}  # all validated before any run
    results, rows = {}, []
    for soil, config in configs.items():
        env = BipedEnv(args.episodes, device, config)
        if args.controller == "reference":
            policy = zero_policy(env)
        title = f"{args.controller}, {soil}" + ("" if soil == "rigid" else " soil")
        with UsdRecorder(usd, env, args.worlds, args.fps) if usd else contextlib.nullcontext() as recorder:
            results[soil], soil_rows = evaluate(
                env, policy, args.seconds, f"{args.out}/{soil}", title, recorder.record_frame if recorder else None,
                args.success_distance,
            )
        rows += soil_rows
    settings = {
        "controller": args.controller, "checkpoint": args.checkpoint, "episodes": args.episodes,
        "seconds": args.seconds, "seed": args.seed, "reset_noise_rad": args.reset_noise,
        "reset_noise_rad_s": rate_noise, "random_phase": not args.fixed_phase,
        "pushes": dataclasses.asdict(pushes), "success_distance_m": args.success_distance,
    }
    write_report(args.out, settings, results, rows)
    print(format_table(results))
    print(f"wrote {args.out}/metrics.json, episodes.csv and per soil foot_forces.png, sinkage.png, snapshots.png")
    if usd:
        print(f"wrote {usd} ({recorder.frames} frames)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="warpbiped", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_train(sub)
    _add_eval(sub)
    _add_bevameter(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, OSError) as error:  # bad input, missing or existing files, corrupt checkpoints
        print(f"warpbiped: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

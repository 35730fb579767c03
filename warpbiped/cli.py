"""The ``warpbiped`` command line: ``train``, ``eval`` and ``bevameter``."""

from __future__ import annotations

import argparse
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


def _add_eval(sub):
    parser = sub.add_parser("eval", help="run a walking controller, write metrics.json and plots")
    parser.add_argument("--controller", choices=["reference", "policy"], default="reference",
                        help="reference: the gait's joint PD; policy: a trained checkpoint")
    parser.add_argument("--checkpoint", help="checkpoint file of a trained policy (--controller policy)")
    parser.add_argument("--soil", default="soft", help="soft (default), mid, lete_sand or rigid")
    parser.add_argument("--episodes", type=int, default=4, help="episodes, one per world (default 4)")
    parser.add_argument("--seconds", type=float, default=20.0, help="episode length [s] (default 20)")
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    parser.add_argument("--out", default="out/eval", help="folder for metrics.json and the plots")
    parser.set_defaults(func=_run_eval)


def _default_device(device):
    import warp as wp

    return device or ("cuda:0" if wp.is_cuda_available() else "cpu")


def _run_eval(args):
    import dataclasses

    from warpbiped.env import BipedEnv, EnvConfig
    from warpbiped.evaluate import evaluate, format_table, reference_env_config, zero_policy

    if args.episodes < 1 or args.seconds <= 0:
        raise ValueError(f"--episodes={args.episodes} and --seconds={args.seconds} must be positive")
    device = _default_device(args.device)
    if args.controller == "reference":
        config = reference_env_config(EnvConfig(soil=args.soil, episode_seconds=args.seconds))
        env = BipedEnv(args.episodes, device, config)
        policy = zero_policy(env)
    else:
        from warpbiped.train.ddpg import load_policy, load_env_config

        if not args.checkpoint:
            raise ValueError("--controller policy needs --checkpoint FILE")
        config = dataclasses.replace(load_env_config(args.checkpoint), soil=args.soil, episode_seconds=args.seconds)
        env = BipedEnv(args.episodes, device, config)
        policy = load_policy(args.checkpoint, env.device)
    result = evaluate(env, policy, args.seconds, args.out, f"{args.controller}, {args.soil} soil")
    print(format_table(result))
    print(f"wrote {args.out}/metrics.json, foot_forces.png, sinkage.png, snapshots.png")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="warpbiped", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_bevameter(sub)
    _add_eval(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except ValueError as error:
        print(f"warpbiped: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

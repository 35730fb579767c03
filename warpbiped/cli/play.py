"""``warpbiped play``: a controller run in real time in one of Newton's viewers (:mod:`warpbiped.frontends.play`)."""

from __future__ import annotations

import argparse

from warpbiped.cli.common import (
    EnvFlag,
    add_controller_arguments,
    add_env_flags,
    add_set_argument,
    check_numbers,
    controller,
    default_device,
    env_flag_names,
    env_flag_overrides,
    naming_flags,
    soil_help,
)
from warpbiped.frontends.play import VIEWERS, build_controller, check_viewer, default_viewer, make_viewer, play
from warpbiped.frontends.usd_export import check_usd_path

ENV_FLAGS = (EnvFlag("--soil", "soil", str, help_note=f"({soil_help()}, rigid or random)"),)
"""The play's shorthands of ``--set env.FIELD=VALUE`` (the soil: the checkpoint's, or soft for the reference)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_controller_arguments(parser)
    parser.add_argument("--worlds", type=int, default=4, help="worlds, side by side (default 4)")
    add_env_flags(parser, ENV_FLAGS)
    add_set_argument(parser, "env.terrain.soil_law=chrono")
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


def run(args) -> None:
    check_numbers(args, ("worlds", "seconds"))
    viewer = check_viewer(args.viewer or default_viewer())
    if viewer == "usd":  # checked before the env is built
        check_usd_path(args.out, "--out")
    seconds = 10.0 if args.seconds is None and viewer in ("usd", "null") else args.seconds
    chosen = controller(args)
    device = default_device(args.device)
    with naming_flags(env_flag_names(ENV_FLAGS)):
        env, policy = build_controller(
            chosen, args.checkpoint, args.worlds, device, env_flag_overrides(args, ENV_FLAGS) + args.set
        )
    steps = play(env, policy, make_viewer(viewer, args.out, fps=round(1.0 / env.control_dt)), seconds)
    print(f"played {steps * env.control_dt:.2f} s of {args.worlds} worlds ({chosen}) in the {viewer} viewer")
    if viewer == "usd":
        print(f"wrote {args.out}")

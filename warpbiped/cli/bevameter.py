"""``warpbiped bevameter``: the virtual plate tests on the SCM soil (:mod:`warpbiped.soil.bevameter`)."""

from __future__ import annotations

import argparse

from warpbiped.cli.common import check_numbers, soil_help
from warpbiped.paths import PLOT_SUFFIXES, check_output_file, json_text
from warpbiped.soil import SoilParams, bevameter, soil_preset
from warpbiped.soil.terrain import SOIL_LAWS, TerrainConfig
from warpbiped.values import field_docs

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

POSITIVE = ("plate", "grid", "dt", "speed", "depth", "mass", "ramp", "pressure", "distance", "push", "hold", "travel")
"""The tests' numeric flags that must be positive (those a test has)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    tests = parser.add_subparsers(dest="test", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--soil", default="soft", help=f"{soil_help()} (default soft)")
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


def run(args) -> None:
    check_numbers(args, [name for name in POSITIVE if hasattr(args, name)], ("lateral",) if args.test == "hold" else ())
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
        bench = bevameter.PlateBench(soil, lx, ly, soil_name=args.soil, **common)
        load = bevameter.HoldLoad(
            args.pressure, args.lateral, args.ramp, args.push, args.hold, args.travel, args.earth_pressure
        )
        result = bevameter.hold_test(bench, load)
    if csv:
        result.write_csv(csv)
    if plot:
        result.plot(plot, f"bevameter {args.test}: {args.soil} soil, {lx} x {ly} m plate")
    result.summary["soil"] = args.soil
    print(json_text(result.summary))

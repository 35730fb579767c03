"""``warpbiped curves``: learning curves of training runs, each seed and the seeds' mean ± std per group."""

from __future__ import annotations

import argparse
from pathlib import Path

from warpbiped.paths import PLOT_SUFFIXES, check_output_file
from warpbiped.train.curves import X_AXES, parse_target, plot_curves


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--group",
        nargs="+",
        action="append",
        required=True,
        metavar=("LABEL", "RUN"),
        help="a label and its runs (run folders or metrics.jsonl files); repeat for each group",
    )
    parser.add_argument(
        "--key",
        default="eval/success_rate",
        help="the column: of the evaluation rows (eval/..., default eval/success_rate) or of the training rows"
        " (episode_length, tracking_error_m_s, ...)",
    )
    axes = ", ".join(f"{name} ({label})" for name, label in X_AXES.items())
    parser.add_argument("--x", default="wall_s", help=f"the x axis: {axes}; default wall_s")
    parser.add_argument(
        "--target",
        help="a target of the column, >=VALUE or <=VALUE (e.g. '>=0.97'): drawn, and each run's first x meeting it "
        "marked and printed (the time to target)",
    )
    parser.add_argument("--title", default="", help="the plot's title")
    parser.add_argument("--out", required=True, help="image file (.png, .svg or .pdf)")


def run(args) -> None:
    groups = {}
    for label, *runs in args.group:
        if not runs:
            raise ValueError(f"--group {label}: give a label and at least one run")
        files = [Path(run) / "metrics.jsonl" if Path(run).is_dir() else Path(run) for run in runs]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise ValueError(f"--group {label}: no metrics file {', '.join(missing)}")
        groups[label] = files
    target = None if args.target is None else parse_target(args.target)
    out = check_output_file(args.out, "--out", PLOT_SUFFIXES)
    reached = plot_curves(groups, out, args.key, args.title, args.x, target)
    for label, times in reached.items():
        for file, t in zip(groups[label], times):
            when = "not reached" if t is None else f"{t:g} ({args.x})"
            print(f"{label}: {file.parent.name} {args.key} {args.target}: {when}")
    print(f"wrote {out}")

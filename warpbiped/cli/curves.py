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
        help="a label and its runs (run folders or metrics.jsonl files; A+B: run B continued run A, started with"
        " --init-from its last checkpoint, and is drawn after it); repeat for each group",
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


CHAIN = "+"
"""Joins a run and the runs that continue it in one ``--group`` entry."""


def metrics_file(run: str) -> Path:
    """A run folder's ``metrics.jsonl``, or the file itself."""
    return Path(run) / "metrics.jsonl" if Path(run).is_dir() else Path(run)


def run(args) -> None:
    groups = {}
    for label, *runs in args.group:
        if not runs:
            raise ValueError(f"--group {label}: give a label and at least one run")
        chains = [[metrics_file(part) for part in run.split(CHAIN)] for run in runs]
        missing = [str(f) for chain in chains for f in chain if not f.is_file()]
        if missing:
            raise ValueError(f"--group {label}: no metrics file {', '.join(missing)}")
        groups[label] = chains
    target = None if args.target is None else parse_target(args.target)
    out = check_output_file(args.out, "--out", PLOT_SUFFIXES)
    reached = plot_curves(groups, out, args.key, args.title, args.x, target)
    for label, times in reached.items():
        for chain, t in zip(groups[label], times):
            when = "not reached" if t is None else f"{t:g} ({args.x})"
            name = CHAIN.join(f.parent.name for f in chain)
            print(f"{label}: {name} {args.key} {args.target}: {when}")
    print(f"wrote {out}")

"""Training throughput of one process against the same run under ``torchrun --nproc-per-node 1``.

    python benchmarks/distributed_overhead.py --device cuda:0 --seconds 20
    python benchmarks/distributed_overhead.py --device cpu --seconds 10 -- --num-worlds 4 --algo td3

Runs ``warpbiped train`` twice with the same arguments (anything after ``--`` is passed on) for ``--seconds``
of training each: once as a plain process, once through torch.distributed's launcher (one rank: the
all-reduces, the rank-0 checks and the reduced metrics run, over NCCL on CUDA and gloo on the CPU). Prints one
JSON line: the device's name, each run's transitions/s (median of the metrics rows after the first, which holds
compilation and the warm-up) and their ratio.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import torch
from timing import device_name, steady_training_rate


def training_rate(launcher: list[str], args: list[str], out: Path) -> float:
    """Median transitions/s of the training rows after the first of one ``warpbiped train`` run."""
    # run from the output's folder: `python -m` puts the working directory first on the import path, and the
    # repository's root would shadow the installed package
    out.mkdir(parents=True)
    subprocess.run([*launcher, "train", *args, "--out", str(out)], check=True, stdout=subprocess.DEVNULL, cwd=out)
    rate = steady_training_rate(out / "metrics.jsonl")
    if rate is None:
        raise SystemExit(f"{out}: fewer than two metrics rows; train longer (--seconds) or log more often")
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--seconds", type=float, default=20.0, help="training seconds of each run")
    parser.add_argument("--log-every", type=int, default=20, help="env steps per metrics row")
    parser.add_argument("train_args", nargs="*", help="more `warpbiped train` arguments, after --")
    args = parser.parse_args()
    if args.seconds <= 0 or args.log_every < 1:
        parser.error(f"--seconds={args.seconds} and --log-every={args.log_every} must be positive")
    if shutil.which("torchrun") is None:
        raise SystemExit("torchrun is not on PATH (it comes with torch)")
    train_args = [
        "--device",
        args.device,
        *args.train_args,
        "--set",
        f"train.max_wall_s={args.seconds}",
        "--set",
        f"train.log_every={args.log_every}",
    ]
    plain = [sys.executable, "-m", "warpbiped.cli"]
    launched = ["torchrun", "--standalone", "--nproc-per-node", "1", "-m", "warpbiped.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        single = training_rate(plain, train_args, Path(tmp) / "single")
        distributed = training_rate(launched, train_args, Path(tmp) / "torchrun")
    print(
        json.dumps(
            {
                "device": device_name(args.device),
                "train_args": train_args,
                "single_transitions_per_s": single,
                "torchrun_1_transitions_per_s": distributed,
                "torchrun_over_single": distributed / single,
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()

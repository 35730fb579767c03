"""``warpbiped export``: a checkpoint's policy as ONNX or TorchScript, checked against the checkpoint."""

from __future__ import annotations

import argparse

from warpbiped.paths import json_text
from warpbiped.train.export import export


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint file of a trained policy")
    parser.add_argument("--out", required=True, help="policy.onnx or policy.pt")


def run(args) -> None:
    print(json_text(export(args.checkpoint, args.out)))

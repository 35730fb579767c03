"""Timing shared by the benchmark scripts."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import warp as wp


def timed(step: Callable[[], None], repeats: int, device) -> float:
    """Wall time [s] of ``repeats`` calls of ``step`` after one warm-up call; on CUDA the step is captured once as
    a CUDA graph and replayed (the device is synchronised before and after)."""
    device = wp.get_device(device)
    step()
    graph = None
    if device.is_cuda:
        with wp.ScopedCapture(device) as capture:
            step()
        graph = capture.graph
    wp.synchronize_device(device)
    began = time.perf_counter()
    for _ in range(repeats):
        if graph is None:
            step()
        else:
            wp.capture_launch(graph)
    wp.synchronize_device(device)
    return time.perf_counter() - began


def device_name(device: str) -> str:
    """The card's name of a torch device string ("cuda:0"), or "cpu"."""
    import torch

    return torch.cuda.get_device_name(torch.device(device)) if device.startswith("cuda") else "cpu"


def steady_training_rate(metrics_file: Path) -> float | None:
    """Median transitions/s of a run's training rows after the first (which holds compilation, graph capture and
    the warm-up); None with fewer than two rows."""
    rows = [json.loads(line) for line in Path(metrics_file).read_text().splitlines()]
    rates = [row["transitions_per_s"] for row in rows if row["row"] == "train"][1:]
    return statistics.median(rates) if rates else None

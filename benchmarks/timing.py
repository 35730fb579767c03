"""Timing shared by the benchmark scripts."""

from __future__ import annotations

import time
from collections.abc import Callable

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

"""Unit quaternions (x, y, z, w) for the tests that turn bodies by hand."""

import math

import numpy as np


def quat_about(axis: int, angle: float) -> np.ndarray:
    """The turn by ``angle`` [rad] about the world axis ``axis`` (0: x, 1: y, 2: z)."""
    q = np.array([0.0, 0.0, 0.0, math.cos(angle / 2)])
    q[axis] = math.sin(angle / 2)
    return q


def quat_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a b (the turn b, then a)."""
    (x1, y1, z1, w1), (x2, y2, z2, w2) = a, b
    return np.array(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )

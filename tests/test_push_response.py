"""benchmarks/push_response.py: the falls by the reference gait's step phase at the push's start."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from push_response import falls_by_phase, phase_edges  # noqa: E402


def test_the_step_phases_are_the_double_support_then_thirds_of_the_swing():
    np.testing.assert_allclose(phase_edges(0.2), [0.0, 0.2, 0.2 + 0.8 / 3, 0.2 + 1.6 / 3, 1.0])


def test_each_fall_counts_in_the_phase_its_push_began_in():
    """Pushes at step phases 0.1 (double support), 0.3, 0.5, 0.8 and 0.9 (the swing's thirds begin at 0.2, 0.467
    and 0.733); the first, third and fourth fell; the last world is not one of ``mine``."""
    phase = np.array([0.1, 0.3, 0.5, 0.8, 0.9])
    fell = np.array([True, False, True, True, True])
    mine = np.array([True, True, True, True, False])
    cells = falls_by_phase(phase, fell, mine, double_support=0.2)
    assert cells == "double support 1 of 1, swing 1/3 0 of 1, swing 2/3 1 of 1, swing 3/3 1 of 1"

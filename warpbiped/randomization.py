"""Domain randomisation of the soil: one soil per world, drawn from ranges of the SCM parameters.

``EnvConfig(soil="random")`` draws each world's :class:`~warpbiped.soil.SoilParams` at construction from
``EnvConfig.soil_ranges`` with the env's seed (:func:`draw_soils`); the soil of a world then stays fixed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from warpbiped.soil import SoilParams

LOG_UNIFORM = ("k_phi", "janosi", "elastic")
"""Parameters drawn log-uniformly (scale-like moduli); the others are drawn uniformly."""

SOIL_STREAM = 0x5011
"""Second seed word of the soil draws, apart from every other random stream of the env."""


@dataclasses.dataclass(frozen=True)
class SoilRanges:
    """(low, high) of each :class:`~warpbiped.soil.SoilParams` field (same units); ``low == high`` fixes it.

    The defaults hold every preset (:data:`~warpbiped.soil.SOIL_PRESETS`): k_φ 0.1e6 … 5.301e6 Pa/mⁿ, k_c 0 and
    1.02e5 Pa/m^(n−1), n 0.793 … 1.1, c 0 … 1.3e3 Pa, φ 30 … 31.1°, K 0.01 … 0.012 m, K_e 4e7 … 4e8 Pa/m.
    ``k_phi``, ``janosi`` and ``elastic`` are drawn log-uniformly, the others uniformly.
    """

    k_phi: tuple[float, float] = (0.8e5, 6e6)
    k_c: tuple[float, float] = (0.0, 1.2e5)
    n: tuple[float, float] = (0.75, 1.15)
    cohesion: tuple[float, float] = (0.0, 1.5e3)
    friction_deg: tuple[float, float] = (28.0, 34.0)
    janosi: tuple[float, float] = (0.008, 0.015)
    elastic: tuple[float, float] = (4e7, 4e8)
    damping: tuple[float, float] = (3e4, 3e4)

    def __post_init__(self):
        for field in dataclasses.fields(self):
            low, high = pair = tuple(getattr(self, field.name))
            if not (len(pair) == 2 and math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"soil_ranges {field.name}={pair!r} must be (low, high), finite, low <= high")
            if field.name in LOG_UNIFORM and low <= 0.0:
                raise ValueError(f"soil_ranges {field.name}={pair!r} is drawn log-uniformly: low must be > 0")
        for corner in (0, 1):  # every draw lies in the box, so valid corners make valid draws (k_phi + k_c > 0 too)
            try:
                SoilParams(**{f.name: getattr(self, f.name)[corner] for f in dataclasses.fields(self)})
            except ValueError as error:
                raise ValueError(f"soil_ranges: {error}") from None


def draw_soils(ranges: SoilRanges, num_worlds: int, seed: int) -> list[SoilParams]:
    """One soil per world, each parameter drawn independently in its range; reproducible per ``seed``."""
    rng = np.random.default_rng((seed, SOIL_STREAM))
    columns = {}
    for field in dataclasses.fields(ranges):
        low, high = getattr(ranges, field.name)
        if field.name in LOG_UNIFORM:
            columns[field.name] = np.exp(rng.uniform(math.log(low), math.log(high), num_worlds))
        else:
            columns[field.name] = rng.uniform(low, high, num_worlds)
    return [SoilParams(**{name: float(values[w]) for name, values in columns.items()}) for w in range(num_worlds)]

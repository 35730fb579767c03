"""Domain randomisation of the soil: one soil per world, drawn from ranges of the SCM parameters.

``EnvConfig(soil="random")`` draws each world's :class:`~warpbiped.soil.SoilParams` at construction from
``EnvConfig.soil_ranges`` with the env's seed (:func:`draw_soils`); the soil of a world then stays fixed.

Drawn independently, the parameters make soft soil rare: a sole sinks deep only where k_φ is low, k_c near 0
and n high at once, a corner of the box. The default spread (``sinkage``) therefore draws the worlds evenly in
the logarithm of their static sinkage under the robot's sole (:meth:`SoleLoad.sinkage`), from the firmest soil of
the box to the softest.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from warpbiped.soil import SoilParams, plate_width, static_sinkage

LOG_UNIFORM = ("k_phi", "janosi", "elastic")
"""Parameters drawn log-uniformly (scale-like moduli); the others are drawn uniformly."""

SOIL_STREAM = 0x5011
"""Second seed word of the soil draws, apart from every other random stream of the env."""

SPREADS = ("sinkage", "parameters")
"""How :func:`draw_soils` spreads the worlds over the box (see ``SoilRanges.spread``)."""

CANDIDATES_PER_WORLD = 32
"""Soils drawn from the box per world, among which the ``sinkage`` spread picks one per world."""


@dataclasses.dataclass(frozen=True)
class SoleLoad:
    """A sole pressing on the soil: the reference load of the ``sinkage`` spread (SI units)."""

    pressure: float
    """Mean sole pressure p [Pa] (the robot's weight on one sole)."""
    width: float
    """Bekker's plate width b [m] (:func:`~warpbiped.soil.plate_width` of the sole)."""

    @classmethod
    def of_robot(cls, robot) -> SoleLoad:
        """The robot's whole weight on one sole: p = M g / (l_x l_y), b = l_x l_y / (l_x + l_y)."""
        length, width = robot.foot_size[0], robot.foot_size[1]
        return cls(pressure=robot.weight / (length * width), width=plate_width(length, width))

    def sinkage(self, k_phi, k_c, n):
        """The static sinkage [m] of this load on soils (k_φ, k_c, n): :func:`~warpbiped.soil.static_sinkage`."""
        return static_sinkage(self.pressure, k_phi, k_c, n, self.width)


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
    spread: str = "sinkage"
    """How the worlds spread over the box: ``sinkage`` evenly in log z_s, the static sinkage of the robot's sole
    (:meth:`SoleLoad.sinkage` of :meth:`SoleLoad.of_robot`), so soils as soft as ``soft`` are as common as
    firm ones; ``parameters``: each parameter drawn on its own (log-uniform or uniform)."""

    def __post_init__(self):
        if self.spread not in SPREADS:
            raise ValueError(f"soil_ranges spread={self.spread!r}; choose one of {SPREADS}")
        for field in parameter_fields(self):
            low, high = pair = tuple(getattr(self, field.name))
            if not (len(pair) == 2 and math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"soil_ranges {field.name}={pair!r} must be (low, high), finite, low <= high")
            if field.name in LOG_UNIFORM and low <= 0.0:
                raise ValueError(f"soil_ranges {field.name}={pair!r} is drawn log-uniformly: low must be > 0")
        for corner in (0, 1):  # every draw lies in the box, so valid corners make valid draws (k_phi + k_c > 0 too)
            try:
                SoilParams(**{f.name: getattr(self, f.name)[corner] for f in parameter_fields(self)})
            except ValueError as error:
                raise ValueError(f"soil_ranges: {error}") from None


def parameter_fields(ranges: SoilRanges) -> list[dataclasses.Field]:
    """The fields of ``ranges`` that are ranges of :class:`~warpbiped.soil.SoilParams` fields."""
    return [field for field in dataclasses.fields(ranges) if field.name != "spread"]


def draw_box(ranges: SoilRanges, count: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``count`` soils, each parameter drawn on its own in its range: name -> values, shape ``(count,)``."""
    columns = {}
    for field in parameter_fields(ranges):
        low, high = getattr(ranges, field.name)
        if field.name in LOG_UNIFORM:
            columns[field.name] = np.exp(rng.uniform(math.log(low), math.log(high), count))
        else:
            columns[field.name] = rng.uniform(low, high, count)
    return columns


def draw_soils(ranges: SoilRanges, num_worlds: int, seed: int, load: SoleLoad) -> list[SoilParams]:
    """One soil per world from the box of ``ranges``, spread as ``ranges.spread`` says; reproducible per ``seed``.

    ``sinkage``: :data:`CANDIDATES_PER_WORLD` soils per world are drawn from the box; each world draws a target
    uniform in [min, max] of the candidates' log z_s (:meth:`SoleLoad.sinkage` of ``load``) and takes the
    candidate nearest to it.
    """
    rng = np.random.default_rng((seed, SOIL_STREAM))
    if ranges.spread == "parameters":
        columns = draw_box(ranges, num_worlds, rng)
    else:
        candidates = draw_box(ranges, CANDIDATES_PER_WORLD * num_worlds, rng)
        log_sinkage = np.log(load.sinkage(candidates["k_phi"], candidates["k_c"], candidates["n"]))
        order = np.argsort(log_sinkage)
        targets = rng.uniform(log_sinkage[order[0]], log_sinkage[order[-1]], num_worlds)
        above = np.clip(np.searchsorted(log_sinkage[order], targets), 1, len(order) - 1)
        below_nearer = targets - log_sinkage[order[above - 1]] < log_sinkage[order[above]] - targets
        picks = order[np.where(below_nearer, above - 1, above)]
        columns = {name: values[picks] for name, values in candidates.items()}
    return [SoilParams(**{name: float(values[w]) for name, values in columns.items()}) for w in range(num_worlds)]

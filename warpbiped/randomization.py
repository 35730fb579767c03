"""Domain randomisation of the soil: one soil per world, drawn from ranges of the SCM parameters.

``EnvConfig(soil="random")`` draws each world's :class:`~warpbiped.soil.SoilParams` at construction from
``EnvConfig.soil_ranges`` with the env's seed (:func:`draw_soils`); the soil of a world then stays fixed.

Drawn independently, the parameters make soft soil rare: a sole sinks deep only where k_φ is low, k_c near 0
and n high at once, a corner of the box. The default spread (``sinkage``) therefore draws the worlds evenly in
the logarithm of their static sinkage under the robot's sole (:meth:`SoleLoad.sinkage`), from the firmest soil of
the box to the softest, and solves for (n, k_c, k_φ) that sink that deep (:func:`draw_even_sinkage`).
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

    def modulus(self, sinkage, n):
        """The Bekker modulus k = k_c / b + k_φ [Pa/mⁿ] under which this load sinks ``sinkage`` [m]: p / zⁿ."""
        return self.pressure / sinkage**n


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
    (:meth:`SoleLoad.sinkage` of :meth:`SoleLoad.of_robot`), from the box's firmest soil to its softest
    (:func:`draw_even_sinkage`); ``parameters``: each parameter drawn on its own (log-uniform or uniform)."""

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


def sinkage_range(ranges: SoilRanges, load: SoleLoad) -> tuple[float, float]:
    """(least, greatest) static sinkage [m] of ``load`` over the box: z = (p / (k_c / b + k_φ))^(1/n) is monotone
    in k_φ, in k_c and, at fixed k, in n, so both lie at corners of (k_φ, k_c, n)."""
    corners = np.array(np.meshgrid(ranges.k_phi, ranges.k_c, ranges.n)).reshape(3, -1)
    z = load.sinkage(*corners)
    return float(z.min()), float(z.max())


def draw_even_sinkage(ranges: SoilRanges, count: int, rng: np.random.Generator, load: SoleLoad) -> dict:
    """``count`` soils of the box, even in log static sinkage: name -> values, shape ``(count,)``.

    Each soil draws a target z with log z uniform over :func:`sinkage_range`, then n uniform among the exponents
    for which the box holds a modulus k = p / zⁿ (k_φ,low + k_c,low / b ≤ k ≤ k_φ,high + k_c,high / b), then k_c
    uniform among the values that leave k_φ = k − k_c / b in its range, and that k_φ. The other parameters are
    drawn as in :func:`draw_box`.
    """
    columns = draw_box(ranges, count, rng)
    low, high = sinkage_range(ranges, load)
    z = np.exp(rng.uniform(math.log(low), math.log(high), count))
    b = load.width
    k_least = ranges.k_phi[0] + ranges.k_c[0] / b
    k_most = ranges.k_phi[1] + ranges.k_c[1] / b
    # k = p / z^n lies in [k_least, k_most] where n log z lies in [log(p / k_most), log(p / k_least)]
    log_z = np.log(z)
    log_z = np.where(np.abs(log_z) > 1e-12, log_z, 1e-12)  # z = 1 m: any n of the box
    ends = np.stack([np.log(load.pressure / k_most) / log_z, np.log(load.pressure / k_least) / log_z])
    n_low = np.clip(ends.min(axis=0), *ranges.n)
    n_high = np.clip(ends.max(axis=0), *ranges.n)
    n = rng.uniform(n_low, n_high)
    k = load.modulus(z, n)
    k_c_low = np.clip(b * (k - ranges.k_phi[1]), *ranges.k_c)
    k_c_high = np.clip(b * (k - ranges.k_phi[0]), *ranges.k_c)
    k_c = rng.uniform(k_c_low, k_c_high)
    columns.update(n=n, k_c=k_c, k_phi=np.clip(k - k_c / b, *ranges.k_phi))
    return columns


def draw_soils(ranges: SoilRanges, num_worlds: int, seed: int, load: SoleLoad) -> list[SoilParams]:
    """One soil per world from the box of ``ranges``, spread as ``ranges.spread`` says (:func:`draw_box` or
    :func:`draw_even_sinkage` under ``load``); reproducible per ``seed``."""
    rng = np.random.default_rng((seed, SOIL_STREAM))
    if ranges.spread == "parameters":
        columns = draw_box(ranges, num_worlds, rng)
    else:
        columns = draw_even_sinkage(ranges, num_worlds, rng, load)
    return [SoilParams(**{name: float(values[w]) for name, values in columns.items()}) for w in range(num_worlds)]

"""Domain randomisation of the soil and of the ground's shape: one of each per world, drawn from ranges.

``EnvConfig(soil="random")`` draws each world's :class:`~warpbiped.soil.SoilParams` at construction from
``EnvConfig.soil_ranges`` with the env's seed (:func:`draw_soils`); the soil of a world then stays fixed. Likewise
``EnvConfig.ground_ranges`` with ``enabled`` draws each world's :class:`~warpbiped.soil.ground.GroundConfig` (flat, a
slope or a rough field: :func:`draw_grounds`).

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
from warpbiped.soil.ground import GROUND_KINDS, MAX_SLOPE_DEG, GroundConfig

LOG_UNIFORM = ("k_phi", "janosi", "elastic")
"""Parameters drawn log-uniformly (scale-like moduli); the others are drawn uniformly."""

SOIL_STREAM = 0x5011
"""Second seed word of the soil draws, apart from every other random stream of the env."""

GROUND_STREAM = 0x6A0D
"""Second seed word of the ground draws."""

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


@dataclasses.dataclass(frozen=True)
class GroundRanges:
    """Ranges of each world's ground (SI units; angles in degrees), drawn at construction when ``enabled``.

    The worlds are split among the kinds (flat, slope, rough) as ``shares`` say (each kind's count within one of
    its share of the worlds, assigned to worlds in a random order); a slope's angle is uniform in ``slope_deg``, a
    rough field's root-mean-square height in ``amplitude`` and its typical wavelength in ``wavelength``.
    """

    enabled: bool = False
    """Draw each world's ground from these ranges (``EnvConfig.ground`` is then not used; SCM soil only)."""
    shares: tuple[float, float, float] = (0.2, 0.4, 0.4)
    """Shares of flat, sloped and rough worlds (each >= 0, summing to 1)."""
    slope_deg: tuple[float, float] = (-8.0, 8.0)
    """(low, high) slope along +x [deg], uphill for a positive angle, within (-45, 45)."""
    amplitude: tuple[float, float] = (0.005, 0.03)
    """(low, high) root-mean-square height of a rough field [m]."""
    wavelength: tuple[float, float] = (0.5, 2.0)
    """(low, high) typical wavelength of a rough field [m]."""

    def __post_init__(self):
        shares = tuple(self.shares)
        if not (
            len(shares) == len(GROUND_KINDS)
            and all(math.isfinite(share) and share >= 0.0 for share in shares)
            and abs(sum(shares) - 1.0) < 1e-6
        ):
            raise ValueError(f"ground_ranges shares={shares!r} must be shares of {GROUND_KINDS}, >= 0, summing to 1")
        for name in ("slope_deg", "amplitude", "wavelength"):
            low, high = pair = tuple(getattr(self, name))
            if not (len(pair) == 2 and math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"ground_ranges {name}={pair!r} must be (low, high), finite, low <= high")
        if not (-MAX_SLOPE_DEG < self.slope_deg[0] and self.slope_deg[1] < MAX_SLOPE_DEG):
            raise ValueError(
                f"ground_ranges slope_deg={tuple(self.slope_deg)!r} must lie within (-{MAX_SLOPE_DEG:g}, "
                f"{MAX_SLOPE_DEG:g}) deg"
            )
        if self.amplitude[0] < 0.0:
            raise ValueError(f"ground_ranges amplitude={tuple(self.amplitude)!r} must be >= 0 m")
        if self.wavelength[0] <= 0.0:
            raise ValueError(f"ground_ranges wavelength={tuple(self.wavelength)!r} must be > 0 m")


def draw_grounds(ranges: GroundRanges, num_worlds: int, seed: int) -> tuple[GroundConfig, ...]:
    """One ground per world from ``ranges`` (see :class:`GroundRanges`); reproducible per ``seed``. A rough
    world's waves are seeded by ``seed`` and the world (:meth:`GroundConfig.waves`)."""
    rng = np.random.default_rng((seed, GROUND_STREAM))
    # world w of an even split at quantile (w + 1/2) / n, then the worlds shuffled
    bounds = np.cumsum(ranges.shares)
    kinds = np.minimum(np.searchsorted(bounds, (np.arange(num_worlds) + 0.5) / num_worlds), len(GROUND_KINDS) - 1)
    kinds = rng.permutation(kinds)
    slope = rng.uniform(*ranges.slope_deg, num_worlds)
    amplitude = rng.uniform(*ranges.amplitude, num_worlds)
    wavelength = rng.uniform(*ranges.wavelength, num_worlds)
    shape = {
        "flat": lambda w: {},
        "slope": lambda w: {"slope_deg": float(slope[w])},
        "rough": lambda w: {"amplitude": float(amplitude[w]), "wavelength": float(wavelength[w]), "seed": seed},
    }
    return tuple(GroundConfig(GROUND_KINDS[k], **shape[GROUND_KINDS[k]](w)) for w, k in enumerate(kinds))

"""The shape of the undeformed ground: flat, a slope, or a seeded rough field, chosen per world.

:class:`GroundConfig` describes one world's ground; :class:`Ground` packs one per world into the Warp arrays
the kernels read (:class:`warpbiped.kernels.ground.GroundShapes`) and answers host queries of the level z0.
The same z0(x, y) gives the SCM nodes their undeformed level (also the rows a moving soil window recycles),
the rigid ground's height field, the fall test and the evaluation's sinkage.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import newton
import numpy as np
import warp as wp

from warpbiped.kernels import ground as kernels

GROUND_KINDS = ("flat", "slope", "rough")
ROUGH_WAVES = 16
"""Waves summed in a rough field."""
MAX_SLOPE_DEG = 45.0
"""Slopes must be steeper than -this and less steep than this [deg]."""
RIGID_FIELD_SPACING = 0.05
"""Sample spacing of a rigid rough ground's height field [m]."""
RIGID_FIELD_EXTENT = ((-5.0, 95.0), (-2.0, 2.0))
"""x and y ranges [m] covered by a rigid rough ground's height field (Newton's height fields are finite)."""


@dataclasses.dataclass(frozen=True)
class GroundConfig:
    """One world's undeformed ground (SI units; angles in degrees).

    * ``flat``: z0 = height;
    * ``slope``: z0 = height + tan(slope_deg) x, uphill along +x for a positive angle;
    * ``rough``: z0 = height + sum of ``ROUGH_WAVES`` cosines of random directions and phases, wavelengths
      uniform in [wavelength / 2, 3 wavelength / 2] and equal amplitudes sqrt(2 / M) * amplitude, so that the
      field has mean 0 and root-mean-square ``amplitude`` over the plane. The waves are drawn from
      ``(seed, world)``: the same seed gives the same field, each world its own.
    """

    kind: str = "flat"
    height: float = 0.0
    """Level at the origin [m]."""
    slope_deg: float = 0.0
    """Slope along +x [deg] (``slope``)."""
    amplitude: float = 0.02
    """Root-mean-square height [m] (``rough``)."""
    wavelength: float = 1.0
    """Typical wavelength [m] (``rough``)."""
    seed: int = 0
    """Seed of the waves (``rough``)."""

    def __post_init__(self):
        if self.kind not in GROUND_KINDS:
            raise ValueError(f"ground kind={self.kind!r}; choose one of {GROUND_KINDS}")
        if not math.isfinite(self.height):
            raise ValueError(f"ground height={self.height!r} must be a finite number of metres")
        if not (math.isfinite(self.slope_deg) and abs(self.slope_deg) < MAX_SLOPE_DEG):
            raise ValueError(
                f"ground slope_deg={self.slope_deg!r} must be within (-{MAX_SLOPE_DEG}, {MAX_SLOPE_DEG}) deg"
            )
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0.0):
            raise ValueError(f"ground amplitude={self.amplitude!r} (roughness) must be >= 0 m")
        if not (math.isfinite(self.wavelength) and self.wavelength > 0.0):
            raise ValueError(f"ground wavelength={self.wavelength!r} must be a positive number of metres")

    @property
    def grade(self) -> float:
        """dz0/dx [-]."""
        return math.tan(math.radians(self.slope_deg)) if self.kind == "slope" else 0.0

    def waves(self, world: int) -> np.ndarray:
        """(k_x, k_y, phi, a) of each wave of ``world``'s field, ``(ROUGH_WAVES, 4)`` (zero unless ``rough``)."""
        waves = np.zeros((ROUGH_WAVES, 4))
        if self.kind != "rough":
            return waves
        rng = np.random.default_rng([self.seed, world])
        wavenumber = 2.0 * math.pi / (self.wavelength * rng.uniform(0.5, 1.5, ROUGH_WAVES))
        direction = rng.uniform(0.0, 2.0 * math.pi, ROUGH_WAVES)
        waves[:, 0] = wavenumber * np.cos(direction)
        waves[:, 1] = wavenumber * np.sin(direction)
        waves[:, 2] = rng.uniform(0.0, 2.0 * math.pi, ROUGH_WAVES)
        waves[:, 3] = self.amplitude * math.sqrt(2.0 / ROUGH_WAVES)
        return waves


SPEC_FIELDS = {"flat": (), "slope": ("slope_deg",), "rough": ("amplitude", "wavelength")}
"""The numbers of each kind's command-line spec ``KIND:NUMBER:...`` (:func:`parse_ground`), in order."""
GROUND_SPECS = "flat, slope:DEG, rough:AMPLITUDE:WAVELENGTH (m)"
"""The command-line ground specs, for help and errors."""


def parse_ground(spec: str, seed: int = 0) -> GroundConfig:
    """The ground of a command-line spec: ``flat``, ``slope:DEG`` (uphill along +x for DEG > 0) or
    ``rough:AMPLITUDE:WAVELENGTH`` (root-mean-square height and typical wavelength [m], the waves drawn from
    ``seed``). A ValueError names a bad spec."""
    kind, *numbers = spec.split(":")
    if kind not in SPEC_FIELDS or len(numbers) != len(SPEC_FIELDS[kind]):
        raise ValueError(f"ground={spec!r} is not one of {GROUND_SPECS}")
    try:
        values = [float(number) for number in numbers]
    except ValueError:
        raise ValueError(f"ground={spec!r}: {':'.join(numbers)} must be numbers ({GROUND_SPECS})") from None
    fields = dict(zip(SPEC_FIELDS[kind], values)) | ({"seed": seed} if kind == "rough" else {})
    try:
        return GroundConfig(kind, **fields)
    except ValueError as error:
        raise ValueError(f"ground={spec!r}: {error}") from None


def ground_config(value) -> GroundConfig | tuple[GroundConfig, ...]:
    """A ground as configs take it: a GroundConfig or a tuple of them, also from their ``dataclasses.asdict``
    form (a dict, or a list of dicts, as a saved config holds them)."""
    if isinstance(value, dict):
        return GroundConfig(**value)
    if isinstance(value, (list, tuple)):
        return tuple(ground_config(v) for v in value)
    if not isinstance(value, GroundConfig):
        raise ValueError(f"ground={value!r} must be a GroundConfig or a sequence of them")
    return value


def per_world(grounds: GroundConfig | Sequence[GroundConfig], num_worlds: int) -> list[GroundConfig]:
    """One ground per world: a single config for all, or a sequence cycled over the worlds (world w gets
    ``grounds[w % len(grounds)]``, so that a batch mixes them evenly)."""
    if isinstance(grounds, GroundConfig):
        return [grounds] * num_worlds
    grounds = list(grounds)
    if not grounds or not all(isinstance(g, GroundConfig) for g in grounds):
        raise ValueError(f"ground must be a GroundConfig or a non-empty sequence of them, got {grounds!r}")
    return [grounds[w % len(grounds)] for w in range(num_worlds)]


class Ground:
    """The undeformed ground of ``num_worlds`` worlds on ``device`` (see the module docstring).

    ``shared``: every world gets world 0's ground (rigid ground: one static Newton shape for all worlds).
    """

    def __init__(
        self,
        num_worlds: int,
        grounds: GroundConfig | Sequence[GroundConfig] = GroundConfig(),
        device=None,
        shared: bool = False,
    ):
        self.num_worlds = num_worlds
        self.device = wp.get_device(device)
        self.configs = per_world(grounds, num_worlds)
        self.shared = shared
        waves = np.stack([g.waves(0 if shared else w) for w, g in enumerate(self.configs)])  # (world, wave, 4)
        if shared and len({g for g in self.configs}) > 1:
            raise ValueError("a shared ground takes one ground shape for every world")
        s = kernels.GroundShapes()
        s.height = wp.array([g.height for g in self.configs], dtype=float, device=self.device)  # (world,)
        s.grade = wp.array([g.grade for g in self.configs], dtype=float, device=self.device)  # (world,)
        s.relief = wp.array(np.abs(waves[..., 3]).sum(axis=1), dtype=float, device=self.device)  # (world,)
        s.waves = wp.array(waves, dtype=wp.vec4, device=self.device)  # (world, wave)
        self.shapes = s

    @property
    def flat(self) -> bool:
        """True when every world's ground is flat and at the same height."""
        return all(g.kind == "flat" and g.height == self.configs[0].height for g in self.configs)

    def level(self, world, x, y) -> np.ndarray:
        """z0 [m] at points ``(x, y)`` [m] of worlds ``world`` (numpy-broadcastable; copies to the host)."""
        world, x, y = np.broadcast_arrays(
            np.asarray(world, dtype=np.int32), np.asarray(x, dtype=np.float32), np.asarray(y, dtype=np.float32)
        )
        if world.size == 0:
            return np.zeros(world.shape, dtype=np.float32)
        d = self.device
        xy = wp.array(np.stack([x.ravel(), y.ravel()], axis=1), dtype=wp.vec2, device=d)
        z = wp.zeros(world.size, dtype=float, device=d)
        wp.launch(
            kernels.sample_ground,
            world.size,
            inputs=[self.shapes, wp.array(world.ravel(), dtype=int, device=d), xy, z],
            device=d,
        )
        return z.numpy().reshape(world.shape)


def add_rigid_ground(builder: newton.ModelBuilder, ground: Ground) -> None:
    """Add the rigid ground of a shared :class:`Ground` to ``builder`` as a static shape of all worlds: a
    plane (flat or sloped) or a height field sampled from the rough field over ``RIGID_FIELD_EXTENT``."""
    if not ground.shared:
        raise ValueError("rigid ground needs a shared Ground (one shape for every world)")
    config = ground.configs[0]
    if config.kind == "flat":
        builder.add_ground_plane(height=config.height)
        return
    if config.kind == "slope":
        angle = math.radians(config.slope_deg)  # z = h + tan(angle) x  <=>  -sin x + cos z - h cos = 0
        builder.add_shape_plane(
            (-math.sin(angle), 0.0, math.cos(angle), -config.height * math.cos(angle)), width=0.0, length=0.0
        )
        return
    (x0, x1), (y0, y1) = RIGID_FIELD_EXTENT
    xs = np.arange(x0, x1 + 0.5 * RIGID_FIELD_SPACING, RIGID_FIELD_SPACING)
    ys = np.arange(y0, y1 + 0.5 * RIGID_FIELD_SPACING, RIGID_FIELD_SPACING)
    x, y = np.meshgrid(xs, ys)  # (row = y, column = x), Newton's height-field layout
    z = ground.level(0, x, y)
    field = newton.Heightfield(z, nrow=len(ys), ncol=len(xs), hx=0.5 * (x1 - x0), hy=0.5 * (y1 - y0))
    centre = wp.vec3(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0)
    builder.add_shape_heightfield(xform=wp.transform(centre, wp.quat_identity()), heightfield=field)

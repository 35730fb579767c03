"""Soil parameters of the Soil Contact Model (SCM) and the named presets.

One :class:`SoilParams` describes one soil. A batch of worlds may hold different soils:
:func:`soil_array` packs one entry per world into a Warp array of shape ``(world,)``.

The sub-package ``warpbiped.soil`` is the soil and the ground: these parameters, :mod:`~warpbiped.soil.ground`
(the undeformed ground per world), :mod:`~warpbiped.soil.terrain` (the soil windows and the launch code of an SCM
step) and :mod:`~warpbiped.soil.bevameter` (the plate tests).
"""

from __future__ import annotations

import dataclasses
import math
import typing
import warnings
from collections.abc import Sequence

import numpy as np
import warp as wp

from warpbiped.kernels.scm import SoilModel
from warpbiped.values import parse_value

RIGID = "rigid"
"""Name of the non-deformable ground: no SCM, Newton's own rigid contact."""


@dataclasses.dataclass(frozen=True)
class SoilParams:
    """Bekker–Wong / Mohr–Coulomb / Janosi–Hanamoto soil, SI units.

    Pressure under a plate of width ``b`` loaded past yield: ``sigma = (k_c / b + k_phi) * s**n``.
    Shear limit: ``tau_max = cohesion + sigma * tan(friction_deg)``, reached as
    ``tau = tau_max * (1 - exp(-j / janosi))`` over the shear displacement ``j``.
    Passive earth pressure on a buried face pushed into the soil (Rankine), at depth ``z`` below the surface:
    ``sigma_p = K_p * unit_weight * z + 2 * cohesion * sqrt(K_p)`` with ``K_p = tan^2(45 deg + friction_deg / 2)``.
    """

    k_phi: float = 0.2e6
    """Frictional modulus k_φ [Pa/m^n]."""
    k_c: float = 0.0
    """Cohesive modulus k_c [Pa/m^(n-1)]."""
    n: float = 1.1
    """Sinkage exponent n [-]."""
    cohesion: float = 0.0
    """Cohesion c [Pa]."""
    friction_deg: float = 30.0
    """Internal friction angle φ [deg]."""
    janosi: float = 0.01
    """Janosi–Hanamoto shear modulus K [m]."""
    elastic: float = 4e7
    """Elastic stiffness K_e [Pa/m] of unloading and reloading below yield; at least k_phi (otherwise the plastic
    sinkage s_p = s - sigma / K_e would shrink under a growing load)."""
    damping: float = 3e4
    """Vertical damping R [Pa·s/m]; it damps the rate of the elastic shear displacement too."""
    bulldozing: bool = False
    """Soil pushed out of the footprint heaps up on the rim and ahead of a dragged foot and flows down to the
    repose angle, volume conserved (off: SCM's compaction only)."""
    repose_deg: float = 40.0
    """Repose (flow) angle [deg] of bulldozed soil, in (0, 90) (Chrono's erosion angle)."""
    unit_weight: float = 14e3
    """Unit weight γ [N/m^3] (weight of soil per volume) of the passive earth pressure K_p γ z on buried faces;
    14 kN/m^3 is a loose dry soil (Das, Principles of Geotechnical Engineering: loose uniform sand 14.5 kN/m^3,
    dense 18 kN/m^3)."""

    def __post_init__(self):
        checks = {
            "k_phi": self.k_phi >= 0.0,
            "k_c": self.k_c >= 0.0,
            "n": self.n > 0.0,
            "cohesion": self.cohesion >= 0.0,
            "friction_deg": 0.0 <= self.friction_deg < 90.0,
            "janosi": self.janosi > 0.0,
            "elastic": self.elastic > 0.0,
            "damping": self.damping >= 0.0,
            "repose_deg": 0.0 < self.repose_deg < 90.0,
            "unit_weight": self.unit_weight >= 0.0,
        }
        valid_ranges = {
            "k_phi": ">= 0",
            "k_c": ">= 0",
            "n": "> 0",
            "cohesion": ">= 0",
            "friction_deg": "in [0, 90)",
            "janosi": "> 0",
            "elastic": "> 0",
            "damping": ">= 0",
            "repose_deg": "in (0, 90)",
            "unit_weight": ">= 0",
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise ValueError(f"soil parameter {name}={value!r} is invalid: must be finite and {valid_ranges[name]}")
        if not isinstance(self.bulldozing, bool):
            raise ValueError(f"soil parameter bulldozing={self.bulldozing!r} must be True or False")
        if self.k_phi + self.k_c <= 0.0:
            raise ValueError(f"soil parameters k_phi={self.k_phi!r} and k_c={self.k_c!r}: k_phi + k_c must be > 0")
        if self.elastic < self.k_phi:
            raise ValueError(
                f"soil parameter elastic={self.elastic!r} is below k_phi={self.k_phi!r}: the elastic stiffness K_e"
                " must be >= k_phi"
            )

    def bekker_modulus(self, width_m: float) -> float:
        """k = k_c / b + k_φ [Pa/m^n] for a contact patch of width ``b`` [m]."""
        return self.k_c / width_m + self.k_phi

    def static_sinkage(self, pressure: float, width_m: float) -> float:
        """The sinkage [m] of a patch of width ``b`` [m] carrying ``pressure`` [Pa]: :func:`static_sinkage`."""
        return static_sinkage(pressure, self.k_phi, self.k_c, self.n, width_m)

    @property
    def passive_coefficient(self) -> float:
        """Rankine's passive earth pressure coefficient K_p = tan^2(45 deg + phi / 2) [-] (3 at phi = 30 deg)."""
        return math.tan(math.radians(45.0 + 0.5 * self.friction_deg)) ** 2

    def replace(self, **changes) -> SoilParams:
        """A copy with the given fields changed (``None`` values are ignored), validated again."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})


def plate_width(lx: float, ly: float) -> float:
    """Bekker's b = 2 A / L of an lx x ly plate, as of the SCM's contact patches: lx ly / (lx + ly) [m]."""
    return lx * ly / (lx + ly)


def static_sinkage(pressure, k_phi, k_c, n, width):
    """Bekker's static sinkage [m] of a patch of width b carrying p: p = (k_c / b + k_φ) z^n, so
    z = (p / (k_c / b + k_φ))^(1/n). Takes floats or numpy arrays (one soil per entry)."""
    return (pressure / (k_c / width + k_phi)) ** (1.0 / n)


SOIL_PRESETS: dict[str, SoilParams] = {
    # The source study's soft soil (a loose soil: unit weight 14 kN/m^3, the default).
    "soft": SoilParams(),
    # A firmer dry sand: 15 kN/m^3, a typical dry sand between Das's loose and dense uniform sands.
    "mid": SoilParams(k_phi=2e6, elastic=2e8, unit_weight=15e3),
    # Wong's LETE sand; 16 kN/m^3 taken for a medium-dense dry sand (Das: 14.5 loose, 18 dense uniform sand).
    "lete_sand": SoilParams(
        k_phi=5.301e6,
        k_c=1.02e5,
        n=0.793,
        cohesion=1.3e3,
        friction_deg=31.1,
        janosi=0.012,
        elastic=4e8,
        unit_weight=16e3,
    ),
    # The soft soil with half its frictional modulus: its sole sinks about twice as deep as on soft (the same
    # loose soil, 14 kN/m^3).
    "soft_half_kphi": SoilParams(k_phi=1e5),
}
"""Deformable soils by name. ``"rigid"`` (:data:`RIGID`) is the non-deformable ground, not an SCM soil."""


def explicit_step_limit(damping_ratio: float) -> float:
    """Largest stable omega dt of the explicit soil spring under semi-implicit Euler.

    A mass on a spring k and a damper c whose force is taken from the state at the start of the step,
    v <- v - (omega^2 x + 2 zeta omega v) dt, x <- x + v dt, is stable for
    omega dt < 2 (sqrt(1 + zeta^2) - zeta), with zeta = c / (2 m omega) (2 when undamped).
    """
    return 2.0 * (math.sqrt(1.0 + damping_ratio**2) - damping_ratio)


def check_stability(
    soil: SoilParams, mass: float, area: float, dt: float, spacing: float, body: str, soil_name: str
) -> float:
    """omega dt of a body of ``mass`` [kg] resting with ``area`` [m^2] on the soil, checked against the explicit limit.

    The stiffest soil contact is elastic: n loaded nodes of area spacing^2 each, k = n K_e spacing^2 = K_e A, so
    omega = sqrt(K_e A / m), with A at least one node's area. The damping ratio zeta = R A / (2 m omega) lowers the
    limit (:func:`explicit_step_limit`). Returns omega dt; warns (``RuntimeWarning``) above 1 and raises
    ``ValueError`` above the limit, naming the soil, the body and the largest stable ``dt``.
    """
    if not (mass > 0.0 and area > 0.0 and dt > 0.0):
        raise ValueError(f"stability check of {body!r}: mass={mass!r} kg, area={area!r} m^2, dt={dt!r} s must be > 0")
    area = max(area, spacing * spacing)
    omega = math.sqrt(soil.elastic * area / mass)
    limit = explicit_step_limit(soil.damping * area / (2.0 * mass * omega))
    omega_dt = omega * dt
    what = (
        f"{body!r} ({mass:g} kg on {area:.3g} m^2) on soil {soil_name!r} (K_e = {soil.elastic:g} Pa/m)"
        f" at dt = {dt:g} s: omega dt = {omega_dt:.3g}"
    )
    if omega_dt > limit:
        raise ValueError(
            f"the explicit soil step is unstable for {what} > {limit:.3g}; the largest stable dt is"
            f" {limit / omega:.3g} s (omega dt <= 1 at dt <= {1.0 / omega:.3g} s)"
        )
    if omega_dt > 1.0:
        warnings.warn(
            f"little stability margin for {what} (explicit limit {limit:.3g}); dt <= {1.0 / omega:.3g} s keeps omega dt"
            " <= 1",
            RuntimeWarning,
            stacklevel=2,
        )
    return omega_dt


def soil_preset(name: str) -> SoilParams:
    """The SCM soil called ``name``: a preset of :data:`SOIL_PRESETS`, or ``PRESET:FIELD=VALUE,...``, the preset
    with those :class:`SoilParams` fields changed (``soft:k_phi=1e5,n=1.0``; ``bulldozing=true``). Raises
    ``ValueError`` naming an unknown preset or field, or a bad value."""
    preset, colon, changes = name.partition(":")
    if preset not in SOIL_PRESETS:
        known = ", ".join([*SOIL_PRESETS, RIGID])
        raise ValueError(f"unknown soil {preset!r}; known soils: {known} ('rigid' has no SCM parameters)")
    if not colon:
        return SOIL_PRESETS[preset]
    fields = typing.get_type_hints(SoilParams)
    values = {}
    for change in changes.split(","):
        key, equals, text = change.partition("=")
        if key not in fields or not equals:
            raise ValueError(f"soil {name!r}: {change!r} is not FIELD=VALUE with FIELD one of {', '.join(fields)}")
        values[key] = parse_value(text, fields[key], key=f"soil {name!r}: {key}")
    return dataclasses.replace(SOIL_PRESETS[preset], **values)


def soil_array(soils: SoilParams | Sequence[SoilParams], num_worlds: int, device=None) -> wp.array:
    """Per-world soil parameters as a Warp array of :class:`SoilModel`, shape ``(world,)``.

    ``soils`` is one soil for every world or a sequence with one soil per world.
    """
    if isinstance(soils, SoilParams):
        soils = [soils] * num_worlds
    if len(soils) != num_worlds:
        raise ValueError(f"got {len(soils)} soils for {num_worlds} worlds; give one soil or one per world")
    values = []
    for soil in soils:
        model = SoilModel()
        model.k_phi = soil.k_phi
        model.k_c = soil.k_c
        model.n = soil.n
        model.cohesion = soil.cohesion
        model.tan_phi = math.tan(math.radians(soil.friction_deg))
        model.janosi = soil.janosi
        model.elastic = soil.elastic
        model.damping = soil.damping
        model.unit_weight = soil.unit_weight
        model.passive_coefficient = soil.passive_coefficient
        values.append(model)
    return wp.array(values, dtype=SoilModel, device=device)


def repose_slopes(soils: SoilParams | Sequence[SoilParams], num_worlds: int, device=None) -> wp.array:
    """tan(repose angle) of each world's soil where it bulldozes, else 0, shape ``(world,)``."""
    if isinstance(soils, SoilParams):
        soils = [soils] * num_worlds
    slopes = [math.tan(math.radians(s.repose_deg)) if s.bulldozing else 0.0 for s in soils]
    return wp.array(np.asarray(slopes, dtype=np.float32), dtype=float, device=device)


def any_bulldozing(soils: SoilParams | Sequence[SoilParams]) -> bool:
    """True when some soil bulldozes, so the displaced soil must be tracked."""
    if isinstance(soils, SoilParams):
        soils = [soils]
    return any(s.bulldozing for s in soils)


def any_cohesive(soils: SoilParams | Sequence[SoilParams]) -> bool:
    """True when some soil has k_c > 0, so the contact-patch width b must be computed."""
    if isinstance(soils, SoilParams):
        soils = [soils]
    return bool(np.any([s.k_c > 0.0 for s in soils]))

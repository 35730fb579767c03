"""Soil parameters of the Soil Contact Model (SCM) and the named presets.

One :class:`SoilParams` describes one soil. A batch of worlds may hold different soils:
:func:`soil_array` packs one entry per world into a Warp array of shape ``(world,)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import warp as wp

from warpbiped.kernels.scm import SoilModel

RIGID = "rigid"
"""Name of the non-deformable ground: no SCM, Newton's own rigid contact."""


@dataclasses.dataclass(frozen=True)
class SoilParams:
    """Bekker–Wong / Mohr–Coulomb / Janosi–Hanamoto soil, SI units.

    Pressure under a plate of width ``b`` loaded past yield: ``sigma = (k_c / b + k_phi) * s**n``.
    Shear limit: ``tau_max = cohesion + sigma * tan(friction_deg)``, reached as
    ``tau = tau_max * (1 - exp(-j / janosi))`` over the shear displacement ``j``.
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
    """Elastic stiffness K_e [Pa/m] of unloading and reloading below yield."""
    damping: float = 3e4
    """Vertical damping R [Pa·s/m]."""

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
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise ValueError(f"soil parameter {name}={value!r} is invalid: must be finite and {valid_ranges[name]}")
        if self.k_phi + self.k_c <= 0.0:
            raise ValueError(f"soil parameters k_phi={self.k_phi!r} and k_c={self.k_c!r}: k_phi + k_c must be > 0")

    def bekker_modulus(self, width_m: float) -> float:
        """k = k_c / b + k_φ [Pa/m^n] for a contact patch of width ``b`` [m]."""
        return self.k_c / width_m + self.k_phi

    def replace(self, **changes) -> SoilParams:
        """A copy with the given fields changed (``None`` values are ignored), validated again."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})


SOIL_PRESETS: dict[str, SoilParams] = {
    # The source study's soft soil.
    "soft": SoilParams(),
    "mid": SoilParams(k_phi=2e6, elastic=2e8),
    # Wong's LETE sand.
    "lete_sand": SoilParams(
        k_phi=5.301e6, k_c=1.02e5, n=0.793, cohesion=1.3e3, friction_deg=31.1, janosi=0.012, elastic=4e8
    ),
}
"""Deformable soils by name. ``"rigid"`` (:data:`RIGID`) is the non-deformable ground, not an SCM soil."""


def soil_preset(name: str) -> SoilParams:
    """The SCM soil called ``name``; raises ``ValueError`` listing the known names."""
    try:
        return SOIL_PRESETS[name]
    except KeyError:
        known = ", ".join([*SOIL_PRESETS, RIGID])
        raise ValueError(f"unknown soil {name!r}; known soils: {known} ('rigid' has no SCM parameters)") from None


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
        values.append(model)
    return wp.array(values, dtype=SoilModel, device=device)


def any_cohesive(soils: SoilParams | Sequence[SoilParams]) -> bool:
    """True when some soil has k_c > 0, so the contact-patch width b must be computed."""
    if isinstance(soils, SoilParams):
        soils = [soils]
    return bool(np.any([s.k_c > 0.0 for s in soils]))

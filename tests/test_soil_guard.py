"""The explicit-step guard and the K_e >= k_phi check, against the closed-form stability limit."""

import math
import warnings

import numpy as np
import pytest
from newton import GeoType

from warpbiped.cli import main
from warpbiped.soil import (
    SOIL_PRESETS,
    SoilParams,
    check_stability,
    explicit_step_limit,
)
from warpbiped.soil.terrain import footprint_area

FOOT_AREA = 0.09 * 0.06
"""The biped's 9 x 6 cm sole [m^2]."""


def test_lete_sand_at_2ms_is_refused_naming_soil_body_and_largest_dt():
    soil = SOIL_PRESETS["lete_sand"]
    omega = math.sqrt(soil.elastic * FOOT_AREA / 1.0)  # 1 kg foot: about 1470 rad/s
    zeta = soil.damping * FOOT_AREA / (2.0 * omega)
    largest_dt = 2.0 * (math.sqrt(1.0 + zeta**2) - zeta) / omega  # about 1.29 ms
    with pytest.raises(ValueError) as error:
        check_stability(soil, 1.0, FOOT_AREA, 2e-3, 0.01, "left_foot", "lete_sand")
    message = str(error.value)
    assert "'left_foot'" in message and "'lete_sand'" in message
    assert f"largest stable dt is {largest_dt:.3g} s" in message


def test_lete_sand_at_1ms_is_accepted_with_a_margin_warning():
    soil = SOIL_PRESETS["lete_sand"]
    with pytest.warns(RuntimeWarning, match="little stability margin"):
        omega_dt = check_stability(soil, 1.0, FOOT_AREA, 1e-3, 0.01, "left_foot", "lete_sand")
    assert omega_dt == pytest.approx(math.sqrt(soil.elastic * FOOT_AREA) * 1e-3, rel=1e-12)


def test_soft_soil_at_1ms_passes_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        omega_dt = check_stability(SOIL_PRESETS["soft"], 1.0, FOOT_AREA, 1e-3, 0.01, "foot", "soft")
    assert omega_dt == pytest.approx(0.465, abs=1e-3)


def test_a_body_smaller_than_a_node_loads_at_least_one_node():
    soil = SOIL_PRESETS["soft"]
    omega_dt = check_stability(soil, 0.01, 1e-6, 1e-3, 0.01, "pebble", "soft")
    assert omega_dt == pytest.approx(math.sqrt(soil.elastic * 1e-4 / 0.01) * 1e-3, rel=1e-12)


def test_explicit_limit_matches_the_amplification_matrix():
    """Spectral radius of semi-implicit Euler with explicit damping crosses 1 exactly at the limit."""
    for zeta in (0.0, 0.05, 0.5):
        h = explicit_step_limit(zeta)

        def radius(x, zeta=zeta):
            m = np.array([[1 - x * x, x * (1 - 2 * zeta * x)], [-x, 1 - 2 * zeta * x]])  # (omega x, v) per step
            return np.max(np.abs(np.linalg.eigvals(m)))

        assert radius(0.999 * h) <= 1.0 + 1e-9 and radius(1.001 * h) > 1.0


def test_footprint_areas():
    assert footprint_area(GeoType.BOX, (0.045, 0.03, 0.01)) == pytest.approx(FOOT_AREA)
    assert footprint_area(GeoType.SPHERE, (0.1, 0, 0)) == pytest.approx(math.pi * 0.01)
    assert footprint_area(GeoType.CAPSULE, (0.02, 0.05, 0)) == pytest.approx(0.004 + math.pi * 4e-4)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    assert footprint_area(GeoType.MESH, (0.045, 0.03, 0.01), corners) == pytest.approx(FOOT_AREA)


def test_elastic_stiffness_below_k_phi_is_refused():
    with pytest.raises(ValueError, match="elastic=1000.0 is below k_phi=200000.0"):
        SoilParams(elastic=1000.0)
    SoilParams(elastic=2e5)  # K_e = k_phi is allowed


def test_cli_refuses_soft_elastic_and_unstable_steps(capsys):
    assert main(["bevameter", "load", "--elastic", "1000", "--mass", "1", "--plate", "0.09", "0.06"]) == 2
    assert "elastic=1000.0 is below k_phi" in capsys.readouterr().err
    args = ["bevameter", "load", "--soil", "lete_sand", "--mass", "1", "--plate", "0.09", "0.06", "--dt", "2e-3"]
    assert main(args) == 2
    assert "largest stable dt" in capsys.readouterr().err

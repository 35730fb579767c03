"""The virtual bevameter command against the classic plate-test formulas, on every soil preset."""

import csv
import dataclasses
import json
import math

import pytest

from warpbiped.cli import main
from warpbiped.cli.bevameter import SOIL_OVERRIDES
from warpbiped.soil import SOIL_PRESETS, SoilParams
from warpbiped.values import field_docs


def run(capsys, *args):
    assert main(["bevameter", *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_robot_on_one_foot_sinks_as_predicted(capsys):
    out = run(capsys, "load", "--soil", "soft", "--mass", "17.5", "--plate", "0.09", "0.06")
    expected = (17.5 * 9.81 / (0.09 * 0.06 * 0.2e6)) ** (1 / 1.1)  # (W / (A k_phi))^(1/n), about 0.19 m
    assert out["sinkage_m"] == pytest.approx(expected, rel=0.02)
    assert out["analytic_sinkage_m"] == pytest.approx(expected, rel=1e-9)
    assert out["rel_error"] < 0.02


@pytest.mark.parametrize("soil", sorted(SOIL_PRESETS))
def test_sinkage_matches_bekker_on_every_preset(capsys, soil, tmp_path):
    csv_path, png = tmp_path / "s.csv", tmp_path / "s.png"
    out = run(
        capsys,
        "sinkage",
        "--soil",
        soil,
        "--plate",
        "0.09",
        "0.06",
        "--depth",
        "0.05",
        "--csv",
        str(csv_path),
        "--plot",
        str(png),
    )
    s = SOIL_PRESETS[soil]
    k = s.k_c / (0.09 * 0.06 / 0.15) + s.k_phi
    assert out["analytic_pressure_pa"] == pytest.approx(k * 0.05**s.n + s.damping * 0.01, rel=1e-6)
    assert out["rel_error"] < 0.02
    assert out["fit_k"] == pytest.approx(k, rel=0.02) and out["fit_n"] == pytest.approx(s.n, rel=0.02)
    rows = list(csv.DictReader(open(csv_path)))
    assert len(rows) > 1000 and float(rows[-1]["sinkage_m"]) == pytest.approx(0.05, rel=1e-3)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("soil", sorted(SOIL_PRESETS))
def test_shear_matches_janosi_on_every_preset(capsys, soil):
    out = run(capsys, "shear", "--soil", soil, "--plate", "0.09", "0.06", "--pressure", "2e4", "--speed", "0.02")
    s = SOIL_PRESETS[soil]
    tau_max = s.cohesion + 2e4 * math.tan(math.radians(s.friction_deg))
    lx, ly, d, k = 0.09, 0.06, 0.09, s.janosi
    expected = tau_max * ly * ((lx - d) * (1 - math.exp(-d / k)) + d - k * (1 - math.exp(-d / k)))
    assert out["analytic_shear_force_n"] == pytest.approx(expected, rel=1e-9)
    assert out["rel_error"] < 0.02
    assert out["transient_rel_error"] < 0.02  # F(d) over the drag, averaged over each grid row's passage
    assert out["fit_janosi_m"] == pytest.approx(k, rel=0.1)


@pytest.mark.parametrize("soil", ["mid", "lete_sand"])
def test_load_matches_on_stiffer_presets(capsys, soil):
    out = run(capsys, "load", "--soil", soil, "--mass", "10", "--plate", "0.1", "0.1")
    assert out["rel_error"] < 0.02


def test_bad_soil_value_is_a_clear_error(capsys):
    assert main(["bevameter", "load", "--kphi", "-3", "--mass", "1", "--plate", "0.1", "0.1"]) == 2
    assert "k_phi=-3.0" in capsys.readouterr().err


def test_hold_at_half_the_limit_stops_near_the_plate_formula(capsys):
    """A free 11 kg plate (2e4 Pa on 9 x 6 cm) pushed at 0.5 tau_max A holds: no creep after 3 s, and the slip is
    that of the plate formula (rows entering under the leading edge start unsheared) within half a grid row: the
    first row enters at once, unsheared, at a slip of half a row, and the plate lurches on."""
    out = run(capsys, "hold", "--soil", "soft", "--plate", "0.09", "0.06", "--pressure", "2e4", "--lateral", "0.5")
    s = SOIL_PRESETS["soft"]
    assert out["janosi_slip_m"] == pytest.approx(-s.janosi * math.log(0.5), rel=1e-12)
    d, k, lx = out["analytic_slip_m"], s.janosi, 0.09
    assert (1 - math.exp(-d / k)) * (1 - (d + k) / lx) + d / lx == pytest.approx(0.5, rel=1e-9)  # F(d) = 0.5 tau_max A
    assert abs(out["creep_rate_m_per_s"]) < 1e-4
    assert abs(out["slip_m"] - out["analytic_slip_m"]) < 0.5 * 0.01 and not out["reached_travel"]  # grid 0.01 m


def test_hold_above_the_limit_slides(capsys):
    out = run(capsys, "hold", "--soil", "soft", "--plate", "0.09", "0.06", "--pressure", "2e4", "--lateral", "1.1")
    assert out["analytic_slip_m"] is None and out["janosi_slip_m"] is None
    assert out["reached_travel"] and out["creep_rate_m_per_s"] > 0.05


def test_every_soil_field_has_a_documented_bevameter_flag(capsys):
    """The bevameter's flags cover every SoilParams field, and each flag's help is that field's docstring."""
    names = {f.name for f in dataclasses.fields(SoilParams)}
    docs = field_docs(SoilParams)
    assert set(docs) == names  # every field documented where it is declared
    assert set(SOIL_OVERRIDES.values()) | {"bulldozing"} == names
    with pytest.raises(SystemExit):
        main(["bevameter", "sinkage", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    for field in names:
        assert docs[field] in help_text, field


@pytest.mark.parametrize("soil", ["soft", "lete_sand"])
def test_drag_meets_the_rankine_force(capsys, soil):
    """An upright plate 10 cm wide buried 10 cm, dragged 2 mm along its normal: F = w (K_p gamma h^2 / 2 +
    2 c sqrt(K_p) h) on its leading face (c = 0 and c > 0); the SCM's shear on its bottom edge adds to the drag."""
    out = run(capsys, "drag", "--soil", soil, "--plate", "0.15", "0.1", "--depth", "0.1", "--distance", "0.002")
    s = SOIL_PRESETS[soil]
    k_p = math.tan(math.radians(45 + s.friction_deg / 2)) ** 2
    expected = 0.1 * (k_p * s.unit_weight * 0.1**2 / 2 + 2 * s.cohesion * math.sqrt(k_p) * 0.1)
    assert out["analytic_earth_force_n"] == pytest.approx(expected, rel=1e-9)
    assert out["rel_error"] < 0.02
    assert out["drag_force_n"] > out["earth_force_n"] > 0


def test_drag_deeper_than_the_plate_is_a_clear_error(capsys):
    assert main(["bevameter", "drag", "--plate", "0.1", "0.1", "--depth", "0.2"]) == 2
    assert "depth=0.2" in capsys.readouterr().err

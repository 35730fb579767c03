"""A virtual bevameter: the classic terramechanics plate tests, run on the SCM soil.

A rigid box plate (``lx`` x ``ly`` [m], 2 cm thick) on one world of soil:

* :func:`sinkage_test` pushes it in at a slow constant speed and records pressure against sinkage;
* :func:`load_test` ramps a weight onto it slowly and records where it settles;
* :func:`shear_test` settles it under a normal pressure and drags it along x, recording the shear force;
* :func:`hold_test` loads a free plate with a weight, then pushes it along x with a fraction of its shear limit
  and records whether it holds (the Janosi slip) or slides;
* :func:`drag_test` stands the plate up, buried to a depth, and drags it along its normal, recording the passive
  earth pressure on its leading face (Rankine).

The sunk plate of the shear and hold tests meets the earth pressure on its buried leading face too; their
formulas are those of the sole alone, so they run without it unless asked (``earth_pressure``). Every test runs
our soil law or, with ``soil_law="chrono"``, Chrono's (:attr:`~warpbiped.soil.terrain.TerrainConfig.soil_law`).

Each returns a :class:`BevameterResult`: a JSON-ready summary (measured, analytic and relative error) and
the time series. The analytic formulas are the functions ``analytic_*`` below.
For exact areas choose plate sides that are whole multiples of the grid spacing.
"""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import warp as wp
from newton import GeoType

from warpbiped.env.memory import check_fits
from warpbiped.kernels import bevameter as kernels
from warpbiped.robot import GRAVITY
from warpbiped.soil import SoilParams, check_stability, plate_width
from warpbiped.soil.terrain import ContactShapes, Terrain, TerrainConfig

PLATE_THICKNESS = 0.02
"""Plate thickness [m]."""


def analytic_pressure(soil: SoilParams, lx: float, ly: float, sinkage: np.ndarray, speed: float) -> np.ndarray:
    """Plate pushed in at speed v: p(s) = (k_c / b + k_phi) s^n + R v [Pa]."""
    return soil.bekker_modulus(plate_width(lx, ly)) * np.power(sinkage, soil.n) + soil.damping * speed


def analytic_sinkage(soil: SoilParams, lx: float, ly: float, mass: float) -> float:
    """Plate loaded quasi-statically by m g: s = (m g / (A (k_c / b + k_phi)))^(1/n) [m]."""
    return soil.static_sinkage(mass * GRAVITY / (lx * ly), plate_width(lx, ly))


def analytic_shear_force(soil: SoilParams, lx: float, ly: float, pressure: float, displacement, janosi=None):
    """Shear force [N] after dragging d along x under normal pressure sigma.

    Nodes under the plate from the start have slid d, those that entered under the leading edge less:
    F = (c + sigma tan phi) ly [(lx - d)(1 - e^(-d/K)) + d - K (1 - e^(-d/K))].
    """
    k = soil.janosi if janosi is None else janosi
    d = np.asarray(displacement, dtype=float)
    decay = 1.0 - np.exp(-d / k)
    return shear_strength(soil, pressure) * ly * ((lx - d) * decay + d - k * decay)


def analytic_earth_force(soil: SoilParams, width: float, depth: float) -> float:
    """Rankine's passive force [N] on a vertical face of ``width`` [m] buried ``depth`` [m]:
    F = w (K_p gamma h^2 / 2 + 2 c sqrt(K_p) h), K_p = tan^2(45 deg + phi / 2)."""
    k_p = soil.passive_coefficient
    return width * (0.5 * k_p * soil.unit_weight * depth**2 + 2.0 * soil.cohesion * math.sqrt(k_p) * depth)


def shear_strength(soil: SoilParams, pressure: float) -> float:
    """Mohr–Coulomb limit tau_max = c + sigma tan(phi) [Pa]."""
    return soil.cohesion + pressure * math.tan(math.radians(soil.friction_deg))


def janosi_slip(soil: SoilParams, lateral: float) -> float | None:
    """Shear displacement [m] at which one node holds the fraction f of its shear limit, on the Janosi curve:
    tau_max (1 - e^(-J/K)) = f tau_max  =>  J = -K ln(1 - f); None for f >= 1."""
    return -soil.janosi * math.log(1.0 - lateral) if lateral < 1.0 else None


def holding_limit(soil: SoilParams, lx: float) -> float:
    """Largest fraction of tau_max A that a plate of length lx can hold: its shear force after a slip d = lx,
    F(lx) / (tau_max A) = 1 - (K / lx)(1 - e^(-lx/K)) (the rows that entered under the leading edge have slid
    less; beyond lx the force stays there: the plate slides)."""
    return 1.0 - soil.janosi / lx * (1.0 - math.exp(-lx / soil.janosi))


def analytic_hold_slip(soil: SoilParams, lx: float, lateral: float) -> float | None:
    """Slip d [m] of a plate pushed with the fraction f of its shear limit tau_max A: the d <= lx at which its
    shear force (:func:`analytic_shear_force`) is f tau_max A; None above :func:`holding_limit` (it slides).
    F(d) grows monotonically on [0, lx] (dF/dd = tau_max ly (lx - d) e^(-d/K) / K): bisection."""
    if lateral > holding_limit(soil, lx):
        return None

    def fraction(d):
        return float(analytic_shear_force(soil, lx, 1.0, 1.0, d)) / (shear_strength(soil, 1.0) * lx)

    lo, hi = 0.0, lx
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fraction(mid) < lateral else (lo, mid)
    return 0.5 * (lo + hi)


@dataclasses.dataclass
class BevameterResult:
    summary: dict
    """Scalar results, printed as JSON."""
    series: dict[str, np.ndarray]
    """Time series by column name (SI units in the names)."""
    curve: tuple[str, str, str]
    """(x column, y column, analytic y column) of the test's characteristic curve."""

    def write_csv(self, path: str):
        names = list(self.series)
        with open(path, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(names)
            writer.writerows(np.column_stack([self.series[n] for n in names]).tolist())

    def plot(self, path: str, title: str):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        x, y, analytic = self.curve
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(self.series[x], self.series[y], label="SCM (simulated)")
        ax.plot(self.series[x], self.series[analytic], "--", label="analytic")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


class PlateRig:
    """One rigid plate (body 0) over one world of soil, centred so its edges fall between nodes.

    The plate lies flat (``lx`` along x, ``ly`` along y, :data:`PLATE_THICKNESS` thick), or, ``upright``, stands
    on an ``ly`` edge: ``lx`` tall, ``ly`` wide along y, the thickness along x. ``earth_pressure`` and ``soil_law``
    set :attr:`~warpbiped.soil.terrain.TerrainConfig.earth_pressure` and
    :attr:`~warpbiped.soil.terrain.TerrainConfig.soil_law`.
    """

    def __init__(
        self,
        soil: SoilParams,
        lx: float,
        ly: float,
        spacing: float,
        travel: float,
        device=None,
        earth_pressure: bool = True,
        upright: bool = False,
        soil_law: str = "warpbiped",
    ):
        self.soil, self.lx, self.ly = soil, lx, ly
        self.device = wp.get_device(device)
        self.half = 0.5 * np.array([PLATE_THICKNESS, ly, lx] if upright else [lx, ly, PLATE_THICKNESS])
        length_x = 2.0 * self.half[0]  # footprint along x
        margin = 3  # nodes of free soil around the plate
        config = TerrainConfig(
            spacing=spacing,
            length=length_x + travel + 2 * margin * spacing,
            width=ly + 2 * margin * spacing,
            origin=(0.0, 0.0),
            earth_pressure=earth_pressure,
            soil_law=soil_law,
        )
        # the plate covers nodes margin .. margin + n - 1 on each axis, its edges half a spacing beyond
        self.start_x = spacing * (margin + 0.5 * (round(length_x / spacing) - 1))
        self.center_y = spacing * (margin + 0.5 * (round(ly / spacing) - 1))
        shapes = ContactShapes.from_arrays(
            body=[0],
            transform=[[0, 0, 0, 0, 0, 0, 1]],
            shape_type=[int(GeoType.BOX)],
            scale=[self.half],
            shape_ids=[[0]],
            device=self.device,
        )
        nx, ny = config.shape
        check_fits(
            config.bytes_per_world(cohesive=True),
            self.device,
            f"a soil grid of {nx} x {ny} nodes",
            "use a coarser --grid or a smaller --plate",
        )
        self.terrain = Terrain(1, shapes, soil, config, self.device)
        self.surface = self.terrain.ground.configs[0].height
        """Undeformed soil level [m] (flat ground)."""
        self.body_q = wp.zeros(1, dtype=wp.transform, device=self.device)
        self.body_qd = wp.zeros(1, dtype=wp.spatial_vector, device=self.device)
        self.body_com = wp.zeros(1, dtype=wp.vec3, device=self.device)
        self.body_f = wp.zeros(1, dtype=wp.spatial_vector, device=self.device)

    def drive(self, x: float, bottom: float, velocity: tuple[float, float, float]):
        """Place the plate with its sole at height ``bottom`` [m] and centre at ``x`` [m]."""
        position = wp.vec3(x, self.center_y, bottom + self.half[2])
        wp.launch(
            kernels.drive_plate, 1, inputs=[self.body_q, self.body_qd, position, wp.vec3(*velocity)], device=self.device
        )

    def soil_step(self, dt: float):
        self.terrain.step(self.body_q, self.body_qd, self.body_com, self.body_f, dt)

    def add_earth_pressure(self, body_f: wp.array, dt: float):
        """Add the earth pressure on the plate in the last step into ``body_f`` (``(1,)``)."""
        self.terrain.add_earth_pressure(body_f, dt)

    def record(self, row: int, history: wp.array, body_f: wp.array | None = None):
        """history[row] = (centre x, z [m], soil force F_x, F_y, F_z [N]) of ``body_f`` (the rig's by default),
        which is cleared; history shaped ``(step, 5)``."""
        body_f = self.body_f if body_f is None else body_f
        wp.launch(kernels.record_plate, 1, inputs=[self.body_q, body_f, row, history], device=self.device)

    def history(self, steps: int) -> wp.array:
        return wp.zeros((steps, 5), dtype=float, device=self.device)  # (step, [x, z, F_x, F_y, F_z])

    def push(self, mass: float, applied: tuple[float, float, float], dt: float):
        """Advance the free plate of ``mass`` [kg] under the soil force and ``applied`` [N] (weight included)."""
        inputs = [self.body_q, self.body_qd, self.body_f, mass, wp.vec3(*applied), dt]
        wp.launch(kernels.push_plate, 1, inputs=inputs, device=self.device)

    def sinkage_of(self, history: np.ndarray) -> np.ndarray:
        """Sinkage [m] of the sole below the undeformed level, from recorded centre heights."""
        return self.surface - (history[:, 1] - self.half[2])


def _rel_error(measured: float, analytic: float) -> float:
    return float(abs(measured - analytic) / abs(analytic))


def _max_rel_error(measured: np.ndarray, analytic: np.ndarray) -> float:
    return float(np.max(np.abs(measured - analytic) / np.abs(analytic)))


def row_mean(values: np.ndarray, steps: int) -> np.ndarray:
    """Mean of ``values`` over each run of ``steps`` consecutive samples, one per run's last sample (from the
    ``steps``-th on): over one grid row's passage under a dragged plate's leading edge, the saw-tooth of the rows
    entering averages out."""
    return np.convolve(values, np.full(steps, 1.0 / steps), mode="valid")


def _fit_power_law(sinkage: np.ndarray, pressure: np.ndarray) -> tuple[float, float]:
    """Least-squares line through log p = log k + n log s: returns (k, n)."""
    n, log_k = np.polyfit(np.log(sinkage), np.log(pressure), 1)
    return float(math.exp(log_k)), float(n)


def sinkage_test(
    soil, lx, ly, speed=0.01, depth=0.1, spacing=0.01, dt=1e-3, device=None, soil_law="warpbiped"
) -> BevameterResult:
    """Push the plate in at ``speed`` [m/s] from just above the surface to ``depth`` [m]."""
    rig = PlateRig(soil, lx, ly, spacing, 0.0, device, soil_law=soil_law)
    gap = 2.0 * speed * dt
    steps = int(math.ceil((depth + gap) / (speed * dt)))
    history = rig.history(steps)
    for k in range(steps):
        bottom = rig.surface + gap - speed * dt * (k + 1)
        rig.drive(rig.start_x, bottom, (0.0, 0.0, -speed))
        rig.soil_step(dt)
        rig.record(k, history)
    h = history.numpy()
    sinkage = rig.sinkage_of(h)
    pressure = h[:, 4] / (lx * ly)
    analytic = analytic_pressure(soil, lx, ly, np.maximum(sinkage, 0.0), speed)
    fit_range = sinkage > 0.1 * depth
    fit_k, fit_n = _fit_power_law(sinkage[fit_range], pressure[fit_range] - soil.damping * speed)
    summary = {
        "test": "sinkage",
        "sinkage_m": float(sinkage[-1]),
        "pressure_pa": float(pressure[-1]),
        "analytic_pressure_pa": float(analytic[-1]),
        "rel_error": _rel_error(pressure[-1], analytic[-1]),
        "fit_k": fit_k,
        "analytic_k": soil.bekker_modulus(plate_width(lx, ly)),
        "fit_n": fit_n,
    }
    series = {
        "time_s": dt * np.arange(1, steps + 1),
        "sinkage_m": sinkage,
        "pressure_pa": pressure,
        "analytic_pressure_pa": analytic,
    }
    return BevameterResult(summary, series, ("sinkage_m", "pressure_pa", "analytic_pressure_pa"))


def load_test(
    soil,
    lx,
    ly,
    mass,
    ramp=2.0,
    settle=1.0,
    spacing=0.01,
    dt=1e-3,
    device=None,
    soil_name="custom",
    soil_law="warpbiped",
) -> BevameterResult:
    """Ramp the weight m g onto a free (vertical) plate over ``ramp`` [s], hold it ``settle`` [s]."""
    if mass <= 0.0:
        raise ValueError(f"plate mass={mass!r} kg must be positive")
    check_stability(soil, mass, lx * ly, dt, spacing, "plate", soil_name)
    rig = PlateRig(soil, lx, ly, spacing, 0.0, device, soil_law=soil_law)
    rig.drive(rig.start_x, rig.surface, (0.0, 0.0, 0.0))
    steps = int(math.ceil((ramp + settle) / dt))
    weights = mass * GRAVITY * np.minimum(dt * np.arange(1, steps + 1) / ramp, 1.0)
    history = rig.history(steps)
    for k in range(steps):
        rig.soil_step(dt)
        rig.push(mass, (0.0, 0.0, -float(weights[k])), dt)
        rig.record(k, history)
    sinkage = rig.sinkage_of(history.numpy())
    analytic = analytic_sinkage(soil, lx, ly, mass)
    summary = {
        "test": "load",
        "mass_kg": mass,
        "sinkage_m": float(sinkage[-1]),
        "analytic_sinkage_m": analytic,
        "rel_error": _rel_error(sinkage[-1], analytic),
    }
    analytic_series = np.array([analytic_sinkage(soil, lx, ly, w / GRAVITY) for w in np.maximum(weights, 1e-9)])
    series = {
        "time_s": dt * np.arange(1, steps + 1),
        "weight_n": weights,
        "sinkage_m": sinkage,
        "analytic_sinkage_m": analytic_series,
    }
    return BevameterResult(summary, series, ("weight_n", "sinkage_m", "analytic_sinkage_m"))


def shear_test(
    soil,
    lx,
    ly,
    pressure,
    speed=0.01,
    distance=None,
    spacing=0.01,
    dt=1e-3,
    device=None,
    earth_pressure=False,
    soil_law="warpbiped",
) -> BevameterResult:
    """Sink the plate until it carries ``pressure`` [Pa], then drag it ``distance`` [m] along x at ``speed``
    (with the earth pressure on its leading face when ``earth_pressure``; the formula is the sole's alone).

    Besides the force at the end (``rel_error``), the summary measures the transient F(d) over the drag from
    d = one grid spacing on: ``transient_rel_error``, the largest relative error of F averaged over one grid
    row's passage (:func:`row_mean`: the saw-tooth of the rows entering under the leading edge averages out),
    and ``sawtooth_rel_error``, the largest of F itself.
    """
    distance = lx if distance is None else distance
    if not 0.0 < distance <= lx:
        raise ValueError(f"shear distance={distance!r} m must be in (0, lx={lx}]")
    if pressure <= 0.0:
        raise ValueError(f"normal pressure={pressure!r} Pa must be positive")
    rig = PlateRig(soil, lx, ly, spacing, distance, device, earth_pressure, soil_law=soil_law)
    depth = soil.static_sinkage(pressure, plate_width(lx, ly))
    push_speed = 0.01
    push_steps = int(math.ceil(depth / (push_speed * dt)))
    drag_steps = int(math.ceil(distance / (speed * dt)))
    top = rig.surface
    history = rig.history(drag_steps)
    scratch = rig.history(1)
    for k in range(push_steps):
        bottom = top - min(push_speed * dt * (k + 1), depth)
        rig.drive(rig.start_x, bottom, (0.0, 0.0, -push_speed if k + 1 < push_steps else 0.0))
        rig.soil_step(dt)
        rig.record(0, scratch)
    rig.drive(rig.start_x, top - depth, (0.0, 0.0, 0.0))  # hold still: damping off, pressure at yield
    rig.soil_step(dt)
    rig.record(0, scratch)
    for k in range(drag_steps):
        rig.drive(rig.start_x + speed * dt * (k + 1), top - depth, (speed, 0.0, 0.0))
        rig.soil_step(dt)
        rig.record(k, history)
    h = history.numpy()
    displacement = speed * dt * np.arange(1, drag_steps + 1)
    force = -h[:, 2]
    analytic = analytic_shear_force(soil, lx, ly, pressure, displacement)
    row = min(drag_steps, max(1, int(round(spacing / (speed * dt)))))  # steps of one grid row's passage
    summary = {
        "test": "shear",
        "pressure_pa": float(h[-1, 4] / (lx * ly)),
        "displacement_m": float(displacement[-1]),
        "shear_force_n": float(force[-1]),
        "analytic_shear_force_n": float(analytic[-1]),
        "rel_error": _rel_error(force[-1], analytic[-1]),
        "transient_rel_error": _max_rel_error(row_mean(force, row), row_mean(analytic, row)),
        "sawtooth_rel_error": _max_rel_error(force[row - 1 :], analytic[row - 1 :]),
        "fit_janosi_m": _fit_janosi(soil, lx, ly, pressure, displacement, force),
    }
    series = {
        "time_s": displacement / speed,
        "displacement_m": displacement,
        "shear_force_n": force,
        "analytic_shear_force_n": analytic,
    }
    return BevameterResult(summary, series, ("displacement_m", "shear_force_n", "analytic_shear_force_n"))


@dataclasses.dataclass(frozen=True)
class PlateBench:
    """What a plate test runs on: the soil, an ``lx`` x ``ly`` [m] plate, the node spacing [m], the time step [s],
    the Warp device and the soil law; ``soil_name`` names the soil in the stability guard's errors."""

    soil: SoilParams
    lx: float
    ly: float
    spacing: float = 0.01
    dt: float = 1e-3
    device: str | None = None
    soil_name: str = "custom"
    soil_law: str = "warpbiped"


@dataclasses.dataclass(frozen=True)
class HoldLoad:
    """The hold test's load and push (see :func:`hold_test`); bad values raise ValueError naming them."""

    pressure: float
    """Normal pressure of the plate's weight [Pa]."""
    lateral: float
    """The push, a fraction of the shear limit tau_max A."""
    ramp: float = 2.0
    """Time the weight is ramped on over [s]."""
    push: float = 0.5
    """Time the push is ramped on over [s]."""
    hold: float = 3.0
    """Time the full push is held [s] (at least 1: the creep rate is over the last second)."""
    travel: float = 0.3
    """The test stops once the plate has slid this far [m]."""
    earth_pressure: bool = False
    """Add the passive earth pressure on the sunk plate's leading face (the formulas are the sole's alone)."""

    def __post_init__(self):
        if not self.pressure > 0.0:
            raise ValueError(f"normal pressure={self.pressure!r} Pa must be positive")
        if not self.lateral >= 0.0:
            raise ValueError(f"lateral={self.lateral!r} must be a fraction >= 0 of the shear limit")
        if not (self.hold >= 1.0 and self.push >= 0.0 and self.ramp > 0.0 and self.travel > 0.0):
            raise ValueError(
                f"hold={self.hold!r} s must be >= 1 (the creep rate is over the last second); push={self.push!r} s"
                f" >= 0, ramp={self.ramp!r} s and travel={self.travel!r} m > 0"
            )


def hold_test(bench: PlateBench, load: HoldLoad) -> BevameterResult:
    """Load a free plate with the weight ``pressure`` [Pa] x A, then push it along x with the force
    F = ``lateral`` x tau_max A (tau_max = c + sigma tan phi at that pressure); with the earth pressure on its
    leading face when ``earth_pressure`` (the analytic slip is the sole's alone).

    The plate has the mass m = pressure A / g and is free in x and z (semi-implicit Euler at ``dt``). Its weight
    is ramped on over ``ramp`` [s] and settles 1 s, as in :func:`load_test`; then F is ramped on over ``push``
    [s] and held ``hold`` [s], or until the plate has slid ``travel`` [m] (the soil patch ends there). The
    summary gives the final slip, the creep rate over the last second, the plate's analytic slip
    (:func:`analytic_hold_slip`) and one node's Janosi slip (:func:`janosi_slip`).
    """
    soil, lx, ly, spacing, dt = bench.soil, bench.lx, bench.ly, bench.spacing, bench.dt
    lateral, ramp, push, hold, travel = load.lateral, load.ramp, load.push, load.hold, load.travel
    area = lx * ly
    mass = load.pressure * area / GRAVITY
    check_stability(soil, mass, area, dt, spacing, "plate", bench.soil_name)
    limit = shear_strength(soil, load.pressure) * area
    force = lateral * limit
    rig = PlateRig(soil, lx, ly, spacing, travel, bench.device, load.earth_pressure, soil_law=bench.soil_law)
    rig.drive(rig.start_x, rig.surface, (0.0, 0.0, 0.0))
    weight = mass * GRAVITY
    load_steps = int(math.ceil((ramp + 1.0) / dt))
    push_steps = int(math.ceil((push + hold) / dt))
    history = rig.history(load_steps + push_steps)
    for k in range(load_steps):
        rig.soil_step(dt)
        rig.push(mass, (0.0, 0.0, -weight * min((k + 1) * dt / ramp, 1.0)), dt)
        rig.record(k, history)
    steps = load_steps
    check_every = max(1, int(round(0.1 / dt)))  # look for the end of the travel every 0.1 s
    for k in range(push_steps):
        rig.soil_step(dt)
        rig.push(mass, (force * min((k + 1) * dt / push, 1.0) if push > 0.0 else force, 0.0, -weight), dt)
        rig.record(steps, history)
        steps += 1
        if (k + 1) % check_every == 0 and history[steps - 1].numpy()[0] - rig.start_x >= travel:
            break
    h = history.numpy()[:steps]
    time = dt * np.arange(1, steps + 1)
    slip = h[:, 0] - rig.start_x
    second = min(int(round(1.0 / dt)), steps - 1)
    analytic = analytic_hold_slip(soil, lx, lateral)
    applied = force * np.clip((time - load_steps * dt) / push if push > 0.0 else 1.0, 0.0, 1.0)
    summary = {
        "test": "hold",
        "mass_kg": mass,
        "pressure_pa": float(h[-1, 4] / area),
        "lateral_fraction": lateral,
        "lateral_force_n": force,
        "shear_limit_n": limit,
        "slip_m": float(slip[-1]),
        "creep_rate_m_per_s": float((slip[-1] - slip[-1 - second]) / (second * dt)),
        "analytic_slip_m": analytic,
        "janosi_slip_m": janosi_slip(soil, lateral),
        "holding_limit_fraction": holding_limit(soil, lx),
        "pushed_s": (steps - load_steps) * dt,
        "reached_travel": bool(slip[-1] >= travel),
    }
    series = {
        "time_s": time,
        "lateral_force_n": applied,
        "shear_force_n": -h[:, 2],
        "sinkage_m": rig.sinkage_of(h),
        "slip_m": slip,
        "analytic_slip_m": np.where(time > load_steps * dt + push, np.nan if analytic is None else analytic, np.nan),
    }
    return BevameterResult(summary, series, ("time_s", "slip_m", "analytic_slip_m"))


def drag_test(
    soil, lx, ly, depth, speed=0.01, distance=0.01, spacing=0.01, dt=1e-3, device=None, soil_law="warpbiped"
) -> BevameterResult:
    """Stand the plate up (``lx`` tall, ``ly`` wide, its face normal along x), bury it to ``depth`` [m] and drag it
    ``distance`` [m] along x at ``speed`` [m/s]; the earth pressure on its leading face against Rankine's
    :func:`analytic_earth_force` of a face ``ly`` wide buried ``depth`` (the soil ahead is undeformed).

    The plate is placed at its depth in one step and moves kinematically, so the force is mobilised fully for
    speed >= 1 mm/s. Measured alone: the rig's terrain runs without earth pressure, which is added into an
    array of its own after each step (:meth:`~warpbiped.soil.terrain.Terrain.add_earth_pressure`); ``drag_force_n``
    adds the SCM's shear on the buried bottom edge to it.
    """
    if not 0.0 < depth <= lx:
        raise ValueError(f"drag depth={depth!r} m must be in (0, lx={lx}]: the plate is lx tall")
    if not (speed > 0.0 and distance > 0.0):
        raise ValueError(f"drag speed={speed!r} m/s and distance={distance!r} m must be positive")
    rig = PlateRig(soil, lx, ly, spacing, distance, device, earth_pressure=False, upright=True, soil_law=soil_law)
    bottom = rig.surface - depth
    steps = int(math.ceil(distance / (speed * dt)))
    earth_f = wp.zeros(1, dtype=wp.spatial_vector, device=rig.device)  # (body,)
    history, earth = rig.history(steps), rig.history(steps)
    for k in range(steps):
        rig.drive(rig.start_x + speed * dt * k, bottom, (speed, 0.0, 0.0))
        rig.soil_step(dt)
        rig.add_earth_pressure(earth_f, dt)
        rig.record(k, history)
        rig.record(k, earth, earth_f)
    h, e = history.numpy(), earth.numpy()
    displacement = speed * dt * np.arange(steps)
    force = -e[:, 2]
    drag = -(h[:, 2] + e[:, 2])
    analytic = analytic_earth_force(soil, ly, depth)
    summary = {
        "test": "drag",
        "depth_m": depth,
        "displacement_m": float(displacement[-1]),
        "earth_force_n": float(force[-1]),
        "analytic_earth_force_n": analytic,
        "rel_error": _rel_error(force[-1], analytic),
        "drag_force_n": float(drag[-1]),
    }
    series = {
        "time_s": dt * np.arange(1, steps + 1),
        "displacement_m": displacement,
        "earth_force_n": force,
        "analytic_earth_force_n": np.full(steps, analytic),
        "drag_force_n": drag,
    }
    return BevameterResult(summary, series, ("displacement_m", "earth_force_n", "analytic_earth_force_n"))


def _fit_janosi(soil, lx, ly, pressure, displacement, force) -> float:
    """K [m] that best fits the force curve, tau_max fitted with it (linear least squares for each K).

    Golden-section search over log K in [1e-5, 1] m.
    """

    def residual(log_k):
        shape = analytic_shear_force(soil, lx, ly, pressure, displacement, janosi=math.exp(log_k))
        scale = np.dot(shape, force) / np.dot(shape, shape)
        return float(np.sum((force - scale * shape) ** 2))

    lo, hi = math.log(1e-5), 0.0
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(80):
        a = hi - ratio * (hi - lo)
        b = lo + ratio * (hi - lo)
        if residual(a) < residual(b):
            hi = b
        else:
            lo = a
    return math.exp(0.5 * (lo + hi))

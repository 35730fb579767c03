"""Warp functions of the joint motors: the DC-motor torque-speed envelope.

Configuration and launch: :class:`warpbiped.robot.ActuatorConfig`, :mod:`warpbiped.env`. A joint's torque passes
the envelope at the physics rate, after the controller and before Newton; the ``ideal`` box clip is the same
envelope with 1 / omega_0 = 0.
"""

import warp as wp


@wp.struct
class Actuators:
    """The motor of each actuated joint, arrays ``(joint,)`` in :data:`~warpbiped.robot.JOINT_NAMES` order."""

    tau_peak: wp.array(dtype=float)
    """Peak torque tau_peak [N·m]."""
    inverse_omega_0: wp.array(dtype=float)
    """1 / omega_0, the inverse no-load speed [s/rad]; 0 for the ideal box clip."""


@wp.func
def motor_torque_bounds(actuators: Actuators, k: int, qd: float) -> wp.vec2:
    """(tau_min, tau_max) [N·m] of joint k at the joint rate qd [rad/s]:

    tau_max = clamp(tau_peak (1 - qd / omega_0), 0, tau_peak)
    tau_min = clamp(tau_peak (-1 - qd / omega_0), -tau_peak, 0)

    so that a joint driving (tau qd > 0) gives at most tau_peak (1 - |qd| / omega_0) and a braking one the full
    tau_peak.
    """
    peak = actuators.tau_peak[k]
    ratio = qd * actuators.inverse_omega_0[k]
    return wp.vec2(wp.clamp(peak * (-1.0 - ratio), -peak, 0.0), wp.clamp(peak * (1.0 - ratio), 0.0, peak))


@wp.func
def motor_torque(actuators: Actuators, k: int, tau_command: float, qd: float) -> wp.vec2:
    """(tau, on_envelope): the command tau_command [N·m] clipped to :func:`motor_torque_bounds` at qd, and 1 when
    the command reached a bound (0 otherwise)."""
    bounds = motor_torque_bounds(actuators, k, qd)
    on = float(0.0)
    if tau_command <= bounds[0] or tau_command >= bounds[1]:
        on = 1.0
    return wp.vec2(wp.clamp(tau_command, bounds[0], bounds[1]), on)

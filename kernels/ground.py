"""Warp functions of the undeformed ground: the level z0(x, y) of each world, flat, sloped or rough.

Launch code and the configuration: :mod:`warpbiped.soil.ground`. Every world has its own shape, so one batch can
mix flat ground, slopes and rough fields:

    z0(x, y) = height + grade x + sum_m a_m cos(k_m . (x, y) + phi_m)

``grade`` = tan(slope) along +x (the walking direction); the sum is a smooth random field of a few waves
(zero amplitudes on flat and sloped ground).
"""

import warp as wp


@wp.struct
class GroundShapes:
    """The undeformed ground of every world."""

    height: wp.array(dtype=float)
    """Level at x = y = 0 [m], ``(world,)``."""
    grade: wp.array(dtype=float)
    """dz0/dx = tan(slope) [-], ``(world,)``."""
    relief: wp.array(dtype=float)
    """sum_m |a_m| [m], the largest height the waves can add, ``(world,)``."""
    waves: wp.array2d(dtype=wp.vec4)
    """(k_x [rad/m], k_y [rad/m], phi [rad], a [m]) of each wave, ``(world, wave)``."""


@wp.func
def ground_level(ground: GroundShapes, world: int, x: float, y: float):
    """z0(x, y) [m] of ``world``: height + grade x + sum_m a_m cos(k_x,m x + k_y,m y + phi_m)."""
    z = ground.height[world] + ground.grade[world] * x
    for m in range(ground.waves.shape[1]):
        w = ground.waves[world, m]
        z += w[3] * wp.cos(w[0] * x + w[1] * y + w[2])
    return z


@wp.func
def ground_ceiling(ground: GroundShapes, world: int, x: float, half_x: float):
    """An upper bound [m] of z0 over x in [x - half_x, x + half_x] (any y): height + grade x + |grade| half_x +
    sum_m |a_m|."""
    return ground.height[world] + ground.grade[world] * x + wp.abs(ground.grade[world]) * half_x + ground.relief[world]


@wp.kernel
def sample_ground(
    ground: GroundShapes, world: wp.array(dtype=int), xy: wp.array(dtype=wp.vec2), z: wp.array(dtype=float)
):
    """z[p] = z0 of ``world[p]`` at ``xy[p]`` (host queries: metrics, plots, export)."""
    p = wp.tid()
    z[p] = ground_level(ground, world[p], xy[p][0], xy[p][1])

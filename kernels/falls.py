"""When a world's robot has fallen: its pelvis too low, its torso tilted or its pelvis rolled too far, or a corner of
its upper body below the local surface (ruts included)."""

import warp as wp

from warpbiped.kernels.earth_pressure import surface_level
from warpbiped.kernels.ground import ground_level
from warpbiped.kernels.world_state import EpisodeRules, RobotState, RobotTables, pelvis_up, roll_angle, torso_up


@wp.func
def local_surface(rules: EpisodeRules, world: int, x: float, y: float) -> float:
    """The surface [m] at (x, y): the soil's current level at the nearest node (ruts included; the undeformed
    level z0 outside the soil window), or z0 on rigid ground."""
    if rules.rigid_ground != 0:
        return ground_level(rules.ground, world, x, y)
    return surface_level(rules.soil, rules.ground, world, x, y)


@wp.func
def upper_body_below_ground(tables: RobotTables, rules: EpisodeRules, state: RobotState, world: int) -> bool:
    """True when a corner of the box of the pelvis, torso or a thigh (``upper_bodies``) is below the local surface
    under it (:func:`local_surface`: a knee over its foot's rut may go below the undeformed level)."""
    for b in range(4):
        pose = state.body_q[tables.upper_bodies[world, b]]
        half = tables.upper_half_extents[b]
        for corner in range(8):
            sign = wp.vec3(
                float(2 * (corner & 1) - 1), float(2 * ((corner >> 1) & 1) - 1), float(2 * ((corner >> 2) & 1) - 1)
            )
            p = wp.transform_point(pose, wp.cw_mul(sign, half))
            if p[2] < local_surface(rules, world, p[0], p[1]):
                return True
    return False


@wp.func
def fallen(tables: RobotTables, rules: EpisodeRules, state: RobotState, world: int) -> bool:
    """The robot has fallen: its pelvis is less than ``fall_height`` above the undeformed ground under it, its torso
    is tilted past the limit (up_z < ``fall_cos_tilt``), its pelvis rolled past ``fall_roll``
    (:func:`~warpbiped.kernels.world_state.roll_angle`), or a corner of its upper body is below the local surface
    (:func:`upper_body_below_ground`)."""
    pelvis = wp.transform_get_translation(state.body_q[tables.pelvis[world]])
    if pelvis[2] - ground_level(rules.ground, world, pelvis[0], pelvis[1]) < rules.fall_height:
        return True
    if torso_up(tables, state.body_q, world)[2] < rules.fall_cos_tilt:
        return True
    if wp.abs(roll_angle(pelvis_up(tables, state.body_q, world))) > rules.fall_roll:
        return True
    return upper_body_below_ground(tables, rules, state, world)

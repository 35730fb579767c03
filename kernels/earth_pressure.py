"""Warp kernels of the passive earth pressure (Rankine) on the buried side faces of the SCM box shapes.

Launch code: :meth:`warpbiped.soil.terrain.Terrain.step`. The SCM node law (:mod:`warpbiped.kernels.scm`) pushes
only along vertical rays, on the faces that look down; a buried face pushed sideways into the soil meets the
passive earth pressure at depth z below the local surface:

    sigma_p(z) = K_p gamma z + 2 c sqrt(K_p),   K_p = tan^2(45 deg + phi / 2)

(gamma the soil's unit weight, c its cohesion, phi its friction angle). The four side faces of each box are the
faces whose normals lie across the box's most vertical axis; the two faces along that axis (the sole and the
top) are left to the rays. Each side face is cut into :data:`STRIPS` strips across its width; along a strip's
height the depth is linear, so its load is integrated exactly. One thread per (world, shape); spheres, capsules
and meshes get no earth pressure.
"""

import warp as wp

from warpbiped.kernels.ground import GroundShapes, ground_level
from warpbiped.kernels.scm import (
    GEO_BOX,
    BodyMotion,
    ShapeGeometry,
    ShapeWindows,
    SoilGrid,
    SoilModel,
    grid_contains,
    node_position,
    node_slot,
)

STRIPS = wp.constant(4)
"""Strips across the width of each side face, each with its own local surface and velocity."""
strip_values = wp.types.vector(length=STRIPS, dtype=float)
"""One value per strip (length :data:`STRIPS`)."""
strip_points = wp.types.matrix(shape=(STRIPS, 3), dtype=float)
"""One point [m] per strip, a row each (:data:`STRIPS` rows)."""
MIN_REFERENCE_SPEED = wp.constant(1.0e-3)
"""Smallest mobilisation speed v_ref [m/s] (:func:`face_wrench`)."""


@wp.struct
class BoxFace:
    """One side face of a box, world frame."""

    centre: wp.vec3
    """Centre of the face [m]."""
    normal: wp.vec3
    """Outward unit normal."""
    up: wp.vec3
    """Unit vector along the face's height, pointing up (up_z > 0)."""
    half_height: float
    """Half the face's extent along ``up`` [m]."""
    across: wp.vec3
    """Unit vector along the face's width."""
    half_width: float
    """Half the face's extent along ``across`` [m]."""


@wp.struct
class StripLoad:
    """The full (unmobilised) Rankine load on one strip of a face."""

    force: float
    """Magnitude [N], along minus the face's normal."""
    point: wp.vec3
    """Centre of pressure [m], world frame."""
    speed: float
    """Velocity of the centre of pressure along the face's outward normal [m/s] (> 0: into the soil)."""


@wp.func
def box_up_axis(axes: wp.mat33):
    """The box axis k (rows of ``axes``: the box's axes in the world frame) most aligned with the vertical:
    argmax_k |axes[k]_z|."""
    best = int(0)
    for k in range(1, 3):
        if wp.abs(axes[k][2]) > wp.abs(axes[best][2]):
            best = k
    return best


@wp.func
def box_side_face(centre: wp.vec3, axes: wp.mat33, half: wp.vec3, up_axis: int, axis: int, sign: float):
    """The face on side ``sign`` (+-1) of ``axis`` of the box with centre p, axes a_k (rows of ``axes``, world
    frame) and half extents h: centre p + sign h_axis a_axis, normal sign a_axis, height along a_up (turned to
    point up), width along the third axis."""
    other = 3 - up_axis - axis
    face = BoxFace()
    face.normal = sign * axes[axis]
    face.centre = centre + half[axis] * face.normal
    face.up = wp.sign(axes[up_axis][2]) * axes[up_axis]
    face.half_height = half[up_axis]
    face.across = axes[other]
    face.half_width = half[other]
    return face


@wp.func
def surface_level(grid: SoilGrid, ground: GroundShapes, world: int, x: float, y: float):
    """Soil level [m] at the node nearest to (x, y): its current level, or the undeformed level z0 there when
    the node is outside the world's soil window."""
    i = int(wp.round((x - grid.origin[0]) / grid.spacing))
    j = int(wp.round((y - grid.origin[1]) / grid.spacing))
    if grid_contains(grid, world, i, j):
        slot = node_slot(grid, i, j)
        return grid.node[world, slot[0], slot[1]].level
    p = node_position(grid, i, j, 0.0)
    return ground_level(ground, world, p[0], p[1])


@wp.func
def passive_line_load(bottom_depth: float, rise: float, length: float, gradient: float, intercept: float):
    """Rankine load per unit width [N/m] on a straight line of ``length`` [m] whose bottom lies ``bottom_depth``
    [m] below the surface and whose depth falls by ``rise`` (> 0) per metre along it, with its centre of
    pressure [m along the line from the bottom]: (Q, s_c).

    depth d(s) = d_b - rise s, buried for s < L = clamp(d_b / rise, 0, length);  sigma = a d + b
    (a = K_p gamma ``gradient`` [Pa/m], b = 2 c sqrt(K_p) ``intercept`` [Pa]):
    Q = int_0^L sigma ds = L (a (d_b - rise L / 2) + b)
    s_c = (1 / Q) int_0^L sigma s ds = ((a d_b + b) L^2 / 2 - a rise L^3 / 3) / Q
    """
    buried = wp.clamp(bottom_depth / rise, 0.0, length)
    load = buried * (gradient * (bottom_depth - 0.5 * rise * buried) + intercept)
    if load <= 0.0:
        return wp.vec2(0.0)
    moment = buried * buried * (0.5 * (gradient * bottom_depth + intercept) - gradient * rise * buried / 3.0)
    return wp.vec2(load, moment / load)


@wp.func
def strip_load(
    face: BoxFace,
    strip: int,
    grid: SoilGrid,
    ground: GroundShapes,
    world: int,
    motion: BodyMotion,
    gradient: float,
    intercept: float,
):
    """Full Rankine load of strip ``strip`` (< STRIPS) of the face: the strip of width w = 2 h_w / STRIPS along
    the face's height through c + (-h_w + (strip + 1/2) w) across, loaded per :func:`passive_line_load` below
    the surface in front of it (:func:`surface_level` one node spacing beyond the strip's centre along the
    normal): F = w Q, at the centre of pressure, which moves at v = v_com + omega x (p - x_com)."""
    width = 2.0 * face.half_width / float(STRIPS)
    centre = face.centre + (-face.half_width + (float(strip) + 0.5) * width) * face.across
    bottom = centre - face.half_height * face.up
    ahead = centre + grid.spacing * face.normal
    surface = surface_level(grid, ground, world, ahead[0], ahead[1])
    line = passive_line_load(surface - bottom[2], face.up[2], 2.0 * face.half_height, gradient, intercept)
    load = StripLoad()
    load.force = width * line[0]
    load.point = bottom + line[1] * face.up
    load.speed = wp.dot(face.normal, motion.v_com + wp.cross(motion.omega, load.point - motion.x_com))
    return load


@wp.func
def face_wrench(
    face: BoxFace,
    grid: SoilGrid,
    ground: GroundShapes,
    world: int,
    motion: BodyMotion,
    gradient: float,
    intercept: float,
    inv_mass: float,
    dt: float,
):
    """Wrench (force, torque about x_com) of the mobilised earth pressure on the strips that move into the soil.

    Each strip with v_n > 0 pushes back with F = F_strip min(1, v_n / v_ref) along minus the normal, at its
    centre of pressure (never pulling: F >= 0). v_ref = max(MIN_REFERENCE_SPEED, F_rankine dt / m) with
    F_rankine the full load of the face's strips that move in, so that the damping the mobilisation implies
    along the normal, F_rankine / v_ref, never exceeds m / dt (m = 1 / ``inv_mass``, the body's mass; 0 for a
    body driven kinematically): the explicit step then cannot overshoot, and the full force does not switch
    on at the slightest forward speed and chatter.
    """
    forces = strip_values()  # each strip's full load [N], zero where it does not move into the soil
    speeds = strip_values()
    points = strip_points()
    for strip in range(STRIPS):
        load = strip_load(face, strip, grid, ground, world, motion, gradient, intercept)
        if load.speed > 0.0:
            forces[strip] = load.force
            speeds[strip] = load.speed
            points[strip] = load.point
    rankine = float(0.0)
    for strip in range(STRIPS):
        rankine += forces[strip]
    wrench = wp.spatial_vector()
    if rankine <= 0.0:
        return wrench
    reference_speed = wp.max(MIN_REFERENCE_SPEED, rankine * dt * inv_mass)
    for strip in range(STRIPS):
        if forces[strip] > 0.0:
            force = -forces[strip] * wp.min(1.0, speeds[strip] / reference_speed) * face.normal
            wrench += wp.spatial_vector(force, wp.cross(points[strip] - motion.x_com, force))
    return wrench


@wp.kernel
def passive_earth_pressure(
    windows: ShapeWindows,
    geometry: ShapeGeometry,
    grid: SoilGrid,
    ground: GroundShapes,
    soils: wp.array(dtype=SoilModel),
    body_inv_mass: wp.array(dtype=float),
    body_f: wp.array(dtype=wp.spatial_vector),
    dt: float,
):
    """Add the passive earth pressure on the four side faces of each box shape (:func:`face_wrench`) to its
    body's ``body_f`` (force, torque about the centre of mass, world frame); the poses and motions are this
    step's (:func:`~warpbiped.kernels.scm.place_windows`). Rankine's a = K_p gamma and b = 2 c sqrt(K_p) come
    from the world's soil; ``body_inv_mass`` is 1 / m per body, ``(body,)``."""
    world, k = wp.tid()
    shape = windows.shape[world, k]
    if geometry.type[shape] != GEO_BOX:
        return
    soil = soils[world]
    gradient = soil.passive_coefficient * soil.unit_weight
    intercept = 2.0 * soil.cohesion * wp.sqrt(soil.passive_coefficient)
    motion = windows.motion[world, k]
    x_ws = wp.transform_inverse(windows.world_to_shape[world, k])
    centre = wp.transform_get_translation(x_ws)
    axes = wp.transpose(wp.quat_to_matrix(wp.transform_get_rotation(x_ws)))  # rows: the box axes, world frame
    half = geometry.scale[shape]
    up_axis = box_up_axis(axes)
    inv_mass = body_inv_mass[motion.body]
    wrench = wp.spatial_vector()
    for axis in range(3):
        if axis != up_axis:
            for side in range(2):
                face = box_side_face(centre, axes, half, up_axis, axis, float(2 * side - 1))
                wrench += face_wrench(face, grid, ground, world, motion, gradient, intercept, inv_mass, dt)
    if wp.length_sq(wp.spatial_top(wrench)) > 0.0:
        wp.atomic_add(body_f, motion.body, wrench)

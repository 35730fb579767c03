"""Warp kernels of the Soil Contact Model (SCM): ray casts, the per-node soil law, contact patches, wrenches.

Only kernels and functions live here; the launch code is :mod:`warpbiped.soil.terrain`.

Arrays are shaped by world. Each world's soil is a *soil window* of ``(nx, ny)`` nodes over an unbounded lattice:
lattice node ``(i, j)`` sits at ``origin + (i, j) * spacing`` in the world frame, and the window holds the
nodes ``start <= (i, j) < start + (nx, ny)`` of its world (``SoilGrid.start``). The window is a ring buffer:
node ``(i, j)`` is stored in slot ``(i mod nx, j mod ny)`` of the ``(world, nx, ny)`` array of
:class:`SoilNode` structs (a node's whole state in one 32-byte sector), so moving the window rewrites only the
rows and columns that enter it (:func:`recycle_soil`), never copies the others. Each collision shape that
takes part in SCM owns a *shape window*: the nodes under its world-frame bounding box, re-placed every step (at most
``size x size`` nodes, ``size`` from the shape's bounding radius). The node kernels are tiled launches over
``(world, shape)`` with one block per window, whose threads stride over the window's nodes: only the nodes
near shapes are visited, never the grid. A node covered by several windows is *owned* by the first of them and
processed by that window's block alone. Each block sums the wrench of its nodes in registers and adds it to
the body with one atomic (block-wide ``tile_sum``). Optional features come as struct types chosen at launch,
so that a kernel compiles without what it does not use: :class:`ContactPatches` / :class:`NoPatches` (k_c > 0)
and :class:`Bulldozing` / :class:`NoBulldozing`; the bulldozing kernels work in the windows widened by a
margin (:func:`widen_windows`). The soil law comes the same way: :class:`WarpbipedSoilLaw` (ours) or
:class:`ChronoSoilLaw` (Chrono's SCM, for like-for-like replays). Nodes are addressed by lattice index
through :func:`grid_contains` and :func:`node_slot`.
"""

import math
from typing import Any

import warp as wp
from newton import GeoType

from warpbiped.kernels.ground import GroundShapes, ground_ceiling, ground_level

# CUDA only: approximate division, square root and pow/exp (a few ulp; the CPU build is unaffected). The
# per-node law is a long chain of dependent arithmetic, and the accurate powf and divisions are long
# instruction sequences (soil-law kernel on sm_90: 2542 -> 2261 PTX instructions, powf -> lg2 + ex2).
wp.set_module_options({"fast_math": True})

RAY_BELOW = wp.constant(0.4)
"""A node's ray starts this far [m] below the node's current level ..."""
RAY_ABOVE = wp.constant(0.1)
"""... and ends this far [m] above it."""
NO_CONTACT_STEP = wp.constant(-1000000)
"""``contact_step`` of a node never loaded (or reset)."""
CHRONO_NULL_LENGTH = wp.constant(1.0e-10)
"""A tangential slip speed [m/s] below this has no direction in Chrono (its ``ChVector::Normalize`` tolerance),
which then takes +x."""
HALF_DIAGONAL_CUT = wp.constant(0.5 * math.sqrt(0.5))
"""Perimeter [spacings] of half a marching-squares segment that cuts a grid cell diagonally."""

GEO_SPHERE = wp.constant(int(GeoType.SPHERE))
GEO_CAPSULE = wp.constant(int(GeoType.CAPSULE))
GEO_BOX = wp.constant(int(GeoType.BOX))
GEO_MESH = wp.constant(int(GeoType.MESH))


@wp.struct
class SoilModel:
    """One world's soil (see :class:`warpbiped.soil.SoilParams`); SI units."""

    k_phi: float
    k_c: float
    n: float
    cohesion: float
    tan_phi: float
    janosi: float
    elastic: float
    damping: float
    unit_weight: float
    """γ [N/m^3] of the passive earth pressure."""
    passive_coefficient: float
    """Rankine's K_p = tan^2(45 deg + phi / 2) [-]."""


@wp.struct
class SoilNode:
    """State of one soil node; the node kernels read and write it whole (32 bytes, one memory sector)."""

    z0: float
    """Undeformed level [m]."""
    level: float
    """Current surface level [m] (keeps the ruts)."""
    plastic: float
    """Plastic sinkage s_p [m]."""
    yield_pressure: float
    """Yield pressure σ_y [Pa]: the highest Bekker pressure reached so far."""
    shear_disp: wp.vec2
    """Shear displacement [m]: the elastic J (world x, y) of the current contact, |J| < K, in our law
    (:func:`shear_increment`); the slip path length j in x (y = 0) in Chrono's (:class:`ChronoSoilLaw`)."""
    pressure_kpa: wp.float16
    """Normal pressure σ [kPa] of the step named in ``contact_step`` (an output: half precision, 3 digits)."""
    shear_stress_kpa: wp.float16
    """Shear stress |τ| [kPa] of the step named in ``contact_step`` (an output: half precision, 3 digits)."""
    contact_step: int
    """Last step in which the node carried load."""


@wp.struct
class SoilGrid:
    """Soil of all worlds: each world's window of nodes on the lattice (see the module docstring)."""

    origin: wp.vec2
    """World-frame (x, y) of lattice node (0, 0) [m]."""
    spacing: float
    """Node spacing [m]."""
    node: wp.array3d(dtype=SoilNode)
    """Node state by storage slot (i mod nx, j mod ny), ``(world, nx, ny)``."""
    start: wp.array(dtype=wp.vec2i)
    """Lattice index of each world's first window node, ``(world,)``."""


@wp.struct
class ContactPatches:
    """Connected contact patches of all worlds (kept only when some soil has k_c > 0); arrays ``(world, nx, ny)``."""

    label: wp.array3d(dtype=int)
    """Patch label of each loaded node: flat slot index ``slot_i * ny + slot_j`` of the patch's root node."""
    area: wp.array3d(dtype=float)
    """Patch area [m^2], stored at the patch's root node."""
    perimeter: wp.array3d(dtype=float)
    """Patch perimeter [m], stored at the patch's root node."""


@wp.struct
class NoPatches:
    """What :func:`load_nodes` takes in place of :class:`ContactPatches` when every soil has k_c = 0: b drops
    out of the law, and the kernel probes the nodes itself (a separate type, so that this kernel compiles
    without the patch code). :func:`seed_patch_labels` passes one too, to probe."""


@wp.struct
class Bulldozing:
    """Soil pushed aside by the bodies (kept only when some soil bulldozes, see :func:`deposit_displaced_soil`)."""

    moved: wp.array3d(dtype=float)
    """Soil height [m] leaving a loaded node or arriving at an unloaded one this step, not applied yet,
    ``(world, nx, ny)``; zero between steps."""
    repose_slope: wp.array(dtype=float)
    """tan of the repose (flow) angle of each world's soil, ``(world,)``; 0 where the soil does not bulldoze."""


@wp.struct
class NoBulldozing:
    """What :func:`load_nodes` takes in place of :class:`Bulldozing` when no soil bulldozes (a separate type, so
    that the kernel compiles without it)."""


@wp.struct
class WarpbipedSoilLaw:
    """Our soil law (the default; see :func:`load_node`): the elastic shear displacement J, restarted with each
    contact, holds a sub-limit load; the damped pressure is clamped at zero."""


@wp.struct
class ChronoSoilLaw:
    """Chrono's SCM law (``SCMLoader::ComputeInternalForces``) where ours differs on purpose: the shear follows
    the slip path length j, kept for the node's life, along the slip; the damping is not clamped (suction) and
    does not act on the shear; the body's velocity is taken, and the force applied, at the node's level before
    the step. A separate type, so that the default kernels compile without it."""


@wp.struct
class BodyMotion:
    """A body's rigid motion in one step, world frame: a point p moves at v(p) = v_com + omega x (p - x_com)."""

    body: int
    x_com: wp.vec3
    """Centre of mass [m]."""
    v_com: wp.vec3
    """Velocity of the centre of mass [m/s]."""
    omega: wp.vec3
    """Angular velocity [rad/s]."""


@wp.struct
class ShapeWindows:
    """Which shapes take part in SCM and where their node windows are."""

    shape: wp.array2d(dtype=int)
    """Global shape index, ``(world, shape)``."""
    radius: wp.array(dtype=float)
    """Bounding radius [m] of each SCM shape, ``(shape,)``."""
    size: wp.array(dtype=int)
    """Largest window edge in nodes (the bounding circle's), ``(shape,)``."""
    start: wp.array2d(dtype=wp.vec4i)
    """Per step: first node (i, j) of the window and its node counts (n_i, n_j), zero when the shape cannot
    touch the soil, ``(world, shape)``."""
    world_to_shape: wp.array2d(dtype=wp.transform)
    """Per step: inverse of the shape's world transform, ``(world, shape)``."""
    motion: wp.array2d(dtype=BodyMotion)
    """Per step: motion of the shape's body, ``(world, shape)``."""


@wp.struct
class ShapeGeometry:
    """Collision geometry of box, sphere and capsule shapes, indexed by global shape (Newton's ``Model.shape_*``
    arrays)."""

    body: wp.array(dtype=int)
    transform: wp.array(dtype=wp.transform)
    type: wp.array(dtype=int)
    scale: wp.array(dtype=wp.vec3)


@wp.struct
class MeshGeometry:
    """Collision geometry when some SCM shape is a triangle mesh: the shapes plus each one's ``wp.Mesh`` id.

    A separate type, so that the kernels for primitives compile without the mesh ray query, whose BVH
    traversal stack costs every node thread registers and local memory. Kernel arguments typed ``Any`` take
    either geometry.
    """

    shapes: ShapeGeometry
    source: wp.array(dtype=wp.uint64)


@wp.struct
class BodyState:
    """The rigid bodies the soil pushes on, indexed by body (Newton's ``State``/``Model`` arrays); the
    soil's wrenches go to ``body_f``: force at the centre of mass and torque, world frame."""

    q: wp.array(dtype=wp.transform)
    """Body frame poses ``body_q``."""
    qd: wp.array(dtype=wp.spatial_vector)
    """Twists ``body_qd``: centre-of-mass velocity and angular velocity, world frame."""
    com: wp.array(dtype=wp.vec3)
    """Centres of mass in the body frames ``body_com``."""


# ----------------------------------------------------------------------------------------------------------
# Ray casts in a shape's local frame. Each returns the ray parameter t in [0, t_max] at which the ray
# origin + t * direction enters the shape, or -1 on a miss. A ray that starts inside the shape misses it,
# for every shape type alike: the shape reaches below the ray's start, out of the node's reach (a hit
# there would be a guess, and t = 0 would sink the node by the whole RAY_BELOW at once).
# ----------------------------------------------------------------------------------------------------------


@wp.func
def ray_box(origin: wp.vec3, direction: wp.vec3, half: wp.vec3, t_max: float):
    """Slab test: t_enter = max_k min((±h_k - o_k) / d_k), t_exit = min_k max(...); a hit needs
    0 <= t_enter <= min(t_exit, t_max)."""
    t_enter = float(-1.0e30)
    t_exit = float(1.0e30)
    for k in range(3):
        if wp.abs(direction[k]) < 1.0e-12:
            if wp.abs(origin[k]) > half[k]:
                return -1.0
        else:
            t0 = (-half[k] - origin[k]) / direction[k]
            t1 = (half[k] - origin[k]) / direction[k]
            t_enter = wp.max(t_enter, wp.min(t0, t1))
            t_exit = wp.min(t_exit, wp.max(t0, t1))
    if t_enter > t_exit or t_enter < 0.0 or t_enter > t_max:
        return -1.0
    return t_enter


@wp.func
def ray_sphere(origin: wp.vec3, direction: wp.vec3, radius: float, t_max: float):
    """|o + t d|^2 = r^2  =>  t = -(o.d) - sqrt((o.d)^2 - |o|^2 + r^2)  (d unit length), a hit if in [0, t_max]."""
    b = wp.dot(origin, direction)
    c = wp.dot(origin, origin) - radius * radius
    disc = b * b - c
    if disc < 0.0:
        return -1.0
    t = -b - wp.sqrt(disc)
    if t < 0.0 or t > t_max:
        return -1.0
    return t


@wp.func
def ray_capsule(origin: wp.vec3, direction: wp.vec3, radius: float, half_height: float, t_max: float):
    """Capsule along local z (the points within r of the segment |z| <= h): a miss if the origin is inside,
    else the nearest entry into the cylinder |(o + t d)_xy| = r, |z| <= h, or into an end sphere."""
    axis_point = wp.vec3(0.0, 0.0, wp.clamp(origin[2], -half_height, half_height))
    if wp.length_sq(origin - axis_point) < radius * radius:
        return -1.0
    best = float(-1.0)
    a = direction[0] * direction[0] + direction[1] * direction[1]
    if a > 1.0e-12:
        b = origin[0] * direction[0] + origin[1] * direction[1]
        c = origin[0] * origin[0] + origin[1] * origin[1] - radius * radius
        disc = b * b - a * c
        if c > 0.0 and disc >= 0.0:  # outside the infinite cylinder: its entry
            t = (-b - wp.sqrt(disc)) / a
            if t >= 0.0 and t <= t_max and wp.abs(origin[2] + t * direction[2]) <= half_height:
                best = t
    for k in range(2):
        end = wp.vec3(0.0, 0.0, half_height * (2.0 * float(k) - 1.0))
        t = ray_sphere(origin - end, direction, radius, t_max)
        if t >= 0.0 and (best < 0.0 or t < best):
            best = t
    return best


@wp.func
def ray_mesh(mesh: wp.uint64, origin: wp.vec3, direction: wp.vec3, scale: wp.vec3, t_max: float):
    """Mesh ray query in unscaled mesh coordinates: o' = o / scale, d' = d / scale keep the same t. The first
    face hit from behind (``sign`` < 0) means the ray starts inside: a miss (closed meshes, outward normals)."""
    inv = wp.cw_div(wp.vec3(1.0), scale)
    query = wp.mesh_query_ray(mesh, wp.cw_mul(origin, inv), wp.cw_mul(direction, inv), t_max)
    if query.result and query.sign > 0.0:
        return query.t
    return -1.0


@wp.func
def ray_shape(geometry: ShapeGeometry, shape: int, world_to_shape: wp.transform, origin: wp.vec3, t_max: float):
    """First hit [m along +z] of the vertical ray from world point ``origin`` on one collision shape."""
    o = wp.transform_point(world_to_shape, origin)
    d = wp.transform_vector(world_to_shape, wp.vec3(0.0, 0.0, 1.0))
    scale = geometry.scale[shape]
    kind = geometry.type[shape]
    if kind == GEO_BOX:
        return ray_box(o, d, scale, t_max)
    if kind == GEO_SPHERE:
        return ray_sphere(o, d, scale[0], t_max)
    if kind == GEO_CAPSULE:
        return ray_capsule(o, d, scale[0], scale[1], t_max)
    return -1.0


@wp.func
def ray_shape(geometry: MeshGeometry, shape: int, world_to_shape: wp.transform, origin: wp.vec3, t_max: float):
    """As for primitives, and meshes through ``wp.Mesh`` ray queries."""
    if geometry.shapes.type[shape] == GEO_MESH:
        o = wp.transform_point(world_to_shape, origin)
        d = wp.transform_vector(world_to_shape, wp.vec3(0.0, 0.0, 1.0))
        return ray_mesh(geometry.source[shape], o, d, geometry.shapes.scale[shape], t_max)
    return ray_shape(geometry.shapes, shape, world_to_shape, origin, t_max)


# ----------------------------------------------------------------------------------------------------------
# Windows and node ownership
# ----------------------------------------------------------------------------------------------------------


@wp.struct
class Window:
    """One slot's window as the block that owns it sees it, read once before the block's node loop."""

    world: int
    slot: int
    start: wp.vec4i
    """First node (i, j) and node counts (n_i, n_j), as in :attr:`ShapeWindows.start`."""
    shape: int
    """Global index of the slot's shape."""
    world_to_shape: wp.transform
    """Inverse of the shape's world transform, as in :attr:`ShapeWindows.world_to_shape`."""
    motion: BodyMotion
    """Motion of the shape's body, as in :attr:`ShapeWindows.motion`."""
    alone: bool
    """No other window of the world overlaps this one: every node is the slot's own and only its shape can
    hit the nodes' rays (the usual case; the ownership test and the ray loop over the slots are skipped)."""


@wp.func
def window_covers(window: wp.vec4i, i: int, j: int):
    return i >= window[0] and i < window[0] + window[2] and j >= window[1] and j < window[1] + window[3]


@wp.func
def windows_overlap(a: wp.vec4i, b: wp.vec4i):
    """True when the two node rectangles, both non-empty, share a node."""
    if a[2] * a[3] == 0 or b[2] * b[3] == 0:
        return False
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


@wp.func
def block_window(windows: ShapeWindows, world: int, k: int):
    """Window of slot k in ``world`` this step, with whether it overlaps any other slot's window."""
    win = Window()
    win.world = world
    win.slot = k
    win.start = windows.start[world, k]
    win.shape = windows.shape[world, k]
    win.world_to_shape = windows.world_to_shape[world, k]
    win.motion = windows.motion[world, k]
    win.alone = True
    for t in range(windows.size.shape[0]):
        if t != k and windows_overlap(win.start, windows.start[world, t]):
            win.alone = False
    return win


@wp.func
def window_nodes(win: Window):
    """Number of nodes in the window."""
    return win.start[2] * win.start[3]


@wp.func
def wrap(i: int, n: int):
    """i mod n in [0, n), also for negative i."""
    r = i % n
    if r < 0:
        r += n
    return r


@wp.func
def grid_contains(grid: SoilGrid, world: int, i: int, j: int):
    """True when lattice node (i, j) lies in ``world``'s window."""
    di = i - grid.start[world][0]
    dj = j - grid.start[world][1]
    return di >= 0 and di < grid.node.shape[1] and dj >= 0 and dj < grid.node.shape[2]


@wp.func
def node_slot(grid: SoilGrid, i: int, j: int):
    """Storage slot (i mod nx, j mod ny) of lattice node (i, j)."""
    return wp.vec2i(wrap(i, grid.node.shape[1]), wrap(j, grid.node.shape[2]))


@wp.func
def owned_node(grid: SoilGrid, windows: ShapeWindows, win: Window, local: int):
    """Node number ``local`` (< :func:`window_nodes`) of the window, as (i, j, slot_i, slot_j): its lattice
    index and storage slot; slot_i = -1 when the node is outside the world's soil window or covered by the
    window of an earlier slot (that slot owns it).
    """
    i = win.start[0] + local / win.start[3]
    j = win.start[1] + local % win.start[3]
    if not grid_contains(grid, win.world, i, j):
        return wp.vec4i(i, j, -1, -1)
    if not win.alone:
        for t in range(win.slot):
            if window_covers(windows.start[win.world, t], i, j):
                return wp.vec4i(i, j, -1, -1)
    slot = node_slot(grid, i, j)
    return wp.vec4i(i, j, slot[0], slot[1])


@wp.func
def node_position(grid: SoilGrid, i: int, j: int, z: float):
    """World-frame position of lattice node (i, j) at height ``z``."""
    return wp.vec3(grid.origin[0] + float(i) * grid.spacing, grid.origin[1] + float(j) * grid.spacing, z)


@wp.func
def in_contact(grid: SoilGrid, world: int, i: int, j: int, step: int):
    """True when lattice node (i, j) is inside the world's window and loaded in ``step``."""
    if not grid_contains(grid, world, i, j):
        return False
    slot = node_slot(grid, i, j)
    return grid.node[world, slot[0], slot[1]].contact_step == step


@wp.func
def shape_half_extent(geometry: ShapeGeometry, shape: int, x_ws: wp.transform, radius: float):
    """Half extents [m] of the shape's world-frame bounding box.

    box: e_a = sum_b |R_ab| h_b;  capsule (axis R e_z): e = |R e_z| h + r;  sphere: r;  mesh: the bounding radius.
    """
    scale = geometry.scale[shape]
    kind = geometry.type[shape]
    rot = wp.quat_to_matrix(wp.transform_get_rotation(x_ws))
    if kind == GEO_BOX:
        return wp.vec3(
            wp.abs(rot[0, 0]) * scale[0] + wp.abs(rot[0, 1]) * scale[1] + wp.abs(rot[0, 2]) * scale[2],
            wp.abs(rot[1, 0]) * scale[0] + wp.abs(rot[1, 1]) * scale[1] + wp.abs(rot[1, 2]) * scale[2],
            wp.abs(rot[2, 0]) * scale[0] + wp.abs(rot[2, 1]) * scale[1] + wp.abs(rot[2, 2]) * scale[2],
        )
    if kind == GEO_CAPSULE:
        axis = wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2])
        return wp.vec3(wp.abs(axis[0]), wp.abs(axis[1]), wp.abs(axis[2])) * scale[1] + wp.vec3(scale[0])
    if kind == GEO_SPHERE:
        return wp.vec3(scale[0])
    return wp.vec3(radius)


@wp.func
def window_span(centre: float, half: float, origin: float, spacing: float, size: int):
    """First node index at or above centre - half and the count of nodes up to centre + half (<= size)."""
    first = int(wp.floor((centre - half - origin) / spacing)) + 1
    last = int(wp.floor((centre + half - origin) / spacing))
    return wp.vec2i(first, wp.clamp(last - first + 1, 0, size))


@wp.kernel
def place_windows(
    windows: ShapeWindows,
    geometry: ShapeGeometry,
    bodies: BodyState,
    grid: SoilGrid,
    ground: GroundShapes,
    step_counter: wp.array(dtype=int),
):
    """Window of each SCM shape: the nodes under its world bounding box (centre p, half extents e), its pose
    and its body's motion.

    The window is empty unless p_z - e_z < top + RAY_ABOVE, i.e. unless the shape can reach a ray (``top``:
    the highest undeformed level under the box, :func:`~warpbiped.kernels.ground.ground_ceiling`; levels only
    go down). Also starts the step: step <- step + 1 (a device-side counter, so that no host value enters a
    captured step).
    """
    world, k = wp.tid()
    if world == 0 and k == 0:
        step_counter[0] = step_counter[0] + 1
    shape = windows.shape[world, k]
    body = geometry.body[shape]
    x_wb = bodies.q[body]
    x_ws = wp.transform_multiply(x_wb, geometry.transform[shape])
    p = wp.transform_get_translation(x_ws)
    half = shape_half_extent(geometry, shape, x_ws, windows.radius[k])
    size = windows.size[k]
    span_i = window_span(p[0], half[0], grid.origin[0], grid.spacing, size)
    span_j = window_span(p[1], half[1], grid.origin[1], grid.spacing, size)
    if p[2] - half[2] >= ground_ceiling(ground, world, p[0], half[0]) + RAY_ABOVE:
        span_i = wp.vec2i(span_i[0], 0)
    windows.start[world, k] = wp.vec4i(span_i[0], span_j[0], span_i[1], span_j[1])
    windows.world_to_shape[world, k] = wp.transform_inverse(x_ws)
    motion = BodyMotion()
    motion.body = body
    motion.x_com = wp.transform_point(x_wb, bodies.com[body])
    qd = bodies.qd[body]
    motion.v_com = wp.spatial_top(qd)
    motion.omega = wp.spatial_bottom(qd)
    windows.motion[world, k] = motion


# ----------------------------------------------------------------------------------------------------------
# The per-node soil law
# ----------------------------------------------------------------------------------------------------------


@wp.func
def cast_node_ray(grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, i: int, j: int, level: float):
    """Lowest hit of the vertical ray of node (i, j) at ``level`` (from RAY_BELOW under it to RAY_ABOVE over
    it) on the shapes whose windows cover the node (only the window's own when it is alone): (z_hit, slot),
    slot -1 on a miss.
    """
    origin = node_position(grid, i, j, level - RAY_BELOW)
    best_t = RAY_BELOW + RAY_ABOVE
    best = int(-1)
    first = win.slot
    last = win.slot + 1
    if not win.alone:
        first = 0
        last = windows.size.shape[0]
    for k in range(first, last):
        if k == win.slot or window_covers(windows.start[win.world, k], i, j):
            shape = win.shape
            world_to_shape = win.world_to_shape
            if k != win.slot:
                shape = windows.shape[win.world, k]
                world_to_shape = windows.world_to_shape[win.world, k]
            t = ray_shape(geometry, shape, world_to_shape, origin, best_t)
            if t >= 0.0 and (best < 0 or t < best_t):
                best_t = t
                best = k
    return origin[2] + best_t, best


@wp.func
def cast_contact(
    law: Any, grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, node_index: wp.vec4i, step: int
):
    """Cast the ray of the node ``node_index`` (i, j, slot_i, slot_j); mark the node loaded in ``step`` if it is.

    sinkage s = z0 - z_hit; the node is loaded when the elastic trial pressure K_e (s - s_p) is positive,
    i.e. s > s_p (and s > 0). A contact that did not continue from the previous step starts as the soil
    ``law`` starts one (:func:`start_contact`). Returns (node, z_hit, slot hit), slot -1 when the node is not
    loaded.
    """
    node = grid.node[win.world, node_index[2], node_index[3]]
    z_hit, slot = cast_node_ray(grid, windows, geometry, win, node_index[0], node_index[1], node.level)
    sinkage = node.z0 - z_hit
    if slot < 0 or sinkage <= 0.0 or sinkage <= node.plastic:
        return node, z_hit, -1
    if node.contact_step != step - 1:
        node = start_contact(law, node)
    node.contact_step = step
    return node, z_hit, slot


@wp.func
def start_contact(law: WarpbipedSoilLaw, node: SoilNode):
    """Ours: a new contact (a new footstep) starts unsheared, J = 0."""
    node.shear_disp = wp.vec2(0.0)
    return node


@wp.func
def start_contact(law: ChronoSoilLaw, node: SoilNode):
    """Chrono: j is kept (a node record's ``kshear`` is never reset): a node sheared by an earlier contact starts
    where that one left it."""
    return node


@wp.func
def janosi_fraction(slip: float, janosi: float):
    """1 - exp(-j / K) of a slip j [m] over the Janosi length K [m], without the cancellation of an approximate
    exp near 1 (below j / K = 1e-3: a (1 - a / 2), a = j / K)."""
    a = slip / janosi
    if a < 1.0e-3:
        return a * (1.0 - 0.5 * a)
    return 1.0 - wp.exp(-a)


@wp.func
def shear_increment(shear_disp: wp.vec2, slip_velocity: wp.vec2, janosi: float, dt: float):
    """Change dJ of the elastic shear displacement J over one step of slip at velocity v_t [m/s].

    dJ/dt = v_t - |v_t| J / K: J relaxes towards K v_t / |v_t| over the slip path with the Janosi length K, so
    |J| < K, and from J = 0 a straight slip j gives |J| = K (1 - exp(-j / K)), tau = tau_max |J| / K: the
    Janosi-Hanamoto curve. Integrated exactly for v_t constant over the step:
    dJ = (K v_t / |v_t| - J)(1 - exp(-|v_t| dt / K)).
    """
    speed = wp.length(slip_velocity)
    if speed == 0.0:
        return wp.vec2(0.0)
    return (janosi / speed * slip_velocity - shear_disp) * janosi_fraction(speed * dt, janosi)


@wp.func
def contact_level(law: WarpbipedSoilLaw, level: float, z_hit: float):
    """Ours: the body's point at the node is where the ray hits it now, z_hit [m]."""
    return z_hit


@wp.func
def contact_level(law: ChronoSoilLaw, level: float, z_hit: float):
    """Chrono: the node at its level before the step [m] (where ``SCMLoader`` takes the point's velocity and
    applies the force)."""
    return level


@wp.func
def damped_pressure(law: WarpbipedSoilLaw, sigma: float, damping_stress: float):
    """Ours: sigma - R v_n [Pa], clamped at zero: the soil never pulls."""
    return wp.max(sigma - damping_stress, 0.0)


@wp.func
def damped_pressure(law: ChronoSoilLaw, sigma: float, damping_stress: float):
    """Chrono: sigma - R v_n [Pa], not clamped: a lifting body is pulled down (suction)."""
    return sigma - damping_stress


@wp.func
def shear_stress(
    law: WarpbipedSoilLaw, soil: SoilModel, node: SoilNode, tau_max: float, slip_velocity: wp.vec2, dt: float
):
    """Ours: J <- J + dJ (:func:`shear_increment`); tau = tau_max J / K, plus R dJ / dt while |J| shrinks
    (J . dJ < 0: the elastic unloading, which this damps so that a held load settles; a build-up, J . dJ >= 0,
    follows the Janosi curve undamped); |tau| clamped at tau_max [Pa]. Returns (node, tau (world x, y))."""
    d_shear = shear_increment(node.shear_disp, slip_velocity, soil.janosi, dt)
    tau = tau_max / soil.janosi * (node.shear_disp + d_shear)
    if wp.dot(node.shear_disp, d_shear) < 0.0:
        tau = tau + soil.damping / dt * d_shear
    node.shear_disp = node.shear_disp + d_shear
    tau_norm = wp.length(tau)
    if tau_norm > tau_max:
        tau = tau * (tau_max / tau_norm)
    return node, tau


@wp.func
def shear_stress(
    law: ChronoSoilLaw, soil: SoilModel, node: SoilNode, tau_max: float, slip_velocity: wp.vec2, dt: float
):
    """Chrono: j <- j + |v_t| dt (the path length, in ``shear_disp[0]``); tau = tau_max (1 - exp(-j / K)) [Pa]
    along the slip v_t / |v_t| (+x below CHRONO_NULL_LENGTH), not clamped: it flips with the slip at once, and
    under suction (tau_max < 0) it pushes along the slip. Returns (node, tau (world x, y))."""
    speed = wp.length(slip_velocity)
    direction = wp.vec2(-1.0, 0.0)  # tau of a force along +x
    if speed >= CHRONO_NULL_LENGTH:
        direction = slip_velocity / speed
    slip = node.shear_disp[0] + speed * dt
    node.shear_disp = wp.vec2(slip, 0.0)
    return node, tau_max * janosi_fraction(slip, soil.janosi) * direction


@wp.func
def load_node(
    law: Any,
    grid: SoilGrid,
    soil: SoilModel,
    bekker_k: float,
    motion: BodyMotion,
    i: int,
    j: int,
    node: SoilNode,
    z_hit: float,
    dt: float,
):
    """The SCM law at a node loaded at level ``z_hit`` by the body moving with ``motion``; returns (new node
    state, wrench on the body). ``law`` picks :class:`WarpbipedSoilLaw` or :class:`ChronoSoilLaw` choices.

    s = z0 - z_hit;  sigma_tr = K_e (s - s_p)
    loading past yield (sigma_tr > sigma_y): sigma = k s^n with k = k_c / b + k_phi (``bekker_k``);
        sigma_y <- sigma;  s_p <- s - sigma / K_e
    else (unloading / reloading):            sigma = sigma_tr
    velocity: v at the node's point p (:func:`contact_level`)
    damping: sigma <- sigma - R v_n (:func:`damped_pressure`: ours clamps it at zero, Chrono does not)
    shear:   tau_max = c + sigma tan(phi);  tau from :func:`shear_stress` (a 2D vector)
    force:   F = A (sigma n - tau), n = +z;  wrench (F, (p - x_com) x F)
    level:   z <- z0 - s
    """
    sinkage = node.z0 - z_hit
    sigma = soil.elastic * (sinkage - node.plastic)
    if sigma > node.yield_pressure:
        sigma = bekker_k * wp.pow(sinkage, soil.n)
        node.yield_pressure = sigma
        node.plastic = sinkage - sigma / soil.elastic

    p = node_position(grid, i, j, contact_level(law, node.level, z_hit))
    v = motion.v_com + wp.cross(motion.omega, p - motion.x_com)
    sigma = damped_pressure(law, sigma, soil.damping * v[2])
    tau_max = soil.cohesion + sigma * soil.tan_phi
    node, tau = shear_stress(law, soil, node, tau_max, wp.vec2(v[0], v[1]), dt)
    node.pressure_kpa = wp.float16(1.0e-3 * sigma)
    node.shear_stress_kpa = wp.float16(1.0e-3 * wp.length(tau))
    node.level = z_hit

    force = grid.spacing * grid.spacing * wp.vec3(-tau[0], -tau[1], sigma)
    return node, wp.spatial_vector(force, wp.cross(p - motion.x_com, force))


@wp.func
def add_block_wrench(block_sum: wp.spatial_vector, lane: int, body: int, body_f: wp.array(dtype=wp.spatial_vector)):
    """body_f[body] += sum of ``block_sum`` over the block's threads (one atomic per block)."""
    total = wp.tile_sum(wp.tile(block_sum, preserve_type=True))
    if lane == 0:
        wp.atomic_add(body_f, body, total[0])


@wp.func
def loaded_node(grid: SoilGrid, windows: ShapeWindows, win: Window, local: int, step: int):
    """Owned node ``local`` of the window as (i, j, slot_i, slot_j) (see :func:`owned_node`); slot_i = -1
    unless it is owned and loaded in ``step``."""
    node = owned_node(grid, windows, win, local)
    if node[2] >= 0 and grid.node[win.world, node[2], node[3]].contact_step != step:
        node = wp.vec4i(node[0], node[1], -1, -1)
    return node


@wp.func
def label_slot(patches: ContactPatches, label: int):
    """Storage slot (slot_i, slot_j) named by a patch label."""
    ny = patches.label.shape[2]
    return wp.vec2i(label / ny, label % ny)


@wp.func
def bekker_modulus(patches: NoPatches, soil: SoilModel, world: int, node_index: wp.vec4i):
    """k = k_phi (k_c = 0)."""
    return soil.k_phi


@wp.func
def bekker_modulus(patches: ContactPatches, soil: SoilModel, world: int, node_index: wp.vec4i):
    """k = k_c / b + k_phi with b = 2 A_patch / L_patch of the patch of the node (sums stored at the patch's
    root node)."""
    root = label_slot(patches, patches.label[world, node_index[2], node_index[3]])
    b = 2.0 * patches.area[world, root[0], root[1]] / patches.perimeter[world, root[0], root[1]]
    return soil.k_c / b + soil.k_phi


@wp.func
def contact_this_step(
    patches: NoPatches,
    law: Any,
    grid: SoilGrid,
    windows: ShapeWindows,
    geometry: Any,
    win: Window,
    node_index: wp.vec4i,
    step: int,
):
    """The owned node's contact in this step, cast here (see :func:`cast_contact`): (node, z_hit, slot hit)."""
    return cast_contact(law, grid, windows, geometry, win, node_index, step)


@wp.func
def contact_this_step(
    patches: ContactPatches,
    law: Any,
    grid: SoilGrid,
    windows: ShapeWindows,
    geometry: Any,
    win: Window,
    node_index: wp.vec4i,
    step: int,
):
    """The owned node's contact in this step, cast before (:func:`seed_patch_labels`, which started it by
    ``law``): if it is loaded, cast its ray again for the hit. Returns (node, z_hit, slot hit)."""
    node = grid.node[win.world, node_index[2], node_index[3]]
    z_hit = float(0.0)
    slot = int(-1)
    if node.contact_step == step:
        z_hit, slot = cast_node_ray(grid, windows, geometry, win, node_index[0], node_index[1], node.level)
    return node, z_hit, slot


@wp.func
def prepare_window_node(
    patches: Any, law: Any, grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, local: int, step: int
):
    """Node ``local`` (< :func:`window_nodes`) of the window, ready for the soil law: (node index (i, j,
    slot_i, slot_j), node, z_hit, slot hit); slot hit -1 when the node is outside the soil window, owned by
    an earlier slot or not loaded."""
    node = SoilNode()
    z_hit = float(0.0)
    slot = int(-1)
    owned = owned_node(grid, windows, win, local)
    if owned[2] >= 0:
        node, z_hit, slot = contact_this_step(patches, law, grid, windows, geometry, win, owned, step)
    return owned, node, z_hit, slot


@wp.func
def record_displaced(
    bulldozing: NoBulldozing, grid: SoilGrid, world: int, i: int, j: int, level: float, new_level: float
):
    """No soil bulldozes: nothing to record."""
    pass


@wp.func
def record_displaced(
    bulldozing: Bulldozing, grid: SoilGrid, world: int, i: int, j: int, level: float, new_level: float
):
    """moved[node] = level - new level: the soil height pushed out of the loaded node (i, j) this step
    (negative when the surface follows a rising body up); in worlds whose soil bulldozes."""
    if bulldozing.repose_slope[world] > 0.0:
        slot = node_slot(grid, i, j)
        bulldozing.moved[world, slot[0], slot[1]] = level - new_level


@wp.func
def settle_node(
    patches: Any,
    bulldozing: Any,
    law: Any,
    grid: SoilGrid,
    windows: ShapeWindows,
    soil: SoilModel,
    body_f: wp.array(dtype=wp.spatial_vector),
    win: Window,
    node_index: wp.vec4i,
    node: SoilNode,
    z_hit: float,
    slot: int,
    dt: float,
):
    """The soil ``law`` at a probed node (nothing when ``slot`` < 0) with k from :func:`bekker_modulus`; stores
    the node and, when soil bulldozes, the height it pushed out (:func:`record_displaced`). Returns the node's
    wrench when it acts on the window's own body; a wrench on another body is
    added to ``body_f`` atomically here and zero is returned.
    """
    if slot < 0:
        return wp.spatial_vector()
    bekker_k = bekker_modulus(patches, soil, win.world, node_index)
    motion = win.motion
    if slot != win.slot:
        motion = windows.motion[win.world, slot]
    level = node.level
    node, wrench = load_node(law, grid, soil, bekker_k, motion, node_index[0], node_index[1], node, z_hit, dt)
    grid.node[win.world, node_index[2], node_index[3]] = node
    record_displaced(bulldozing, grid, win.world, node_index[0], node_index[1], level, node.level)
    if motion.body == win.motion.body:
        return wrench
    wp.atomic_add(body_f, motion.body, wrench)
    return wp.spatial_vector()


@wp.kernel
def load_nodes(
    grid: SoilGrid,
    windows: ShapeWindows,
    geometry: Any,
    patches: Any,
    bulldozing: Any,
    law: Any,
    soils: wp.array(dtype=SoilModel),
    body_f: wp.array(dtype=wp.spatial_vector),
    step_counter: wp.array(dtype=int),
    dt: float,
):
    """Apply the soil law to every loaded node of each window; add the wrenches to ``body_f``, those on
    the window's own body summed over the block first.

    ``patches`` is :class:`NoPatches` (every soil has k_c = 0: the nodes are probed here) or the
    :class:`ContactPatches` summed after :func:`seed_patch_labels` (k_c / b enters the law); ``bulldozing`` is
    :class:`NoBulldozing` or the :class:`Bulldozing` state that records the soil each node pushes out;
    ``law`` is :class:`WarpbipedSoilLaw` or :class:`ChronoSoilLaw` (:func:`load_node`).
    """
    world, k, lane = wp.tid()
    win = block_window(windows, world, k)
    if window_nodes(win) == 0:
        return  # the whole block: nothing under the shape, no wrench to add
    step = step_counter[0]
    soil = soils[world]
    block_sum = wp.spatial_vector()
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node_index, node, z_hit, slot = prepare_window_node(patches, law, grid, windows, geometry, win, local, step)
        block_sum += settle_node(
            patches, bulldozing, law, grid, windows, soil, body_f, win, node_index, node, z_hit, slot, dt
        )
    add_block_wrench(block_sum, lane, win.motion.body, body_f)


@wp.kernel
def seed_patch_labels(
    grid: SoilGrid,
    windows: ShapeWindows,
    geometry: Any,
    patches: ContactPatches,
    law: Any,
    step_counter: wp.array(dtype=int),
):
    """Probe every owned node (first pass when contact patches are needed), a new contact started by the soil
    ``law``; seed a loaded node's patch label with its own flat slot index and zero its area and perimeter sums
    (a patch's sums are kept at its root, one of its loaded nodes)."""
    world, k, lane = wp.tid()
    ny = grid.node.shape[2]
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node_index, node, z_hit, slot = prepare_window_node(
            NoPatches(), law, grid, windows, geometry, win, local, step_counter[0]
        )
        if slot >= 0:
            grid.node[world, node_index[2], node_index[3]] = node
            patches.label[world, node_index[2], node_index[3]] = node_index[2] * ny + node_index[3]
            patches.area[world, node_index[2], node_index[3]] = 0.0
            patches.perimeter[world, node_index[2], node_index[3]] = 0.0


# ----------------------------------------------------------------------------------------------------------
# Contact patches (4-neighbour connected loaded nodes) and their width b = 2 A / L
# ----------------------------------------------------------------------------------------------------------


@wp.func
def neighbour(i: int, j: int, side: int):
    """The 4-neighbour ``side`` (0..3) of node (i, j): (i, j-1), (i-1, j), (i, j+1), (i+1, j)."""
    return wp.vec2i(i + (side % 2) * (side - 2), j + ((side + 1) % 2) * (side - 1))


@wp.func
def patch_root(patches: ContactPatches, world: int, label: int):
    """Root of the patch tree through ``label``: follow label -> label of the node it names while that is
    smaller; a root names itself."""
    root = int(label)
    at = label_slot(patches, root)
    parent = patches.label[world, at[0], at[1]]
    while parent < root:
        root = parent
        at = label_slot(patches, root)
        parent = patches.label[world, at[0], at[1]]
    return root


@wp.func
def join_patches(patches: ContactPatches, world: int, a: int, b: int):
    """Union of the trees through labels ``a`` and ``b``: the larger root is linked under the smaller by an atomic
    min, retried from the value it met until both reach one root (Playne and Hawick 2018, "A new algorithm for
    parallel connected-component labelling on GPUs"), so that every root stays the smallest label of its tree."""
    x = int(a)
    y = int(b)
    joined = bool(False)
    while not joined:
        x = patch_root(patches, world, x)
        y = patch_root(patches, world, y)
        if x == y:
            joined = True
        else:
            high = wp.max(x, y)
            low = wp.min(x, y)
            at = label_slot(patches, high)
            met = wp.atomic_min(patches.label, world, at[0], at[1], low)
            joined = met == high
            x = met
            y = low


@wp.kernel
def join_neighbour_patches(
    grid: SoilGrid, windows: ShapeWindows, patches: ContactPatches, step_counter: wp.array(dtype=int)
):
    """Join each loaded owned node's patch tree with those of its loaded neighbours (i, j-1) and (i-1, j): every
    4-neighbour pair of loaded nodes once, since every loaded node is owned by one window. After it each patch is
    one tree rooted at its smallest flat slot index."""
    world, k, lane = wp.tid()
    step = step_counter[0]
    ny = grid.node.shape[2]
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[2] >= 0:
            for side in range(2):
                n = neighbour(node[0], node[1], side)
                if in_contact(grid, world, n[0], n[1], step):
                    slot = node_slot(grid, n[0], n[1])
                    join_patches(patches, world, node[2] * ny + node[3], slot[0] * ny + slot[1])


@wp.func
def loaded_neighbourhood(grid: SoilGrid, world: int, i: int, j: int, step: int):
    """Which of the 8 neighbours of node (i, j) are loaded in ``step``: bit (di + 1) * 3 + (dj + 1) is set
    for a loaded node (i + di, j + dj)."""
    bits = int(0)
    for di in range(-1, 2):
        for dj in range(-1, 2):
            if (di != 0 or dj != 0) and in_contact(grid, world, i + di, j + dj, step):
                bits = bits | (1 << ((di + 1) * 3 + dj + 1))
    return bits


@wp.func
def neighbour_loaded(bits: int, di: int, dj: int):
    return ((bits >> ((di + 1) * 3 + dj + 1)) & 1) == 1


@wp.func
def boundary_length(bits: int):
    """A loaded node's share of its patch's perimeter [spacings], from its loaded 8-neighbourhood ``bits``:
    marching squares on the loaded-node indicator, with the corners of axis-aligned edges kept square.

    Each side e facing an unloaded node gives two halves, one for each tangent t = +-e_perp:
    1/2 where the boundary runs on straight (p + t loaded, p + e + t not); 1/2 at a corner both of whose
    edges run along the grid (p + t, p + e + t, p + e - t and p + t - e unloaded); else 1/(2 sqrt 2), the
    diagonal cut of a slanted edge's step. Exact for patches with grid-aligned edges; for a slanted straight
    edge at angle a the length is (cos a + (sqrt 2 - 1) sin a) times its own, at most 8 % over
    (a = 22.5 deg), where the 4-neighbour staircase gives cos a + sin a (41 % over at 45 deg).
    """
    total = float(0.0)
    for side in range(4):
        e = neighbour(0, 0, side)
        if not neighbour_loaded(bits, e[0], e[1]):
            for k in range(2):
                sign = 2 * k - 1
                t = wp.vec2i(-e[1] * sign, e[0] * sign)
                along = neighbour_loaded(bits, t[0], t[1])
                outer = neighbour_loaded(bits, e[0] + t[0], e[1] + t[1])
                if along and not outer:
                    total += 0.5
                elif (
                    not along
                    and not outer
                    and not neighbour_loaded(bits, e[0] - t[0], e[1] - t[1])
                    and not neighbour_loaded(bits, t[0] - e[0], t[1] - e[1])
                ):
                    total += 0.5
                else:
                    total += HALF_DIAGONAL_CUT
    return total


@wp.kernel
def sum_patches(grid: SoilGrid, windows: ShapeWindows, patches: ContactPatches, step_counter: wp.array(dtype=int)):
    """label <- root of the node's patch tree (after :func:`join_neighbour_patches`); at the root
    A_patch += spacing^2 and L_patch += spacing * :func:`boundary_length` per node."""
    world, k, lane = wp.tid()
    step = step_counter[0]
    ny = grid.node.shape[2]
    h = grid.spacing
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[2] >= 0:
            root = patch_root(patches, world, node[2] * ny + node[3])
            patches.label[world, node[2], node[3]] = root
            at = label_slot(patches, root)
            length = boundary_length(loaded_neighbourhood(grid, world, node[0], node[1], step))
            wp.atomic_add(patches.area, world, at[0], at[1], h * h)
            wp.atomic_add(patches.perimeter, world, at[0], at[1], h * length)


# ----------------------------------------------------------------------------------------------------------
# The moving window: resets and recycled rows
# ----------------------------------------------------------------------------------------------------------


@wp.func
def fresh_node(grid: SoilGrid, ground: GroundShapes, world: int, i: int, j: int):
    """Undeformed, unloaded soil at lattice node (i, j): level = z0 = the ground's level there."""
    p = node_position(grid, i, j, 0.0)
    node = SoilNode()
    node.z0 = ground_level(ground, world, p[0], p[1])
    node.level = node.z0
    node.contact_step = NO_CONTACT_STEP
    return node


@wp.func
def window_start_for(grid: SoilGrid, anchor: wp.vec3, behind: wp.vec2):
    """Lattice index of the first node of a window that keeps ``behind`` [m] (x, y) of soil behind and to
    the right of the point ``anchor``: floor((anchor_xy - behind - origin) / spacing)."""
    return wp.vec2i(
        int(wp.floor((anchor[0] - behind[0] - grid.origin[0]) / grid.spacing)),
        int(wp.floor((anchor[1] - behind[1] - grid.origin[1]) / grid.spacing)),
    )


# ----------------------------------------------------------------------------------------------------------
# Bulldozing: the soil pushed out of loaded nodes goes onto the rim and flows down to the repose angle
# ----------------------------------------------------------------------------------------------------------


@wp.kernel
def widen_windows(start: wp.array2d(dtype=wp.vec4i), margin: int, wide: wp.array2d(dtype=wp.vec4i)):
    """wide = each non-empty window (:attr:`ShapeWindows.start`) grown by ``margin`` nodes on every side: the
    rim that bulldozed soil is deposited on and flows over, ``(world, shape)``."""
    world, k = wp.tid()
    window = start[world, k]
    if window[2] * window[3] > 0:
        window = wp.vec4i(window[0] - margin, window[1] - margin, window[2] + 2 * margin, window[3] + 2 * margin)
    wide[world, k] = window


@wp.func
def open_sides(grid: SoilGrid, world: int, i: int, j: int, step: int):
    """Bit ``side`` set for each 4-neighbour (:func:`neighbour`) of node (i, j) inside the grid and not loaded."""
    bits = int(0)
    for side in range(4):
        n = neighbour(i, j, side)
        if grid_contains(grid, world, n[0], n[1]) and not in_contact(grid, world, n[0], n[1], step):
            bits = bits | (1 << side)
    return bits


@wp.func
def open_side_count(bits: int):
    return (bits & 1) + ((bits >> 1) & 1) + ((bits >> 2) & 1) + ((bits >> 3) & 1)


@wp.func
def deposit(bulldozing: Bulldozing, grid: SoilGrid, world: int, i: int, j: int, bits: int, height: float):
    """moved += ``height`` at each open side's neighbour of node (i, j) (``bits`` from :func:`open_sides`)."""
    for side in range(4):
        if (bits >> side) & 1 == 1:
            n = neighbour(i, j, side)
            slot = node_slot(grid, n[0], n[1])
            wp.atomic_add(bulldozing.moved, world, slot[0], slot[1], height)


@wp.kernel
def deposit_displaced_soil(
    grid: SoilGrid, windows: ShapeWindows, bulldozing: Bulldozing, step_counter: wp.array(dtype=int)
):
    """Put the soil height d that each loaded node pushed out (``moved``) onto unloaded 4-neighbours.

    A node with n open sides (:func:`open_sides`) gives each of their neighbours d / n: a dragged foot's
    leading nodes heap it up ahead. The d of nodes with no open side is pooled over the window and spread
    evenly over all open sides of its loaded nodes: a stamp raises the whole rim. Volume is conserved:
    sum d spacing^2 leaves the loaded nodes (their level is already the body's), the same arrives in
    ``moved`` of the rim nodes (applied by :func:`apply_moved_soil`); only soil pushed across the grid's
    edge is lost. ``windows`` are the shapes' own windows (the loaded nodes' owners).
    """
    world, k, lane = wp.tid()
    if bulldozing.repose_slope[world] <= 0.0:
        return
    step = step_counter[0]
    win = block_window(windows, world, k)
    pooled = float(0.0)
    sides = int(0)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[2] >= 0:
            displaced = bulldozing.moved[world, node[2], node[3]]
            bulldozing.moved[world, node[2], node[3]] = 0.0
            bits = open_sides(grid, world, node[0], node[1], step)
            count = open_side_count(bits)
            if count > 0:
                deposit(bulldozing, grid, world, node[0], node[1], bits, displaced / float(count))
            else:
                pooled += displaced
            sides += count
    pool = wp.tile_extract(wp.tile_sum(wp.tile(pooled)), 0)
    pool_sides = wp.tile_extract(wp.tile_sum(wp.tile(sides)), 0)
    if pool == 0.0 or pool_sides == 0:
        return
    share = pool / float(pool_sides)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[2] >= 0:
            deposit(bulldozing, grid, world, node[0], node[1], open_sides(grid, world, node[0], node[1], step), share)


@wp.kernel
def erode_edges(
    grid: SoilGrid,
    windows: ShapeWindows,
    bulldozing: Bulldozing,
    step_counter: wp.array(dtype=int),
    axis: int,
    parity: int,
):
    """Relax one class of grid edges towards the repose angle: the edges from each node (i, j) of the widened
    windows (:func:`widen_windows`) whose index along ``axis`` (0: i, 1: j) has ``parity`` to its neighbour
    one further along ``axis``. Where both nodes are unloaded and |z_a - z_b| exceeds spacing tan(repose),
    half the excess moves downhill (level and z0 alike), leaving the pair at the repose slope. No node is on
    two edges of one class, so each edge is applied at once, race-free and volume-conserving; the four
    classes in turn make one sweep (Gauss-Seidel; Chrono's erosion moves 1/8 of the excess per iteration).
    """
    world, k, lane = wp.tid()
    slope = bulldozing.repose_slope[world]
    if slope <= 0.0:
        return
    step = step_counter[0]
    limit = grid.spacing * slope
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        owned = owned_node(grid, windows, win, local)
        n = wp.vec2i(owned[0] + 1 - axis, owned[1] + axis)
        along = owned[0]
        if axis == 1:
            along = owned[1]
        if (
            owned[2] >= 0
            and along % 2 == parity
            and grid_contains(grid, world, n[0], n[1])
            and not in_contact(grid, world, owned[0], owned[1], step)
            and not in_contact(grid, world, n[0], n[1], step)
        ):
            a = wp.vec2i(owned[2], owned[3])
            b = node_slot(grid, n[0], n[1])
            high = grid.node[world, a[0], a[1]]
            low = grid.node[world, b[0], b[1]]
            drop = high.level - low.level
            excess = wp.abs(drop) - limit
            if excess > 0.0:
                flow = wp.sign(drop) * 0.5 * excess
                high.level = high.level - flow
                high.z0 = high.z0 - flow
                low.level = low.level + flow
                low.z0 = low.z0 + flow
                grid.node[world, a[0], a[1]] = high
                grid.node[world, b[0], b[1]] = low


@wp.kernel
def apply_moved_soil(grid: SoilGrid, windows: ShapeWindows, bulldozing: Bulldozing):
    """Raise (or lower) each node of the widened windows (:func:`widen_windows`) by its ``moved`` height, level
    and undeformed level z0 alike (deposited soil is fresh ground), and clear ``moved``."""
    world, k, lane = wp.tid()
    if bulldozing.repose_slope[world] <= 0.0:
        return
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        owned = owned_node(grid, windows, win, local)
        if owned[2] >= 0:
            slot = wp.vec2i(owned[2], owned[3])
            height = bulldozing.moved[world, slot[0], slot[1]]
            if height != 0.0:
                node = grid.node[world, slot[0], slot[1]]
                node.level = node.level + height
                node.z0 = node.z0 + height
                grid.node[world, slot[0], slot[1]] = node
                bulldozing.moved[world, slot[0], slot[1]] = 0.0


@wp.kernel
def reset_soil(
    grid: SoilGrid,
    ground: GroundShapes,
    world_mask: wp.array(dtype=wp.bool),
    body_q: wp.array(dtype=wp.transform),
    anchor_body: wp.array(dtype=int),
    behind: wp.vec2,
    next_start: wp.array(dtype=wp.vec2i),
):
    """Worlds whose mask is set: place the window around the anchor body (when ``anchor_body`` is given, else
    keep it) and restore undeformed, unloaded soil on all its nodes. One block per world: the other worlds'
    blocks return at once. The window starts go to ``next_start`` (copied to ``grid.start`` after the
    launch, so that no lane reads a start another lane has moved)."""
    world, lane = wp.tid()
    start = grid.start[world]
    if world_mask[world] and anchor_body.shape[0] > 0:
        start = window_start_for(grid, wp.transform_get_translation(body_q[anchor_body[world]]), behind)
    if lane == 0:
        next_start[world] = start
    if not world_mask[world]:
        return
    nx = grid.node.shape[1]
    ny = grid.node.shape[2]
    for local in range(lane, nx * ny, wp.block_dim()):
        i = start[0] + local / ny
        j = start[1] + local % ny
        slot = node_slot(grid, i, j)
        grid.node[world, slot[0], slot[1]] = fresh_node(grid, ground, world, i, j)


@wp.kernel
def recycle_soil(
    grid: SoilGrid,
    ground: GroundShapes,
    body_q: wp.array(dtype=wp.transform),
    anchor_body: wp.array(dtype=int),
    behind: wp.vec2,
    max_shift: int,
    next_start: wp.array(dtype=wp.vec2i),
):
    """Move each world's window towards its anchor body, at most ``max_shift`` nodes along each axis; the
    rows and columns that enter the window (those that left it, reused as ring-buffer slots) get fresh soil.
    One block per world; a world whose window stays put does nothing. The new starts go to ``next_start``
    (see :func:`reset_soil`)."""
    world, lane = wp.tid()
    old = grid.start[world]
    target = window_start_for(grid, wp.transform_get_translation(body_q[anchor_body[world]]), behind)
    new = wp.vec2i(
        wp.clamp(target[0], old[0] - max_shift, old[0] + max_shift),
        wp.clamp(target[1], old[1] - max_shift, old[1] + max_shift),
    )
    if lane == 0:
        next_start[world] = new
    if new[0] == old[0] and new[1] == old[1]:
        return
    nx = grid.node.shape[1]
    ny = grid.node.shape[2]
    shift_i = wp.min(wp.abs(new[0] - old[0]), nx)
    shift_j = wp.min(wp.abs(new[1] - old[1]), ny)
    # entering rows: new[0] .. new[0] + shift_i - 1 (moving back) or the last shift_i rows (moving on)
    first_i = new[0]
    if new[0] > old[0]:
        first_i = new[0] + nx - shift_i
    first_j = new[1]
    if new[1] > old[1]:
        first_j = new[1] + ny - shift_j
    rows = shift_i * ny
    for local in range(lane, rows + nx * shift_j, wp.block_dim()):
        i = first_i + local / ny
        j = new[1] + local % ny
        if local >= rows:  # entering columns, over the new rows
            i = new[0] + (local - rows) / shift_j
            j = first_j + (local - rows) % shift_j
        slot = node_slot(grid, i, j)
        grid.node[world, slot[0], slot[1]] = fresh_node(grid, ground, world, i, j)

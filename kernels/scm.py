"""Warp kernels of the Soil Contact Model (SCM): ray casts, the per-node soil law, contact patches, wrenches.

Only kernels and functions live here; the launch code is :mod:`warpbiped.terrain`.

Arrays are shaped by world. The node grid of each world is ``(world, nx, ny)`` of :class:`SoilNode`
structs (a node's whole state in one 32-byte sector); node ``(i, j)`` sits at ``origin + (i, j) * spacing``
in the world frame. Each collision shape that takes part in SCM owns a *window*: the nodes under its
world-frame bounding box, re-placed every step (at most ``size x size`` nodes, ``size`` from the shape's
bounding radius). The node kernels are tiled launches over ``(world, shape)`` with one block per window,
whose threads stride over the window's nodes: only the nodes near shapes are visited, never the grid. A
node covered by several windows is *owned* by the first of them and processed by that window's block
alone. Each block sums the wrench of its nodes in registers and adds it to the body with one atomic
(block-wide ``tile_sum``). Optional features come as struct types chosen at launch, so that a kernel
compiles without what it does not use: :class:`ContactPatches` / :class:`NoPatches` (k_c > 0) and
:class:`Bulldozing` / :class:`NoBulldozing`; the bulldozing kernels work in the windows widened by a margin
(:func:`widen_windows`). New code reads a node by lattice index through :func:`grid_contains` and
:func:`node_slot`.
"""

import math
from typing import Any

import warp as wp
from newton import GeoType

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
    """Elastic shear displacement J [m] (world x, y) of the current contact, |J| < K (see :func:`shear_increment`)."""
    pressure_kpa: wp.float16
    """Normal pressure σ [kPa] of the step named in ``contact_step`` (an output: half precision, 3 digits)."""
    shear_stress_kpa: wp.float16
    """Shear stress |τ| [kPa] of the step named in ``contact_step`` (an output: half precision, 3 digits)."""
    contact_step: int
    """Last step in which the node carried load."""


@wp.struct
class SoilGrid:
    """Soil of all worlds; every array is ``(world, nx, ny)``."""

    origin: wp.vec2
    spacing: float
    node: wp.array3d(dtype=SoilNode)
    """Node state."""


@wp.struct
class ContactPatches:
    """Connected contact patches of all worlds (kept only when some soil has k_c > 0); arrays ``(world, nx, ny)``."""

    label: wp.array3d(dtype=int)
    """Patch label of each loaded node: flat index ``i * ny + j`` of the patch's root node."""
    area: wp.array3d(dtype=float)
    """Patch area [m^2], stored at the patch's root node."""
    perimeter: wp.array3d(dtype=float)
    """Patch perimeter [m], stored at the patch's root node."""


@wp.struct
class NoPatches:
    """What :func:`load_nodes` takes in place of :class:`ContactPatches` when every soil has k_c = 0: b drops
    out of the law, and the kernel probes the nodes itself (a separate type, so that this kernel compiles
    without the patch code). :func:`probe_nodes` passes one too, to probe."""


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
def owned_node(windows: ShapeWindows, win: Window, local: int, nx: int, ny: int):
    """Node (i, j) number ``local`` (< :func:`window_nodes`) of the window, as (1, i, j); (0, 0, 0)
    when outside the grid or covered by the window of an earlier slot (that slot owns it).
    """
    i = win.start[0] + local / win.start[3]
    j = win.start[1] + local % win.start[3]
    if i < 0 or i >= nx or j < 0 or j >= ny:
        return wp.vec3i(0, 0, 0)
    if not win.alone:
        for t in range(win.slot):
            if window_covers(windows.start[win.world, t], i, j):
                return wp.vec3i(0, 0, 0)
    return wp.vec3i(1, i, j)


@wp.func
def node_position(grid: SoilGrid, i: int, j: int, z: float):
    return wp.vec3(grid.origin[0] + float(i) * grid.spacing, grid.origin[1] + float(j) * grid.spacing, z)


@wp.func
def grid_contains(grid: SoilGrid, world: int, i: int, j: int):
    """True when the lattice node (i, j) is stored in the world's grid."""
    return i >= 0 and i < grid.node.shape[1] and j >= 0 and j < grid.node.shape[2]


@wp.func
def node_slot(grid: SoilGrid, world: int, i: int, j: int):
    """Storage slot of the lattice node (i, j) (inside the grid: :func:`grid_contains`): index
    ``grid.node[world, slot[0], slot[1]]`` and the per-node arrays of :class:`ContactPatches` with it."""
    return wp.vec2i(i, j)


@wp.func
def in_contact(grid: SoilGrid, world: int, i: int, j: int, step: int):
    """True when node (i, j) is inside the grid and loaded in ``step``."""
    nx = grid.node.shape[1]
    ny = grid.node.shape[2]
    if i < 0 or i >= nx or j < 0 or j >= ny:
        return False
    return grid.node[world, i, j].contact_step == step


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
    top: float,
    step_counter: wp.array(dtype=int),
):
    """Window of each SCM shape: the nodes under its world bounding box (centre p, half extents e), its pose
    and its body's motion.

    The window is empty unless p_z - e_z < top + RAY_ABOVE, i.e. unless the shape can reach a ray (``top``
    is the highest undeformed level: levels only go down). Also starts the step: step <- step + 1 (a
    device-side counter, so that no host value enters a captured step).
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
    if p[2] - half[2] >= top + RAY_ABOVE:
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
def probe_node(grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, i: int, j: int, step: int):
    """Cast the node's ray; mark the node loaded in ``step`` if it is.

    sinkage s = z0 - z_hit; the node is loaded when the elastic trial pressure K_e (s - s_p) is positive,
    i.e. s > s_p (and s > 0). A contact that did not continue from the previous step starts with shear
    displacement j = 0. Returns (node, z_hit, slot hit), slot -1 when the node is not loaded.
    """
    node = grid.node[win.world, i, j]
    z_hit, slot = cast_node_ray(grid, windows, geometry, win, i, j, node.level)
    sinkage = node.z0 - z_hit
    if slot < 0 or sinkage <= 0.0 or sinkage <= node.plastic:
        return node, z_hit, -1
    if node.contact_step != step - 1:
        node.shear_disp = wp.vec2(0.0)
    node.contact_step = step
    return node, z_hit, slot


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
    a = speed * dt / janosi
    gain = 1.0 - wp.exp(-a)
    if a < 1.0e-3:
        gain = a * (1.0 - 0.5 * a)  # 1 - exp(-a) without the cancellation of an approximate exp near 1
    return (janosi / speed * slip_velocity - shear_disp) * gain


@wp.func
def load_node(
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
    state, wrench on the body).

    s = z0 - z_hit;  sigma_tr = K_e (s - s_p)
    loading past yield (sigma_tr > sigma_y): sigma = k s^n with k = k_c / b + k_phi (``bekker_k``);
        sigma_y <- sigma;  s_p <- s - sigma / K_e
    else (unloading / reloading):            sigma = sigma_tr
    damping: sigma <- max(sigma - R v_n, 0)  (suction is clamped to zero; Chrono does not clamp)
    shear:   J <- J + dJ (:func:`shear_increment`);  tau_max = c + sigma tan(phi)
             tau = tau_max J / K + R dJ / dt, its magnitude clamped at tau_max (a 2D vector)
    force:   F = A (sigma n - tau), n = +z;  wrench (F, (p - x_com) x F)
    level:   z <- z0 - s
    """
    sinkage = node.z0 - z_hit
    sigma = soil.elastic * (sinkage - node.plastic)
    if sigma > node.yield_pressure:
        sigma = bekker_k * wp.pow(sinkage, soil.n)
        node.yield_pressure = sigma
        node.plastic = sinkage - sigma / soil.elastic

    p = node_position(grid, i, j, z_hit)
    v = motion.v_com + wp.cross(motion.omega, p - motion.x_com)
    sigma = wp.max(sigma - soil.damping * v[2], 0.0)
    d_shear = shear_increment(node.shear_disp, wp.vec2(v[0], v[1]), soil.janosi, dt)
    node.shear_disp = node.shear_disp + d_shear
    tau_max = soil.cohesion + sigma * soil.tan_phi
    tau = tau_max / soil.janosi * node.shear_disp + soil.damping / dt * d_shear
    tau_norm = wp.length(tau)
    if tau_norm > tau_max:
        tau = tau * (tau_max / tau_norm)
        tau_norm = tau_max
    node.pressure_kpa = wp.float16(1.0e-3 * sigma)
    node.shear_stress_kpa = wp.float16(1.0e-3 * tau_norm)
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
    """Owned node ``local`` of the window if it is loaded in ``step``, as (1, i, j); else (0, 0, 0)."""
    node = owned_node(windows, win, local, grid.node.shape[1], grid.node.shape[2])
    if node[0] == 1 and not in_contact(grid, win.world, node[1], node[2], step):
        node = wp.vec3i(0, 0, 0)
    return node


@wp.func
def bekker_modulus(patches: NoPatches, soil: SoilModel, world: int, i: int, j: int):
    """k = k_phi (k_c = 0)."""
    return soil.k_phi


@wp.func
def bekker_modulus(patches: ContactPatches, soil: SoilModel, world: int, i: int, j: int):
    """k = k_c / b + k_phi with b = 2 A_patch / L_patch of the patch of node (i, j) (sums stored at the
    patch's root node)."""
    ny = patches.label.shape[2]
    label = patches.label[world, i, j]
    b = 2.0 * patches.area[world, label / ny, label % ny] / patches.perimeter[world, label / ny, label % ny]
    return soil.k_c / b + soil.k_phi


@wp.func
def probe_owned_node(
    patches: NoPatches, grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, i: int, j: int, step: int
):
    """Probe the owned node (i, j) here (see :func:`probe_node`): (node, z_hit, slot hit)."""
    return probe_node(grid, windows, geometry, win, i, j, step)


@wp.func
def probe_owned_node(
    patches: ContactPatches, grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, i: int, j: int, step: int
):
    """The owned node (i, j) was probed before (:func:`probe_nodes`): if it is loaded, cast its ray again
    for the hit. Returns (node, z_hit, slot hit)."""
    node = grid.node[win.world, i, j]
    z_hit = float(0.0)
    slot = int(-1)
    if node.contact_step == step:
        z_hit, slot = cast_node_ray(grid, windows, geometry, win, i, j, node.level)
    return node, z_hit, slot


@wp.func
def probe_window_node(
    patches: Any, grid: SoilGrid, windows: ShapeWindows, geometry: Any, win: Window, local: int, step: int
):
    """Node ``local`` (< :func:`window_nodes`) of the window, ready for the soil law: (i, j, node, z_hit, slot
    hit); slot -1 when the node is outside the grid, owned by an earlier slot or not loaded."""
    node = SoilNode()
    z_hit = float(0.0)
    slot = int(-1)
    owned = owned_node(windows, win, local, grid.node.shape[1], grid.node.shape[2])
    if owned[0] == 1:
        node, z_hit, slot = probe_owned_node(patches, grid, windows, geometry, win, owned[1], owned[2], step)
    return owned[1], owned[2], node, z_hit, slot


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
        slot = node_slot(grid, world, i, j)
        bulldozing.moved[world, slot[0], slot[1]] = level - new_level


@wp.func
def settle_node(
    patches: Any,
    bulldozing: Any,
    grid: SoilGrid,
    windows: ShapeWindows,
    soil: SoilModel,
    body_f: wp.array(dtype=wp.spatial_vector),
    win: Window,
    i: int,
    j: int,
    node: SoilNode,
    z_hit: float,
    slot: int,
    dt: float,
):
    """The soil law at a probed node (nothing when ``slot`` < 0) with k from :func:`bekker_modulus`; stores
    the node and, when soil bulldozes, the height it pushed out (:func:`record_displaced`). Returns the node's
    wrench when it acts on the window's own body; a wrench on another body is
    added to ``body_f`` atomically here and zero is returned.
    """
    if slot < 0:
        return wp.spatial_vector()
    bekker_k = bekker_modulus(patches, soil, win.world, i, j)
    motion = win.motion
    if slot != win.slot:
        motion = windows.motion[win.world, slot]
    level = node.level
    node, wrench = load_node(grid, soil, bekker_k, motion, i, j, node, z_hit, dt)
    grid.node[win.world, i, j] = node
    record_displaced(bulldozing, grid, win.world, i, j, level, node.level)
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
    soils: wp.array(dtype=SoilModel),
    body_f: wp.array(dtype=wp.spatial_vector),
    step_counter: wp.array(dtype=int),
    dt: float,
):
    """Apply the soil law to every loaded node of each window; add the wrenches to ``body_f``, those on
    the window's own body summed over the block first.

    ``patches`` is :class:`NoPatches` (every soil has k_c = 0: the nodes are probed here) or the
    :class:`ContactPatches` summed after :func:`probe_nodes` (k_c / b enters the law); ``bulldozing`` is
    :class:`NoBulldozing` or the :class:`Bulldozing` state that records the soil each node pushes out.
    """
    world, k, lane = wp.tid()
    step = step_counter[0]
    soil = soils[world]
    win = block_window(windows, world, k)
    block_sum = wp.spatial_vector()
    for local in range(lane, window_nodes(win), wp.block_dim()):
        i, j, node, z_hit, slot = probe_window_node(patches, grid, windows, geometry, win, local, step)
        block_sum += settle_node(patches, bulldozing, grid, windows, soil, body_f, win, i, j, node, z_hit, slot, dt)
    add_block_wrench(block_sum, lane, win.motion.body, body_f)


@wp.kernel
def probe_nodes(
    grid: SoilGrid,
    windows: ShapeWindows,
    geometry: Any,
    patches: ContactPatches,
    step_counter: wp.array(dtype=int),
):
    """Probe every owned node (first pass when contact patches are needed); seed its patch label."""
    world, k, lane = wp.tid()
    ny = grid.node.shape[2]
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        i, j, node, z_hit, slot = probe_window_node(NoPatches(), grid, windows, geometry, win, local, step_counter[0])
        if slot >= 0:
            grid.node[world, i, j] = node
            patches.label[world, i, j] = i * ny + j


# ----------------------------------------------------------------------------------------------------------
# Contact patches (4-neighbour connected loaded nodes) and their width b = 2 A / L
# ----------------------------------------------------------------------------------------------------------


@wp.func
def neighbour(i: int, j: int, side: int):
    """The 4-neighbour ``side`` (0..3) of node (i, j): (i, j-1), (i-1, j), (i, j+1), (i+1, j)."""
    return wp.vec2i(i + (side % 2) * (side - 2), j + ((side + 1) % 2) * (side - 1))


@wp.kernel
def propagate_labels(
    grid: SoilGrid,
    windows: ShapeWindows,
    patches: ContactPatches,
    step_counter: wp.array(dtype=int),
    changed: wp.array(dtype=int),
):
    """label <- min(label, labels of loaded 4-neighbours, label of the node the label names); changed <- 1
    where a label went down.

    Repeated until no label changes, this converges to the smallest flat index of each connected patch
    (its root).
    """
    world, k, lane = wp.tid()
    step = step_counter[0]
    ny = grid.node.shape[2]
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[0] == 1:
            old = patches.label[world, node[1], node[2]]
            label = old
            for side in range(4):
                n = neighbour(node[1], node[2], side)
                if in_contact(grid, world, n[0], n[1], step):
                    label = wp.min(label, patches.label[world, n[0], n[1]])
            label = wp.min(label, patches.label[world, label / ny, label % ny])
            if label < old:
                patches.label[world, node[1], node[2]] = label
                changed[0] = 1


@wp.kernel
def clear_patches(grid: SoilGrid, windows: ShapeWindows, patches: ContactPatches, step_counter: wp.array(dtype=int)):
    """Zero the area and perimeter sums at each patch root."""
    world, k, lane = wp.tid()
    ny = grid.node.shape[2]
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step_counter[0])
        if node[0] == 1 and patches.label[world, node[1], node[2]] == node[1] * ny + node[2]:
            patches.area[world, node[1], node[2]] = 0.0
            patches.perimeter[world, node[1], node[2]] = 0.0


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
    """A_patch += spacing^2 per node;  L_patch += spacing * :func:`boundary_length` per node."""
    world, k, lane = wp.tid()
    step = step_counter[0]
    ny = grid.node.shape[2]
    h = grid.spacing
    win = block_window(windows, world, k)
    for local in range(lane, window_nodes(win), wp.block_dim()):
        node = loaded_node(grid, windows, win, local, step)
        if node[0] == 1:
            label = patches.label[world, node[1], node[2]]
            length = boundary_length(loaded_neighbourhood(grid, world, node[1], node[2], step))
            wp.atomic_add(patches.area, world, label / ny, label % ny, h * h)
            wp.atomic_add(patches.perimeter, world, label / ny, label % ny, h * length)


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
            slot = node_slot(grid, world, n[0], n[1])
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
        if node[0] == 1:
            slot = node_slot(grid, world, node[1], node[2])
            displaced = bulldozing.moved[world, slot[0], slot[1]]
            bulldozing.moved[world, slot[0], slot[1]] = 0.0
            bits = open_sides(grid, world, node[1], node[2], step)
            count = open_side_count(bits)
            if count > 0:
                deposit(bulldozing, grid, world, node[1], node[2], bits, displaced / float(count))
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
        if node[0] == 1:
            deposit(bulldozing, grid, world, node[1], node[2], open_sides(grid, world, node[1], node[2], step), share)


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
        owned = owned_node(windows, win, local, grid.node.shape[1], grid.node.shape[2])
        n = wp.vec2i(owned[1] + 1 - axis, owned[2] + axis)
        along = owned[1]
        if axis == 1:
            along = owned[2]
        if (
            owned[0] == 1
            and along % 2 == parity
            and grid_contains(grid, world, n[0], n[1])
            and not in_contact(grid, world, owned[1], owned[2], step)
            and not in_contact(grid, world, n[0], n[1], step)
        ):
            a = node_slot(grid, world, owned[1], owned[2])
            b = node_slot(grid, world, n[0], n[1])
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
        owned = owned_node(windows, win, local, grid.node.shape[1], grid.node.shape[2])
        if owned[0] == 1:
            slot = node_slot(grid, world, owned[1], owned[2])
            height = bulldozing.moved[world, slot[0], slot[1]]
            if height != 0.0:
                node = grid.node[world, slot[0], slot[1]]
                node.level = node.level + height
                node.z0 = node.z0 + height
                grid.node[world, slot[0], slot[1]] = node
                bulldozing.moved[world, slot[0], slot[1]] = 0.0


@wp.kernel
def restore_ground(grid: SoilGrid, world_mask: wp.array(dtype=wp.bool), height: float):
    """z0 <- ``height`` in every world whose mask is set (bulldozing moves z0; :func:`reset_soil` keeps it)."""
    world, i, j = wp.tid()
    if world_mask[world]:
        node = grid.node[world, i, j]
        node.z0 = height
        grid.node[world, i, j] = node


@wp.kernel
def reset_soil(grid: SoilGrid, world_mask: wp.array(dtype=wp.bool)):
    """Restore the undeformed, unloaded soil (level = z0) of every world whose mask is set."""
    world, i, j = wp.tid()
    if not world_mask[world]:
        return
    node = SoilNode()
    node.z0 = grid.node[world, i, j].z0
    node.level = node.z0
    node.contact_step = NO_CONTACT_STEP
    grid.node[world, i, j] = node

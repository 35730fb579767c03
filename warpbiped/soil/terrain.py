"""SCM terrain: per-world soil windows and the launch code of one soil step.

The kernels are in :mod:`warpbiped.kernels.scm`. One :meth:`Terrain.step` adds each shape's soil wrench
(force, torque about the body's centre of mass, world frame) into ``body_f`` — Newton's ``state.body_f``
convention — using only device-side data, so it can be captured in a CUDA graph. With
``TerrainConfig.earth_pressure`` it adds the passive earth pressure on the buried side faces of the box shapes
too (:mod:`warpbiped.kernels.earth_pressure`).

Each world's soil is a fixed-size window of nodes on an unbounded lattice, stored as a ring buffer (see
:mod:`warpbiped.kernels.scm`). :meth:`Terrain.follow` moves every window towards its anchor body (the env's
pelvis), recycling the rows that fall behind as fresh soil ahead; :meth:`Terrain.reset` restores the masked
worlds' soil around their anchors. Memory per world is constant, however far the robot walks. A node's
undeformed level comes from the world's :class:`~warpbiped.soil.ground.Ground` at the node's position.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import warp as wp
from newton import GeoType

from warpbiped.kernels import earth_pressure, scm
from warpbiped.soil import SoilParams, any_bulldozing, any_cohesive, repose_slopes, soil_array
from warpbiped.soil.ground import Ground, GroundConfig

BLOCK_DIM = 32
"""Threads per shape window on CUDA: one warp (a foot's window has about 54 nodes at the default grid, so
larger blocks leave more threads idle per window)."""
WORLD_BLOCK_DIM = 256
"""Threads per world of the reset and recycle kernels (one block per world)."""
MAX_WINDOW_SHIFT = 16
"""Most nodes a window moves along each axis per :meth:`Terrain.follow` (16 cm per control step at the
default spacing, i.e. 8 m/s at 50 Hz); a farther target is reached over several calls."""
SOIL_NODE_BYTES = 32
"""Size of one :class:`~warpbiped.kernels.scm.SoilNode` [bytes]."""
PATCH_NODE_BYTES = 12
"""Contact-patch label, area and perimeter per node [bytes] (only when some soil has k_c > 0)."""
BULLDOZING_MARGIN = 6
"""Nodes added to every side of a shape's window for the bulldozing kernels: the rim that displaced soil is
deposited on and flows over (one node beyond it, the flow stops until a window covers it again)."""
EROSION_SWEEPS = 2
"""Relaxation sweeps towards the repose angle per step when some soil bulldozes, each over the four classes of
grid edges (Chrono's erosion iterations)."""
SOIL_LAWS = {"warpbiped": scm.WarpbipedSoilLaw, "chrono": scm.ChronoSoilLaw}
"""The soil laws by :attr:`TerrainConfig.soil_law` name, as the kernels' struct types (see docs/soil.md, "Soil law:
ours and Chrono's")."""


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Geometry of each world's soil window and the soil law (the same for every world)."""

    spacing: float = 0.01
    """Node spacing δ [m]; each node carries the area δ²."""
    length: float = 2.5
    """Window length along x, the walking direction [m]."""
    width: float = 0.6
    """Window width along y [m]."""
    behind_fraction: float = 0.4
    """Share of the length kept behind the anchor (the robot's pelvis) when the window follows it; the rest
    lies ahead. Across y the window is centred on the anchor."""
    origin: tuple[float, float] = (-1.0, -0.3)
    """World-frame (x, y) of lattice node (0, 0) [m], where each window starts until it is moved."""
    soil_law: str = "warpbiped"
    """Soil law: warpbiped (ours: an elastic shear displacement that holds a sub-limit load; the damped pressure
    clamped at zero) or chrono (Chrono's SCM: the shear of the slip path length, kept for the node's life, along
    the slip; unclamped damping)."""
    earth_pressure: bool = True
    """Passive earth pressure (Rankine, K_p γ z + 2 c sqrt(K_p)) on the buried side faces of the box shapes that
    move into the soil, mobilised smoothly with the speed (off: the SCM's vertical rays only)."""

    def __post_init__(self):
        for name in ("spacing", "length", "width"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"terrain {name}={value!r} must be a positive number of metres")
        if self.spacing > min(self.length, self.width):
            raise ValueError(
                f"terrain spacing={self.spacing!r} is larger than the window {self.length} x {self.width} m"
            )
        if not 0.0 < self.behind_fraction < 1.0:
            raise ValueError(f"terrain behind_fraction={self.behind_fraction!r} must be in (0, 1)")
        if self.soil_law not in SOIL_LAWS:
            raise ValueError(f"terrain soil_law={self.soil_law!r} must be one of {tuple(SOIL_LAWS)}")
        if not isinstance(self.earth_pressure, bool):
            raise ValueError(f"terrain earth_pressure={self.earth_pressure!r} must be True or False")

    @property
    def shape(self) -> tuple[int, int]:
        """Nodes (nx, ny) of one world's window."""
        return (int(round(self.length / self.spacing)) + 1, int(round(self.width / self.spacing)) + 1)

    @property
    def behind(self) -> float:
        """Soil behind the anchor along x [m]."""
        return self.behind_fraction * self.length

    @property
    def ahead(self) -> float:
        """Soil ahead of the anchor along x [m]."""
        return self.length - self.behind

    def bytes_per_world(self, cohesive: bool = False) -> int:
        """Soil memory of one world [bytes]: the node states, and the patch arrays when ``cohesive``."""
        nx, ny = self.shape
        return nx * ny * (SOIL_NODE_BYTES + (PATCH_NODE_BYTES if cohesive else 0))


def bounding_radius(shape_type: int, scale: np.ndarray, vertices: np.ndarray | None = None) -> float:
    """Radius [m] of a sphere about the shape's origin that holds the whole shape."""
    if shape_type == GeoType.BOX:
        return float(np.linalg.norm(scale))
    if shape_type == GeoType.SPHERE:
        return float(scale[0])
    if shape_type == GeoType.CAPSULE:
        return float(scale[0] + scale[1])
    if shape_type == GeoType.MESH:
        return float(np.max(np.linalg.norm(np.asarray(vertices) * scale, axis=1)))
    raise ValueError(f"SCM supports box, sphere, capsule and mesh shapes, not {GeoType(shape_type).name}")


def footprint_area(shape_type: int, scale: np.ndarray, vertices: np.ndarray | None = None) -> float:
    """Largest area [m^2] the shape can press onto the soil (for :func:`warpbiped.soil.check_stability`).

    box: its largest face, 4 max(h_x h_y, h_x h_z, h_y h_z); sphere: pi r^2; capsule lying flat: 4 r h + pi r^2;
    mesh: the largest face of its vertices' bounding box.
    """
    scale = np.asarray(scale, dtype=float)
    if shape_type == GeoType.SPHERE:
        return float(np.pi * scale[0] ** 2)
    if shape_type == GeoType.CAPSULE:
        return float(4.0 * scale[0] * scale[1] + np.pi * scale[0] ** 2)
    if shape_type == GeoType.MESH:
        points = np.asarray(vertices) * scale
        scale = 0.5 * (points.max(axis=0) - points.min(axis=0))
    elif shape_type != GeoType.BOX:
        raise ValueError(f"SCM supports box, sphere, capsule and mesh shapes, not {GeoType(shape_type).name}")
    return float(4.0 * max(scale[0] * scale[1], scale[0] * scale[2], scale[1] * scale[2]))


@dataclasses.dataclass
class ContactShapes:
    """The collision shapes that press on the soil, as Warp arrays indexed by global shape id."""

    primitives: scm.ShapeGeometry
    """Body, transform, type and scale of every shape."""
    geometry: scm.ShapeGeometry | scm.MeshGeometry
    """What the ray-casting kernels take: ``primitives``, or a :class:`~warpbiped.kernels.scm.MeshGeometry`
    holding them when some shape is a triangle mesh."""
    shape_ids: np.ndarray
    """Global shape index of each SCM shape, ``(world, shape)``."""
    radius: np.ndarray
    """Bounding radius [m] of each SCM shape slot, ``(shape,)`` (largest over the worlds)."""
    body_inv_mass: wp.array
    """Inverse mass 1 / m [1/kg] of each body, ``(body,)`` (Newton's ``Model.body_inv_mass``); 0 for a body
    whose motion is prescribed. It bounds the mobilisation of the earth pressure."""

    @classmethod
    def from_arrays(
        cls, body, transform, shape_type, scale, shape_ids, vertices=None, source=None, device=None, body_inv_mass=None
    ):
        """From per-shape numpy data: ``body (N,)``, ``transform (N, 7)``, ``shape_type (N,)``, ``scale (N, 3)``.

        ``vertices`` maps a mesh shape's id to its vertices and ``source`` holds each shape's ``wp.Mesh``
        id (0 for primitives). ``body_inv_mass (body,)`` holds each body's 1 / m [1/kg] (0 for a body whose
        motion is prescribed); None: every body's motion is prescribed (kinematic plates).
        """
        bodies = int(np.max(body)) + 1
        inv_mass = np.zeros(bodies) if body_inv_mass is None else np.asarray(body_inv_mass, dtype=float)
        if inv_mass.ndim != 1 or len(inv_mass) < bodies or not np.all(np.isfinite(inv_mass) & (inv_mass >= 0.0)):
            raise ValueError(
                f"body_inv_mass={body_inv_mass!r} must hold a finite 1 / m >= 0 [1/kg] for each of {bodies} bodies"
            )
        shape_ids = np.atleast_2d(np.asarray(shape_ids, dtype=np.int32))
        scale = np.asarray(scale, dtype=np.float32).reshape(-1, 3)
        shape_type = np.asarray(shape_type, dtype=np.int32)
        vertices = vertices or {}
        radius = np.array(
            [[bounding_radius(int(shape_type[s]), scale[s], vertices.get(int(s))) for s in row] for row in shape_ids]
        ).max(axis=0)
        primitives = scm.ShapeGeometry()
        primitives.body = wp.array(np.asarray(body, dtype=np.int32), dtype=int, device=device)
        primitives.transform = wp.array(
            np.asarray(transform, dtype=np.float32).reshape(-1, 7), dtype=wp.transform, device=device
        )
        primitives.type = wp.array(shape_type, dtype=int, device=device)
        primitives.scale = wp.array(scale, dtype=wp.vec3, device=device)
        geometry = primitives
        if np.any(shape_type[np.unique(shape_ids)] == GeoType.MESH):
            if source is None:
                raise ValueError("mesh shapes take part in SCM but no wp.Mesh ids (source) were given")
            meshes = scm.MeshGeometry()
            meshes.shapes = primitives
            meshes.source = wp.array(np.asarray(source, dtype=np.uint64), dtype=wp.uint64, device=device)
            geometry = meshes
        return cls(
            primitives=primitives,
            geometry=geometry,
            shape_ids=shape_ids,
            radius=radius,
            body_inv_mass=wp.array(inv_mass.astype(np.float32), dtype=float, device=device),  # (body,)
        )

    @classmethod
    def from_model(cls, model, shape_ids: np.ndarray):
        """The shapes ``shape_ids (world, shape)`` of a finalized Newton model."""
        shape_type = model.shape_type.numpy()
        vertices = {
            int(s): model.shape_source[s].vertices for s in np.unique(shape_ids) if shape_type[s] == GeoType.MESH
        }
        return cls.from_arrays(
            model.shape_body.numpy(),
            model.shape_transform.numpy(),
            shape_type,
            model.shape_scale.numpy(),
            shape_ids,
            vertices=vertices,
            source=model.shape_source_ptr.numpy(),
            device=model.device,
            body_inv_mass=model.body_inv_mass.numpy(),
        )


class Terrain:
    """Deformable SCM soil of ``num_worlds`` worlds, each a window of ``(nx, ny)`` nodes.

    ``soil`` is one :class:`SoilParams` for all worlds or one per world; ``ground`` the undeformed ground (a
    :class:`~warpbiped.soil.ground.Ground`, or what it takes: one :class:`~warpbiped.soil.ground.GroundConfig` or a
    sequence). ``anchor_bodies (world,)`` are the bodies the windows follow (:meth:`follow`, :meth:`reset`
    with ``body_q``); without them every window stays where it starts, at ``config.origin``.
    """

    def __init__(
        self,
        num_worlds: int,
        shapes: ContactShapes,
        soil: SoilParams | Sequence[SoilParams] = SoilParams(),
        config: TerrainConfig = TerrainConfig(),
        device=None,
        ground: Ground | GroundConfig | Sequence[GroundConfig] = GroundConfig(),
        anchor_bodies: Sequence[int] | np.ndarray | None = None,
    ):
        if shapes.shape_ids.shape[0] != num_worlds:
            raise ValueError(f"shape_ids has {shapes.shape_ids.shape[0]} rows for {num_worlds} worlds")
        self.num_worlds = num_worlds
        self.config = config
        self.device = wp.get_device(device)
        self.soil = soil
        self.soils = soil_array(soil, num_worlds, self.device)
        self.shapes = shapes
        self.ground = ground if isinstance(ground, Ground) else Ground(num_worlds, ground, self.device)
        if self.ground.num_worlds != num_worlds:
            raise ValueError(f"the ground has {self.ground.num_worlds} worlds, the terrain {num_worlds}")
        anchors = np.zeros(0, dtype=np.int32) if anchor_bodies is None else np.asarray(anchor_bodies, dtype=np.int32)
        if anchor_bodies is not None and anchors.shape != (num_worlds,):
            raise ValueError(f"anchor_bodies has shape {anchors.shape}; give one body per world ({num_worlds},)")
        self.anchor_bodies = wp.array(anchors, dtype=int, device=self.device)  # (world,) or empty
        self.nx, self.ny = config.shape
        grid_shape = (num_worlds, self.nx, self.ny)  # (world, nx, ny)

        g = scm.SoilGrid()
        g.origin = wp.vec2(*config.origin)
        g.spacing = config.spacing
        g.node = wp.empty(grid_shape, dtype=scm.SoilNode, device=self.device)  # (world, nx, ny) by slot
        g.start = wp.zeros(num_worlds, dtype=wp.vec2i, device=self.device)  # (world,) lattice index
        self.grid = g
        self._next_start = wp.zeros(num_worlds, dtype=wp.vec2i, device=self.device)  # (world,)
        self._behind = wp.vec2(config.behind, 0.5 * config.width)
        self.law = SOIL_LAWS[config.soil_law]()  # a struct type: the kernels compile with this law alone
        # contact patches (b = 2 A / L) only when some soil has k_c > 0
        self.cohesive = any_cohesive(soil)
        self.patches = scm.NoPatches()
        if self.cohesive:
            self.patches = scm.ContactPatches()
            self.patches.label = wp.zeros(grid_shape, dtype=int, device=self.device)  # (world, nx, ny)
            self.patches.area = wp.zeros(grid_shape, dtype=float, device=self.device)  # (world, nx, ny)
            self.patches.perimeter = wp.zeros(grid_shape, dtype=float, device=self.device)  # (world, nx, ny)

        size = np.floor(2.0 * shapes.radius / config.spacing).astype(np.int32) + 1
        w = scm.ShapeWindows()
        w.shape = wp.array(shapes.shape_ids, dtype=int, device=self.device)  # (world, shape)
        w.radius = wp.array(shapes.radius.astype(np.float32), dtype=float, device=self.device)  # (shape,)
        w.size = wp.array(size, dtype=int, device=self.device)  # (shape,)
        w.start = wp.zeros(shapes.shape_ids.shape, dtype=wp.vec4i, device=self.device)  # (world, shape)
        w.world_to_shape = wp.zeros(shapes.shape_ids.shape, dtype=wp.transform, device=self.device)  # (world, shape)
        w.motion = wp.zeros(shapes.shape_ids.shape, dtype=scm.BodyMotion, device=self.device)  # (world, shape)
        self.windows = w
        # displaced soil only when some soil bulldozes; its kernels see the windows BULLDOZING_MARGIN nodes wider
        self.bulldozes = any_bulldozing(soil)
        self.bulldozing = scm.NoBulldozing()
        if self.bulldozes:
            self.bulldozing = scm.Bulldozing()
            self.bulldozing.moved = wp.zeros(grid_shape, dtype=float, device=self.device)  # (world, nx, ny)
            self.bulldozing.repose_slope = repose_slopes(soil, num_worlds, self.device)  # (world,)
            wide = scm.ShapeWindows()  # the same shapes, poses and motions; start: the widened windows
            wide.shape, wide.radius, wide.size = w.shape, w.radius, w.size
            wide.world_to_shape, wide.motion = w.world_to_shape, w.motion
            wide.start = wp.zeros(shapes.shape_ids.shape, dtype=wp.vec4i, device=self.device)  # (world, shape)
            self.wide_windows = wide
        self.step_counter = wp.zeros(1, dtype=int, device=self.device)
        self.reset()

    @property
    def bytes_per_world(self) -> int:
        """Soil memory of one world [bytes] (node states, and patch arrays when some soil has k_c > 0)."""
        return self.config.bytes_per_world(self.cohesive)

    def step(self, body_q: wp.array, body_qd: wp.array, body_com: wp.array, body_f: wp.array, dt: float):
        """Advance the soil by one physics step of ``dt`` [s]; add the soil wrenches into ``body_f``.

        ``body_q``/``body_qd``/``body_f`` are per-body (Newton's state arrays), ``body_com`` the body-frame
        centres of mass. ``body_f`` is accumulated into, not cleared. With ``config.earth_pressure`` the passive
        earth pressure (:meth:`add_earth_pressure`) follows the SCM nodes' wrenches; without it its kernel is not
        launched.
        """
        d = self.device
        g, w, geo, patches = self.grid, self.windows, self.shapes.geometry, self.patches
        bodies = scm.BodyState()
        bodies.q, bodies.qd, bodies.com = body_q, body_qd, body_com
        wp.launch(
            scm.place_windows,
            dim=w.start.shape,
            inputs=[w, self.shapes.primitives, bodies, g, self.ground.shapes, self.step_counter],
            device=d,
        )

        def launch_windows(kernel, inputs):  # one block of BLOCK_DIM threads per (world, shape) window
            wp.launch_tiled(kernel, dim=w.start.shape, inputs=inputs, block_dim=BLOCK_DIM, device=d)

        if self.cohesive:
            launch_windows(scm.seed_patch_labels, [g, w, geo, patches, self.law, self.step_counter])
            launch_windows(scm.join_neighbour_patches, [g, w, patches, self.step_counter])
            launch_windows(scm.sum_patches, [g, w, patches, self.step_counter])
        dozing = self.bulldozing
        inputs = [g, w, geo, patches, dozing, self.law, self.soils, body_f, self.step_counter, dt]
        launch_windows(scm.load_nodes, inputs)
        if self.bulldozes:
            wide = self.wide_windows
            wp.launch(scm.widen_windows, dim=w.start.shape, inputs=[w.start, BULLDOZING_MARGIN, wide.start], device=d)
            launch_windows(scm.deposit_displaced_soil, [g, w, dozing, self.step_counter])
            launch_windows(scm.apply_moved_soil, [g, wide, dozing])
            for _ in range(EROSION_SWEEPS):
                for axis, parity in ((0, 0), (0, 1), (1, 0), (1, 1)):
                    launch_windows(scm.erode_edges, [g, wide, dozing, self.step_counter, axis, parity])
        if self.config.earth_pressure:  # after the soil moved: the levels in front of the faces are this step's
            self.add_earth_pressure(body_f, dt)

    def add_earth_pressure(self, body_f: wp.array, dt: float):
        """Add the passive earth pressure on the buried side faces of the box shapes, posed and moving as in the
        last :meth:`step`, into ``body_f`` (per body; force at the centre of mass and torque, world frame):
        :func:`~warpbiped.kernels.earth_pressure.passive_earth_pressure`, one thread per (world, shape).
        :meth:`step` calls it when ``config.earth_pressure``; called after a step without it, it gives the earth
        pressure alone (the bevameter's drag test)."""
        w = self.windows
        inputs = [w, self.shapes.primitives, self.grid, self.ground.shapes, self.soils, self.shapes.body_inv_mass]
        wp.launch(
            earth_pressure.passive_earth_pressure, dim=w.shape.shape, inputs=[*inputs, body_f, dt], device=self.device
        )

    def follow(self, body_q: wp.array):
        """Move each world's window towards its anchor body (at most ``MAX_WINDOW_SHIFT`` nodes per axis),
        keeping ``config.behind`` [m] of soil behind it and centring it across; the rows and columns that enter
        get fresh soil, the others keep their state. Capturable; a window that stays put costs nothing."""
        if self.anchor_bodies.shape[0] == 0:
            raise ValueError("Terrain.follow needs anchor_bodies (one body per world) at construction")
        wp.launch_tiled(
            scm.recycle_soil,
            dim=self.num_worlds,
            inputs=[
                self.grid,
                self.ground.shapes,
                body_q,
                self.anchor_bodies,
                self._behind,
                MAX_WINDOW_SHIFT,
                self._next_start,
            ],
            block_dim=WORLD_BLOCK_DIM,
            device=self.device,
        )
        wp.copy(self.grid.start, self._next_start)

    def reset(self, world_mask: wp.array | np.ndarray | None = None, body_q: wp.array | None = None):
        """Restore undeformed, unloaded soil in the masked worlds (all when ``world_mask`` is None), their
        windows placed around their anchor bodies in ``body_q`` if given (else where they are). Only the
        masked worlds' nodes are touched."""
        if world_mask is None:
            world_mask = np.ones(self.num_worlds, dtype=bool)
        if not isinstance(world_mask, wp.array):
            world_mask = wp.array(np.asarray(world_mask, dtype=bool), dtype=wp.bool, device=self.device)
        anchors = self.anchor_bodies
        if body_q is None:
            body_q = wp.empty(0, dtype=wp.transform, device=self.device)
            anchors = wp.empty(0, dtype=int, device=self.device)
        elif anchors.shape[0] == 0:
            raise ValueError("Terrain.reset(body_q=...) needs anchor_bodies (one body per world) at construction")
        wp.launch_tiled(
            scm.reset_soil,
            dim=self.num_worlds,
            inputs=[self.grid, self.ground.shapes, world_mask, body_q, anchors, self._behind, self._next_start],
            block_dim=WORLD_BLOCK_DIM,
            device=self.device,
        )
        wp.copy(self.grid.start, self._next_start)

    # ---- host-side views for tests, plots and export (these copy to the host) ----

    def window_start(self) -> np.ndarray:
        """Lattice index (i, j) of each world's first window node, ``(world, 2)`` (a copy)."""
        return self.grid.start.numpy().copy()

    def window_nodes(self) -> int:
        """Candidate nodes the last step visited, all worlds (sum of the shape window areas)."""
        start = self.windows.start.numpy()
        return int((start[..., 2] * start[..., 3]).sum())

    def unrolled(self, by_slot: np.ndarray, world: int | None = None) -> np.ndarray:
        """A per-slot array ``(world, nx, ny, ...)`` (or ``(nx, ny, ...)`` of one ``world``) in lattice order:
        entry [w, a, b] is the node at lattice index ``window_start()[w] + (a, b)``, the window from its
        back-right corner."""
        start = self.window_start() if world is None else self.window_start()[world : world + 1]
        rows = (start[:, 0, None] + np.arange(self.nx)) % self.nx  # (world, nx)
        columns = (start[:, 1, None] + np.arange(self.ny)) % self.ny  # (world, ny)
        if world is not None:
            return by_slot[rows[0][:, None], columns[0][None, :]]
        worlds = np.arange(self.num_worlds)[:, None, None]
        return by_slot[worlds, rows[:, :, None], columns[:, None, :]]

    def nodes(self, world: int | None = None) -> np.ndarray:
        """Node state in lattice order (see :meth:`unrolled`), a numpy structured array with the fields of
        :class:`~warpbiped.kernels.scm.SoilNode` (``z0``, ``level``, ``plastic``, ...), ``(world, nx, ny)``, or
        ``(nx, ny)`` of one ``world`` (which copies only that world)."""
        if world is None:
            return self.unrolled(self.grid.node.numpy())
        return self.unrolled(self.grid.node[world].numpy(), world)

    def node_xy(self, world: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """World-frame x (nx,) and y (ny,) of the node lines of ``world``'s window in lattice order [m]."""
        h = self.config.spacing
        i, j = self.window_start()[world]
        return self.config.origin[0] + h * (i + np.arange(self.nx)), self.config.origin[1] + h * (
            j + np.arange(self.ny)
        )

    def loaded_mask(self) -> np.ndarray:
        """Nodes loaded in the last step, ``(world, nx, ny)`` bool (lattice order)."""
        return self.nodes()["contact_step"] == int(self.step_counter.numpy()[0])

    def pressure(self) -> np.ndarray:
        """Normal pressure σ [Pa] of the last step, zero at unloaded nodes, ``(world, nx, ny)`` float32."""
        return np.where(self.loaded_mask(), 1e3 * self.nodes()["pressure_kpa"].astype(np.float32), 0.0)

    def shear_stress(self) -> np.ndarray:
        """Shear stress |τ| [Pa] of the last step, zero at unloaded nodes, ``(world, nx, ny)`` float32."""
        return np.where(self.loaded_mask(), 1e3 * self.nodes()["shear_stress_kpa"].astype(np.float32), 0.0)

    def patch_width(self) -> np.ndarray:
        """Contact-patch width b = 2 A / L [m] used by the last step at each loaded node, zero elsewhere,
        ``(world, nx, ny)``; only when some soil has k_c > 0 (else no patches are kept)."""
        if not self.cohesive:
            raise ValueError("no contact patches: every soil has k_c = 0, so b is not computed")
        loaded = self.loaded_mask()
        world, i, j = np.nonzero(loaded)
        label = self.patches.label.numpy()[world, i, j]
        root = (world, label // self.ny, label % self.ny)
        width = np.zeros(loaded.shape, dtype=np.float32)
        width[world, i, j] = 2.0 * self.patches.area.numpy()[root] / self.patches.perimeter.numpy()[root]
        return width

    def sinkage(self) -> np.ndarray:
        """Depth of the surface below the undeformed level [m], ``(world, nx, ny)``."""
        nodes = self.nodes()
        return nodes["z0"] - nodes["level"]

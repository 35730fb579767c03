"""SCM terrain: per-world node grids and the launch code of one soil step.

The kernels are in :mod:`warpbiped.kernels.scm`. One :meth:`Terrain.step` adds each shape's soil wrench
(force, torque about the body's centre of mass, world frame) into ``body_f`` — Newton's ``state.body_f``
convention — using only device-side data, so it can be captured in a CUDA graph.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import warp as wp
from newton import GeoType

from warpbiped.kernels import scm
from warpbiped.soil import SoilParams, any_bulldozing, any_cohesive, repose_slopes, soil_array

BLOCK_DIM = 32
"""Threads per shape window on CUDA: one warp (a foot's window has about 54 nodes at the default grid).
Measured on an H100 at 4096 worlds, 32 beat 64 and 128, which leave more threads idle per window."""
BULLDOZING_MARGIN = 6
"""Nodes added to every side of a shape's window for the bulldozing kernels: the rim that displaced soil is
deposited on and flows over (one node beyond it, the flow stops until a window covers it again)."""
EROSION_SWEEPS = 2
"""Relaxation sweeps towards the repose angle per step when some soil bulldozes, each over the four classes of
grid edges (Chrono's erosion iterations)."""


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """Geometry of each world's soil patch (the same for every world)."""

    spacing: float = 0.01
    """Node spacing δ [m]; each node carries the area δ²."""
    length: float = 12.0
    """Patch length along x, the walking direction [m]."""
    width: float = 0.6
    """Patch width along y [m]."""
    origin: tuple[float, float] = (-1.0, -0.3)
    """World-frame (x, y) of node (0, 0) [m]."""
    height: float = 0.0
    """Undeformed level z0 [m]."""

    def __post_init__(self):
        for name in ("spacing", "length", "width"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"terrain {name}={value!r} must be a positive number of metres")
        if self.spacing > min(self.length, self.width):
            raise ValueError(f"terrain spacing={self.spacing!r} is larger than the patch {self.length} x {self.width} m")

    @property
    def shape(self) -> tuple[int, int]:
        """Nodes (nx, ny) of one world's grid."""
        return (int(round(self.length / self.spacing)) + 1, int(round(self.width / self.spacing)) + 1)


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

    @classmethod
    def from_arrays(cls, body, transform, shape_type, scale, shape_ids, vertices=None, source=None, device=None):
        """From per-shape numpy data: ``body (N,)``, ``transform (N, 7)``, ``shape_type (N,)``, ``scale (N, 3)``.

        ``vertices`` maps a mesh shape's id to its vertices and ``source`` holds each shape's ``wp.Mesh``
        id (0 for primitives).
        """
        shape_ids = np.atleast_2d(np.asarray(shape_ids, dtype=np.int32))
        scale = np.asarray(scale, dtype=np.float32).reshape(-1, 3)
        shape_type = np.asarray(shape_type, dtype=np.int32)
        vertices = vertices or {}
        radius = np.array(
            [[bounding_radius(int(shape_type[s]), scale[s], vertices.get(int(s))) for s in row] for row in shape_ids]
        ).max(axis=0)
        primitives = scm.ShapeGeometry()
        primitives.body = wp.array(np.asarray(body, dtype=np.int32), dtype=int, device=device)
        primitives.transform = wp.array(np.asarray(transform, dtype=np.float32).reshape(-1, 7), dtype=wp.transform, device=device)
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
        return cls(primitives=primitives, geometry=geometry, shape_ids=shape_ids, radius=radius)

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
        )


class Terrain:
    """Deformable SCM soil of ``num_worlds`` worlds, each an ``(nx, ny)`` node grid.

    ``soil`` is one :class:`SoilParams` for all worlds or one per world.
    """

    def __init__(
        self,
        num_worlds: int,
        shapes: ContactShapes,
        soil: SoilParams | Sequence[SoilParams] = SoilParams(),
        config: TerrainConfig = TerrainConfig(),
        device=None,
    ):
        if shapes.shape_ids.shape[0] != num_worlds:
            raise ValueError(f"shape_ids has {shapes.shape_ids.shape[0]} rows for {num_worlds} worlds")
        self.num_worlds = num_worlds
        self.config = config
        self.device = wp.get_device(device)
        self.soil = soil
        self.soils = soil_array(soil, num_worlds, self.device)
        self.shapes = shapes
        self.nx, self.ny = config.shape
        grid_shape = (num_worlds, self.nx, self.ny)  # (world, nx, ny)

        undeformed = scm.SoilNode()
        undeformed.z0 = undeformed.level = config.height
        undeformed.contact_step = scm.NO_CONTACT_STEP
        g = scm.SoilGrid()
        g.origin = wp.vec2(*config.origin)
        g.spacing = config.spacing
        g.node = wp.full(grid_shape, undeformed, dtype=scm.SoilNode, device=self.device)
        self.grid = g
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
        # set by a label sweep that lowered some label: the sweeps repeat while it is (a device-side loop)
        self.labels_changed = wp.zeros(1, dtype=int, device=self.device)
        self.step_counter = wp.zeros(1, dtype=int, device=self.device)

    def step(self, body_q: wp.array, body_qd: wp.array, body_com: wp.array, body_f: wp.array, dt: float):
        """Advance the soil by one physics step of ``dt`` [s]; add the soil wrenches into ``body_f``.

        ``body_q``/``body_qd``/``body_f`` are per-body (Newton's state arrays), ``body_com`` the body-frame
        centres of mass. ``body_f`` is accumulated into, not cleared.
        """
        d = self.device
        g, w, geo, patches = self.grid, self.windows, self.shapes.geometry, self.patches
        bodies = scm.BodyState()
        bodies.q, bodies.qd, bodies.com = body_q, body_qd, body_com
        inputs = [w, self.shapes.primitives, bodies, g, self.config.height, self.step_counter]
        wp.launch(scm.place_windows, dim=w.start.shape, inputs=inputs, device=d)

        def launch_windows(kernel, inputs):  # one block of BLOCK_DIM threads per (world, shape) window
            wp.launch_tiled(kernel, dim=w.start.shape, inputs=inputs, block_dim=BLOCK_DIM, device=d)

        def label_sweep():
            self.labels_changed.zero_()
            launch_windows(scm.propagate_labels, [g, w, patches, self.step_counter, self.labels_changed])

        if self.cohesive:
            launch_windows(scm.probe_nodes, [g, w, geo, patches, self.step_counter])
            self.labels_changed.fill_(1)
            wp.capture_while(self.labels_changed, label_sweep)
            launch_windows(scm.clear_patches, [g, w, patches, self.step_counter])
            launch_windows(scm.sum_patches, [g, w, patches, self.step_counter])
        dozing = self.bulldozing
        launch_windows(scm.load_nodes, [g, w, geo, patches, dozing, self.soils, body_f, self.step_counter, dt])
        if self.bulldozes:
            wide = self.wide_windows
            wp.launch(scm.widen_windows, dim=w.start.shape, inputs=[w.start, BULLDOZING_MARGIN, wide.start], device=d)
            launch_windows(scm.deposit_displaced_soil, [g, w, dozing, self.step_counter])
            launch_windows(scm.apply_moved_soil, [g, wide, dozing])
            for _ in range(EROSION_SWEEPS):
                for axis, parity in ((0, 0), (0, 1), (1, 0), (1, 1)):
                    launch_windows(scm.erode_edges, [g, wide, dozing, self.step_counter, axis, parity])

    def reset(self, world_mask: wp.array | np.ndarray | None = None):
        """Restore the undeformed soil of the masked worlds (all when ``world_mask`` is None)."""
        if world_mask is None:
            world_mask = np.ones(self.num_worlds, dtype=bool)
        if not isinstance(world_mask, wp.array):
            world_mask = wp.array(np.asarray(world_mask, dtype=bool), dtype=wp.bool, device=self.device)
        dim, d = (self.num_worlds, self.nx, self.ny), self.device
        if self.bulldozes:  # bulldozing moves the undeformed level
            wp.launch(scm.restore_ground, dim=dim, inputs=[self.grid, world_mask, self.config.height], device=d)
        wp.launch(scm.reset_soil, dim=dim, inputs=[self.grid, world_mask], device=d)

    # ---- host-side views for tests, plots and export (these copy to the host) ----

    def window_nodes(self) -> int:
        """Candidate nodes the last step visited, all worlds (sum of the window areas)."""
        start = self.windows.start.numpy()
        return int((start[..., 2] * start[..., 3]).sum())

    def nodes(self, world: int | None = None) -> np.ndarray:
        """Node state, a numpy structured array with the fields of :class:`~warpbiped.kernels.scm.SoilNode`
        (``z0``, ``level``, ``plastic``, ...), ``(world, nx, ny)``, or ``(nx, ny)`` of one ``world``."""
        return (self.grid.node if world is None else self.grid.node[world]).numpy()

    def loaded_mask(self) -> np.ndarray:
        """Nodes loaded in the last step, ``(world, nx, ny)`` bool."""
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

    def node_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame x (nx,) and y (ny,) of the node lines [m]."""
        h = self.config.spacing
        return self.config.origin[0] + h * np.arange(self.nx), self.config.origin[1] + h * np.arange(self.ny)

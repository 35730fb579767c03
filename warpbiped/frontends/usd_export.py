"""USD export of a run: the robot bodies, each world's deforming soil and the foot forces, streamed.

``UsdRecorder(path, env, worlds=(0,), fps=50)`` writes, per :meth:`UsdRecorder.record_frame` call (one
per control step; every ``k``-th one when ``fps`` is ``k`` times below the control rate), one time
sample of everything that moved. Time codes are frame numbers 0, 1, 2, ...; ``timeCodesPerSecond`` =
``framesPerSecond`` = ``fps``, so frame ``i`` is at ``i / fps`` seconds of recording. Stage: up axis Z,
``metersPerUnit`` 1, ``startTimeCode`` 0, ``endTimeCode`` the last frame, default prim ``/World``.

Layout, per exported world ``w``::

    /World/world_w                      Xform; warpbiped:leftFootForce, warpbiped:rightFootForce (float,
                                        time-sampled): the mean soil normal force on each sole over the
                                        frame's control step [N] (``env.info["foot_force_n"]``; zero on
                                        rigid ground, where it is not measured)
    /World/world_w/<body>               Xform per body, time-sampled translate (float3) and orient (quatf):
                                        the body's world pose (``env.snapshot().body_q``)
    /World/world_w/<body>/<shape>       the body's visible shapes as Gprims (a box is a Cube of size 2
                                        scaled by its half extents, as in :class:`newton.viewer.ViewerUSD`)
    /World/world_w/soil/tile_I_J        SCM soil surface: Meshes of fixed topology (quads), time-sampled
                                        points (z = the node's level) and extent; displayColor indexed into
                                        a sand-to-rut palette by sinkage (time-sampled indices)

The soil export (see :class:`SoilExport`) keeps files small in three ways:

* **rows**: full resolution (every node row) within ``strip_half_width`` (0.08 m) of either foot's y at
  the recorder's creation, every ``row_stride``-th (5th) row elsewhere, plus the window's edge rows. Only
  shapes load the soil and a planar biped's shapes stay within |y| < 0.095 m, so the full-resolution
  strip (|y| <= 0.145 m) holds every node that can change; the coarse rows show the rest of the window.
  A free-root robot that drifts out of the strip is shown over the coarse rows only. All node columns
  are kept (the feet land anywhere along the walk).
* **tiles**: the exported lattice is cut along x every ``tile_length`` (0.25 m) and across y at the feet's
  mid-line (tile ``I`` along x counted from lattice column 0, negative behind it; ``J`` = 0 below the
  mid-line in y, 1 above); neighbours share their edge nodes. The soil window follows the robot, so a tile
  is defined when the window first reaches it and keeps the surface it had when the window left it: the
  file shows the ground of the whole walk, ruts included.
* **sparse samples**: a tile gets a time sample only at frames where one of its nodes moved (and a
  copy of its previous sample one frame earlier, so that interpolation holds the old surface until the
  change); untouched tiles keep their first sample. The default 2.5 m x 0.6 m window at 1 cm exports
  251 columns x 37 rows at a time, about 11 tiles of 26 x 19 points, of which a walker changes one to
  three per frame.

Streaming: a ``.usdc`` file (and ``.usd``, crate by default) is saved whenever the samples written since
the last save pass ``flush_bytes`` (32 MiB); USD's crate format appends the new samples to the file
and drops them from memory. (Each save also rewrites the sample tables of the attributes that changed
since the previous one: saving every frame makes the file grow quadratically, so saves go by bytes.)
What stays in memory is each attribute's table of sample times and file offsets, some 60 B per sample.
A ``.usda`` text file cannot be appended to: its samples stay in memory until :meth:`close` (less
memory than the text they become).

``python benchmarks/usd_export_memory.py`` measures the recorder's memory over a long faked walk (the
numbers are in docs/benchmarks.md).

Newton's :class:`newton.viewer.ViewerUSD` is not used for the bodies: it writes one prim per *shape*
under ``/root`` (shape world poses, not body transforms), lays all worlds out in one scene with its
own world offsets rather than one prim per world, and keeps every sample in memory until ``close()``.
The bodies here are written with pxr directly, reusing its box-as-scaled-Cube convention.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from newton import GeoType, ShapeFlags
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from warpbiped.env.snapshot import Snapshot, SoilWindow
from warpbiped.paths import check_output_file

SUFFIXES = (".usd", ".usda", ".usdc")
FOOT_FORCE_ATTRS = ("warpbiped:leftFootForce", "warpbiped:rightFootForce")
"""World-prim attributes of the left and right sole's soil normal force [N]."""
SAND, RUT = (0.87, 0.77, 0.57), (0.33, 0.21, 0.11)
"""displayColor of undisturbed soil and of soil sunk by ``SoilExport.sinkage_scale`` or more."""
COLOR_LEVELS = 32
"""Palette entries between SAND and RUT (the soil's displayColor indices)."""
SCALAR_SAMPLE_BYTES = 64
"""Estimated memory of one time sample of a small value (a pose, a force) in an unsaved layer."""
_GPRIMS = {
    GeoType.BOX: UsdGeom.Cube,
    GeoType.SPHERE: UsdGeom.Sphere,
    GeoType.CAPSULE: UsdGeom.Capsule,
    GeoType.CYLINDER: UsdGeom.Cylinder,
}


@dataclasses.dataclass(frozen=True)
class SoilExport:
    """Which soil nodes are exported and how they are coloured (see the module docstring)."""

    strip_half_width: float = 0.08
    """Every node row within this distance [m] of either foot's y is exported."""
    row_stride: int = 5
    """Outside that strip, every ``row_stride``-th row (and the edge rows) is exported."""
    tile_length: float = 0.25
    """Length along x of one soil Mesh [m]."""
    sinkage_scale: float = 0.1
    """Sinkage [m] at which the colour reaches RUT."""


def check_usd_path(path: str | Path, what: str = "USD file") -> Path:
    """``path`` as a Path once it names a writable USD file (its folder is created if missing); ``what`` names
    it in errors (the CLI flag that gave it, e.g. ``--usd``).

    Raises:
        ValueError: naming the path, if its extension is not one of :data:`SUFFIXES`, it is a folder or a
            read-only file, or its folder cannot be created or written to (the OS error is the cause).
    """
    return check_output_file(path, what, SUFFIXES)


def check_worlds(worlds: Sequence[int], num_worlds: int) -> tuple[int, ...]:
    """The world indices to export, checked against ``num_worlds``; raises ValueError."""
    worlds = tuple(int(w) for w in worlds)
    if not worlds or len(set(worlds)) != len(worlds) or not all(0 <= w < num_worlds for w in worlds):
        raise ValueError(f"worlds {worlds} must be distinct indices in [0, {num_worlds})")
    return worlds


def frame_stride(fps: float, control_dt: float) -> int:
    """Control steps per frame at ``fps`` [1/s]; the control rate must be a whole multiple of ``fps``."""
    stride = 1.0 / (fps * control_dt) if fps > 0 else 0.0
    if not (stride >= 1.0 - 1e-9 and abs(stride - round(stride)) < 1e-6):
        raise ValueError(f"fps={fps} must divide the control rate {1.0 / control_dt:g} Hz into whole steps")
    return int(round(stride))


def _identifier(label: str, taken: set[str]) -> str:
    """A prim name from the last part of a Newton label, unique among ``taken`` (which it joins)."""
    name = Tf.MakeValidIdentifier(label.rstrip("/").rsplit("/", 1)[-1] or "prim")
    unique, k = name, 1
    while unique in taken:
        unique, k = f"{name}_{k}", k + 1
    taken.add(unique)
    return unique


def _open_layer(path: Path) -> Sdf.Layer:
    """A new empty layer at ``path`` (an already open layer of that path, e.g. a re-run, is cleared)."""
    layer = Sdf.Layer.Find(str(path))
    if layer is None:
        return Sdf.Layer.CreateNew(str(path))
    layer.Clear()
    return layer


def _is_crate(path: Path) -> bool:
    """Whether the saved file is in USD's binary crate format (which saves by appending)."""
    with open(path, "rb") as file:
        return file.read(8) == b"PXR-USDC"


def _palette() -> Vt.Vec3fArray:
    """COLOR_LEVELS colours from SAND to RUT."""
    t = np.linspace(0.0, 1.0, COLOR_LEVELS, dtype=np.float32)[:, None]
    return Vt.Vec3fArray.FromNumpy((1.0 - t) * np.float32(SAND) + t * np.float32(RUT))


@dataclasses.dataclass
class _Tile:
    """One soil Mesh: the nodes it covers and its last written sample."""

    mesh: UsdGeom.Mesh
    columns: np.ndarray
    """Lattice index i of its node columns (x)."""
    rows: np.ndarray
    """Lattice index j of its node rows (y)."""
    xy: np.ndarray
    """(points, 2) node x, y [m], float32."""
    z0: np.ndarray
    """(columns, rows) undeformed level [m]."""
    surface: np.ndarray
    """(columns, rows) the level the soil window last showed at each node [m] (z0 before it got there)."""
    z: np.ndarray | None = None
    """(columns, rows) level of the last sample [m]."""
    frame: int = -1
    """Frame of the last sample."""


class _WorldExport:
    """The prims of one exported world and the writing of its samples."""

    def __init__(self, stage: Usd.Stage, model, now: Snapshot, world: int, soil: SoilExport):
        self.world = world
        self.prim = UsdGeom.Xform.Define(stage, f"/World/world_{world}")
        self.forces = [self._force_attr(name, side) for name, side in zip(FOOT_FORCE_ATTRS, ("left", "right"))]
        bodies = now.layout.bodies(world)
        self.bodies = np.arange(bodies.start, bodies.stop)
        self.body_ops = self._define_bodies(stage, model)
        self.sinkage_scale = soil.sinkage_scale
        self.tiles = {}
        window = now.soil(world)
        if window is not None:
            feet_y = now.body_q[now.layout.foot_bodies[world], 1]
            rows = window.start[1] + _soil_rows(window.ys, feet_y, soil)  # lattice j of the exported rows
            middle = window.start[1] + int(np.argmin(np.abs(window.ys - feet_y.mean())))
            below, above = rows[rows <= middle], rows[rows >= middle]
            self.row_groups = [below, above] if len(below) > 1 and len(above) > 1 else [rows]
            self.tile_columns = max(1, int(round(soil.tile_length / window.spacing)))
            self.scope = UsdGeom.Scope.Define(stage, self.prim.GetPath().AppendChild("soil"))
            self.stage = stage

    def _force_attr(self, name: str, side: str) -> Usd.Attribute:
        attr = self.prim.GetPrim().CreateAttribute(name, Sdf.ValueTypeNames.Float, custom=True)
        attr.SetDocumentation(f"mean soil normal force on the {side} sole over the control step [N]")
        return attr

    def _define_bodies(self, stage: Usd.Stage, model) -> list[tuple[UsdGeom.XformOp, UsdGeom.XformOp]]:
        """One Xform per body with its shapes; returns each body's (translate, orient) ops."""
        shape_body = model.shape_body.numpy()
        visible = (model.shape_flags.numpy() & int(ShapeFlags.VISIBLE)) != 0
        names, ops = set(), []
        for body in self.bodies:
            xform = UsdGeom.Xform.Define(
                stage, self.prim.GetPath().AppendChild(_identifier(model.body_label[body], names))
            )
            ops.append((xform.AddTranslateOp(UsdGeom.XformOp.PrecisionFloat), xform.AddOrientOp()))
            shape_names = set()
            for shape in np.flatnonzero((shape_body == body) & visible):
                _define_shape(
                    stage, xform.GetPath().AppendChild(_identifier(model.shape_label[shape], shape_names)), model, shape
                )
        return ops

    def _window_tiles(self, window: SoilWindow) -> range:
        """Indices of the tiles that the soil ``window`` covers (tile I holds lattice columns
        [I n, (I + 1) n], ``n`` = ``tile_columns``)."""
        i0, n = int(window.start[0]), self.tile_columns
        return range(i0 // n, (i0 + len(window.xs) - 1) // n + 1)

    def define_tiles(self, now: Snapshot) -> None:
        """Define the tiles the soil window has reached (undeformed ground as their surface); outside any
        ``Sdf.ChangeBlock``, where prims cannot be defined."""
        window = now.soil(self.world)
        if window is None:
            return
        for tile in self._window_tiles(window):
            if tile in self.tiles:
                continue
            n = self.tile_columns
            columns = np.arange(tile * n, (tile + 1) * n + 1)
            origin, h = window.origin, window.spacing
            self.tiles[tile] = []
            for j, rows in enumerate(self.row_groups):
                gx, gy = np.meshgrid(origin[0] + h * columns, origin[1] + h * rows, indexing="ij")
                name = f"tile_{tile:03d}_{j}" if tile >= 0 else f"tile_m{-tile:03d}_{j}"  # m: behind column 0
                mesh = _define_grid_mesh(self.stage, self.scope.GetPath().AppendChild(name), *gx.shape)
                z0 = now.ground_level(self.world, gx, gy)
                xy = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32)
                self.tiles[tile].append(_Tile(mesh, columns, rows, xy, z0, z0.copy()))

    def write(self, frame: int, now: Snapshot, foot_force: np.ndarray) -> int:
        """Sample this world at ``frame``: all bodies' poses, the foot forces (world, 2) and the soil tiles
        that changed under its soil window. Returns the bytes written."""
        for (translate, orient), (px, py, pz, qx, qy, qz, qw) in zip(self.body_ops, now.body_q[self.bodies]):
            translate.Set(Gf.Vec3f(float(px), float(py), float(pz)), frame)
            orient.Set(Gf.Quatf(float(qw), float(qx), float(qy), float(qz)), frame)
        for attr, force in zip(self.forces, foot_force[self.world]):
            attr.Set(float(force), frame)
        written = SCALAR_SAMPLE_BYTES * (2 * len(self.body_ops) + len(self.forces))
        window = now.soil(self.world)
        if window is not None:
            level = window.nodes["level"]  # (nx, ny) from the window's first node
            i0, j0 = window.start
            nx, ny = level.shape
            for tile in self._window_tiles(window):
                for part in self.tiles[tile]:
                    a, b = part.columns - i0, part.rows - j0
                    ca, cb = (a >= 0) & (a < nx), (b >= 0) & (b < ny)  # nodes inside the window
                    part.surface[np.ix_(ca, cb)] = level[np.ix_(a[ca], b[cb])]
                    written += self._write_tile(part, frame)
        return written

    def _write_tile(self, tile: _Tile, frame: int) -> int:
        """Sample ``tile`` at ``frame`` if its surface changed; returns the bytes written."""
        z = tile.surface
        if tile.z is not None and np.array_equal(z, tile.z):
            return 0
        written = 0
        if 0 <= tile.frame < frame - 1:  # hold the previous surface until this frame
            written += self._sample_tile(tile, tile.z, frame - 1)
        written += self._sample_tile(tile, z, frame)
        tile.z, tile.frame = z.copy(), frame
        return written

    def _sample_tile(self, tile: _Tile, z: np.ndarray, frame: int) -> int:
        points = np.column_stack([tile.xy, z.ravel()]).astype(np.float32)
        sinkage = (tile.z0 - z).ravel()
        colour = np.clip(np.rint(sinkage / self.sinkage_scale * (COLOR_LEVELS - 1)), 0, COLOR_LEVELS - 1).astype(
            np.int32
        )
        tile.mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points), frame)
        tile.mesh.GetExtentAttr().Set(
            Vt.Vec3fArray.FromNumpy(np.stack([points.min(axis=0), points.max(axis=0)])), frame
        )
        tile.mesh.GetDisplayColorPrimvar().SetIndices(Vt.IntArray.FromNumpy(colour), frame)
        return points.nbytes + colour.nbytes


def _soil_rows(ys: np.ndarray, feet_y: np.ndarray, soil: SoilExport) -> np.ndarray:
    """Indices of the exported node rows: the strip around the feet, every ``row_stride``-th, the edges."""
    near = (np.abs(ys[:, None] - feet_y[None, :]) <= soil.strip_half_width + 1e-9).any(axis=1)
    coarse = np.arange(len(ys)) % max(1, soil.row_stride) == 0
    coarse[-1] = True
    return np.flatnonzero(near | coarse)


def _define_grid_mesh(stage: Usd.Stage, path: Sdf.Path, columns: int, rows: int) -> UsdGeom.Mesh:
    """A Mesh of ``columns`` x ``rows`` points (column-major, as numpy ``(columns, rows)``) in quads
    facing +z, with an indexed vertex displayColor over the palette; points are set per frame."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    i, j = np.meshgrid(np.arange(columns - 1), np.arange(rows - 1), indexing="ij")
    corner = (i * rows + j).ravel()
    quads = np.stack([corner, corner + rows, corner + rows + 1, corner + 1], axis=1)  # counter-clockwise from +z
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    colour = mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
    colour.Set(_palette())
    return mesh


def _define_shape(stage: Usd.Stage, path: Sdf.Path, model, shape: int):
    """The Gprim of Newton shape ``shape`` at its body-frame transform."""
    geo_type = GeoType(int(model.shape_type.numpy()[shape]))
    if geo_type not in _GPRIMS:
        raise ValueError(
            f"USD export supports {[t.name for t in _GPRIMS]} shapes, not {geo_type.name} ({model.shape_label[shape]})"
        )
    gprim = _GPRIMS[geo_type].Define(stage, path)
    scale = model.shape_scale.numpy()[shape].astype(float)
    px, py, pz, qx, qy, qz, qw = model.shape_transform.numpy()[shape].astype(float)
    gprim.AddTranslateOp().Set(Gf.Vec3d(px, py, pz))
    gprim.AddOrientOp().Set(Gf.Quatf(qw, qx, qy, qz))
    if geo_type == GeoType.BOX:  # the Cube's fallback size 2 scaled to the half extents
        gprim.AddScaleOp().Set(Gf.Vec3f(*scale))
    else:  # Newton's and USD's axis is z; scale = (radius, half height, -)
        gprim.CreateRadiusAttr(scale[0])
        if geo_type != GeoType.SPHERE:
            gprim.CreateHeightAttr(2.0 * scale[1])
    gprim.CreateExtentAttr(UsdGeom.Boundable.ComputeExtentFromPlugins(gprim, Usd.TimeCode.Default()))
    gprim.CreateDisplayColorAttr([Gf.Vec3f(*model.shape_color.numpy()[shape].astype(float))])


class UsdRecorder:
    """Streams a run of ``env`` into the USD file ``path`` (see the module docstring).

    ``worlds`` are the exported world indices, ``fps`` the frame rate [1/s] (default: the control rate;
    a whole fraction of it, then every ``control rate / fps``-th :meth:`record_frame` call is recorded),
    ``soil`` which soil nodes are exported, ``flush_bytes`` how many bytes of unsaved samples trigger a
    save of a crate file. Use as a context manager or call :meth:`close`. The path is checked (and the
    file's static part written) here, before any frame: a bad path raises ValueError naming it.
    """

    def __init__(
        self,
        path: str | Path,
        env,
        worlds: Sequence[int] = (0,),
        fps: float | None = None,
        soil: SoilExport = SoilExport(),
        flush_bytes: float = 32 * 2**20,
    ):
        self.path = check_usd_path(path)
        self.env = env
        self.worlds = check_worlds(worlds, env.num_worlds)
        self.fps = 1.0 / env.control_dt if fps is None else float(fps)
        self.stride = frame_stride(self.fps, env.control_dt)
        self.flush_bytes = flush_bytes
        self.frames = 0
        """Frames recorded so far."""
        self._calls = 0
        self._unsaved = 0
        self._layer = _open_layer(self.path)
        self.stage = Usd.Stage.Open(self._layer)
        self._define_stage()
        now = env.snapshot()
        self._exports = [_WorldExport(self.stage, env.model, now, w, soil) for w in self.worlds]
        self._layer.Save()
        self._streams = _is_crate(self.path)

    def _define_stage(self):
        stage = self.stage
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(self.fps)
        stage.SetFramesPerSecond(self.fps)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(0)
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())

    def record_frame(self, active: np.ndarray | None = None):
        """Record the env's current state as the next frame (every ``stride``-th call; see the class).

        Worlds where ``active (world,)`` is False, if given, get no sample at this frame, e.g. worlds
        whose episode has ended (USD then shows their last sample).
        """
        call, self._calls = self._calls, self._calls + 1
        if call % self.stride:
            return
        env, frame = self.env, self.frames
        now = env.snapshot()
        foot_force = env.info["foot_force_n"].cpu().numpy()
        for export in self._exports:
            export.define_tiles(now)
        with Sdf.ChangeBlock():
            for export in self._exports:
                if active is not None and not active[export.world]:
                    continue
                self._unsaved += export.write(frame, now, foot_force)
        self.stage.SetEndTimeCode(frame)
        self.frames += 1
        if self._streams and self._unsaved >= self.flush_bytes:
            self._save()

    def _save(self):
        self._layer.Save()
        self._unsaved = 0

    def close(self):
        """Write what is left and release the file (idempotent)."""
        if self.stage is None:
            return
        self._save()
        self.stage = self._layer = None

    def __enter__(self) -> UsdRecorder:
        return self

    def __exit__(self, *exc):
        self.close()

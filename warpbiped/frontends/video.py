"""Video of a run: world 0 seen from the side over its deforming soil, the feet's soil forces in a strip below.

``VideoRecorder(path, env, fps=25, view="side", size=None, title="")`` is called once per control step
(:meth:`VideoRecorder.record_frame`, e.g. as the ``on_frame`` callback of :func:`warpbiped.frontends.evaluate.record`)
and keeps every ``k``-th state as a frame, ``k`` = control rate / ``fps``. A frame holds only the small data
its picture needs (not an image):

* the 8 corners of each of world 0's boxes, world frame ``(shape, 8, 3)`` [m] (the snapshot's ``body_q``
  composed with the layout's ``shape_transform``, half extents ``shape_scale``; :mod:`warpbiped.env.snapshot`);
* the soil level along the node row under each foot, ``(2, points)`` [m] (the snapshot's soil window of world
  0, and the undeformed ground for ``PROFILE_MARGIN`` beyond the window's ends; on rigid ground the ground
  alone);
* for the 3/4 view, the soil surface and its sinkage within ``SURFACE_HALF_LENGTH`` of the pelvis, every
  ``SURFACE_STRIDE``-th node.

The feet's soil normal force (``env.info["foot_force_n"][0]``, [N]) is kept at every call. :meth:`close`
renders the frames with matplotlib (Agg canvas, no display) and writes the file:

* ``.gif`` with Pillow, every frame quantised to the first frame's 256-colour palette (one byte per pixel
  and frame is held until the file is written);
* ``.mp4`` (H.264) through matplotlib's ``FFMpegWriter``, frames streamed to the ``ffmpeg`` binary
  (``rcParams["animation.ffmpeg_path"]``, found on the PATH); without it the recorder refuses the path.

Picture: the side view (x to the right, z up, equal scales) shows each box's section through its centre
(feet in the colours of their force curves), the soil cut along the left foot's node row (filled) and the
right foot's row (dashed line, its ruts), the camera centred on the pelvis with the ground under the pelvis
at ``GROUND_SHARE`` of the height, and the recording time. ``view="side+3d"`` adds a 3/4 view (mplot3d) of
the boxes over the soil surface, coloured from SAND to RUT by sinkage. The strip below plots both feet's force
over the whole recording with a cursor at the frame's time. The file is written under a temporary name and
renamed when complete.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from warpbiped.env.snapshot import Snapshot, rotate
from warpbiped.frontends.usd_export import RUT, SAND, SoilExport, frame_stride
from warpbiped.paths import check_output_file

SUFFIXES = (".gif", ".mp4")
VIEWS = ("side", "side+3d")
DEFAULT_SIZE = {"side": (640, 480), "side+3d": (1120, 480)}
"""Frame size (width, height) [px] of each view when none is given."""
MIN_SIZE = 160
"""Smallest frame width and height [px]."""
DPI = 100
SIDE_HEIGHT = 1.2
"""Height of the scene shown by the side view [m]; its width follows from the panel's aspect."""
GROUND_SHARE = 0.25
"""Share of the side view's height below the ground level under the pelvis."""
PROFILE_MARGIN = 2.0
"""The side view's ground profile reaches this far [m] beyond the soil window's ends (undeformed ground there),
or about the pelvis on rigid ground."""
PROFILE_SPACING = 0.01
"""Point spacing [m] of the ground profile on rigid ground (the node spacing on soil)."""
SURFACE_HALF_LENGTH = 0.6
"""Half length [m] along x of the soil surface patch of the 3/4 view, about the pelvis."""
SURFACE_STRIDE = 3
"""Node stride of the 3/4 view's soil surface (on rigid ground: in units of ``PROFILE_SPACING``)."""
SURFACE_HALF_WIDTH = 0.3
"""Half width [m] across y of the 3/4 view's ground patch on rigid ground, about the pelvis (on soil: the
window's width)."""
BODY, FEET = "#b8b8b8", ("tab:blue", "tab:red")
"""Colours of the bodies and of the (left, right) feet and their force curves (the soil's: SAND to RUT by
sinkage, up to ``SoilExport.sinkage_scale``, as in the USD export)."""
_FACES = np.array([[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]])
"""A box's 6 faces as corner cycles; corner ``4 bx + 2 by + bz`` lies at ``(±hx, ±hy, ±hz)``, bit 1 = +."""
_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float32)  # (8, 3)


def check_video_path(path: str | Path) -> Path:
    """``path`` as a Path once it names a video file that can be written (its folder is created if missing).

    Raises:
        ValueError: naming the path, if its extension is not one of :data:`SUFFIXES`, it is a folder, its
            folder cannot be written to, or it is an ``.mp4`` and matplotlib finds no ffmpeg binary.
    """
    path = check_output_file(path, "video file", SUFFIXES)
    if path.suffix == ".mp4":
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            raise ValueError(
                f"video file {path}: writing .mp4 needs the ffmpeg program ({FFMpegWriter.bin_path()!r} is not on "
                "the PATH; matplotlib's rcParams['animation.ffmpeg_path'] names it); write a .gif instead"
            )
    return path


def check_video(
    path: str | Path, view: str = "side", size: tuple[int, int] | None = None
) -> tuple[Path, tuple[int, int]]:
    """The video file and frame size (width, height) [px] once ``path`` passes :func:`check_video_path`, ``view``
    is one of :data:`VIEWS` and ``size`` (default :data:`DEFAULT_SIZE` of the view) is whole pixels, at least
    :data:`MIN_SIZE` and, for ``.mp4`` (H.264), even; raises ValueError naming the bad value."""
    path = check_video_path(path)
    if view not in VIEWS:
        raise ValueError(f"video view {view!r}; choose one of {', '.join(VIEWS)}")
    width, height = DEFAULT_SIZE[view] if size is None else size
    mp4 = path.suffix == ".mp4"
    if not all(float(v).is_integer() and v >= MIN_SIZE for v in (width, height)) or (mp4 and (width % 2 or height % 2)):
        raise ValueError(
            f"video size {(width, height)} must be whole pixels, at least {MIN_SIZE}{' and even' if mp4 else ''}"
        )
    return path, (int(width), int(height))


def box_corners(
    body_q: np.ndarray,
    shape_body: np.ndarray,
    shape_transform: np.ndarray,
    half_extents: np.ndarray,
    shapes: np.ndarray,
) -> np.ndarray:
    """World-frame corners ``(shape, 8, 3)`` [m] of the boxes ``shapes``: corner ``4 bx + 2 by + bz`` at
    ``X_body X_shape (±hx, ±hy, ±hz)``, bit 1 meaning +."""
    local = _SIGNS[None] * half_extents[shapes, None, :]
    x_shape = shape_transform[shapes]
    in_body = rotate(x_shape[:, None, 3:], local) + x_shape[:, None, :3]
    x_body = body_q[shape_body[shapes]]
    return rotate(x_body[:, None, 3:], in_body) + x_body[:, None, :3]


def side_sections(corners: np.ndarray) -> np.ndarray:
    """Each box's section through its centre in the x–z plane, ``(shape, 4, 2)`` [m], from
    :func:`box_corners`: the mean of each pair of corners that differ in y."""
    mid = corners.reshape(-1, 2, 2, 2, 3).mean(axis=2)  # (shape, bx, bz, 3)
    return mid[:, [0, 1, 1, 0], [0, 0, 1, 1]][..., [0, 2]]


@dataclasses.dataclass
class _Frame:
    """What one picture needs (see the module docstring)."""

    time_s: float
    corners: np.ndarray
    """(shape, 8, 3) [m]."""
    pelvis: np.ndarray
    """(3,) pelvis position [m]."""
    ground_z: float
    """Undeformed ground level under the pelvis [m]."""
    profile_x: np.ndarray
    """(points,) x of the soil profiles [m]."""
    profile_z: np.ndarray
    """(2, points) soil level under the left and the right foot [m]."""
    surface: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
    """3/4 view only: x (a,), y (b,), level (a, b) and sinkage z0 - level (a, b) of the soil surface patch [m]."""


class VideoRecorder:
    """Records world 0 of ``env`` and writes the video ``path`` at :meth:`close` (see the module docstring).

    ``fps`` [1/s] must divide the control rate into whole steps; ``view`` is one of :data:`VIEWS`; ``size`` the
    frame (width, height) [px] (default :data:`DEFAULT_SIZE` of the view); ``title`` is drawn above the side
    view. Path, view and size (:func:`check_video`) and fps are checked here, before any frame: bad values raise
    ValueError naming them.
    As a context manager the file is written when the block ends without an exception.
    """

    def __init__(
        self,
        path: str | Path,
        env,
        fps: float = 25.0,
        view: str = "side",
        size: tuple[int, int] | None = None,
        title: str = "",
    ):
        self.path, self.size = check_video(path, view, size)
        self.view, self.title = view, title
        self.fps = float(fps)
        self.stride = frame_stride(self.fps, env.control_dt)
        self.env = env
        self._frames: list[_Frame] = []
        self._forces: list[np.ndarray] = []  # (2,) per call [N]
        self._calls = 0
        self._stopped = self._closed = False
        self._layout = layout = env.layout
        self._shapes = layout.shapes[0]
        feet = [int(np.flatnonzero(self._shapes == s)[0]) for s in layout.foot_shapes[0]]
        self.shape_colours = np.array([BODY] * len(self._shapes), dtype=object)
        """Fill colour of each of world 0's boxes."""
        self.shape_colours[feet] = FEET

    @property
    def frames(self) -> int:
        """Frames recorded so far."""
        return len(self._frames)

    def record_frame(self, active: np.ndarray | None = None):
        """Keep the env's current state of world 0 as the next frame (every ``stride``-th call) and its foot
        forces (every call). Once ``active (world,)`` is False for world 0 (its episode ended; the env has
        already started the next one), this and all later calls record nothing."""
        if active is not None and not active[0]:
            self._stopped = True
        if self._stopped:
            return
        call, self._calls = self._calls, self._calls + 1
        self._forces.append(self.env.info["foot_force_n"][0].cpu().numpy().astype(np.float32))
        if call % self.stride == 0:
            self._frames.append(self._capture(call * self.env.control_dt))

    def _capture(self, time_s: float) -> _Frame:
        now, layout = self.env.snapshot(), self._layout
        body_q = now.body_q
        corners = box_corners(body_q, layout.shape_body, layout.shape_transform, layout.shape_scale, self._shapes)
        pelvis = body_q[int(layout.pelvis_body[0]), :3]
        feet_y = body_q[layout.foot_bodies[0], 1]
        profile_x, profile_z = _profiles(now, pelvis[0], feet_y)
        surface = _surface(now, pelvis) if self.view == "side+3d" else None
        f32 = np.float32
        return _Frame(
            time_s,
            corners.astype(f32),
            pelvis.astype(f32),
            float(now.ground_level(0, pelvis[0], pelvis[1])),
            profile_x.astype(f32),
            profile_z.astype(f32),
            None if surface is None else tuple(a.astype(f32) for a in surface),
        )

    def close(self):
        """Render the frames and write the file (once; nothing is written when no frame was recorded)."""
        if self._closed or not self._frames:
            return
        self._closed = True
        import matplotlib

        forces = np.array(self._forces)  # (call, 2) [N]
        partial = self.path.with_name(f"{self.path.stem}.partial{self.path.suffix}")
        try:
            with matplotlib.rc_context({"font.size": _font_size(self.size)}):
                picture = _Picture(self, self.env.control_dt * np.arange(len(forces)), forces)
                (_write_gif if self.path.suffix == ".gif" else _write_mp4)(picture, self._frames, partial, self.fps)
            os.replace(partial, self.path)
        finally:
            partial.unlink(missing_ok=True)

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()


def _profiles(now: Snapshot, x: float, feet_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The side view's ground under each foot of world 0: x (points,) and level (foot, points) [m].

    On soil, the window's node rows nearest each foot's y, extended by ``PROFILE_MARGIN`` of undeformed ground
    beyond the window's ends; on rigid ground the ground's shape within ``PROFILE_MARGIN`` of ``x``."""
    soil = now.soil(0)
    if soil is None:
        px = x + np.arange(-PROFILE_MARGIN, PROFILE_MARGIN + 1e-9, PROFILE_SPACING)
        return px, now.ground_level(0, px[None, :], feet_y[:, None])
    xs, ys, h = soil.xs, soil.ys, soil.spacing
    extra = int(np.ceil(PROFILE_MARGIN / h))
    px = xs[0] + h * np.arange(-extra, len(xs) + extra)
    level = now.ground_level(0, px[None, :], feet_y[:, None])
    rows = np.argmin(np.abs(ys[:, None] - feet_y[None, :]), axis=0)
    level[:, extra : extra + len(xs)] = soil.nodes["level"][:, rows].T
    return px, level


def _surface(now: Snapshot, pelvis: np.ndarray) -> tuple[np.ndarray, ...]:
    """The 3/4 view's ground patch of world 0 within ``SURFACE_HALF_LENGTH`` of the pelvis along x: x (a,),
    y (b,), level (a, b) and sinkage (a, b) [m]; on soil every ``SURFACE_STRIDE``-th node of the window, on
    rigid ground (no sinkage) samples ``SURFACE_STRIDE * PROFILE_SPACING`` apart within ``SURFACE_HALF_WIDTH``
    of the pelvis across y."""
    soil = now.soil(0)
    if soil is None:
        h = SURFACE_STRIDE * PROFILE_SPACING
        sx = pelvis[0] + np.arange(-SURFACE_HALF_LENGTH, SURFACE_HALF_LENGTH + 1e-9, h)
        sy = pelvis[1] + np.arange(-SURFACE_HALF_WIDTH, SURFACE_HALF_WIDTH + 1e-9, h)
        level = now.ground_level(0, sx[:, None], sy[None, :])
        return sx, sy, level, np.zeros_like(level)
    xs, ys = soil.xs, soil.ys
    near = np.flatnonzero(np.abs(xs - pelvis[0]) <= SURFACE_HALF_LENGTH)[::SURFACE_STRIDE]
    across = np.arange(0, len(ys), SURFACE_STRIDE)
    patch = soil.nodes[np.ix_(near, across)]
    return xs[near], ys[across], patch["level"], patch["z0"] - patch["level"]


class _Picture:
    """The figure of one video frame (side view, optional 3/4 view, force strip); :meth:`show` sets a frame."""

    def __init__(self, recorder: VideoRecorder, times: np.ndarray, forces: np.ndarray):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PolyCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Polygon

        width, height = recorder.size
        self.figure = Figure(figsize=((width + 0.5) / DPI, (height + 0.5) / DPI), dpi=DPI)  # + 0.5: no rounding down
        self.canvas = FigureCanvasAgg(self.figure)
        self.colours = recorder.shape_colours
        three_d = recorder.view == "side+3d"
        grid = self.figure.add_gridspec(
            2,
            2 if three_d else 1,
            height_ratios=(3, 1),
            left=0.09,
            right=0.98,
            bottom=0.1,
            top=0.93,
            hspace=0.35,
            wspace=0.05,
        )
        side = self.side = self.figure.add_subplot(grid[0, 0])
        box = side.get_position()
        self.half_width = 0.5 * SIDE_HEIGHT * (box.width * width) / (box.height * height)  # equal scales
        self.soil = side.add_patch(Polygon(np.zeros((3, 2)), closed=True, facecolor=SAND, edgecolor="none"))
        (self.far_row,) = side.plot([], [], color=FEET[0], lw=0.8)
        (self.near_row,) = side.plot([], [], color=FEET[1], lw=0.8, ls="--")
        self.bodies = side.add_collection(PolyCollection([], edgecolors="k", linewidths=0.8))
        self.stamp = side.text(0.02, 0.96, "", transform=side.transAxes, va="top")
        side.set_xlabel("x [m]")
        side.set_ylabel("z [m]")
        side.set_title(recorder.title)
        self.view3d = self.boxes3d = self.surface = None
        if three_d:
            from mpl_toolkits.mplot3d.art3d import Poly3DCollection

            view = self.view3d = self.figure.add_subplot(grid[0, 1], projection="3d")
            view.set_axis_off()
            view.computed_zorder = False  # the robot is drawn over the soil, its sunk feet included
            view.view_init(elev=20.0, azim=-60.0)
            view.set_box_aspect((2.0 * SURFACE_HALF_LENGTH, 0.8, SIDE_HEIGHT), zoom=1.6)
            self.boxes3d = view.add_collection3d(Poly3DCollection([], edgecolors="k", linewidths=0.3, zorder=2))
        strip = self.figure.add_subplot(grid[1, :])
        for foot, (colour, name) in enumerate(zip(FEET, ("left", "right"))):
            strip.plot(times, forces[:, foot], color=colour, lw=1.0, label=f"{name} foot")
        strip.set_xlim(0.0, max(times[-1], recorder.env.control_dt))
        strip.set_ylim(0.0, max(1.1 * forces.max(), 1.0))
        strip.set_xlabel("time [s]")
        strip.set_ylabel("soil force [N]")
        strip.legend(loc="upper right", ncols=2, fontsize="small")
        if not recorder.env.layout.has_soil:
            strip.set_title("rigid ground: soil forces not measured", fontsize="small")
        self.cursor = strip.axvline(0.0, color="k", lw=0.8)

    def show(self, frame: _Frame):
        """Set the figure to ``frame`` (drawn by :meth:`pixels` or a matplotlib writer)."""
        x, bottom = float(frame.pelvis[0]), frame.ground_z - GROUND_SHARE * SIDE_HEIGHT
        self.side.set_xlim(x - self.half_width, x + self.half_width)
        self.side.set_ylim(bottom, bottom + SIDE_HEIGHT)
        px, (far, near) = frame.profile_x, frame.profile_z
        self.soil.set_xy(np.column_stack([np.r_[px[0], px, px[-1]], np.r_[bottom - 1.0, far, bottom - 1.0]]))
        self.far_row.set_data(px, far)
        self.near_row.set_data(px, near)
        order = np.argsort(-frame.corners[:, :, 1].mean(axis=1))  # seen from -y: farthest (largest y) first
        self.bodies.set_verts(side_sections(frame.corners)[order])
        self.bodies.set_facecolor(self.colours[order])
        self.stamp.set_text(f"t = {frame.time_s:.2f} s")
        self.cursor.set_xdata([frame.time_s, frame.time_s])
        if self.view3d is not None:
            self._show_3d(frame)

    def _show_3d(self, frame: _Frame):
        view, (x, y, _) = self.view3d, frame.pelvis
        self.boxes3d.set_verts(frame.corners[:, _FACES].reshape(-1, 4, 3))
        self.boxes3d.set_facecolor(np.repeat(self.colours, len(_FACES)))
        if self.surface is not None:
            self.surface.remove()
        sx, sy, level, sinkage = frame.surface
        gx, gy = np.meshgrid(sx, sy, indexing="ij")
        t = np.clip(sinkage / SoilExport.sinkage_scale, 0.0, 1.0)[..., None]
        colours = (1.0 - t) * np.array(SAND) + t * np.array(RUT)
        self.surface = view.plot_surface(
            gx, gy, level, facecolors=colours, linewidth=0, antialiased=False, shade=False, zorder=1
        )
        view.set_xlim(x - SURFACE_HALF_LENGTH, x + SURFACE_HALF_LENGTH)
        view.set_ylim(y - 0.4, y + 0.4)
        view.set_zlim(frame.ground_z - GROUND_SHARE * SIDE_HEIGHT, frame.ground_z + (1.0 - GROUND_SHARE) * SIDE_HEIGHT)

    def pixels(self) -> np.ndarray:
        """The drawn figure, ``(height, width, 4)`` RGBA bytes."""
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())


def _font_size(size: tuple[int, int]) -> float:
    """Base font size [pt] for a frame of ``size`` [px]: 8 pt at 480 px high, within 6 to 14."""
    return float(np.clip(8.0 * size[1] / 480.0, 6.0, 14.0))


def _write_gif(picture: _Picture, frames: list[_Frame], path: Path, fps: float):
    """Render ``frames`` and save them as an endlessly looping GIF, quantised to the first frame's palette."""
    from PIL import Image

    images, palette = [], None
    for frame in frames:
        picture.show(frame)
        rgb = Image.fromarray(picture.pixels()[..., :3].copy())
        if palette is None:
            palette = rgb.quantize(256, dither=Image.Dither.NONE)
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000.0 / fps), loop=0)


def _write_mp4(picture: _Picture, frames: list[_Frame], path: Path, fps: float):
    """Render ``frames`` into an H.264 ``.mp4`` through ffmpeg, one frame at a time."""
    from matplotlib.animation import FFMpegWriter

    writer = FFMpegWriter(fps=fps)
    with writer.saving(picture.figure, str(path), DPI):
        for frame in frames:
            picture.show(frame)
            writer.grab_frame()

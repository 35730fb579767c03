"""Live view of a walking controller: a few worlds stepped in real time in one of Newton's viewers.

``warpbiped play --checkpoint FILE`` (or ``--controller reference``) builds a small env (the checkpoint's
config, or the reference gait's) and runs it until the viewer closes, ``--seconds`` of simulated time pass or
Ctrl-C. Each control step: the policy's actions and one env step (same-step autoreset: a fallen world starts
its next episode at once), then one viewer frame — ``begin_frame(t)``, ``log_state(env.viewer_state())``
(Newton draws the robot's shapes, and on rigid ground the ground shape), one ``log_mesh`` per world for its soil
window (:class:`SoilMeshes`, from ``env.snapshot()``), ``end_frame()`` — then a sleep until the control period
has passed (a step that took longer is not made up).

Viewers (:data:`VIEWERS`; ``newton.viewer``):

* ``gl``: ``ViewerGL``, an OpenGL window (needs a display and the pyglet package); the camera starts beside
  the worlds and follows world 0 along x (mouse and keys move it as usual; space pauses);
* ``rerun``: ``ViewerRerun``, which serves Rerun's web viewer (needs the rerun-sdk package);
* ``usd``: ``ViewerUSD``, time-sampled prims in a USD file, saved at the end (Newton keeps every frame in
  memory until then; ``warpbiped eval --usd`` streams long runs instead);
* ``null``: ``ViewerNull``, nothing drawn (tests, timing).

The default (:func:`default_viewer`) is ``gl`` when a display is set (``$DISPLAY`` or ``$WAYLAND_DISPLAY``) and
pyglet is installed, else ``rerun`` if installed, else ``usd``. The worlds stand side by side along y,
``WORLD_GAP`` apart beyond the soil window's width (``viewer.set_world_offsets``); each soil mesh is shifted
by its world's offset.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpbiped.env import BipedEnv
from warpbiped.env.memory import check_env_fits
from warpbiped.env.snapshot import Snapshot
from warpbiped.frontends.evaluate import check_controller, controller_env_config, zero_policy
from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import check_trained_robot
from warpbiped.train.config import apply_overrides

VIEWERS = ("gl", "rerun", "usd", "null")
MESH_STRIDE = 2
"""The soil meshes take every ``MESH_STRIDE``-th node line of each window along x and y."""
WORLD_GAP = 0.4
"""Free space [m] between the soil windows of neighbouring worlds (on rigid ground: between 1 m wide lanes)."""
CAMERA_OFFSET = (-1.0, -3.0, 0.6)
"""Camera position at the start relative to world 0's pelvis (x), the middle of the worlds (y) and the
ground (z) [m]; it looks at the pelvis height over that point."""


def default_viewer() -> str:
    """The viewer to use when none is named (see the module docstring)."""
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or not sys.platform.startswith("linux")
    if display and importlib.util.find_spec("pyglet") is not None:
        return "gl"
    return "rerun" if importlib.util.find_spec("rerun") is not None else "usd"


def check_viewer(name: str) -> str:
    """``name`` once it is one of :data:`VIEWERS` and what it needs is installed; raises ValueError naming it."""
    if name not in VIEWERS:
        raise ValueError(f"viewer {name!r}; choose one of {', '.join(VIEWERS)}")
    needs = {"gl": "pyglet", "rerun": "rerun"}.get(name)
    if needs is not None and importlib.util.find_spec(needs) is None:
        package = {"rerun": "rerun-sdk"}.get(needs, needs)
        raise ValueError(f"viewer {name!r} needs the {package} package (pip install {package})")
    return name


def make_viewer(name: str, usd_path: str | Path | None = None, fps: int = 50):
    """A Newton viewer of kind ``name`` (:data:`VIEWERS`); ``usd`` writes ``usd_path`` at ``fps`` frames per
    second (time codes = frames)."""
    import newton.viewer

    check_viewer(name)
    if name == "gl":
        return newton.viewer.ViewerGL()
    if name == "rerun":
        return newton.viewer.ViewerRerun()
    if name == "usd":
        from warpbiped.frontends.usd_export import check_usd_path

        return newton.viewer.ViewerUSD(str(check_usd_path(usd_path)), fps=fps, num_frames=None)
    return newton.viewer.ViewerNull(num_frames=sys.maxsize)  # play() decides when to stop


class SoilMeshes:
    """Each world's soil window as one triangle mesh for a Newton viewer.

    Every ``stride``-th node line of the window (``shape`` (nx, ny) nodes) along x and y, in lattice order (a
    snapshot's :meth:`~warpbiped.env.snapshot.Snapshot.soil`), so the triangles are fixed (two per cell,
    counter-clockwise seen from +z) and only the points (x, y, level) [m], shifted by the world's
    ``offsets (world, 3)``, are sent each frame.
    """

    def __init__(self, shape: tuple[int, int], offsets: np.ndarray, stride: int = MESH_STRIDE, device=None):
        self.offsets = np.asarray(offsets, dtype=np.float32)
        self.columns, self.rows = np.arange(0, shape[0], stride), np.arange(0, shape[1], stride)
        a, b = len(self.columns), len(self.rows)
        i, j = np.meshgrid(np.arange(a - 1), np.arange(b - 1), indexing="ij")
        corner = (i * b + j).ravel()  # point (i, j) is i * b + j
        triangles = np.stack([corner, corner + b, corner + b + 1, corner, corner + b + 1, corner + 1], axis=1)
        self.device = device
        self.indices = wp.array(triangles.ravel().astype(np.int32), dtype=wp.int32, device=device)

    def points(self, now: Snapshot, world: int) -> np.ndarray:
        """The mesh points of ``world`` in the snapshot ``now``, ``(columns * rows, 3)`` [m]."""
        window = now.soil(world)
        level = window.nodes["level"][np.ix_(self.columns, self.rows)]
        gx, gy = np.meshgrid(window.xs[self.columns], window.ys[self.rows], indexing="ij")
        return (np.stack([gx, gy, level], axis=-1).reshape(-1, 3) + self.offsets[world]).astype(np.float32)

    def log(self, viewer, now: Snapshot):
        """Send every world's mesh of the snapshot ``now``, ``/soil/world_<w>``, to ``viewer``."""
        from warpbiped.frontends.usd_export import SAND

        for world in range(len(self.offsets)):
            points = wp.array(self.points(now, world), dtype=wp.vec3, device=self.device)
            viewer.log_mesh(f"/soil/world_{world}", points, self.indices, color=SAND, backface_culling=False)


def play(env, policy, viewer, seconds: float | None = None, realtime: bool = True) -> int:
    """Run ``env`` under ``policy`` in ``viewer`` (see the module docstring) for at most ``seconds`` of simulated
    time (None: until the viewer closes or Ctrl-C), paced to the control rate when ``realtime``; closes the
    viewer and returns the control steps run."""
    dt = env.control_dt
    limit = math.inf if seconds is None else round(seconds / dt)
    viewer.set_model(env.model)
    width = env.config.terrain.width if env.layout.has_soil else 1.0
    viewer.set_world_offsets((0.0, width + WORLD_GAP, 0.0))
    offsets = viewer.world_offsets.numpy()  # (world, 3)
    pelvis = int(env.layout.pelvis_body[0])
    obs, _ = env.reset()
    now = env.snapshot()
    soil = None if now.soil(0) is None else SoilMeshes(now.soil(0).nodes.shape, offsets, device=env.wp_device)
    x0 = float(now.body_q[pelvis, 0])
    _aim_camera(viewer, env, now, x0, offsets)
    steps, deadline = 0, time.perf_counter()
    try:
        _draw(viewer, env, now, soil, 0.0)
        while steps < limit and viewer.is_running():
            if viewer.should_step():  # False while a GL viewer is paused (space), except single steps
                obs = env.step(policy(obs))[0]
                steps += 1
            now = env.snapshot()
            x = float(now.body_q[pelvis, 0])
            _follow(viewer, x - x0)
            x0 = x
            _draw(viewer, env, now, soil, steps * dt)
            if realtime:
                deadline = max(deadline + dt, time.perf_counter())
                time.sleep(max(0.0, deadline - time.perf_counter()))
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return steps


def _draw(viewer, env, now: Snapshot, soil: SoilMeshes | None, time_s: float):
    viewer.begin_frame(time_s)
    viewer.log_state(env.viewer_state())
    if soil is not None:
        soil.log(viewer, now)
    viewer.end_frame()


def _aim_camera(viewer, env, now: Snapshot, x: float, offsets: np.ndarray):
    """Put the camera at ``CAMERA_OFFSET`` from world 0's pelvis ``x``, looking at it (no-op where the viewer
    has no camera)."""
    middle_y = float(offsets[:, 1].mean())
    ground = float(now.ground_level(0, x, 0.0))
    target = np.array([x, middle_y, ground + env.config.gait_config.hip_height])
    pos = np.array([x, middle_y, ground]) + CAMERA_OFFSET
    dx, dy, dz = target - pos
    yaw, pitch = math.degrees(math.atan2(dy, dx)), math.degrees(math.atan2(dz, math.hypot(dx, dy)))
    viewer.set_camera(wp.vec3(*pos), pitch=pitch, yaw=yaw)


def _follow(viewer, dx: float):
    """Move the camera of a viewer that has one (ViewerGL) by ``dx`` along x, keeping its direction."""
    camera = getattr(viewer, "camera", None)
    if camera is not None and dx != 0.0:
        viewer.set_camera(wp.vec3(camera.pos[0] + dx, camera.pos[1], camera.pos[2]))


def build_controller(controller: str, checkpoint: str | None, num_worlds: int, device: str, assignments=()):
    """The env of ``num_worlds`` worlds and the policy of a controller: ``reference`` (the gait's joint PD, soft
    soil) or ``policy`` (the checkpoint's env config); the env changed by ``assignments`` (``env.FIELD=VALUE``, as
    ``--set`` takes them)."""
    check_controller(controller, checkpoint)
    trained = controller_env_config(controller, checkpoint)
    config = apply_overrides({"env": trained}, list(assignments))["env"]
    if controller == "policy":
        check_trained_robot(checkpoint, trained.robot, config.robot)
    check_env_fits(config, num_worlds, device, "--worlds")
    env = BipedEnv(num_worlds, device, config)
    return env, zero_policy(env) if controller == "reference" else load_policy(checkpoint, env.device)

"""What the front-ends (evaluation, video, USD export, the live viewer) read of a :class:`~warpbiped.env.BipedEnv`:
the robots' layout in the model (fixed for the env's life) and a snapshot of the robots and the soil after one
control step, both host copies that the front-ends cannot write through to the env.

``env.layout`` is a :class:`EnvLayout`; ``env.snapshot()`` a :class:`Snapshot`, valid until the env steps or
resets again (reading a stale one raises). :func:`rotate` turns body-frame points into the world frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4) = (x, y, z, w)`` (shapes broadcast):
    v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)."""
    u, w = q[..., :3], q[..., 3:]
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def _read_only(values) -> np.ndarray:
    array = np.array(values)
    array.setflags(write=False)
    return array


@dataclasses.dataclass(frozen=True)
class EnvLayout:
    """Where each world's robot lives in the model's arrays, its collision shapes (read-only arrays), and whether the
    worlds stand on soil."""

    bodies_per_world: int
    pelvis_body: np.ndarray
    """Pelvis body of each world, ``(world,)``."""
    foot_bodies: np.ndarray
    """Left and right foot body of each world, ``(world, 2)``."""
    shapes: np.ndarray
    """Collision shapes of each world's robot, ``(world, shapes)``."""
    foot_shapes: np.ndarray
    """Left and right foot shape of each world, ``(world, 2)``."""
    shape_body: np.ndarray
    """Body of each shape of the model, ``(shape,)``."""
    shape_transform: np.ndarray
    """Pose of each shape in its body's frame, (x, y, z, qx, qy, qz, qw), ``(shape, 7)``."""
    shape_scale: np.ndarray
    """Half extents [m] of each shape (boxes), ``(shape, 3)``."""
    sole_offset: float
    """Height of a foot body's origin above its sole [m]."""
    has_soil: bool
    """The worlds stand on SCM soil (False: rigid ground)."""

    @classmethod
    def of(cls, model, indices, sole_offset: float, has_soil: bool) -> EnvLayout:
        """The layout of a Newton ``model`` of many worlds with the per-world ``indices``
        (:class:`~warpbiped.robot.model.BipedIndices`)."""
        return cls(
            bodies_per_world=model.body_count // model.world_count,
            pelvis_body=_read_only(indices.pelvis_body),
            foot_bodies=_read_only(indices.foot_bodies),
            shapes=_read_only(indices.shapes),
            foot_shapes=_read_only(indices.foot_shapes),
            shape_body=_read_only(model.shape_body.numpy()),
            shape_transform=_read_only(model.shape_transform.numpy()),
            shape_scale=_read_only(model.shape_scale.numpy()),
            sole_offset=sole_offset,
            has_soil=has_soil,
        )

    def bodies(self, world: int) -> slice:
        """The model's body indices of ``world``."""
        return slice(world * self.bodies_per_world, (world + 1) * self.bodies_per_world)


@dataclasses.dataclass(frozen=True)
class SoilWindow:
    """One world's soil window at a snapshot: node (i, j) of the window is lattice node ``start + (i, j)``."""

    xs: np.ndarray
    """x of the window's node columns [m], ``(nx,)``."""
    ys: np.ndarray
    """y of its node rows [m], ``(ny,)``."""
    nodes: np.ndarray
    """The nodes (:class:`~warpbiped.kernels.scm.SoilNode` fields: ``z0``, ``level``, ...), ``(nx, ny)``."""
    start: np.ndarray
    """Lattice index (i, j) of the window's first node, ``(2,)``."""
    origin: tuple[float, float]
    """Position [m] of lattice node (0, 0)."""
    spacing: float
    """Node spacing [m]."""


class Snapshot:
    """The robots and the soil of an env after a control step (see the module docstring).

    ``body_q`` (every body's pose, ``(body, 7)``), ``com_travel`` (each world's forward centre-of-mass travel
    since its episode's start, ``(world,)`` [m]) and ``gait_offset`` (each episode's gait clock start,
    ``(world,)`` [s]) are copied at once; a world's soil window (:meth:`soil`) when first asked for.
    """

    def __init__(self, env):
        self._env, self._version = env, env.version
        self.layout: EnvLayout = env.layout
        self.body_q = _read_only(env.state_0.body_q.numpy())
        episodes = env.episodes
        self.com_travel = _read_only(episodes.com_prev.numpy()[:, 0] - episodes.com_start.numpy()[:, 0])
        self.gait_offset = _read_only(episodes.gait_offset.numpy())
        self._soil: dict[int, SoilWindow] = {}

    def _check_current(self):
        if self._env.version != self._version:
            raise RuntimeError("this snapshot is stale: the env has stepped or reset since; take a new one")

    def world_bodies(self, world: int) -> np.ndarray:
        """The poses of ``world``'s bodies, ``(bodies_per_world, 7)``."""
        return self.body_q[self.layout.bodies(world)]

    def soil(self, world: int) -> SoilWindow | None:
        """``world``'s soil window (None on rigid ground)."""
        if not self.layout.has_soil:
            return None
        if world not in self._soil:
            self._check_current()
            terrain = self._env.terrain
            xs, ys = terrain.node_xy(world)
            self._soil[world] = SoilWindow(
                xs=_read_only(xs),
                ys=_read_only(ys),
                nodes=_read_only(terrain.nodes(world)),
                start=_read_only(terrain.window_start()[world]),
                origin=tuple(terrain.config.origin),
                spacing=terrain.config.spacing,
            )
        return self._soil[world]

    def ground_level(self, world, x, y) -> np.ndarray:
        """The undeformed ground's level z0 [m] of ``world`` at (x, y) (numpy broadcasting)."""
        return self._env.ground.level(world, x, y)

"""Kernels that move the rigid plate of the virtual bevameter (body 0 of a one-body system)."""

import warp as wp


@wp.kernel
def drive_plate(
    body_q: wp.array(dtype=wp.transform),
    body_qd: wp.array(dtype=wp.spatial_vector),
    position: wp.vec3,
    velocity: wp.vec3,
):
    """Prescribed motion: the plate's centre is at ``position`` [m], moving at ``velocity`` [m/s]."""
    body_q[0] = wp.transform(position, wp.quat_identity())
    body_qd[0] = wp.spatial_vector(velocity, wp.vec3(0.0))


@wp.kernel
def push_plate(
    body_q: wp.array(dtype=wp.transform),
    body_qd: wp.array(dtype=wp.spatial_vector),
    body_f: wp.array(dtype=wp.spatial_vector),
    mass: float,
    applied: wp.vec3,
    dt: float,
):
    """Free plate of ``mass`` [kg], translation only (semi-implicit Euler):
    v <- v + (F_soil + F_applied) / m dt;  x <- x + v dt  (``applied`` [N] includes the weight)."""
    v = wp.spatial_top(body_qd[0]) + (wp.spatial_top(body_f[0]) + applied) / mass * dt
    p = wp.transform_get_translation(body_q[0]) + v * dt
    body_q[0] = wp.transform(p, wp.quat_identity())
    body_qd[0] = wp.spatial_vector(v, wp.vec3(0.0))


@wp.kernel
def record_plate(
    body_q: wp.array(dtype=wp.transform),
    body_f: wp.array(dtype=wp.spatial_vector),
    row: int,
    history: wp.array2d(dtype=float),
):
    """history[row] = (plate centre x, z [m], F_x, F_y, F_z [N]); then clear the wrench for the next step."""
    f = wp.spatial_top(body_f[0])
    p = wp.transform_get_translation(body_q[0])
    history[row, 0] = p[0]
    history[row, 1] = p[2]
    history[row, 2] = f[0]
    history[row, 3] = f[1]
    history[row, 4] = f[2]
    body_f[0] = wp.spatial_vector()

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
def fall_plate(
    body_q: wp.array(dtype=wp.transform),
    body_qd: wp.array(dtype=wp.spatial_vector),
    body_f: wp.array(dtype=wp.spatial_vector),
    mass: float,
    weight: float,
    dt: float,
):
    """Vertical semi-implicit Euler: v_z <- v_z + (F_z - W) / m dt;  z <- z + v_z dt."""
    v = wp.spatial_top(body_qd[0])
    vz = v[2] + (wp.spatial_top(body_f[0])[2] - weight) / mass * dt
    p = wp.transform_get_translation(body_q[0])
    body_q[0] = wp.transform(wp.vec3(p[0], p[1], p[2] + vz * dt), wp.quat_identity())
    body_qd[0] = wp.spatial_vector(wp.vec3(0.0, 0.0, vz), wp.vec3(0.0))


@wp.kernel
def record_plate(
    body_q: wp.array(dtype=wp.transform),
    body_f: wp.array(dtype=wp.spatial_vector),
    row: int,
    history: wp.array2d(dtype=float),
):
    """history[row] = (plate centre z [m], F_x, F_y, F_z [N]); then clear the wrench for the next step."""
    f = wp.spatial_top(body_f[0])
    history[row, 0] = wp.transform_get_translation(body_q[0])[2]
    history[row, 1] = f[0]
    history[row, 2] = f[1]
    history[row, 3] = f[2]
    body_f[0] = wp.spatial_vector()

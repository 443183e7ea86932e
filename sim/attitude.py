"""PX4's attitude geometry on plain floats: thrust vector to attitude, and the attitude P law.

Quaternions are (w, x, y, z), Hamilton convention, body FLU to world ENU. These functions run in
the flight controller's inner loop for every UAV at 500 Hz: they avoid NumPy on purpose (NumPy on
3-vectors costs more per call than the whole function, ``../shared/notes/flight.md``).
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a ⊗ b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def yaw_of(q: Quat) -> float:
    """Heading of the body x axis, rad, counter-clockwise from east."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def tilt_of(q: Quat) -> float:
    """Angle between body z and world z, rad."""
    _, x, y, _ = q
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


def quat_from_yaw(yaw: float) -> Quat:
    """Level attitude with heading ``yaw``, rad."""
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


def limit_tilt(bx: float, by: float, bz: float, max_tilt: float) -> tuple[float, float, float]:
    """Unit vector ``b`` rotated towards world z until its tilt is at most ``max_tilt`` rad."""
    if bz >= math.cos(max_tilt):
        return bx, by, bz
    h = math.hypot(bx, by)
    if h < 1e-9:
        return 0.0, 0.0, 1.0
    s = math.sin(max_tilt) / h
    return bx * s, by * s, math.cos(max_tilt)


def attitude_from_body_z(bx: float, by: float, bz: float, yaw: float) -> Quat:
    """Attitude whose z axis is the unit vector ``b`` and whose heading is ``yaw`` (PX4's
    ``bodyzToAttitude``): body x is the yawed y axis crossed with body z."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    # body_x = y_C × body_z with y_C = (−sin ψ, cos ψ, 0).
    xx, xy, xz = cy * bz, sy * bz, -sy * by - cy * bx
    if bz < 0.0:
        xx, xy, xz = -xx, -xy, -xz
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    if n < 1e-9:  # thrust in the horizontal plane: any heading will do
        xx, xy, xz, n = 0.0, 0.0, -1.0, 1.0
    xx, xy, xz = xx / n, xy / n, xz / n
    # body_y = body_z × body_x.
    yx, yy, yz = by * xz - bz * xy, bz * xx - bx * xz, bx * xy - by * xx
    return _quat_from_columns(xx, xy, xz, yx, yy, yz, bx, by, bz)


def _quat_from_columns(
    r00: float,
    r10: float,
    r20: float,
    r01: float,
    r11: float,
    r21: float,
    r02: float,
    r12: float,
    r22: float,
) -> Quat:
    """Quaternion of the rotation matrix with columns (r00, r10, r20), (r01, ...), (r02, ...)."""
    trace = r00 + r11 + r22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        return (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    if r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        return ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    if r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        return ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
    return ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)


def attitude_rates(
    q: Quat,
    qd: Quat,
    gains: tuple[float, float, float],
    yaw_weight: float,
    yaw_rate_ff: float,
    rate_max: tuple[float, float, float],
) -> tuple[float, float, float]:
    """PX4's quaternion attitude P law: body-rate setpoint (rad/s) that turns ``q`` into ``qd``.

    Roll and pitch are corrected first (the reduced attitude that only aligns the thrust axis);
    the yaw error is weighted by ``yaw_weight`` and the yaw gain divided by it (PX4's
    ``MC_YAW_WEIGHT``). ``yaw_rate_ff`` (rad/s about world z) is added in body axes; the result is
    clamped to ``rate_max``. The quaternion products are written out (this runs at 500 Hz per
    UAV); :func:`quat_multiply` states each one.
    """
    w, x, y, z = q
    dw, dx, dy, dz = qd
    # Thrust axes (third columns of the rotation matrices).
    ex, ey, ez = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
    fx, fy, fz = (
        2.0 * (dx * dz + dw * dy),
        2.0 * (dy * dz - dw * dx),
        1.0 - 2.0 * (dx * dx + dy * dy),
    )
    # Shortest rotation from e to f (world frame), then applied to q: the reduced attitude.
    rw = 1.0 + ex * fx + ey * fy + ez * fz
    if rw < 1e-6:  # thrust axes opposite: use the full attitude (PX4's corner case)
        aw, ax, ay, az = dw, dx, dy, dz
    else:
        cx, cy, cz = ey * fz - ez * fy, ez * fx - ex * fz, ex * fy - ey * fx
        n = 1.0 / math.sqrt(rw * rw + cx * cx + cy * cy + cz * cz)
        rw, cx, cy, cz = rw * n, cx * n, cy * n, cz * n
        # red = (rw, c) ⊗ q
        aw = rw * w - cx * x - cy * y - cz * z
        ax = rw * x + cx * w + cy * z - cz * y
        ay = rw * y - cx * z + cy * w + cz * x
        az = rw * z + cx * y - cy * x + cz * w
    # q_mix = red⁻¹ ⊗ qd: the remaining rotation about body z; keep a weighted part of it.
    mw = aw * dw + ax * dx + ay * dy + az * dz
    mz = aw * dz - ax * dy + ay * dx - az * dw
    if mw < 0.0:
        mw, mz = -mw, -mz
    mw = 1.0 if mw > 1.0 else mw
    mz = 1.0 if mz > 1.0 else (-1.0 if mz < -1.0 else mz)
    yw = math.cos(yaw_weight * math.acos(mw))
    yz = math.sin(yaw_weight * math.asin(mz))
    # target = red ⊗ (yw, 0, 0, yz)
    tw = aw * yw - az * yz
    tx = ax * yw + ay * yz
    ty = ay * yw - ax * yz
    tz = az * yw + aw * yz
    # Error rotation qe = q⁻¹ ⊗ target; rate setpoint = gain · 2 · imag(qe), canonical sign.
    qw = w * tw + x * tx + y * ty + z * tz
    sign = 2.0 if qw >= 0.0 else -2.0
    kr, kp, ky = gains
    p = kr * sign * (w * tx - x * tw - y * tz + z * ty)
    r = kp * sign * (w * ty + x * tz - y * tw - z * tx)
    yr = ky / yaw_weight * sign * (w * tz - x * ty + y * tx - z * tw)
    if yaw_rate_ff:
        # World z in body axes: the third row of the rotation matrix.
        p += 2.0 * (x * z - w * y) * yaw_rate_ff
        r += 2.0 * (y * z + w * x) * yaw_rate_ff
        yr += (1.0 - 2.0 * (x * x + y * y)) * yaw_rate_ff
    mr, mp, my = rate_max
    p = mr if p > mr else (-mr if p < -mr else p)
    r = mp if r > mp else (-mp if r < -mp else r)
    yr = my if yr > my else (-my if yr < -my else yr)
    return p, r, yr

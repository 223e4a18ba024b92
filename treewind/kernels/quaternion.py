"""Quaternion and vector helpers of the numba kernels (the numpy ones for arrays of
rotations are `treewind.quaternion`).

Quaternions are (w, x, y, z), unit, composing as R_a * R_b = a * b; rotation vectors
are axis times angle (rad).
"""

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def cross_parts(ax, ay, az, bx, by, bz):
    """a x b from components."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def multiply_parts(aw, ax, ay, az, bw, bx, by, bz):
    """The Hamilton product a * b from components."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@njit(cache=True)
def multiply(a, b):
    """a * b: (4,) quaternions in, (4,) out."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = multiply_parts(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3])
    return out


@njit(cache=True)
def rotate(q, v):
    """Rotate 3-vector v by unit quaternion q: v + w t + q_v x t, t = 2 q_v x v."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    tx, ty, tz = cross_parts(x, y, z, v[0], v[1], v[2])
    tx, ty, tz = 2.0 * tx, 2.0 * ty, 2.0 * tz
    cx, cy, cz = cross_parts(x, y, z, tx, ty, tz)
    out = np.empty(3)
    out[0] = v[0] + w * tx + cx
    out[1] = v[1] + w * ty + cy
    out[2] = v[2] + w * tz + cz
    return out


@njit(cache=True)
def log(q):
    """Rotation vector (3,) of unit quaternion q (angle in [0, pi])."""
    w = q[0]
    s = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.zeros(3)
    if s < 1e-12:
        scale = 2.0 if w >= 0 else -2.0  # small angle: theta ~ 2 v / w
        for c in range(3):
            out[c] = scale * q[c + 1]
        return out
    angle = 2.0 * np.arctan2(s, abs(w))
    sign = 1.0 if w >= 0 else -1.0
    for c in range(3):
        out[c] = sign * angle * q[c + 1] / s
    return out


@njit(cache=True)
def exp(v):
    """Unit quaternion of rotation vector v (3,)."""
    angle = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    out = np.empty(4)
    if angle < 1e-12:
        out[0] = 1.0
        for c in range(3):
            out[c + 1] = 0.5 * v[c]
    else:
        s = np.sin(0.5 * angle) / angle
        out[0] = np.cos(0.5 * angle)
        for c in range(3):
            out[c + 1] = s * v[c]
    n = np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    return out / n


# --- the same operations on components, without allocating (the hot loops') -------------


@njit(cache=True, inline="always")
def rotate_parts(w, x, y, z, v0, v1, v2):
    """`rotate` from components: the same arithmetic, so the same bits."""
    tx, ty, tz = cross_parts(x, y, z, v0, v1, v2)
    tx, ty, tz = 2.0 * tx, 2.0 * ty, 2.0 * tz
    cx, cy, cz = cross_parts(x, y, z, tx, ty, tz)
    return v0 + w * tx + cx, v1 + w * ty + cy, v2 + w * tz + cz


@njit(cache=True, inline="always")
def log_parts(w, x, y, z):
    """`log` from components: the same arithmetic, so the same bits."""
    s = np.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        scale = 2.0 if w >= 0 else -2.0
        return scale * x, scale * y, scale * z
    angle = 2.0 * np.arctan2(s, abs(w))
    sign = 1.0 if w >= 0 else -1.0
    return sign * angle * x / s, sign * angle * y / s, sign * angle * z / s


@njit(cache=True, inline="always")
def _jacobian_coefficients(t2):
    """a = (1 - cos t)/t^2, b = (t - sin t)/t^3, a'/t, b'/t and
    beta = 1/t^2 - (1 + cos t)/(2 t sin t) of the rotation vector's right Jacobian, from
    t^2 = |theta|^2 (their series below t = 0.05, where the closed forms cancel)."""
    if t2 < 0.0025:
        a = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0
        da = -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0
        db = -1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0
        beta = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        t = np.sqrt(t2)
        s, c = np.sin(t), np.cos(t)
        a = (1.0 - c) / t2
        b = (t - s) / (t2 * t)
        da = (t * s - 2.0 * (1.0 - c)) / (t2 * t2)
        db = ((1.0 - c) * t - 3.0 * (t - s)) / (t2 * t2 * t)
        beta = 1.0 / t2 - (1.0 + c) / (2.0 * t * s)
    return a, b, da, db, beta


@njit(cache=True)
def right_jacobian(theta, Jr, Jri):
    """The right Jacobian J_r(theta) (3, 3) of the rotation vector theta (3,) and its
    inverse: a rotation advanced on the right, exp(theta) [omega]x = d exp(theta)/dt, has
    omega = J_r theta' [e.g. Chirikjian 2012, "Stochastic Models, Information Theory,
    and Lie Groups" II, ch. 10]: J_r = 1 - a [theta]x + b [theta]x^2,
    J_r^-1 = 1 + [theta]x / 2 + beta [theta]x^2. Jr, Jri: (3, 3), written."""
    t0, t1, t2 = theta[0], theta[1], theta[2]
    a, b, _, _, beta = _jacobian_coefficients(t0 * t0 + t1 * t1 + t2 * t2)
    # [theta]x and [theta]x^2 = theta theta^T - |theta|^2 1
    n2 = t0 * t0 + t1 * t1 + t2 * t2
    K = ((0.0, -t2, t1), (t2, 0.0, -t0), (-t1, t0, 0.0))
    th = (t0, t1, t2)
    for r in range(3):
        for c in range(3):
            k2 = th[r] * th[c] - (n2 if r == c else 0.0)
            one = 1.0 if r == c else 0.0
            Jr[r, c] = one - a * K[r][c] + b * k2
            Jri[r, c] = one + 0.5 * K[r][c] + beta * k2


@njit(cache=True, inline="always")
def right_jacobian_rate_parts(t0, t1, t2, d0, d1, d2):
    """(dJ_r/dt) theta' for the rotation vector theta (t0, t1, t2) moving at theta'
    (d0, d1, d2): -(a'/t)(theta.theta') theta x theta' + (b'/t)(theta.theta')
    theta x (theta x theta') + b theta' x (theta x theta') (J_r as in
    `right_jacobian`; the terms with theta' x theta' vanish). Second order in theta'."""
    a, b, da, db, _ = _jacobian_coefficients(t0 * t0 + t1 * t1 + t2 * t2)
    dot = t0 * d0 + t1 * d1 + t2 * d2
    c0, c1, c2 = cross_parts(t0, t1, t2, d0, d1, d2)
    e0, e1, e2 = cross_parts(t0, t1, t2, c0, c1, c2)
    f0, f1, f2 = cross_parts(d0, d1, d2, c0, c1, c2)
    return (
        -da * dot * c0 + db * dot * e0 + b * f0,
        -da * dot * c1 + db * dot * e1 + b * f1,
        -da * dot * c2 + db * dot * e2 + b * f2,
    )


@njit(cache=True, inline="always")
def exp_parts(v0, v1, v2):
    """`exp` from components: the same arithmetic, so the same bits."""
    angle = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if angle < 1e-12:
        w, x, y, z = 1.0, 0.5 * v0, 0.5 * v1, 0.5 * v2
    else:
        s = np.sin(0.5 * angle) / angle
        w, x, y, z = np.cos(0.5 * angle), s * v0, s * v1, s * v2
    n = np.sqrt(w**2 + x**2 + y**2 + z**2)
    return w / n, x / n, y / n, z / n


@njit(cache=True)
def rotate_rows(q, v, out):
    """out[r] = `rotate`(q[r], v[r]) for rows q (n, 4), v (n, 3), out (n, 3)."""
    for r in range(q.shape[0]):
        out[r, 0], out[r, 1], out[r, 2] = rotate_parts(
            q[r, 0], q[r, 1], q[r, 2], q[r, 3], v[r, 0], v[r, 1], v[r, 2]
        )


@njit(cache=True)
def multiply_rows(a, b, out):
    """out[r] = a[r] * b[r] (the Hamilton product) for rows (n, 4)."""
    for r in range(a.shape[0]):
        out[r, 0], out[r, 1], out[r, 2], out[r, 3] = multiply_parts(
            a[r, 0], a[r, 1], a[r, 2], a[r, 3], b[r, 0], b[r, 1], b[r, 2], b[r, 3]
        )

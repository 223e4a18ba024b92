"""Numba kernels of the branch dynamics [DESIGN §4].

Segments are rigid bodies joined at their bases by spherical joints with rotational
springs and dampers, in parent-before-child order (parent[i] < i; a root has parent -1
and is joined to the ground). Joint coordinates of segment i:

    joint_rotation[i]  (4,) unit quaternion q_i: rotation of the segment from its rest
                       orientation, in its rest frame: R_i = R_parent * E_i * q_i
    joint_velocity[i]  (3,) rad/s, angular velocity relative to the parent, in the
                       segment's own frame
    joint_accel[i]     (3,) rad/s^2, the last step's joint acceleration (Newmark)

Spring torque J_r(theta)^-T preload - k (*) theta with theta = log(q_i) (rotation
vector, segment frame), k = (k_bend, k_bend, k_twist) and `preload` the generalised
torque that holds the rest pose's self-weight (zero without gravity), so the springs
have the potential theta.k theta/2 - preload.theta; damper -c (*) omega. Each segment's
weight m g acts at its centre of mass; the part of its stiffness that holds a joint
(a subtree hanging from it) is implicit like the springs'.

`articulated_step` is Featherstone's articulated-body algorithm (ABA) in absolute
(world) coordinates [Featherstone 2008, "Rigid Body Dynamics Algorithms", ch. 7], so
every load on a twig reaches its ancestors (the force transfer of Quigley et al. 2017,
§4). The joint springs and dampers are integrated implicitly by Newmark's average
acceleration rule [Newmark 1959] folded into the ABA's joint inertia,
D~ = D + (h/2) C + (h^2/4) K: unconditionally stable for the linear part (1 cm twigs at
frame-rate steps do not blow up), no numerical damping of slow modes (energy is kept),
and stiff, heavily damped twig modes decay. Gyroscopic and Coriolis terms are explicit.

`independent_step` is the thesis's model [Selino 2011, §3.4]: each joint an isolated
damped oscillator driven by its own segment's drag torque, integrated exactly over the
step.

Spatial vectors are 6-vectors [angular; linear] in world axes, each body's about its own
joint's point: a child's articulated inertia and bias force are moved to its parent's
point on the way to the root, and the parent's acceleration to the child's on the way
back. About the world origin instead, the inertias of a long, light chain (a willow's
whip, 20 joints of 2 to 0.6 mm) hold terms of m |x|^2 whose differences the elimination
needs, and a joint's acceleration came out 30% wrong at a 2.6 ms step (the step then
gained energy and blew up); about the joints it is within 1e-5 of the exact solve.
"""

import numpy as np
from numba import njit, prange

from treewind.kernels import quaternion as kq

# --- poses --------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _pose_segments(first, last, parent, rest_offset, rest_rotation, joint_rotation, base, rotation):
    """`posed_frames` over segments first..last-1 (parents before children)."""
    for i in range(first, last):
        p = parent[i]
        e, q = rest_rotation[i], joint_rotation[i]
        lw, lx, ly, lz = kq.multiply_parts(e[0], e[1], e[2], e[3], q[0], q[1], q[2], q[3])
        o = rest_offset[i]
        if p < 0:
            rw, rx, ry, rz = lw, lx, ly, lz
            base[i, 0], base[i, 1], base[i, 2] = o[0], o[1], o[2]
        else:
            r = rotation[p]
            rw, rx, ry, rz = kq.multiply_parts(r[0], r[1], r[2], r[3], lw, lx, ly, lz)
            d0, d1, d2 = kq.rotate_parts(r[0], r[1], r[2], r[3], o[0], o[1], o[2])
            base[i, 0], base[i, 1], base[i, 2] = base[p, 0] + d0, base[p, 1] + d1, base[p, 2] + d2
        n = np.sqrt(rw**2 + rx**2 + ry**2 + rz**2)
        rotation[i, 0], rotation[i, 1], rotation[i, 2], rotation[i, 3] = (
            rw / n, rx / n, ry / n, rz / n,
        )  # fmt: skip


@njit(cache=True)
def posed_frames(parent, rest_offset, rest_rotation, joint_rotation, base, rotation):
    """World base (m, 3) and orientation (m, 4) of every segment from its joint rotation.

    R_i = R_parent * E_i * q_i; b_i = b_parent + R_parent * rest_offset_i. A root's
    parent frame is the world (its rest_offset/rest_rotation place the tree).
    """
    _pose_segments(
        0, parent.shape[0], parent, rest_offset, rest_rotation, joint_rotation, base, rotation
    )


# --- the articulated model ----------------------------------------------------------


def scratch_arrays(m: int) -> tuple:
    """Work space of `articulated_step` for m segments: S, v, c, IA, pA, U, Dinv, u, a,
    W (each subtree's [mass, first moment of mass]), J (each joint's J_r(theta)), T
    (each joint's [theta, theta', theta'']), and the forces of a split step: F0, F1 (m,
    3), what each cycle took (in turn), and Fsum (m, 3), their sum."""
    shapes = (
        (m, 6, 3), (m, 6), (m, 6), (m, 6, 6), (m, 6), (m, 6, 3), (m, 3, 3), (m, 3), (m, 6),
        (m, 4), (m, 3, 3), (m, 9), (m, 3), (m, 3), (m, 3),
    )  # fmt: skip
    return tuple(np.empty(shape) for shape in shapes)


@njit(cache=True)
def _shift_inertia_to_parent(Ia, o0, o1, o2, IP, Rx, T):
    """IP (6, 6) += X^T Ia X: a spatial inertia about a child's point moved to its
    parent's, o = b_child - b_parent, X = [[1, 0], [-O, 1]] (O = [o]x, motion from the
    parent's point to the child's). With Ia = [[A, B], [E, C]]:
    X^T Ia X = [[A - B O + O E - O C O, B + O C], [E - C O, C]]. Rx, T: (3, 3) scratch."""
    Rx[0, 0], Rx[0, 1], Rx[0, 2] = 0.0, -o2, o1
    Rx[1, 0], Rx[1, 1], Rx[1, 2] = o2, 0.0, -o0
    Rx[2, 0], Rx[2, 1], Rx[2, 2] = -o1, o0, 0.0
    for r in range(3):
        for s in range(3):
            # T = E - C O (the bottom-left block)
            T[r, s] = Ia[3 + r, s] - (
                Ia[3 + r, 3] * Rx[0, s] + Ia[3 + r, 4] * Rx[1, s] + Ia[3 + r, 5] * Rx[2, s]
            )
    for r in range(3):
        for s in range(3):
            bo = Ia[r, 3] * Rx[0, s] + Ia[r, 4] * Rx[1, s] + Ia[r, 5] * Rx[2, s]  # (B O)
            ot = Rx[r, 0] * T[0, s] + Rx[r, 1] * T[1, s] + Rx[r, 2] * T[2, s]  # O (E - C O)
            oc = Rx[r, 0] * Ia[3, 3 + s] + Rx[r, 1] * Ia[4, 3 + s] + Rx[r, 2] * Ia[5, 3 + s]
            IP[r, s] += Ia[r, s] - bo + ot
            IP[r, 3 + s] += Ia[r, 3 + s] + oc
            IP[3 + r, s] += T[r, s]
            IP[3 + r, 3 + s] += Ia[3 + r, 3 + s]


@njit(cache=True)
def _add_point_damping(C, x0, x1, x2, scale, a_old, IA, pA, X, M):
    """Add scale J^T C J to a body's spatial inertia IA (6, 6) and scale J^T C J a_old to
    its bias force pA (6,): a damping C (3, 3) on the velocity of the point x, J = [-X  I],
    X = [x]x. X and M are (3, 3) scratch."""
    X[0, 0], X[0, 1], X[0, 2] = 0.0, -x2, x1
    X[1, 0], X[1, 1], X[1, 2] = x2, 0.0, -x0
    X[2, 0], X[2, 1], X[2, 2] = -x1, x0, 0.0
    # M = X C (the top-right block; the bottom-left is its transpose -C X)
    for r_ in range(3):
        for s_ in range(3):
            M[r_, s_] = X[r_, 0] * C[0, s_] + X[r_, 1] * C[1, s_] + X[r_, 2] * C[2, s_]
    for r_ in range(3):
        for s_ in range(3):
            # top-left -X C X = -(X C) X
            tl = -(M[r_, 0] * X[0, s_] + M[r_, 1] * X[1, s_] + M[r_, 2] * X[2, s_])
            IA[r_, s_] += scale * tl
            IA[r_, 3 + s_] += scale * M[r_, s_]
            IA[3 + s_, r_] += scale * M[r_, s_]
            IA[3 + r_, 3 + s_] += scale * C[r_, s_]
    # y = C J a_old, J a_old = a_O + alpha x x; pA += scale [x x y; y]
    c0, c1, c2 = kq.cross_parts(a_old[0], a_old[1], a_old[2], x0, x1, x2)
    j0, j1, j2 = a_old[3] + c0, a_old[4] + c1, a_old[5] + c2
    y0 = C[0, 0] * j0 + C[0, 1] * j1 + C[0, 2] * j2
    y1 = C[1, 0] * j0 + C[1, 1] * j1 + C[1, 2] * j2
    y2 = C[2, 0] * j0 + C[2, 1] * j1 + C[2, 2] * j2
    m0, m1, m2 = kq.cross_parts(x0, x1, x2, y0, y1, y2)
    pA[0] += scale * m0
    pA[1] += scale * m1
    pA[2] += scale * m2
    pA[3] += scale * y0
    pA[4] += scale * y1
    pA[5] += scale * y2


@njit(cache=True)
def _tree_step(
    first,
    last,
    parent,
    base,
    rotation,
    mass,
    com_local,
    inertia_local,
    stiffness,
    damping,
    joint_rotation,
    joint_velocity,
    joint_accel,
    force,
    force_point,
    drag_jacobian,
    applied,
    torque,
    gravity,
    preload,
    rotational_arm2,
    critical_above,
    h,
    base_load,
    S,
    v,
    c,
    IA,
    pA,
    U,
    Dinv,
    u,
    a,
    W,
    J,
    T,
):
    """One Newmark step of the ABA over segments first..last-1 (one tree, one root).

    See `articulated_step`. The implicit drag: the force at the end of the step is
    F = F0 - C (v' - v) at the force point, v' - v = (h/2) (a_p + a_p') by Newmark's rule
    (a_p = J a the point's acceleration, J = [-[x]x  I] from the spatial acceleration
    [alpha; a_O]), so (h/2) J^T C J joins the body's spatial inertia and
    (h/2) J^T C J a_old its bias force. The old spatial accelerations are rebuilt from
    the joint accelerations of the state (a_i = X_i a_parent + S_i qdd_i, without the
    velocity-product terms), so a resumed run takes the same steps. S (m,6,3), v, c, pA,
    a (m,6), IA (m,6,6), U (m,6,3), Dinv (m,3,3), u (m,3) are scratch. base_load (6,) is
    written: the load the tree puts on the ground at its root, [moment about the root's
    base; force] (N m; N).
    Written with explicit loops: the 6x6 algebra of small matrices is faster this way
    than through BLAS calls.
    """
    R = np.empty((3, 3))
    Ic = np.empty((3, 3))
    X = np.empty((3, 3))
    D = np.empty((3, 3))
    UD = np.empty((6, 3))
    vj = np.empty(6)
    tmp6 = np.empty(6)
    # the joint in theta: J_r^-1, then its damper, the weight's stiffness and its inertia
    # as seen by theta (3, 3 each); th, wd: 3-vector scratch (theta, rates, per-axis terms)
    Jri = np.empty((3, 3))
    Cq = np.empty((3, 3))
    Gq = np.empty((3, 3))
    Dq = np.empty((3, 3))
    th = np.empty(3)
    wd = np.empty(3)
    # --- pass 1, root to leaves: velocities, bias accelerations, body inertias --------
    for i in range(first, last):
        qr = rotation[i]
        w, x, y, z = qr[0], qr[1], qr[2], qr[3]
        R[0, 0] = 1 - 2 * (y * y + z * z)
        R[0, 1] = 2 * (x * y - w * z)
        R[0, 2] = 2 * (x * z + w * y)
        R[1, 0] = 2 * (x * y + w * z)
        R[1, 1] = 1 - 2 * (x * x + z * z)
        R[1, 2] = 2 * (y * z - w * x)
        R[2, 0] = 2 * (x * z - w * y)
        R[2, 1] = 2 * (y * z + w * x)
        R[2, 2] = 1 - 2 * (x * x + y * y)
        px, py, pz = base[i, 0], base[i, 1], base[i, 2]
        for col in range(3):
            S[i, 0, col], S[i, 1, col], S[i, 2, col] = R[0, col], R[1, col], R[2, col]
            S[i, 3, col], S[i, 4, col], S[i, 5, col] = 0.0, 0.0, 0.0  # about its own point
        for row in range(6):
            vj[row] = (
                S[i, row, 0] * joint_velocity[i, 0]
                + S[i, row, 1] * joint_velocity[i, 1]
                + S[i, row, 2] * joint_velocity[i, 2]
            )
        p = parent[i]
        o0 = o1 = o2 = 0.0
        if p >= 0:
            # the parent's motion at this joint's point: [w; v_p + w x (b_i - b_p)]
            o0, o1, o2 = px - base[p, 0], py - base[p, 1], pz - base[p, 2]
            t0, t1, t2 = kq.cross_parts(v[p, 0], v[p, 1], v[p, 2], o0, o1, o2)
            v[i, 0], v[i, 1], v[i, 2] = v[p, 0] + vj[0], v[p, 1] + vj[1], v[p, 2] + vj[2]
            v[i, 3], v[i, 4], v[i, 5] = (
                v[p, 3] + t0 + vj[3],
                v[p, 4] + t1 + vj[4],
                v[p, 5] + t2 + vj[5],
            )
        else:
            for row in range(6):
                v[i, row] = vj[row]
        # c = v x_m vj
        wx, wy, wz, ux, uy, uz = v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5]
        c[i, 0], c[i, 1], c[i, 2] = kq.cross_parts(wx, wy, wz, vj[0], vj[1], vj[2])
        a0, a1, a2 = kq.cross_parts(wx, wy, wz, vj[3], vj[4], vj[5])
        b0, b1, b2 = kq.cross_parts(ux, uy, uz, vj[0], vj[1], vj[2])
        c[i, 3], c[i, 4], c[i, 5] = a0 + b0, a1 + b1, a2 + b2
        # the joint in its rotation vector theta = log q: omega = J_r theta', so
        # theta' = J_r^-1 omega, theta'' = J_r^-1 (alpha - J_r' theta'), and the joint's
        # motion S J_r theta' adds R J_r' theta' to the bias acceleration
        jr = joint_rotation[i]
        th[0], th[1], th[2] = kq.log_parts(jr[0], jr[1], jr[2], jr[3])
        kq.right_jacobian(th, J[i], Jri)
        for d in range(3):
            wd[d] = (
                Jri[d, 0] * joint_velocity[i, 0]
                + Jri[d, 1] * joint_velocity[i, 1]
                + Jri[d, 2] * joint_velocity[i, 2]
            )
        r0, r1, r2 = kq.right_jacobian_rate_parts(th[0], th[1], th[2], wd[0], wd[1], wd[2])
        e0 = joint_accel[i, 0] - r0
        e1 = joint_accel[i, 1] - r1
        e2 = joint_accel[i, 2] - r2
        for d in range(3):
            T[i, d] = th[d]
            T[i, 3 + d] = wd[d]
            T[i, 6 + d] = Jri[d, 0] * e0 + Jri[d, 1] * e1 + Jri[d, 2] * e2
        c[i, 0] += R[0, 0] * r0 + R[0, 1] * r1 + R[0, 2] * r2
        c[i, 1] += R[1, 0] * r0 + R[1, 1] * r1 + R[1, 2] * r2
        c[i, 2] += R[2, 0] * r0 + R[2, 1] * r1 + R[2, 2] * r2
        # spatial inertia about the joint's point: COM at xc from it, rotational
        # inertia Ic (world axes)
        cl = com_local[i]
        xc0 = R[0, 0] * cl[0] + R[0, 1] * cl[1] + R[0, 2] * cl[2]
        xc1 = R[1, 0] * cl[0] + R[1, 1] * cl[1] + R[1, 2] * cl[2]
        xc2 = R[2, 0] * cl[0] + R[2, 1] * cl[1] + R[2, 2] * cl[2]
        il = inertia_local[i]
        for r_ in range(3):
            for s_ in range(3):
                Ic[r_, s_] = (
                    R[r_, 0] * il[0] * R[s_, 0]
                    + R[r_, 1] * il[1] * R[s_, 1]
                    + R[r_, 2] * il[2] * R[s_, 2]
                )
        X[0, 0], X[0, 1], X[0, 2] = 0.0, -xc2, xc1
        X[1, 0], X[1, 1], X[1, 2] = xc2, 0.0, -xc0
        X[2, 0], X[2, 1], X[2, 2] = -xc1, xc0, 0.0
        mi = mass[i]
        W[i, 0], W[i, 1], W[i, 2], W[i, 3] = mi, mi * (px + xc0), mi * (py + xc1), mi * (pz + xc2)
        for r_ in range(3):
            for s_ in range(3):
                xxT = X[r_, 0] * X[s_, 0] + X[r_, 1] * X[s_, 1] + X[r_, 2] * X[s_, 2]
                IA[i, r_, s_] = Ic[r_, s_] + mi * xxT
                IA[i, r_, 3 + s_] = mi * X[r_, s_]
                IA[i, 3 + r_, s_] = mi * X[s_, r_]
                IA[i, 3 + r_, 3 + s_] = mi if r_ == s_ else 0.0
        # pA = v x_f (I v) - f_ext
        for row in range(6):
            acc = 0.0
            for col in range(6):
                acc += IA[i, row, col] * v[i, col]
            tmp6[row] = acc
        f0, f1, f2 = kq.cross_parts(wx, wy, wz, tmp6[0], tmp6[1], tmp6[2])
        g0, g1, g2 = kq.cross_parts(ux, uy, uz, tmp6[3], tmp6[4], tmp6[5])
        h0, h1, h2 = kq.cross_parts(wx, wy, wz, tmp6[3], tmp6[4], tmp6[5])
        fp0, fp1, fp2 = force_point[i, 0] - px, force_point[i, 1] - py, force_point[i, 2] - pz
        F0, F1, F2 = force[i, 0], force[i, 1], force[i, 2]
        n0, n1, n2 = kq.cross_parts(fp0, fp1, fp2, F0, F1, F2)
        # self-weight m g at the COM: the external force [xc x m g; m g]
        w0, w1, w2 = mi * gravity[0], mi * gravity[1], mi * gravity[2]
        q0, q1, q2 = kq.cross_parts(xc0, xc1, xc2, w0, w1, w2)
        pA[i, 0] = f0 + g0 - n0 - q0 - torque[i, 0]
        pA[i, 1] = f1 + g1 - n1 - q1 - torque[i, 1]
        pA[i, 2] = f2 + g2 - n2 - q2 - torque[i, 2]
        pA[i, 3] = h0 - F0 - w0
        pA[i, 4] = h1 - F1 - w1
        pA[i, 5] = h2 - F2 - w2
        # --- the implicit drag: old spatial acceleration, then (h/2) J^T C J ---
        for row in range(6):
            a[i, row] = (
                S[i, row, 0] * joint_accel[i, 0]
                + S[i, row, 1] * joint_accel[i, 1]
                + S[i, row, 2] * joint_accel[i, 2]
            )
        if p >= 0:
            t0, t1, t2 = kq.cross_parts(a[p, 0], a[p, 1], a[p, 2], o0, o1, o2)
            a[i, 0], a[i, 1], a[i, 2] = a[i, 0] + a[p, 0], a[i, 1] + a[p, 1], a[i, 2] + a[p, 2]
            a[i, 3], a[i, 4], a[i, 5] = (
                a[i, 3] + a[p, 3] + t0,
                a[i, 4] + a[p, 4] + t1,
                a[i, 5] + a[p, 5] + t2,
            )
        C = drag_jacobian[i]
        if C[0, 0] + C[1, 1] + C[2, 2] > 0.0:
            _add_point_damping(C, fp0, fp1, fp2, 0.5 * h, a[i], IA[i], pA[i], X, D)
            g = rotational_arm2[i]
            if g > 0.0:
                # the leaves' drag resists the segment's turning too: D = g tr(C)/3 on
                # its angular velocity, implicit like the point's
                rot = 0.5 * h * g * (C[0, 0] + C[1, 1] + C[2, 2]) / 3.0
                for r_ in range(3):
                    IA[i, r_, r_] += rot
                    pA[i, r_] += rot * a[i, r_]
    # --- pass 2, leaves to root: articulated inertias, Newmark-implicit joints --------
    weighted = gravity[0] != 0.0 or gravity[1] != 0.0 or gravity[2] != 0.0
    for i in range(last - 1, first - 1, -1):
        # the articulated inertia is symmetric; kept so against rounding, whose skew part
        # the elimination amplifies about 4x per joint down a light chain (1e-16 became
        # 5% at the root of a 27-joint willow whip)
        for row in range(6):
            for col in range(row + 1, 6):
                mean = 0.5 * (IA[i, row, col] + IA[i, col, row])
                IA[i, row, col] = mean
                IA[i, col, row] = mean
        for row in range(6):
            for col in range(3):
                acc = 0.0
                for k in range(6):
                    acc += IA[i, row, k] * S[i, k, col]
                U[i, row, col] = acc
        for r_ in range(3):
            for s_ in range(3):
                acc = 0.0
                for k in range(6):
                    acc += S[i, k, r_] * U[i, k, s_]
                D[r_, s_] = acc
        for r_ in range(3):
            for s_ in range(r_ + 1, 3):
                mean = 0.5 * (D[r_, s_] + D[s_, r_])
                D[r_, s_] = mean
                D[s_, r_] = mean
        if weighted:
            # the weight's stiffness about each axis e_d of this joint, its subtree
            # turning rigidly: K_dd = M (g.r - (g.e_d)(e_d.r)), r the subtree's COM from
            # the joint (d^2 V/d phi^2 of V = -M g.x_c, at the current pose), taken at
            # the end of the step like the springs' (Newmark): a weight lagged by the
            # step pumps energy into a hanging branch (a negative damping K h/2)
            mw = W[i, 0]
            r0 = W[i, 1] / mw - base[i, 0]
            r1 = W[i, 2] / mw - base[i, 1]
            r2 = W[i, 3] / mw - base[i, 2]
            gr = gravity[0] * r0 + gravity[1] * r1 + gravity[2] * r2
            for d in range(3):
                ge = gravity[0] * S[i, 0, d] + gravity[1] * S[i, 1, d] + gravity[2] * S[i, 2, d]
                er = S[i, 0, d] * r0 + S[i, 1, d] * r1 + S[i, 2, d] * r2
                X[d, 0], X[d, 1] = ge, er
            for d in range(3):
                Ic[d, d] = mw * (gr - X[d, 0] * X[d, 1])
        # --- Newmark in theta: the springs' potential theta.K theta/2 - P.theta is
        # quadratic there, so its tangent K is exact and symmetric at any rotation (in
        # omega it is J_r^-T K J_r^-1 plus a skew part that, taken from the step's start,
        # pumps energy into a joint turned far; a whip in a 9 m/s wind blew up) ---
        Jr = J[i]
        for d in range(3):
            kk, cc = stiffness[i, d], damping[i, d]
            # a joint whose frequency with the inertia it moves here (its subtree
            # articulated, D) the step does not resolve, omega h > critical_above,
            # follows its load instead of ringing unresolved: damped at least critically
            # and so that it relaxes within the step (c >= k h; critical damping alone
            # lets a near-massless twig's twist spin at tau / c, thousands of rad/s,
            # which the explicit velocity products cannot carry)
            if critical_above > 0.0 and kk * h * h > critical_above**2 * D[d, d]:
                cc = max(cc, max(2.0 * np.sqrt(kk * D[d, d]), kk * h))
            wd[d] = cc
            # only where the weight holds the joint (K_dd > 0: a hanging subtree): a
            # weight that pulls it over is lagged instead, which damps, and cannot take
            # D~ to zero when a gust turns a branch past its balance
            th[d] = max(Ic[d, d], 0.0) if weighted else 0.0
        # the damper (per axis in omega) and the weight's stiffness in theta:
        # Jr^T diag Jr; the joint's inertia Jr^T D Jr
        for r_ in range(3):
            for s_ in range(3):
                acc_c = 0.0
                acc_g = 0.0
                acc_d = 0.0
                for k in range(3):
                    acc_c += Jr[k, r_] * wd[k] * Jr[k, s_]
                    acc_g += Jr[k, r_] * th[k] * Jr[k, s_]
                    dj = D[k, 0] * Jr[0, s_] + D[k, 1] * Jr[1, s_] + D[k, 2] * Jr[2, s_]
                    acc_d += Jr[k, r_] * dj
                Cq[r_, s_], Gq[r_, s_], Dq[r_, s_] = acc_c, acc_g, acc_d
        for r_ in range(3):
            for s_ in range(3):
                sym_d = 0.5 * (Dq[r_, s_] + Dq[s_, r_])
                D[r_, s_] = sym_d + 0.5 * h * Cq[r_, s_] + 0.25 * h * h * Gq[r_, s_]
            D[r_, r_] += 0.25 * h * h * stiffness[i, r_]
        # the generalised force on theta: preload - K theta_{n+1} - C' theta'_{n+1}
        # - G (theta_{n+1} - theta_n), less the bias force J_r^T S^T pA
        for d in range(3):
            acc = 0.0
            for k in range(6):
                acc += S[i, k, d] * pA[i, k]
            vj[d] = acc
        for d in range(3):
            td, tdd = T[i, 3 + d], T[i, 6 + d]
            q_d = preload[i, d] - stiffness[i, d] * (T[i, d] + h * td + 0.25 * h * h * tdd)
            for k in range(3):
                tk, tkk = T[i, 3 + k], T[i, 6 + k]
                q_d -= Cq[d, k] * (tk + 0.5 * h * tkk) + Gq[d, k] * (h * tk + 0.25 * h * h * tkk)
                q_d -= Jr[k, d] * vj[k]
            u[i, d] = q_d
        # the motion subspace in theta: U = IA S J_r
        for row in range(6):
            u0, u1, u2 = U[i, row, 0], U[i, row, 1], U[i, row, 2]
            for col in range(3):
                UD[row, col] = u0 * Jr[0, col] + u1 * Jr[1, col] + u2 * Jr[2, col]
        for row in range(6):
            for col in range(3):
                U[i, row, col] = UD[row, col]
        # inverse of the symmetric 3x3 D by cofactors
        c00 = D[1, 1] * D[2, 2] - D[1, 2] * D[2, 1]
        c01 = D[1, 2] * D[2, 0] - D[1, 0] * D[2, 2]
        c02 = D[1, 0] * D[2, 1] - D[1, 1] * D[2, 0]
        det = D[0, 0] * c00 + D[0, 1] * c01 + D[0, 2] * c02
        inv = 1.0 / det
        Dinv[i, 0, 0] = c00 * inv
        Dinv[i, 1, 0] = c01 * inv
        Dinv[i, 2, 0] = c02 * inv
        Dinv[i, 0, 1] = (D[0, 2] * D[2, 1] - D[0, 1] * D[2, 2]) * inv
        Dinv[i, 1, 1] = (D[0, 0] * D[2, 2] - D[0, 2] * D[2, 0]) * inv
        Dinv[i, 2, 1] = (D[0, 1] * D[2, 0] - D[0, 0] * D[2, 1]) * inv
        Dinv[i, 0, 2] = (D[0, 1] * D[1, 2] - D[0, 2] * D[1, 1]) * inv
        Dinv[i, 1, 2] = (D[0, 2] * D[1, 0] - D[0, 0] * D[1, 2]) * inv
        Dinv[i, 2, 2] = (D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]) * inv
        p = parent[i]
        if p >= 0:
            for row in range(6):
                for col in range(3):
                    UD[row, col] = (
                        U[i, row, 0] * Dinv[i, 0, col]
                        + U[i, row, 1] * Dinv[i, 1, col]
                        + U[i, row, 2] * Dinv[i, 2, col]
                    )
            # Ia = IA - UD U^T; pa = pA + Ia c + UD u
            for row in range(6):
                for col in range(6):
                    IA[i, row, col] -= (
                        UD[row, 0] * U[i, col, 0]
                        + UD[row, 1] * U[i, col, 1]
                        + UD[row, 2] * U[i, col, 2]
                    )
            for row in range(6):
                acc = (
                    pA[i, row] + UD[row, 0] * u[i, 0] + UD[row, 1] * u[i, 1] + UD[row, 2] * u[i, 2]
                )
                for col in range(6):
                    acc += IA[i, row, col] * c[i, col]
                tmp6[row] = acc
            # to the parent's point, o = b_i - b_p: a force [n; f] becomes [n + o x f; f],
            # an inertia X^T Ia X with X = [[1, 0], [-[o]x, 1]] (motion from p to i)
            o0 = base[i, 0] - base[p, 0]
            o1 = base[i, 1] - base[p, 1]
            o2 = base[i, 2] - base[p, 2]
            t0, t1, t2 = kq.cross_parts(o0, o1, o2, tmp6[3], tmp6[4], tmp6[5])
            pA[p, 0] += tmp6[0] + t0
            pA[p, 1] += tmp6[1] + t1
            pA[p, 2] += tmp6[2] + t2
            pA[p, 3] += tmp6[3]
            pA[p, 4] += tmp6[4]
            pA[p, 5] += tmp6[5]
            _shift_inertia_to_parent(IA[i], o0, o1, o2, IA[p], X, D)
            for k in range(4):
                W[p, k] += W[i, k]
    # --- pass 3, root to leaves: accelerations, Newmark update ------------------------
    qdd = np.empty(3)
    old6 = np.empty(6)
    for i in range(first, last):
        p = parent[i]
        for row in range(6):
            tmp6[row] = c[i, row]  # the ground is still
        if p >= 0:
            # the parent's acceleration at this joint's point
            t0, t1, t2 = kq.cross_parts(
                a[p, 0], a[p, 1], a[p, 2],
                base[i, 0] - base[p, 0], base[i, 1] - base[p, 1], base[i, 2] - base[p, 2],
            )  # fmt: skip
            tmp6[0] += a[p, 0]
            tmp6[1] += a[p, 1]
            tmp6[2] += a[p, 2]
            tmp6[3] += a[p, 3] + t0
            tmp6[4] += a[p, 4] + t1
            tmp6[5] += a[p, 5] + t2
        for d in range(3):
            acc = u[i, d]
            for k in range(6):
                acc -= U[i, k, d] * tmp6[k]
            vj[d] = acc
        for d in range(3):
            qdd[d] = Dinv[i, d, 0] * vj[0] + Dinv[i, d, 1] * vj[1] + Dinv[i, d, 2] * vj[2]
        Jr = J[i]
        for d in range(3):
            wd[d] = Jr[d, 0] * qdd[0] + Jr[d, 1] * qdd[1] + Jr[d, 2] * qdd[2]  # J_r theta''
        for row in range(6):
            old6[row] = a[i, row]
            a[i, row] = (
                tmp6[row] + S[i, row, 0] * wd[0] + S[i, row, 1] * wd[1] + S[i, row, 2] * wd[2]
            )
        # the drag the step used: F0 - (h/2) C (J a_old + J a_new)
        x0 = force_point[i, 0] - base[i, 0]
        x1 = force_point[i, 1] - base[i, 1]
        x2 = force_point[i, 2] - base[i, 2]
        s0, s1, s2 = kq.cross_parts(
            old6[0] + a[i, 0], old6[1] + a[i, 1], old6[2] + a[i, 2], x0, x1, x2
        )
        j0 = old6[3] + a[i, 3] + s0
        j1 = old6[4] + a[i, 4] + s1
        j2 = old6[5] + a[i, 5] + s2
        C = drag_jacobian[i]
        for d in range(3):
            applied[i, d] = force[i, d] - 0.5 * h * (C[d, 0] * j0 + C[d, 1] * j1 + C[d, 2] * j2)
        if p < 0:
            # load on the ground = -(spatial force the joint applies to the tree), with
            # the articulated inertia of the whole tree at its root: f = IA a + pA
            for row in range(6):
                acc = pA[i, row]
                for col in range(6):
                    acc += IA[i, row, col] * a[i, col]
                tmp6[row] = acc
            base_load[0] = -tmp6[0]  # already about the root's base
            base_load[1] = -tmp6[1]
            base_load[2] = -tmp6[2]
            base_load[3] = -tmp6[3]
            base_load[4] = -tmp6[4]
            base_load[5] = -tmp6[5]
        # --- Newmark's update in theta, then back to the state's omega and alpha ---
        for d in range(3):
            td, tdd = T[i, 3 + d], T[i, 6 + d]
            th[d] = T[i, d] + h * td + 0.25 * h * h * (tdd + qdd[d])
            vj[d] = td + 0.5 * h * (tdd + qdd[d])  # theta'
        jr = joint_rotation[i]
        jr[0], jr[1], jr[2], jr[3] = kq.exp_parts(th[0], th[1], th[2])
        kq.right_jacobian(th, Cq, Jri)
        r0, r1, r2 = kq.right_jacobian_rate_parts(th[0], th[1], th[2], vj[0], vj[1], vj[2])
        rate = (r0, r1, r2)
        for d in range(3):
            joint_velocity[i, d] = Cq[d, 0] * vj[0] + Cq[d, 1] * vj[1] + Cq[d, 2] * vj[2]
            joint_accel[i, d] = Cq[d, 0] * qdd[0] + Cq[d, 1] * qdd[1] + Cq[d, 2] * qdd[2] + rate[d]


@njit(cache=True, parallel=True)
def tree_spin(tree_first, parent, rotation, joint_velocity, spin, out):
    """The fastest absolute angular speed in each tree, out (t,) rad/s: the sum of the
    world-frame joint rates from the root, spin (m, 3) scratch (written). The articulated
    step's velocity products (Coriolis, gyroscopic) are explicit, so its step must keep
    this times h small (`BranchDynamics.step` subcycles by it)."""
    for j in prange(tree_first.shape[0] - 1):
        fastest = 0.0
        for i in range(tree_first[j], tree_first[j + 1]):
            q, w = rotation[i], joint_velocity[i]
            r0, r1, r2 = kq.rotate_parts(q[0], q[1], q[2], q[3], w[0], w[1], w[2])
            p = parent[i]
            if p >= 0:
                r0, r1, r2 = r0 + spin[p, 0], r1 + spin[p, 1], r2 + spin[p, 2]
            spin[i, 0], spin[i, 1], spin[i, 2] = r0, r1, r2
            fastest = max(fastest, np.sqrt(r0 * r0 + r1 * r1 + r2 * r2))
        out[j] = fastest


@njit(cache=True, parallel=True)
def articulated_step(
    tree_first,
    cycles,
    parent,
    rest_offset,
    rest_rotation,
    mass,
    com_local,
    inertia_local,
    stiffness,
    damping,
    joint_rotation,
    joint_velocity,
    joint_accel,
    force,
    force_point,
    drag_jacobian,
    applied,
    torque,
    gravity,
    preload,
    rotational_arm2,
    critical_above,
    dt,
    base,
    rotation,
    base_load,
    S,
    v,
    c,
    IA,
    pA,
    U,
    Dinv,
    u,
    a,
    W,
    J,
    T,
    F0,
    F1,
    Fsum,
):
    """Advance every tree by dt seconds (ABA + Newmark joints) in cycles[j] steps of
    dt / cycles[j] each; the trees run in parallel.

    tree_first:    (t + 1,) int64, segment range of tree j is tree_first[j]..[j+1]-1
    cycles:        (t,) int64 >= 1, the steps each tree's dt is split into (each tree's
                   step is its own, so each is split by its own spin,
                   `BranchDynamics.tree_subcycles`); the drag's linear model carries
                   over, each cycle starting from the force the last one ended with,
                   F0 - C (v' - v0), and applied is the cycles' mean
    parent:        (m,) int64, within the whole array; -1 at each root
    rest_offset:   (m, 3) m; rest_rotation: (m, 4) (see `posed_frames`)
    mass:          (m,) kg; com_local: (m, 3) m, COM in the segment frame
    inertia_local: (m, 3) kg m^2, principal inertia about the COM (segment axes)
    stiffness, damping: (m, 3) N m/rad and N m s/rad, per joint axis (x, y bend; z twist)
    joint_rotation (m, 4), joint_velocity (m, 3), joint_accel (m, 3): state, updated
    force:         (m, 3) N, world force on each segment, applied at force_point (m, 3) m
    drag_jacobian: (m, 3, 3) N s/m, the derivative of each force with respect to the
                   relative velocity of the air (`kernels.drag.segment_drag`): the force
                   is implicit in the point's velocity, F0 - C (v' - v); zeros: explicit
    applied:       (m, 3) N, written: the force each segment took over the step (what
                   the air loses to it)
    torque:        (m, 3) N m, world pure torque on each segment
    gravity:       (3,) m/s^2, the acceleration of gravity (zeros: weightless); each
                   segment's weight acts at its COM
    preload:       (m, 3) N m, a constant torque of each joint's spring, in the segment's
                   frame (the spring's torque is preload - k theta): the springs' share
                   of the rest pose's self-weight, so that it is at equilibrium
    rotational_arm2: (m,) m^2, <|d|^2> (2/3) of the points the drag is spread over about
                   each segment's force point (its leaves around and along it): the
                   drag's damping tr(C)/3 times it resists the segment's turning
                   (implicit); zeros: the drag acts at the point alone
    critical_above: omega h above which a joint is damped critically, omega its
                   frequency with the articulated inertia it moves (0: never)
    base, rotation: (m, 3), (m, 4): in, the current pose (`posed_frames`); out, the new
    base_load:     (t, 6) written: per tree [moment about its base (N m); force (N)]
    S, v, c, IA, pA, U, Dinv, u, a, W, J, T, F0, F1, Fsum: float64 work space of
                   `scratch_arrays(m)`, allocated once by the caller (at 70,000 segments
                   it is 60 MB, too much to allocate every step)
    """
    t = tree_first.shape[0] - 1
    for j in prange(t):
        first, last, n = tree_first[j], tree_first[j + 1], cycles[j]
        h = dt / n
        if n > 1:
            for i in range(first, last):
                Fsum[i, 0], Fsum[i, 1], Fsum[i, 2] = 0.0, 0.0, 0.0
        for cycle in range(n):
            # one cycle: the force straight into applied; more: each cycle's in F0, F1 in
            # turn, from the last one's
            source = force if cycle == 0 else (F0 if cycle % 2 == 1 else F1)
            took = applied if n == 1 else (F0 if cycle % 2 == 0 else F1)
            _tree_cycle(
                first, last, parent, rest_offset, rest_rotation, base, rotation, mass,
                com_local, inertia_local, stiffness, damping, joint_rotation, joint_velocity,
                joint_accel, source, force_point, drag_jacobian, took, torque, gravity,
                preload, rotational_arm2, critical_above, h, base_load[j], S, v, c, IA, pA,
                U, Dinv, u, a, W, J, T,
            )  # fmt: skip
            if n > 1:
                for i in range(first, last):
                    for d in range(3):
                        Fsum[i, d] += took[i, d]
        if n > 1:
            for i in range(first, last):
                for d in range(3):
                    applied[i, d] = Fsum[i, d] / n


@njit(cache=True)
def _tree_cycle(
    first, last, parent, rest_offset, rest_rotation, base, rotation, mass, com_local,
    inertia_local, stiffness, damping, joint_rotation, joint_velocity, joint_accel, force,
    force_point, drag_jacobian, applied, torque, gravity, preload, rotational_arm2,
    critical_above, h, base_load, S, v, c, IA, pA, U, Dinv, u, a, W, J, T,
):  # fmt: skip
    """One articulated step of h of the tree of segments first..last-1, then its pose
    (`articulated_step`'s arguments; base_load this tree's (6,) row)."""
    _tree_step(
        first, last, parent, base, rotation, mass, com_local, inertia_local, stiffness,
        damping, joint_rotation, joint_velocity, joint_accel, force, force_point,
        drag_jacobian, applied, torque, gravity, preload, rotational_arm2, critical_above,
        h, base_load, S, v, c, IA, pA, U, Dinv, u, a, W, J, T,
    )  # fmt: skip
    _pose_segments(
        first, last, parent, rest_offset, rest_rotation, joint_rotation, base, rotation
    )  # fmt: skip


# --- the independent model ----------------------------------------------------------


@njit(cache=True)
def _oscillator(x0, v0, accel, omega, zeta, h):
    """Exact solution after h of x'' + 2 zeta omega x' + omega^2 x = accel (constant).

    Returns (x, v). Under-, critically and over-damped cases; omega > 0.
    """
    xs = accel / (omega * omega)  # static offset
    y0 = x0 - xs
    if zeta < 1.0 - 1e-9:
        wd = omega * np.sqrt(1.0 - zeta * zeta)
        e = np.exp(-zeta * omega * h)
        cs, sn = np.cos(wd * h), np.sin(wd * h)
        b = (v0 + zeta * omega * y0) / wd
        y = e * (y0 * cs + b * sn)
        v = e * (v0 * cs - (zeta * omega * v0 + omega * omega * y0) * sn / wd)
    elif zeta > 1.0 + 1e-9:
        s = omega * np.sqrt(zeta * zeta - 1.0)
        r1, r2 = -zeta * omega + s, -zeta * omega - s
        c1 = (v0 - r2 * y0) / (r1 - r2)
        c2 = y0 - c1
        e1, e2 = np.exp(r1 * h), np.exp(r2 * h)
        y = c1 * e1 + c2 * e2
        v = c1 * r1 * e1 + c2 * r2 * e2
    else:
        e = np.exp(-omega * h)
        b = v0 + omega * y0
        y = (y0 + b * h) * e
        v = (b - omega * (y0 + b * h)) * e
    return xs + y, v


@njit(cache=True, parallel=True)
def independent_step(
    parent,
    rest_offset,
    rest_rotation,
    base_inertia,
    stiffness,
    damping,
    joint_rotation,
    joint_velocity,
    force,
    force_point,
    drag_jacobian,
    applied,
    torque,
    h,
    base,
    rotation,
):
    """The thesis's model: every joint a damped oscillator under its own segment's load.

    base_inertia: (m, 3) kg m^2, the segment's own inertia about its base (segment axes);
    other arrays as `articulated_step`. Each axis is integrated exactly over h with the
    torque of the step held constant; no load reaches the parent [Selino 2011, §3.4].
    The implicit drag: F = F0 - C (v' - v) at the force point, whose velocity about
    local axis d is omega_d t_d, t_d = e_d x (x - b): each axis gains the damping
    c_d = t_d . C t_d and the torque c_d omega_d (the part of F0 it replaces); the
    oscillator then stays exact and stable for any drag. applied: F0 - C sum_d
    (omega_d' - omega_d) t_d.
    """
    posed_frames(parent, rest_offset, rest_rotation, joint_rotation, base, rotation)
    m = parent.shape[0]
    for i in prange(m):
        arm = force_point[i] - base[i]
        tw = np.cross(arm, force[i]) + torque[i]
        # world torque into the segment's frame
        qc = rotation[i].copy()
        qc[1:] = -qc[1:]
        tl = kq.rotate(qc, tw)
        theta = kq.log(joint_rotation[i])
        new_theta = np.empty(3)
        C = drag_jacobian[i]
        dv = np.zeros(3)
        for d in range(3):
            e = np.zeros(3)
            e[d] = 1.0
            t = np.cross(kq.rotate(rotation[i], e), arm)
            c_drag = 0.0
            for r_ in range(3):
                c_drag += t[r_] * (C[r_, 0] * t[0] + C[r_, 1] * t[1] + C[r_, 2] * t[2])
            inertia = base_inertia[i, d]
            omega = np.sqrt(stiffness[i, d] / inertia)
            zeta = (damping[i, d] + c_drag) / (2.0 * np.sqrt(stiffness[i, d] * inertia))
            w_old = joint_velocity[i, d]
            accel = (tl[d] + c_drag * w_old) / inertia
            x, v = _oscillator(theta[d], w_old, accel, omega, zeta, h)
            new_theta[d] = x
            joint_velocity[i, d] = v
            for r_ in range(3):
                dv[r_] += (v - w_old) * t[r_]
        for r_ in range(3):
            applied[i, r_] = force[i, r_] - (C[r_, 0] * dv[0] + C[r_, 1] * dv[1] + C[r_, 2] * dv[2])
        joint_rotation[i] = kq.exp(new_theta)
    posed_frames(parent, rest_offset, rest_rotation, joint_rotation, base, rotation)


@njit(cache=True)
def point_velocities(parent, base, rotation, joint_velocity, points, out):
    """World velocity (m, 3) m/s of one point (m, 3) m on each segment, from the joint
    rates: omega_i = omega_parent + R_i w_i, the joint point moves with its parent,
    v = v_joint + omega_i x (x - b_i). Roots are joined to the still ground."""
    m = parent.shape[0]
    omega = np.zeros((m, 3))
    v_joint = np.zeros((m, 3))
    for i in range(m):
        q, jv = rotation[i], joint_velocity[i]
        w = kq.rotate_parts(q[0], q[1], q[2], q[3], jv[0], jv[1], jv[2])
        p = parent[i]
        if p >= 0:
            for c in range(3):
                omega[i, c] = omega[p, c] + w[c]
            dx, dy, dz = base[i, 0] - base[p, 0], base[i, 1] - base[p, 1], base[i, 2] - base[p, 2]
            cx, cy, cz = kq.cross_parts(omega[p, 0], omega[p, 1], omega[p, 2], dx, dy, dz)
            v_joint[i, 0] = v_joint[p, 0] + cx
            v_joint[i, 1] = v_joint[p, 1] + cy
            v_joint[i, 2] = v_joint[p, 2] + cz
        else:
            for c in range(3):
                omega[i, c] = w[c]
        rx, ry, rz = points[i, 0] - base[i, 0], points[i, 1] - base[i, 1], points[i, 2] - base[i, 2]
        cx, cy, cz = kq.cross_parts(omega[i, 0], omega[i, 1], omega[i, 2], rx, ry, rz)
        out[i, 0] = v_joint[i, 0] + cx
        out[i, 1] = v_joint[i, 1] + cy
        out[i, 2] = v_joint[i, 2] + cz


@njit(cache=True)
def segment_axes(rotation, out):
    """The world direction of each segment, out (m, 3): its local z (0, 0, 1) turned by
    rotation (m, 4) (`quaternion.rotate`'s arithmetic, so its bits)."""
    for i in range(rotation.shape[0]):
        q = rotation[i]
        out[i, 0], out[i, 1], out[i, 2] = kq.rotate_parts(q[0], q[1], q[2], q[3], 0.0, 0.0, 1.0)


@njit(cache=True)
def first_runaway_joint(joint_rotation, joint_velocity, max_angle):
    """The first segment whose joint rotation (m, 4) or rate (m, 3) is not finite or has
    turned more than max_angle (rad) from rest, 2 atan2(|q_v|, |q_w|); -1 if none."""
    for i in range(joint_rotation.shape[0]):
        q, w = joint_rotation[i], joint_velocity[i]
        for c in range(4):
            if not np.isfinite(q[c]):
                return i
        for c in range(3):
            if not np.isfinite(w[c]):
                return i
        angle = 2.0 * np.arctan2(np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), abs(q[0]))
        if angle > max_angle:
            return i
    return -1

"""Numba kernel of the buckling guard: the tree's stiffness under its own weight.

The potential of a tree's joints at its rest pose is V = sum_j (theta_j.K_j theta_j / 2 -
P_j.theta_j) + sum_b m_b (-g).x_b: the springs with their preload P (which holds the rest
pose, so grad V = 0 there) and the weight. Its Hessian in the joints' rotation vectors
is H = diag(K_j) + K_g, and the rest pose is stable iff H is positive definite.

The weight's part couples every joint with every one of its ancestors. Turning joint j
about the world axis e (through its base p_j; the twist xi = [e; p_j x e] moves a point x
at xi.x = e x x + p_j x e) and then a joint k of its subtree (ancestors first, as the
joints compose) moves x_b at second order by xi_j x (xi_k x x_b) = e_j x (e_k x (x_b -
p_k)), so for j an ancestor of k (or k itself)

    K_g[j, k] = sum_{b in subtree k} -m_b g.(e_j x (e_k x x_b + v_k))
              = xi_j^T G_k xi_k,   G = [[-[g]x [X]x, M [g]x], [0, 0]]   (6, 6)

with M and X = sum m_b x_b the subtree's mass and first moment: a bilinear form, additive
over the bodies of the subtree, like the composite inertia of the articulated-body
algorithm [Featherstone 2008, ch. 7]. The same elimination leaves to root factors H
(LDL^T in O(n), no fill: the joints a leaf couples to are its ancestors, already coupled):
at joint k, D_k = K_k + sym(Xi^T G_k Xi) (3, 3) with Xi = [xi_1 xi_2 xi_3] its axes, and
the parent receives G_k - U D_k^-1 U^T, U = G_k Xi. H is positive definite iff every D_k
is: D_k is the stiffness of joint k with its whole subtree free to fold, which a
per-joint test (its subtree rigid) overestimates for a chain of light, upright joints.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def _symmetric_min_eigenvalue(A):
    """The smallest eigenvalue of the symmetric 3x3 A (the trigonometric solution of its
    characteristic cubic [Smith 1961, CACM 4:168])."""
    p1 = A[0, 1] ** 2 + A[0, 2] ** 2 + A[1, 2] ** 2
    q = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
    if p1 == 0.0:
        return min(A[0, 0], min(A[1, 1], A[2, 2]))
    p2 = (A[0, 0] - q) ** 2 + (A[1, 1] - q) ** 2 + (A[2, 2] - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    B = (A - q * np.eye(3)) / p
    r = 0.5 * (
        B[0, 0] * (B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1])
        - B[0, 1] * (B[1, 0] * B[2, 2] - B[1, 2] * B[2, 0])
        + B[0, 2] * (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0])
    )
    r = min(1.0, max(-1.0, r))
    phi = np.arccos(r) / 3.0
    return q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)


@njit(cache=True)
def guard_buckling(parent, axes, base, mass, com, gravity, stiffness, margin):
    """Stiffen the joints of one tree so that its rest pose is stable under its weight.

    parent: (m,) int64, parents before children (-1 at the root); axes: (m, 3, 3), the
    world directions of each joint's axes (columns x, y bend, z twist) at rest; base:
    (m, 3) m, the joints' points; mass: (m,) kg and com (m, 3) m (world) of the segments;
    gravity: (3,) m/s^2; stiffness: (m, 3) N m/rad, per axis, updated in place: where the
    weight's condensed pull at a joint relative to its springs (the largest eigenvalue
    of -K^-1/2 sym(Xi^T G Xi) K^-1/2, its subtree free) exceeds 1/margin, its springs
    are scaled up to margin x that, so that D_k >= K_k (1 - 1/margin) there. Returns
    (m,) bool, the joints stiffened, and (m, 3, 3) N m/rad, each joint's condensed
    stiffness D_k (H's determinant is the product of theirs).
    """
    m = parent.shape[0]
    G = np.zeros((m, 6, 6))
    stiffened = np.zeros(m, dtype=np.bool_)
    condensed = np.empty((m, 3, 3))
    gx = np.array([[0.0, -gravity[2], gravity[1]], [gravity[2], 0.0, -gravity[0]],
                   [-gravity[1], gravity[0], 0.0]])  # fmt: skip
    Xi = np.empty((6, 3))
    U = np.empty((6, 3))
    D = np.empty((3, 3))
    Dinv = np.empty((3, 3))
    Kn = np.empty((3, 3))  # -K^-1/2 sym(Xi^T G Xi) K^-1/2
    for i in range(m - 1, -1, -1):
        # --- this segment's own weight: G += [[-[g]x [m x]x, m [g]x], [0, 0]] ---
        X0, X1, X2 = mass[i] * com[i, 0], mass[i] * com[i, 1], mass[i] * com[i, 2]
        xx = np.array([[0.0, -X2, X1], [X2, 0.0, -X0], [-X1, X0, 0.0]])
        for r in range(3):
            for s in range(3):
                acc = 0.0
                for k in range(3):
                    acc += gx[r, k] * xx[k, s]
                G[i, r, s] -= acc
                G[i, r, 3 + s] += mass[i] * gx[r, s]
        # --- the joint's twists and its condensed weight stiffness ---
        p = base[i]
        for d in range(3):
            e0, e1, e2 = axes[i, 0, d], axes[i, 1, d], axes[i, 2, d]
            Xi[0, d], Xi[1, d], Xi[2, d] = e0, e1, e2
            Xi[3, d] = p[1] * e2 - p[2] * e1
            Xi[4, d] = p[2] * e0 - p[0] * e2
            Xi[5, d] = p[0] * e1 - p[1] * e0
        for r in range(6):
            for d in range(3):
                acc = 0.0
                for k in range(6):
                    acc += G[i, r, k] * Xi[k, d]
                U[r, d] = acc
        for d in range(3):
            for e in range(3):
                acc = 0.0
                for k in range(6):
                    acc += Xi[k, d] * U[k, e] + Xi[k, e] * U[k, d]
                D[d, e] = 0.5 * acc
        # the pull relative to the springs: lambda_max of -K^-1/2 G K^-1/2; where it
        # exceeds 1/margin, all three springs scale by the same factor (twist keeps its
        # share of bending), so that D >= K (1 - 1/margin)
        for d in range(3):
            for e in range(3):
                Kn[d, e] = -D[d, e] / np.sqrt(stiffness[i, d] * stiffness[i, e])
        pull = -_symmetric_min_eigenvalue(-Kn)
        if margin * pull > 1.0:
            for d in range(3):
                stiffness[i, d] *= margin * pull
            stiffened[i] = True
        for d in range(3):
            D[d, d] += stiffness[i, d]
        condensed[i] = D
        # --- hand the rest to the parent: G_parent += G - U D^-1 U^T ---
        q = parent[i]
        if q < 0:
            continue
        c00 = D[1, 1] * D[2, 2] - D[1, 2] * D[2, 1]
        c01 = D[1, 2] * D[2, 0] - D[1, 0] * D[2, 2]
        c02 = D[1, 0] * D[2, 1] - D[1, 1] * D[2, 0]
        inv = 1.0 / (D[0, 0] * c00 + D[0, 1] * c01 + D[0, 2] * c02)
        Dinv[0, 0], Dinv[1, 0], Dinv[2, 0] = c00 * inv, c01 * inv, c02 * inv
        Dinv[0, 1] = (D[0, 2] * D[2, 1] - D[0, 1] * D[2, 2]) * inv
        Dinv[1, 1] = (D[0, 0] * D[2, 2] - D[0, 2] * D[2, 0]) * inv
        Dinv[2, 1] = (D[0, 1] * D[2, 0] - D[0, 0] * D[2, 1]) * inv
        Dinv[0, 2] = (D[0, 1] * D[1, 2] - D[0, 2] * D[1, 1]) * inv
        Dinv[1, 2] = (D[0, 2] * D[1, 0] - D[0, 0] * D[1, 2]) * inv
        Dinv[2, 2] = (D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]) * inv
        for r in range(6):
            for s in range(6):
                acc = 0.0
                for d in range(3):
                    for e in range(3):
                        acc += U[r, d] * Dinv[d, e] * U[s, e]
                G[q, r, s] += G[i, r, s] - acc
    return stiffened, condensed

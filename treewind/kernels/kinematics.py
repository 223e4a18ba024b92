"""Kinematics over the segment arrays of a tree (parent-before-child order)."""

import numpy as np
from numba import njit, prange

from treewind.kernels import quaternion as kq


@njit(cache=True, fastmath=False)
def forward_kinematics(parent, offset, rotation, base_out, rotation_out):
    """World base position and orientation of every segment, root to leaves.

    parent:       (m,) int32, parent index, -1 at the root; parent[i] < i
    offset:       (m, 3) float64, m, base of segment i in its parent's frame (tree frame
                  for the root)
    rotation:     (m, 4) float64, unit quaternion (w, x, y, z) of segment i relative to
                  its parent's frame
    base_out:     (m, 3) float64, m, written: world base positions
    rotation_out: (m, 4) float64, written: world orientations (segment axis = local +z)
    """
    m = parent.shape[0]
    for i in range(m):
        p = parent[i]
        if p < 0:
            pw, px, py, pz = 1.0, 0.0, 0.0, 0.0
            ox, oy, oz = 0.0, 0.0, 0.0
        else:
            pw, px, py, pz = (
                rotation_out[p, 0],
                rotation_out[p, 1],
                rotation_out[p, 2],
                rotation_out[p, 3],
            )
            ox, oy, oz = base_out[p, 0], base_out[p, 1], base_out[p, 2]
        # world base = parent base + R_parent * offset
        vx, vy, vz = offset[i, 0], offset[i, 1], offset[i, 2]
        tx = 2.0 * (py * vz - pz * vy)
        ty = 2.0 * (pz * vx - px * vz)
        tz = 2.0 * (px * vy - py * vx)
        base_out[i, 0] = ox + vx + pw * tx + (py * tz - pz * ty)
        base_out[i, 1] = oy + vy + pw * ty + (pz * tx - px * tz)
        base_out[i, 2] = oz + vz + pw * tz + (px * ty - py * tx)
        # world rotation = R_parent * R_local
        qw, qx, qy, qz = rotation[i, 0], rotation[i, 1], rotation[i, 2], rotation[i, 3]
        rw, rx, ry, rz = kq.multiply_parts(pw, px, py, pz, qw, qx, qy, qz)
        rotation_out[i, 0], rotation_out[i, 1] = rw, rx
        rotation_out[i, 2], rotation_out[i, 3] = ry, rz


@njit(cache=True, fastmath=False)
def accumulate_subtree(parent, value, out):
    """out[i] = value[i] + sum of value over all descendants of i (leaves to root).

    parent: (m,) int32 with parent[i] < i; value, out: (m,) float64.
    """
    m = parent.shape[0]
    for i in range(m):
        out[i] = value[i]
    for i in range(m - 1, -1, -1):
        p = parent[i]
        if p >= 0:
            out[p] += out[i]


@njit(cache=True, fastmath=False)
def accumulate_from_root(parent, value, out):
    """out[i] = value[i] + out[parent[i]]: the sum of value over i and all its ancestors
    (root to leaves).

    parent: (m,) integer with parent[i] < i; value, out: (m, c) float64.
    """
    m, c = value.shape
    for i in range(m):
        p = parent[i]
        for j in range(c):
            out[i, j] = value[i, j] + (out[p, j] if p >= 0 else 0.0)


@njit(cache=True, fastmath=False)
def parent_relative_frames(parent, base, turn, world_rotation, rest_rotation, rest_offset):
    """Inverse of `forward_kinematics`: frames relative to the parent from world geometry.

    parent:         (m,) int32/int64, parent[i] < i, -1 at the root
    base:           (m, 3) float64, m, world base of each segment
    turn:           (m, 4) float64, unit quaternion taking the parent's axis (world z for
                    the root) onto the segment's axis: world R_i = turn_i * R_parent
    world_rotation: (m, 4) float64, written: world orientation of each segment
    rest_rotation:  (m, 4) float64, written: R_parent^-1 * R_i, normalised
    rest_offset:    (m, 3) float64, written, m: R_parent^-1 (base_i - base_parent)
    """
    m = parent.shape[0]
    for i in range(m):
        p = parent[i]
        tw, tx, ty, tz = turn[i, 0], turn[i, 1], turn[i, 2], turn[i, 3]
        if p < 0:
            for c in range(4):
                world_rotation[i, c] = turn[i, c]
                rest_rotation[i, c] = turn[i, c]
            for c in range(3):
                rest_offset[i, c] = base[i, c]
            continue
        pw, px, py, pz = (
            world_rotation[p, 0],
            world_rotation[p, 1],
            world_rotation[p, 2],
            world_rotation[p, 3],
        )
        ww, wx, wy, wz = kq.multiply_parts(tw, tx, ty, tz, pw, px, py, pz)
        world_rotation[i, 0], world_rotation[i, 1] = ww, wx
        world_rotation[i, 2], world_rotation[i, 3] = wy, wz
        rw, rx, ry, rz = kq.multiply_parts(pw, -px, -py, -pz, ww, wx, wy, wz)
        norm = np.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        rest_rotation[i, 0], rest_rotation[i, 1] = rw / norm, rx / norm
        rest_rotation[i, 2], rest_rotation[i, 3] = ry / norm, rz / norm
        # rotate d = base_i - base_p by the conjugate of the parent's rotation
        vx, vy, vz = base[i, 0] - base[p, 0], base[i, 1] - base[p, 1], base[i, 2] - base[p, 2]
        ux, uy, uz = -px, -py, -pz
        t0 = 2.0 * (uy * vz - uz * vy)
        t1 = 2.0 * (uz * vx - ux * vz)
        t2 = 2.0 * (ux * vy - uy * vx)
        rest_offset[i, 0] = vx + pw * t0 + (uy * t2 - uz * t1)
        rest_offset[i, 1] = vy + pw * t1 + (uz * t0 - ux * t2)
        rest_offset[i, 2] = vz + pw * t2 + (ux * t1 - uy * t0)


@njit(cache=True, parallel=True)
def joint_keys(parent, rest_rotation, joint_rotation, kept, kept_parent, out):
    """The animated glTF's keys: each kept joint's rotation relative to its parent
    joint, at every frame.

    parent (m,) int, rest_rotation (m, 4): the tree's segments; joint_rotation (F, m, 4)
    the cached joint rotations of F frames; kept (K,) the segments that are joints and
    kept_parent (K,) the segment of each one's parent joint (-1 at a root). World
    orientations as `branches.posed_frames` (R_i = R_parent E_i q_i, normalised), then
    out (F, K, 4) = conj(R_kept_parent) R_kept (R_kept at a root). Frames in parallel,
    each on its own: the same bits at any thread count.
    """
    frames, m = joint_rotation.shape[0], parent.shape[0]
    for f in prange(frames):
        world = np.empty((m, 4))
        for i in range(m):
            e, q = rest_rotation[i], joint_rotation[f, i]
            lw, lx, ly, lz = kq.multiply_parts(e[0], e[1], e[2], e[3], q[0], q[1], q[2], q[3])
            p = parent[i]
            if p >= 0:
                r = world[p]
                lw, lx, ly, lz = kq.multiply_parts(r[0], r[1], r[2], r[3], lw, lx, ly, lz)
            norm = np.sqrt(lw * lw + lx * lx + ly * ly + lz * lz)
            world[i, 0], world[i, 1], world[i, 2], world[i, 3] = (
                lw / norm, lx / norm, ly / norm, lz / norm,
            )  # fmt: skip
        for j in range(kept.shape[0]):
            s, ps = kept[j], kept_parent[j]
            r = world[s]
            if ps < 0:
                out[f, j, 0], out[f, j, 1], out[f, j, 2], out[f, j, 3] = r[0], r[1], r[2], r[3]
            else:
                a = world[ps]
                out[f, j, 0], out[f, j, 1], out[f, j, 2], out[f, j, 3] = kq.multiply_parts(
                    a[0], -a[1], -a[2], -a[3], r[0], r[1], r[2], r[3]
                )


@njit(cache=True, parallel=True)
def gltf_rotation_keys(local, out):
    """The joints' keys (`joint_keys`) as glTF wants them: local (F, K, 4) rotations
    (w, x, y, z), z up, frame-major; out (K, F, 4) joint-major, in glTF's order
    (x, y, z, w) and y-up axes ((x, y, z) -> (x, z, -y), `tree_mesh.z_up_to_y_up`),
    each key on the hemisphere of the one before it (q and -q are one rotation; a
    viewer interpolates the short way only between keys with a positive dot product).
    Joints in parallel, each on its own."""
    frames, joints = local.shape[0], local.shape[1]
    for j in prange(joints):
        p0, p1, p2, p3 = local[0, j, 0], local[0, j, 1], local[0, j, 2], local[0, j, 3]
        for n in range(frames):
            q0, q1, q2, q3 = local[n, j, 0], local[n, j, 1], local[n, j, 2], local[n, j, 3]
            if n > 0 and q0 * p0 + q1 * p1 + q2 * p2 + q3 * p3 < 0.0:
                q0, q1, q2, q3 = -q0, -q1, -q2, -q3
            out[j, n, 0], out[j, n, 1], out[j, n, 2], out[j, n, 3] = q1, q3, -q2, q0
            p0, p1, p2, p3 = q0, q1, q2, q3

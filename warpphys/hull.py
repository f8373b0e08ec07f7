"""Convex hulls on the host: a point cloud becomes the vertices and the polygonal faces that the
hull contact routines use (support points, reference faces to clip against).

``convex_hull`` is quickhull: start from a tetrahedron of extreme points, add the farthest
point of a face's outside set by deleting the faces it sees and fanning the horizon to it,
reassigning only the deleted faces' points (0.3 s for a 35k-vertex mesh). Coplanar triangles are merged into
one polygon face (a box-like hull rests on 4 corners, not on a triangle's 3), each face's loop
ordered counter-clockwise about its outward normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SceneError

# A face polygon holds at most this many vertices on the device (the clipping buffers' size);
# a longer loop (a finely tessellated disc) keeps this many, evenly spaced: a slightly smaller
# polygon inside the true face.
MAX_FACE_VERTICES = 16


@dataclass
class Hull:
    vertices: np.ndarray  # (V, 3) hull vertices [m]
    faces: list  # F lists of vertex indices, counter-clockwise about the outward normal
    planes: np.ndarray  # (F, 4) unit outward normal and offset d: n . x = d on the face


def _plane(p, a, b, c):
    (ux, uy, uz), (vx, vy, vz) = (p[b] - p[a]).tolist(), (p[c] - p[a]).tolist()
    n = np.array([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx])
    ln = float(np.sqrt(n @ n))
    n = n / ln if ln > 0 else n
    return n, float(n @ p[a])


def convex_hull(points, what: str = "hull") -> Hull:
    """Hull of ``points`` (N, 3). Raises SceneError naming ``what`` if the points are fewer than
    4, not finite, or (nearly) coplanar."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 4 or not np.all(np.isfinite(p)):
        raise SceneError(f"{what}: a hull needs at least 4 finite points (N, 3), got {len(p)}")
    p = np.unique(p, axis=0)
    scale = float(np.ptp(p, axis=0).max())
    eps = 1e-9 * max(scale, 1e-12) if scale > 0 else 0.0
    i0 = int(np.argmin(p[:, 0]))
    i1 = int(np.argmax(np.linalg.norm(p - p[i0], axis=1)))
    line = p[i1] - p[i0]
    i2 = int(np.argmax(np.linalg.norm(np.cross(p - p[i0], line), axis=1)))
    n0 = np.cross(line, p[i2] - p[i0])
    heights = (p - p[i0]) @ n0
    i3 = int(np.argmax(np.abs(heights)))
    if scale == 0.0 or abs(heights[i3]) <= 1e-9 * scale * np.linalg.norm(n0) or len({i0, i1, i2, i3}) < 4:
        raise SceneError(f"{what}: the points are coplanar or collinear; a hull needs volume")
    inside = p[[i0, i1, i2, i3]].mean(axis=0)
    # Quickhull (Barber, Dobkin, Huhdanpaa 1996): every point outside the hull belongs to the
    # outside set of one face it sees; a face's farthest point is added next, the faces it sees
    # are deleted, the horizon is fanned to it, and only the deleted faces' points are assigned
    # again, so points inside never come back. (Adding the points by distance from the centre,
    # the earlier loop, re-made most of a 35k-vertex skin mesh's faces: minutes per dm_control
    # dog.xml mesh, 0.3 s now.) Face planes live in growing arrays with an alive mask, so each
    # new point tests every live face at once.
    tris: list = []
    normals = np.zeros((64, 3))
    offsets = np.zeros(64)
    alive = np.zeros(64, bool)
    outside: list = []

    def add(a, b, c, pts):
        nonlocal normals, offsets, alive
        n, d = _plane(p, a, b, c)
        if n @ inside > d:  # orient outward
            a, b = b, a
            n, d = -n, -d
        f = len(tris)
        if f == len(alive):
            normals = np.concatenate([normals, np.zeros_like(normals)])
            offsets = np.concatenate([offsets, np.zeros_like(offsets)])
            alive = np.concatenate([alive, np.zeros_like(alive)])
        tris.append((a, b, c))
        normals[f], offsets[f], alive[f] = n, d, True
        dist = p[pts] @ n - d
        mine = dist > eps
        outside.append((pts[mine], dist[mine]))
        return pts[~mine]

    rest = np.setdiff1d(np.arange(len(p)), [i0, i1, i2, i3])
    for a, b, c in ((i0, i1, i2), (i0, i1, i3), (i0, i2, i3), (i1, i2, i3)):
        rest = add(a, b, c, rest)
    todo = [f for f in range(4) if len(outside[f][0])]
    while todo:
        f = todo.pop()
        if not alive[f] or not len(outside[f][0]):
            continue
        pts, dist = outside[f]
        k = int(pts[int(np.argmax(dist))])
        F = len(tris)
        visible = np.flatnonzero(alive[:F] & (normals[:F] @ p[k] - offsets[:F] > eps))
        edges = set()
        for v in visible:
            a, b, c = tris[v]
            edges.update(((a, b), (b, c), (c, a)))
        horizon = [(a, b) for a, b in edges if (b, a) not in edges]
        orphans = np.concatenate([outside[v][0] for v in visible])
        orphans = orphans[orphans != k]
        for v in visible:
            alive[v] = False
            outside[v] = (orphans[:0], dist[:0])
        for a, b in horizon:
            orphans = add(a, b, k, orphans)
            if len(outside[-1][0]):
                todo.append(len(tris) - 1)
    faces = [[*tris[f], normals[f], float(offsets[f])] for f in range(len(tris)) if alive[f]]
    # Merge coplanar triangles into polygons (each joins the first group on its plane; the
    # groups' planes as arrays: one test per triangle).
    groups: list = []
    tol = 1e-6 * max(scale, 1e-12)
    gn = np.zeros((len(faces), 3))
    gd = np.zeros(len(faces))
    for f in faces:
        ng = len(groups)
        match = np.flatnonzero((gn[:ng] @ f[3] > 1.0 - 1e-6) & (np.abs(gd[:ng] - f[4]) <= tol))
        if len(match):
            groups[int(match[0])][2].update(f[:3])
        else:
            gn[ng], gd[ng] = f[3], f[4]
            groups.append([f[3], f[4], set(f[:3])])
    used = sorted({v for g in groups for v in g[2]})
    index = {v: i for i, v in enumerate(used)}
    out_faces, planes = [], []
    for n, d, verts in groups:
        vs = sorted(verts)
        c = p[vs].mean(axis=0)
        u = p[vs[0]] - c
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        ang = np.arctan2((p[vs] - c) @ w, (p[vs] - c) @ u)
        loop = [index[vs[i]] for i in np.argsort(ang)]
        if len(loop) > MAX_FACE_VERTICES:
            loop = [loop[i] for i in np.linspace(0, len(loop), MAX_FACE_VERTICES, endpoint=False).astype(int)]
        out_faces.append(loop)
        planes.append(np.concatenate([n, [d]]))
    return Hull(vertices=p[used], faces=out_faces, planes=np.array(planes))

"""Convex hulls on the host: a point cloud becomes the vertices and the polygonal faces that the
hull contact routines use (support points, reference faces to clip against).

``convex_hull`` is incremental (Clarkson-Shor style): start from a tetrahedron of extreme
points, add each outside point by deleting the faces it sees and fanning the horizon to it.
O(N F), fine for the few hundred points of a collision mesh. Coplanar triangles are merged into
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
    n = np.cross(p[b] - p[a], p[c] - p[a])
    ln = np.linalg.norm(n)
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
    faces = []

    def add(a, b, c):
        n, d = _plane(p, a, b, c)
        if n @ inside > d:  # orient outward
            a, b = b, a
            n, d = -n, -d
        faces.append([a, b, c, n, d])

    for a, b, c in ((i0, i1, i2), (i0, i1, i3), (i0, i2, i3), (i1, i2, i3)):
        add(a, b, c)
    for k in np.argsort(-np.linalg.norm(p - inside, axis=1)):
        if k in (i0, i1, i2, i3):
            continue
        visible = [f for f in faces if f[3] @ p[k] - f[4] > eps]
        if not visible:
            continue
        edges = set()
        for f in visible:
            edges.update(((f[0], f[1]), (f[1], f[2]), (f[2], f[0])))
        horizon = [(a, b) for a, b in edges if (b, a) not in edges]
        faces = [f for f in faces if not any(f is v for v in visible)]
        for a, b in horizon:
            n, d = _plane(p, a, b, int(k))
            faces.append([a, b, int(k), n, d])
    # Merge coplanar triangles into polygons.
    groups: list = []
    for f in faces:
        for g in groups:
            if g[0] @ f[3] > 1.0 - 1e-6 and abs(g[1] - f[4]) <= 1e-6 * max(scale, 1e-12):
                g[2].update(f[:3])
                break
        else:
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

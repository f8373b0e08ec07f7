"""warpphys.hull.convex_hull (quickhull) against MuJoCo's own convex hull (qhull, compiled into
``mesh_graph`` for a mesh a collision geom uses) on the same vertices, and the hull's defining
properties checked by brute force.

A hull is unique as a set of extreme points, so on a point cloud in general position (random
points on and inside a sphere, no four coplanar) the vertex sets agree exactly, and every face is
a triangle (F = 2 V - 4); a cube's coplanar triangles merge into its 6 quads.
"""

import mujoco
import numpy as np

from warpphys.hull import convex_hull


def mujoco_hull(points):
    """(compiled vertices (N, 3), MuJoCo's hull vertex ids, hull face count) of a mesh of
    ``points`` used by a colliding geom (MuJoCo then stores the hull in mesh_graph)."""
    verts = " ".join(f"{v:.9f}" for v in np.asarray(points).ravel())
    m = mujoco.MjModel.from_xml_string(
        f'<mujoco><asset><mesh name="m" vertex="{verts}"/></asset><worldbody><body><freejoint/>'
        '<geom type="mesh" mesh="m"/></body></worldbody></mujoco>')
    g = m.mesh_graph[m.mesh_graphadr[0]:]
    nv, nf = int(g[0]), int(g[1])
    ids = g[2 + nv:2 + 2 * nv]
    return m.mesh_vert[m.mesh_vertadr[0]:m.mesh_vertadr[0] + m.mesh_vertnum[0]].astype(np.float64), ids, nf


def test_random_cloud_matches_mujoco_hull():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(300, 3))
    # 120 points on the unit sphere (all extreme) and 180 inside it.
    pts = np.concatenate([d[:120] / np.linalg.norm(d[:120], axis=1, keepdims=True),
                          0.9 * d[120:] / np.linalg.norm(d[120:], axis=1, keepdims=True) * rng.random((180, 1))])
    verts, ids, nf = mujoco_hull(pts)
    h = convex_hull(verts)
    ours = {tuple(v) for v in h.vertices}
    theirs = {tuple(v) for v in verts[ids]}
    assert ours == theirs and len(ours) == 120, (len(ours), len(theirs))
    assert len(h.faces) == nf == 2 * len(ours) - 4 and all(len(f) == 3 for f in h.faces)
    # Every input point lies on or below every face plane; each face's vertices lie on it.
    n, off = h.planes[:, :3], h.planes[:, 3]
    assert (verts @ n.T - off <= 1e-9).all()
    for loop, plane in zip(h.faces, h.planes):
        assert np.abs(h.vertices[loop] @ plane[:3] - plane[3]).max() < 1e-12
        # counter-clockwise about the outward normal
        a, b, c = h.vertices[loop[:3]]
        assert np.cross(b - a, c - a) @ plane[:3] > 0


def test_cube_with_inner_and_face_points_merges_to_quads():
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * [0.3, 0.2, 0.1]
    rng = np.random.default_rng(0)
    face_pts = rng.uniform(-1, 1, (40, 3)) * [0.3, 0.2, 0.1]
    face_pts[np.arange(40), rng.integers(0, 3, 40)] = 0.0  # on a mid plane: inside
    face_pts[:10, 0] = 0.3  # on the +x face: not extreme
    h = convex_hull(np.concatenate([face_pts, corners]))
    assert {tuple(v) for v in h.vertices} == {tuple(v) for v in corners}
    assert len(h.faces) == 6 and all(len(f) == 4 for f in h.faces)

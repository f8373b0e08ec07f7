"""Collision shapes on the host: validation and the static candidate-pair list.

Shapes attach to a body (or the world, -1) with a local pose. Two shapes are a candidate pair
when they may ever touch: not on one rigid group (the same body, bodies joined by fixed joints,
or two static bodies), not parent and child (MuJoCo's filterparent; the world excepted), not
excluded, and (type_a & affinity_b) or (type_b & affinity_a) is nonzero (MuJoCo's contype /
conaffinity). Explicit pairs are added whatever the filters say. Pairs are stored with the shape
of the lower ShapeType first, so a pair type (a <= b) names one narrow-phase routine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SceneError
from .types import ShapeType

# Size entries each type uses [m]: sphere (radius), capsule / cylinder (radius, half length along
# the local z axis), box (half extents), plane (none: the local z axis is its normal), hull (none:
# its vertices are given), ellipsoid (semi-axes along the local x, y, z axes).
SIZE_COUNT = {ShapeType.PLANE: 0, ShapeType.SPHERE: 1, ShapeType.CAPSULE: 2, ShapeType.CYLINDER: 2,
              ShapeType.BOX: 3, ShapeType.HULL: 0, ShapeType.ELLIPSOID: 3}


@dataclass
class Shape:
    name: str
    type: ShapeType
    body: int  # -1: the world
    pos: np.ndarray  # (3,) in the body frame [m]
    quat: np.ndarray  # (4,) x, y, z, w
    size: np.ndarray  # (3,) see SIZE_COUNT
    friction: float  # Coulomb coefficient
    restitution: float
    collision_type: int  # bit set (MuJoCo contype)
    collision_affinity: int  # bit set (MuJoCo conaffinity)
    vertices: np.ndarray | None = None  # (N, 3) hull points in the shape frame [m]


def shape_radius(shape: Shape) -> float:
    """Radius [m] of a sphere about the shape origin that holds the shape; -1 for a plane."""
    t, size = shape.type, shape.size
    if t == ShapeType.PLANE:
        return -1.0
    if t == ShapeType.SPHERE:
        return float(size[0])
    if t in (ShapeType.CAPSULE, ShapeType.CYLINDER):
        return float(size[0] + size[1]) if t == ShapeType.CAPSULE else float(np.hypot(size[0], size[1]))
    if t == ShapeType.BOX:
        return float(np.linalg.norm(size))
    if t == ShapeType.ELLIPSOID:
        return float(np.max(size))  # the longest semi-axis
    return float(np.linalg.norm(shape.vertices, axis=1).max())


def check_shape(shape: Shape, body_static: bool) -> None:
    what = f"shape {shape.name!r}"
    n = SIZE_COUNT[shape.type]
    if not np.all(np.isfinite(shape.size)) or np.any(shape.size[:n] <= 0.0):
        raise SceneError(f"{what}: {shape.type.name.lower()} needs {n} positive size value(s), got "
                         f"{shape.size[:n].tolist()}")
    if shape.type == ShapeType.PLANE and not body_static:
        raise SceneError(f"{what}: planes are infinite and must be static (world or static body)")
    if shape.type == ShapeType.HULL:
        v = shape.vertices
        if v is None or v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
            raise SceneError(f"{what}: a hull needs at least 4 finite vertices (N, 3)")
    if not (np.isfinite(shape.friction) and shape.friction >= 0.0):
        raise SceneError(f"{what}: friction must be finite and >= 0, got {shape.friction}")
    if not (np.isfinite(shape.restitution) and 0.0 <= shape.restitution <= 1.0):
        raise SceneError(f"{what}: restitution must lie in [0, 1], got {shape.restitution}")


def rigid_groups(body_count: int, static: np.ndarray, fixed_joints: list) -> np.ndarray:
    """(B,) group id per body: bodies joined by fixed joints share one; all static bodies and the
    world share group -1."""
    group = np.arange(body_count)
    group[static] = -1

    def find(b):
        while b >= 0 and group[b] != b:
            b = group[b]
        return b

    for parent, child in fixed_joints:
        a, c = find(parent) if parent >= 0 else -1, find(child)
        if a != c:
            if c == -1:
                a, c = c, a
            group[c] = a
    return np.array([find(b) for b in range(body_count)], dtype=np.int64)


def candidate_pairs(shapes: list, parent_of: np.ndarray, groups: np.ndarray, exclusions: set,
                    explicit: list, filter_parent: bool = True) -> np.ndarray:
    """(P, 2) shape index pairs, lower ShapeType first, sorted by pair type then index.

    ``parent_of``: (B,) parent body of each body (-1 world); ``groups``: rigid_groups();
    ``exclusions``: frozensets of two body indices (-1 world); ``explicit``: (i, j) shape pairs.
    """

    def group_of(body):
        return -1 if body < 0 else int(groups[body])

    def group_parent(g):
        # The parent group of a rigid group: the group of its root body's parent.
        if g < 0:
            return None
        root = g
        return group_of(int(parent_of[root]))

    out = set()
    for i, a in enumerate(shapes):
        for j in range(i + 1, len(shapes)):
            b = shapes[j]
            ga, gb = group_of(a.body), group_of(b.body)
            if ga == gb:
                continue
            if filter_parent and ga >= 0 and gb >= 0 and (group_parent(ga) == gb or group_parent(gb) == ga):
                continue
            if frozenset((a.body, b.body)) in exclusions:
                continue
            if not ((a.collision_type & b.collision_affinity) or (b.collision_type & a.collision_affinity)):
                continue
            out.add((i, j))
    out.update((min(i, j), max(i, j)) for i, j in explicit)
    pairs = [(i, j) if shapes[i].type <= shapes[j].type else (j, i) for i, j in out]
    pairs.sort(key=lambda p: (int(shapes[p[0]].type), int(shapes[p[1]].type), p))
    return np.array(pairs, dtype=np.int32).reshape(-1, 2)


def pair_types(shapes: list, pairs: np.ndarray) -> dict:
    """{(ShapeType a, ShapeType b): count} of the candidate pairs."""
    out: dict = {}
    for i, j in pairs:
        key = (shapes[i].type, shapes[j].type)
        out[key] = out.get(key, 0) + 1
    return out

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
              ShapeType.BOX: 3, ShapeType.HULL: 0, ShapeType.ELLIPSOID: 3, ShapeType.HFIELD: 3}
# Heightfield: (half extent x, half extent y, elevation of data 1); its grid is Shape.heights.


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
    margin: float = 0.0  # [m] contact surface this far outside the shape (MJCF geom margin)
    heights: np.ndarray | None = None  # (nrow, ncol) heightfield data in [0, 1] (MuJoCo's layout)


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
    if t == ShapeType.HFIELD:
        return float(np.linalg.norm(size))  # corners of the grid at full elevation
    return float(np.linalg.norm(shape.vertices, axis=1).max())


def check_shape(shape: Shape, body_static: bool) -> None:
    what = f"shape {shape.name!r}"
    n = SIZE_COUNT[shape.type]
    if not np.all(np.isfinite(shape.size)) or np.any(shape.size[:n] <= 0.0):
        raise SceneError(f"{what}: {shape.type.name.lower()} needs {n} positive size value(s), got "
                         f"{shape.size[:n].tolist()}")
    if shape.type == ShapeType.PLANE and not body_static:
        raise SceneError(f"{what}: planes are infinite and must be static (world or static body)")
    if shape.type == ShapeType.HFIELD and not body_static:
        raise SceneError(f"{what}: heightfields must be static (world or static body); supported on"
                         " moving bodies: sphere, capsule, cylinder, box, hull, ellipsoid")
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


def _bit_sets(values: list) -> np.ndarray:
    """(S,) int64 bit sets; an object array of Python ints where one needs more than 64 bits (the
    Python API takes any int), so the bit tests below stay exact."""
    try:
        return np.array(values, dtype=np.int64)
    except OverflowError:
        return np.array(values, dtype=object)


# Rows of the shape-pair triangle filtered at a time: about 4M pair slots per block keeps the
# temporaries of a large scene near 100 MB while a 1,000-shape scene is one block.
_BLOCK_PAIRS = 1 << 22


def candidate_pairs(shapes: list, parent_of: np.ndarray, groups: np.ndarray, exclusions: set,
                    explicit: list, filter_parent: bool = True) -> np.ndarray:
    """(P, 2) shape index pairs, lower ShapeType first, sorted by pair type then index.

    ``parent_of``: (B,) parent body of each body (-1 world); ``groups``: rigid_groups();
    ``exclusions``: frozensets of two body indices (-1 world); ``explicit``: (i, j) shape pairs.
    The filters run on numpy arrays, a block of rows of the (S, S) pair triangle at a time.
    """
    S = len(shapes)
    body = np.array([s.body for s in shapes], dtype=np.int64).reshape(S)
    stype = np.array([int(s.type) for s in shapes], dtype=np.int64).reshape(S)
    ctype = _bit_sets([s.collision_type for s in shapes])
    caff = _bit_sets([s.collision_affinity for s in shapes])
    groups = np.asarray(groups, dtype=np.int64).reshape(-1)
    parent_of = np.asarray(parent_of, dtype=np.int64).reshape(-1)

    def group_of(b: np.ndarray) -> np.ndarray:
        out = np.full(b.shape, -1, dtype=np.int64)
        out[b >= 0] = groups[b[b >= 0]]
        return out

    gs = group_of(body)  # (S,) rigid group of each shape's body (-1: world or static)
    # Parent group of each shape's group (the group of the group root's parent); -2 where the
    # shape's group is the world's, which never equals a body group.
    gp = np.full(S, -2, dtype=np.int64)
    gp[gs >= 0] = group_of(parent_of[gs[gs >= 0]])

    # Exclusions as sorted keys of unordered body pairs. A one-body set names shapes of one body,
    # which the rigid-group test already drops.
    ex = np.array([sorted(e) for e in exclusions if len(e) == 2], dtype=np.int64).reshape(-1, 2)
    lo = int(min(body.min(initial=-1), ex.min(initial=-1)))
    span = int(max(body.max(initial=-1), ex.max(initial=-1))) - lo + 1
    ex_keys = np.unique((ex[:, 0] - lo) * span + (ex[:, 1] - lo))

    keys = []
    rows = max(1, _BLOCK_PAIRS // max(S, 1))
    col = np.arange(S)
    for i0 in range(0, S, rows):
        i1 = min(S, i0 + rows)
        r = np.arange(i0, i1)[:, None]
        keep = col[None, :] > r
        ga, gb = gs[i0:i1, None], gs[None, :]
        keep &= ga != gb
        if filter_parent:
            pa, pb = gp[i0:i1, None], gp[None, :]
            keep &= ~((ga >= 0) & (gb >= 0) & ((pa == gb) | (pb == ga)))
        bits = (ctype[i0:i1, None] & caff[None, :]) | (ctype[None, :] & caff[i0:i1, None])
        keep &= bits != 0
        i, j = np.nonzero(keep)
        i += i0
        if len(ex_keys):
            ba, bb = body[i], body[j]
            k = (np.minimum(ba, bb) - lo) * span + (np.maximum(ba, bb) - lo)
            at = np.minimum(np.searchsorted(ex_keys, k), len(ex_keys) - 1)
            hit = ex_keys[at] == k
            i, j = i[~hit], j[~hit]
        keys.append(i * S + j)
    ij = np.array(explicit, dtype=np.int64).reshape(-1, 2)
    bad = np.nonzero(((ij < 0) | (ij >= S)).any(axis=1))[0]
    if len(bad):
        raise SceneError(f"explicit contact pair {tuple(int(x) for x in ij[bad[0]])}: shape indices "
                         f"must lie in [0, {S}) (the scene has {S} shapes)")
    # Each block's keys come sorted and unique (row-major nonzero), so only the explicit pairs
    # the filters did not already keep are added.
    keys = np.concatenate(keys) if keys else np.zeros(0, dtype=np.int64)
    extra = np.unique(ij.min(axis=1) * S + ij.max(axis=1))
    if len(keys) and len(extra):
        at = np.minimum(np.searchsorted(keys, extra), len(keys) - 1)
        extra = extra[keys[at] != extra]
    keys = np.concatenate([keys, extra])
    a, b = keys // S, keys % S
    swap = stype[a] > stype[b]
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    order = np.lexsort((b, a, stype[b], stype[a]))
    return np.stack([a[order], b[order]], axis=1).astype(np.int32).reshape(-1, 2)


def pair_types(shapes: list, pairs: np.ndarray) -> dict:
    """{(ShapeType a, ShapeType b): count} of the candidate pairs ``pairs`` (P, 2), in the order
    each pair type first appears."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if len(pairs) == 0:
        return {}
    stype = np.array([int(s.type) for s in shapes], dtype=np.int64)
    n = int(stype.max()) + 1
    code = stype[pairs[:, 0]] * n + stype[pairs[:, 1]]
    counts = np.bincount(code, minlength=n * n)
    first = sorted((int(np.argmax(code == c)), int(counts[c])) for c in np.flatnonzero(counts))
    out: dict = {}
    for f, c in first:
        i, j = pairs[f]
        out[(shapes[i].type, shapes[j].type)] = c
    return out

"""Heightfield data on the host: the grids of HFIELD shapes, uploaded to the device and
replaceable between steps (the terrain of dm_control's quadruped is zero in its file and filled
at run time).

A heightfield shape (``ShapeType.HFIELD``) has size (sx, sy, sz) [m] and an (nrow, ncol) grid of
elevations in [0, 1] in MuJoCo's layout (``mjModel.hfield_data``): vertex (r, c) lies at
x = -sx + 2 sx c / (ncol - 1), y = -sy + 2 sy r / (nrow - 1), z = sz data[r, c] in the shape's
frame. All worlds share one grid per shape (a 201 x 201 terrain is 160 kB; per world it would
be 660 MB at 4096 worlds). Collision: kernels/heightfield.py.

    model, mjm = wpp.load_mjcf("quadruped.xml")
    model.set_heightfield("terrain", heights)          # (nrow, ncol) in [0, 1]
    warpphys.heightfield.sync_from_mjmodel(model, mjm)  # or: copy mjm.hfield_data as MuJoCo has it
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import SceneError
from .types import ShapeType


def check_heights(what: str, data, shape: tuple | None = None) -> np.ndarray:
    """``data`` as a float32 (nrow, ncol) grid; SceneError naming ``what`` unless it is finite, in
    [0, 1] (MuJoCo's normalized elevations: height = sz * data), at least 2 x 2, and (when given)
    of ``shape``."""
    a = np.asarray(data, dtype=np.float64)
    if shape is not None and a.shape != tuple(shape):
        if a.size == int(np.prod(shape)) and a.ndim == 1:
            a = a.reshape(shape)  # MuJoCo's flat hfield_data slice
        else:
            raise SceneError(f"{what}: heightfield data has shape {a.shape}, the grid is {tuple(shape)} (nrow, ncol)")
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 2:
        raise SceneError(f"{what}: heightfield data must be an (nrow, ncol) grid with nrow, ncol >= 2, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{what}: heightfield data has non-finite values")
    lo, hi = float(a.min()), float(a.max())
    if lo < 0.0 or hi > 1.0:
        raise SceneError(f"{what}: heightfield data must lie in [0, 1] (MuJoCo's normalized elevation; the"
                         f" height is size z times it), got [{lo:g}, {hi:g}]")
    return a.astype(np.float32)


def attach(model) -> None:
    """Upload the grids of the model's HFIELD shapes (``Shape.heights``) into ``model.arrays``
    (hfield_start, hfield_rows, hfield_cols, hfield_data). Runs when a model is loaded, before a
    solver is made (solvers share these arrays; set_heightfield updates them in place)."""
    S = len(model.shapes)
    start = np.full(S, -1, np.int32)
    rows = np.zeros(S, np.int32)
    cols = np.zeros(S, np.int32)
    chunks = []
    n = 0
    for k, sh in enumerate(model.shapes):
        if sh.type != ShapeType.HFIELD:
            continue
        h = check_heights(f"{model.source}: shape {sh.name!r}", sh.heights if sh.heights is not None else
                          np.zeros((0, 0)))
        start[k], rows[k], cols[k] = n, h.shape[0], h.shape[1]
        chunks.append(h.reshape(-1))
        n += h.size
    a, dev = model.arrays, model.device
    a.hfield_start = wp.array(start, dtype=int, device=dev)
    a.hfield_rows = wp.array(rows, dtype=int, device=dev)
    a.hfield_cols = wp.array(cols, dtype=int, device=dev)
    data = np.concatenate(chunks) if chunks else np.zeros(1, np.float32)
    a.hfield_data = wp.array(data, dtype=float, device=dev)


def shape_index(model, shape) -> int:
    """Index of HFIELD shape ``shape`` (index or name); SceneError naming the heightfields."""
    names = [s.name for s in model.shapes if s.type == ShapeType.HFIELD]
    k = None
    if isinstance(shape, str):
        k = next((i for i, s in enumerate(model.shapes) if s.name == shape), None)
    elif 0 <= int(shape) < len(model.shapes):
        k = int(shape)
    if k is None or model.shapes[k].type != ShapeType.HFIELD:
        raise SceneError(f"{model.source}: {shape!r} is not a heightfield shape; heightfields: {names or 'none'}")
    return k


def set_heightfield(model, shape, data) -> None:
    """Replace the grid of heightfield ``shape`` (index or name) with ``data`` (nrow, ncol) in
    [0, 1] (flat MuJoCo order accepted), in every world. A copy into the device array the
    solvers read, so it holds from the next step on (captured graphs included); not allowed
    while a step runs."""
    k = shape_index(model, shape)
    a = model.arrays
    nrow, ncol = int(a.hfield_rows.numpy()[k]), int(a.hfield_cols.numpy()[k])
    h = check_heights(f"{model.source}: shape {model.shapes[k].name!r}", data, (nrow, ncol))
    model.shapes[k].heights = h
    start = int(a.hfield_start.numpy()[k])
    src = wp.array(h.reshape(-1), dtype=float, device=model.device)
    wp.copy(a.hfield_data, src, dest_offset=start, src_offset=0, count=h.size)


def sync_from_mjmodel(model, mjm) -> None:
    """Copy every heightfield grid from ``mjm.hfield_data`` (the compiled MuJoCo model, e.g. after
    dm_control's task filled it), so both engines step the same terrain."""
    for k, sh in enumerate(model.shapes):
        hid = getattr(sh, "hfield_id", None)
        if sh.type == ShapeType.HFIELD and hid is not None:
            adr, nr, nc = int(mjm.hfield_adr[hid]), int(mjm.hfield_nrow[hid]), int(mjm.hfield_ncol[hid])
            set_heightfield(model, k, np.asarray(mjm.hfield_data[adr:adr + nr * nc]).reshape(nr, nc))

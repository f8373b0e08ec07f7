"""warpphys: a batched rigid-body physics engine in NVIDIA Warp."""

from .builder import Builder
from .errors import SceneError, SimulationError, WarpphysError
from .solver import Solver, SolverConfig
from .types import BroadPhase, Control, FrictionCombine, JointType, Model, ShapeType, SolverType, State

__all__ = [
    "BroadPhase", "Builder", "Control", "FrictionCombine", "JointType", "Model", "SceneError", "SimulationError", "Solver",
    "ShapeType", "SolverConfig", "SolverType", "State", "WarpphysError", "load_mjcf", "load_usd",
]


def load_mjcf(*args, **kwargs):
    """See ``warpphys.mjcf.load_mjcf`` (imported lazily: it needs the mujoco package)."""
    from .mjcf import load_mjcf as _load

    return _load(*args, **kwargs)


def load_usd(*args, **kwargs):
    """See ``warpphys.usd.load_usd``: (model, ConformanceReport) (imported lazily: it needs
    usd-core's pxr)."""
    from .usd import load_usd as _load

    return _load(*args, **kwargs)

"""Errors raised for bad input. Each message names the file, element or attribute and the value."""


class WarpphysError(Exception):
    """Base class of every error warpphys raises on purpose."""


class SceneError(WarpphysError, ValueError):
    """A scene (builder input, MJCF or USD file) that warpphys cannot simulate as given."""


class SimulationError(WarpphysError, RuntimeError):
    """A simulation that went wrong at run time (non-finite state, buffer overflow)."""

"""Device-visible integer codes. The host enums in ``warpphys.types`` use the same values."""

import warp as wp

# Joint types (values match warpphys.types.JointType).
JOINT_FREE = wp.constant(0)
JOINT_BALL = wp.constant(1)
JOINT_SLIDE = wp.constant(2)
JOINT_HINGE = wp.constant(3)
JOINT_FIXED = wp.constant(4)

# Solver sweeps (values match warpphys.types.SolverType).
SOLVER_JACOBI = 0
SOLVER_COLORED_GS = 1
SOLVER_PGS = 2

# Equality rows of a joint type (solved as one block); limit and drive rows come on top.
JOINT_BASE_ROWS = {0: 0, 1: 3, 2: 5, 3: 5, 4: 6}

# Joint types with one scalar degree of freedom (limit, drive and joint force apply to it).
SCALAR_JOINTS = (2, 3)

# A world index with this flag value set in `world_flags` produced a non-finite state.
FLAG_NONFINITE = wp.constant(1)

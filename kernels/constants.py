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

# Rows a joint type contributes before its optional limit and drive rows.
JOINT_BASE_ROWS = {0: 0, 1: 3, 2: 5, 3: 5, 4: 6}

# Joint types with one scalar degree of freedom (limit, drive and joint force apply to it).
SCALAR_JOINTS = (2, 3)

# A world index with this flag value set in `world_flags` produced a non-finite state.
FLAG_NONFINITE = wp.constant(1)

# Hinge and slide both have 5 equality rows; their limit and drive rows follow at this offset.
SCALAR_BASE_ROWS = wp.constant(5)
assert all(JOINT_BASE_ROWS[t] == 5 for t in SCALAR_JOINTS)

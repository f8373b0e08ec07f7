"""Device-visible integer codes. The host enums in ``warpphys.types`` use the same values."""

import warp as wp

# Joint types (values match warpphys.types.JointType).
JOINT_FREE = wp.constant(0)
JOINT_BALL = wp.constant(1)
JOINT_SLIDE = wp.constant(2)
JOINT_HINGE = wp.constant(3)
JOINT_FIXED = wp.constant(4)

# Shape types (values match warpphys.types.ShapeType; a pair is ordered lower type first). New
# types are appended, so existing codes (and the pair order of existing scenes) never change.
SHAPE_PLANE, SHAPE_SPHERE, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_BOX, SHAPE_HULL = 0, 1, 2, 3, 4, 5
SHAPE_ELLIPSOID = 6

# MuJoCo's mjtDisableBit / mjtEnableBit values (Model.mj_disable_flags / mj_enable_flags hold
# these masks; tests/test_flags.py checks them against the installed mujoco).
MJ_DSBL_CONSTRAINT, MJ_DSBL_EQUALITY, MJ_DSBL_FRICTIONLOSS, MJ_DSBL_LIMIT = 1, 2, 4, 8
MJ_DSBL_CONTACT, MJ_DSBL_SPRING, MJ_DSBL_DAMPER, MJ_DSBL_GRAVITY = 16, 32, 64, 128
MJ_DSBL_CLAMPCTRL, MJ_DSBL_WARMSTART, MJ_DSBL_FILTERPARENT, MJ_DSBL_ACTUATION = 256, 512, 1024, 2048

# Solver sweeps (values match warpphys.types.SolverType).
SOLVER_JACOBI = 0
SOLVER_COLORED_GS = 1
SOLVER_PGS = 2
SOLVER_REDUCED = 3

# Equality rows of a joint type (solved as one block); limit and drive rows come on top.
JOINT_BASE_ROWS = {0: 0, 1: 3, 2: 5, 3: 5, 4: 6}

# Joint types with one scalar degree of freedom (limit, drive and joint force apply to it).
SCALAR_JOINTS = (2, 3)

# Bits of `world_flags`: the world produced a non-finite state; it wanted more contacts or more
# broad-phase pairs than its buffers hold (the extra ones were dropped, see the demand arrays).
FLAG_NONFINITE = wp.constant(1)
FLAG_CONTACT_OVERFLOW = wp.constant(2)
FLAG_PAIR_OVERFLOW = wp.constant(4)

# Broad phase (values match warpphys.types.BroadPhase; AUTO is resolved on the host).
BROAD_ALL_PAIRS = 1
BROAD_SAP = 2

# A contact's key is pair id * KEY_SLOTS + feature (slot of the pair's routine, < KEY_SLOTS).
KEY_SLOTS = wp.constant(16)

# Contact colors of the colored Gauss-Seidel sweep (bits of an int); a contact finding every
# color taken by its bodies goes to the last one.
MAX_CONTACT_COLORS = wp.constant(31)

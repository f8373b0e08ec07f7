"""Device-visible integer codes. The host enums in ``warpphys.types`` use the same values."""

import pathlib
import zlib

import warp as wp

# A digest of this package's source (every kernels/*.py), for functions whose Warp module hash
# misses some callee (kernels/narrow_phase.py make_pair_routine): an edit rebuilds them.
SOURCE_DIGEST = zlib.crc32(b"".join(p.read_bytes() for p in sorted(pathlib.Path(__file__).parent.glob("*.py")))) & 0x7FFFFFFF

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


# Stages of the reduced step kernels (kernels/reduced_step.py, reduced_lanes.py), for the per-stage
# timing (bench/lanes.py --stages): a launch with stop = k runs every step's stages numbered <= k
# (forward kinematics and tree motion always); the solver passes RSTAGE_ALL.
RSTAGE_CONTACTS = wp.constant(1)  # broad and narrow phase (in lanes: the contact slots)
RSTAGE_DYNAMICS = wp.constant(2)  # mass matrix, bias, tendons, applied / fluid forces, factor, free motion
RSTAGE_ROWS = wp.constant(3)  # limit, friction, tendon, equality and contact rows in joint space
RSTAGE_WARM_START = wp.constant(4)
RSTAGE_SWEEPS = wp.constant(5)
RSTAGE_INTEGRATE = wp.constant(6)  # implicit damping, joint integration, activations, checks, warm-start keep
RSTAGE_ALL = 6

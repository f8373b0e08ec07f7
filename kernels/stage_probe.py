"""Stage-truncated runs of the fused maximal step kernel (kernels/step.py), for the per-stage
timing of ``warpphys bench --suite stages``.

The step kernel guards each stage with its *runtime* ``stop`` argument (the solver passes
STAGE_ALL): a launch with ``stop = k`` runs the stages numbered <= k of every step and skips the
rest; ``make_probe_kernel`` is ``make_step_kernel`` and the kernel's ``numbered_stages`` lists
the (number, name) of the stages it contains. Timing the launches with stop = each
stage's number in turn gives the cost of each stage as the difference of consecutive prefixes.

Why runtime truncation rather than one compiled kernel per prefix or in-kernel counters: one
compile per scene and sweep (a contact step kernel takes 10-20 s to build on this 2-core CPU, a
kernel per prefix would be ~10 of them), no clock intrinsic is available to a Warp kernel on the
CPU, and the branch is one integer compare per stage per step. With ``stop = STAGE_ALL`` a
probe launch is the solver's own launch (tests/test_bench_suite.py checks bitwise equality).

A prefix without ``integrate positions`` leaves the poses unchanged, so every step of such a
launch repeats the same work on the same state; the suite therefore times from a state the real
solver has already stepped into (contacts present), and keeps launches short.

The stage numbers follow the step order; the narrow phase includes ``finish_contacts`` (and with
it colored GS's contact coloring, which the production kernel runs inside that call).
"""

from .step import (STAGE_AABBS, STAGE_ALL, STAGE_BROAD, STAGE_INTEGRATE_POSITION, STAGE_INTEGRATE_VELOCITY,
                   STAGE_JOINT_FORCES, STAGE_JOINT_ROWS, STAGE_KEEP_CONTACTS, STAGE_LOAD, STAGE_NARROW,
                   STAGE_PLANE_PAIRS, STAGE_STORE, STAGE_SWEEPS, STAGE_WARM_START, make_step_kernel)

__all__ = ["STAGE_ALL", "STAGE_GROUP", "make_probe_kernel"]

# The five groups (broad phase, narrow phase, row preparation, sweeps, integration) and
# the stages in each; "load" (copying poses in and the per-step body set-up) goes with the rows.
STAGE_GROUP = {
    STAGE_LOAD: "row preparation", STAGE_JOINT_ROWS: "row preparation", STAGE_AABBS: "broad phase",
    STAGE_PLANE_PAIRS: "broad phase", STAGE_BROAD: "broad phase", STAGE_NARROW: "narrow phase",
    STAGE_INTEGRATE_VELOCITY: "integration", STAGE_JOINT_FORCES: "integration", STAGE_WARM_START: "sweeps",
    STAGE_SWEEPS: "sweeps", STAGE_INTEGRATE_POSITION: "integration", STAGE_KEEP_CONTACTS: "integration",
    STAGE_STORE: "integration",
}

# The solver's own step kernel (same specialization arguments): its ``stop`` argument truncates.
make_probe_kernel = make_step_kernel

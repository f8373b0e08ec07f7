"""Array bundles passed to the step kernel, so signatures stay short (one struct per role).

Shapes use W = world count, B = bodies per world, J = joints per world, R = joint scalar rows
(limits, drives) per world, S = shapes, P = candidate shape pairs, C = contact capacity per
world, Q = broad-phase pair capacity per world. A "constraint id" c < J names the equality block
of joint c, c >= J the scalar row c - J. Contact k of a world owns the scalar rows R + 3 k
(normal), R + 3 k + 1 and R + 3 k + 2 (friction).
"""

import warp as wp

from .blocks import Block
from .rows import Row


vec5 = wp.types.vector(length=5, dtype=float)
vec9 = wp.types.vector(length=9, dtype=float)  # a muscle's gainprm / biasprm (kernels/muscle.py)


@wp.struct
class ModelArrays:
    # Per-world body parameters (W, B).
    body_inv_mass: wp.array2d(dtype=float)  # [1/kg], 0 for a body welded to the world
    body_inertia: wp.array2d(dtype=wp.mat33)  # body frame, about the COM [kg m^2]
    body_inv_inertia: wp.array2d(dtype=wp.mat33)  # inverse of body_inertia, 0 when static
    body_com: wp.array2d(dtype=wp.vec3)  # COM in the body frame [m]
    gravity: wp.array(dtype=wp.vec3)  # (W,) [m/s^2]
    # Joint topology, shared by all worlds (J,).
    joint_type: wp.array(dtype=int)
    joint_parent: wp.array(dtype=int)  # -1 is the world
    joint_child: wp.array(dtype=int)
    joint_X_p: wp.array(dtype=wp.transform)  # joint frame in the parent body frame
    joint_X_c: wp.array(dtype=wp.transform)  # joint frame in the child body frame
    joint_axis: wp.array(dtype=wp.vec3)  # unit axis in the joint frame (hinge, slide)
    joint_limited: wp.array(dtype=int)
    joint_lower: wp.array(dtype=float)  # [rad or m], relative to the reference pose
    joint_upper: wp.array(dtype=float)
    joint_drive: wp.array(dtype=int)  # 1 when the joint owns a drive row
    joint_row_start: wp.array(dtype=int)  # first scalar row (limit, then drive) of the joint
    # Per-world joint parameters (W, J).
    joint_stiffness: wp.array2d(dtype=float)  # passive spring [N m/rad or N/m]
    joint_spring_ref: wp.array2d(dtype=float)  # spring rest position [rad or m]
    joint_damping: wp.array2d(dtype=float)  # [N m s/rad or N s/m]
    joint_armature: wp.array2d(dtype=float)  # added inertia of the DOF [kg m^2 or kg]
    joint_target_ke: wp.array2d(dtype=float)  # PD drive stiffness toward Control.joint_target_q
    joint_target_kd: wp.array2d(dtype=float)  # PD drive damping toward Control.joint_target_qd
    # Collision shapes (S,) and candidate pairs (P,), shared by all worlds.
    shape_type: wp.array(dtype=int)  # ShapeType value
    shape_body: wp.array(dtype=int)  # -1: the world
    shape_X: wp.array(dtype=wp.transform)  # shape frame in the body frame
    shape_size: wp.array(dtype=wp.vec3)  # [m], see warpphys.shapes.SIZE_COUNT
    shape_friction: wp.array(dtype=float)
    shape_restitution: wp.array(dtype=float)
    shape_inflate: wp.array(dtype=float)  # (S,) [m] contact surface this far outside the shape
    # (MJCF geom margin - gap): a pair's contact rows hold it at the sum, as MuJoCo's margin does
    shape_radius: wp.array(dtype=float)  # (S,) bounding-sphere radius about the shape origin
    # [m]; < 0 for planes (unbounded)
    shape_reach: wp.array2d(dtype=float)  # (W, S) bounding radius about the body's COM [m] (the
    # lever arm of the body's rotation over the shape), for the speculative margin; per world
    # because the COM is (the batched environments' randomize moves it)
    # Hull shapes: vertex range (S,) into hull_vert (V,) [m, shape frame]; face range (S,) into
    # face_plane (F,) (outward unit normal, offset [m]) and each face's loop (F,) into face_vert
    # (indices into hull_vert, counter-clockwise about the normal).
    shape_center: wp.array(dtype=wp.vec3)  # (S,) an interior point, shape frame [m] (MPR's start)
    shape_vert_start: wp.array(dtype=int)
    shape_vert_count: wp.array(dtype=int)
    hull_vert: wp.array(dtype=wp.vec3)
    shape_face_start: wp.array(dtype=int)
    shape_face_count: wp.array(dtype=int)
    face_plane: wp.array(dtype=wp.vec4)
    face_vert_start: wp.array(dtype=int)
    face_vert_count: wp.array(dtype=int)
    face_vert: wp.array(dtype=int)
    # Heightfields (kernels/heightfield.py, warpphys/heightfield.py): shape k's nrow x ncol grid
    # (S,) starts at hfield_start[k] in hfield_data (H,), MuJoCo's normalized elevations
    # (row-major; height = shape_size[k].z * data [m]); -1 / 0 for other shapes.
    hfield_start: wp.array(dtype=int)
    hfield_rows: wp.array(dtype=int)
    hfield_cols: wp.array(dtype=int)
    hfield_data: wp.array(dtype=float)
    # Fluid forces (kernels/fluid.py, warpphys/fluid.py; empty without <option density viscosity>):
    # each body's equivalent inertia box sides (B,) [m] (0: no force), its inertia frame in the
    # body frame (B,), and the medium (2,): (density [kg/m^3], viscosity [Pa s], 0), wind [m/s].
    fluid_box: wp.array(dtype=wp.vec3)
    fluid_iquat: wp.array(dtype=wp.quat)
    fluid_medium: wp.array(dtype=wp.vec3)
    pair_a: wp.array(dtype=int)  # (P,) shape of the lower ShapeType
    pair_b: wp.array(dtype=int)
    pair_kind: wp.array(dtype=int)  # index into the kernel's compiled pair routines, -1: none
    pair_mu: wp.array2d(dtype=float)  # (W, P) Coulomb coefficient of the pair's contacts, per world
    # (Model.set_pair_friction; the batched environments' randomize)
    # MuJoCo's soft contact of each pair (the reduced solver's contact rows): solref, solimp
    # (mixed from the two geoms by solmix, or the <pair>'s own), and each body's translational
    # invweight0 (MuJoCo's diagApprox of a contact is the sum over its two bodies).
    pair_solref: wp.array(dtype=wp.vec2)  # (P,)
    pair_solimp: wp.array(dtype=vec5)  # (P,)
    pair_edges: wp.array(dtype=float)  # (P,) edges of MuJoCo's friction pyramid, 2 (condim - 1); 0: condim 1
    body_invweight: wp.array(dtype=float)  # (B,) [1/kg]
    plane_pairs: wp.array(dtype=int)  # candidate pairs with a plane and a routine (pair ids)
    bounded_pairs: wp.array(dtype=int)  # the other candidate pairs with a routine (all-pairs list)
    pair_lookup: wp.array(dtype=int)  # (S * S,) pair id of shapes (i, j), either order; -1: none
    sap_shapes: wp.array(dtype=int)  # (N,) non-plane shapes in some candidate pair (SAP's list)
    # Constraint schedule, shared by all worlds.
    sweep_order: wp.array(dtype=int)  # (J + R,) joint constraint ids in the order a sweep visits them
    body_joint_load: wp.array(dtype=int)  # (B,) joint constraints (blocks, rows) on each dynamic body


@wp.struct
class ControlArrays:
    body_f: wp.array2d(dtype=wp.spatial_vector)  # (W, B) world force [N] then torque [N m] at COM
    joint_f: wp.array2d(dtype=float)  # (W, J) force or torque along a hinge/slide DOF
    joint_target_q: wp.array2d(dtype=float)  # (W, J) drive position target [rad or m]
    joint_target_qd: wp.array2d(dtype=float)  # (W, J) drive velocity target [rad/s or m/s]
    ctrl: wp.array2d(dtype=float)  # (W, NU) actuator controls, MuJoCo's actuator order (reduced solver)
    dof_f: wp.array2d(dtype=float)  # (W, NV) generalized force per dof, MuJoCo qfrc_applied (reduced)


@wp.struct
class SlotWrite:
    """Where write_contact records a contact while the maximal lane kernel steps (kernels/
    step_lanes.py; empty arrays otherwise): element views of the lane group's slot arrays
    (SlotLanes.slot_point, slot_normal, slot_sep, mu as floats: group g, slot j, component c,
    lane i), the slots each lane holds (SlotLanes.held, bit i: lane i) and each world's slot
    lists (SlotLanes.slot_contact, world_slot), and the first slot of each pair (pair_slot0).
    Writing the lane of the world's slot as the contact is found replaced a gather of every held
    slot's contacts from the world buffers after the narrow phase."""

    point: wp.array4d(dtype=float)  # (G, NS, 3, L) [m]
    normal: wp.array4d(dtype=float)  # (G, NS, 3, L)
    sep: wp.array3d(dtype=float)  # (G, NS, L) [m]
    mu: wp.array3d(dtype=float)  # (G, NS, L) the pair's friction coefficient
    held: wp.array2d(dtype=int)  # (G, NS)
    slot_contact: wp.array2d(dtype=int)  # (W, NS) the world's contact index in slot j
    world_slot: wp.array2d(dtype=int)  # (W, C) the slot of the world's contact k
    pair_slot0: wp.array(dtype=int)  # (P,)


@wp.struct
class Scratch:
    blocks: wp.array2d(dtype=Block)  # (W, J) prepared joint blocks of the current step
    block_lam_lin: wp.array2d(dtype=wp.vec3)  # (W, J) accumulated block impulses, joint frame
    block_lam_ang: wp.array2d(dtype=wp.vec3)  #   (kept for warm start) [N s], [N m s]
    rows: wp.array2d(dtype=Row)  # (W, R) prepared scalar rows of the current step
    lam: wp.array2d(dtype=float)  # (W, R) accumulated row impulses, kept for warm start
    v: wp.array2d(dtype=wp.vec3)  # (W, B) COM velocity being solved [m/s]
    w: wp.array2d(dtype=wp.vec3)  # (W, B) angular velocity being solved [rad/s]
    dv: wp.array2d(dtype=wp.vec3)  # (W, B) Jacobi accumulators
    dw: wp.array2d(dtype=wp.vec3)
    com: wp.array2d(dtype=wp.vec3)  # (W, B) world COM at the step start [m]
    inv_inertia: wp.array2d(dtype=wp.mat33)  # (W, B) world inverse inertia at the step start
    world_flags: wp.array(dtype=int)  # (W,) sticky FLAG_* bits
    body_load: wp.array2d(dtype=int)  # (W, B) constraints on each dynamic body this step (Jacobi)
    # Broad phase: world-space AABBs (W, S) [m] grown by each shape's speculative reach (W, S),
    # the SAP order (W, N) kept sorted from step to step, the pairs found (W, Q) and their count.
    aabb_lo: wp.array2d(dtype=wp.vec3)
    aabb_hi: wp.array2d(dtype=wp.vec3)
    shape_margin: wp.array2d(dtype=float)
    sap_order: wp.array2d(dtype=int)
    broad_pairs: wp.array2d(dtype=int)
    broad_count: wp.array(dtype=int)
    # Contacts of the step (W, C): key (pair id * KEY_SLOTS + feature), point [m], normal (first
    # shape to second), separation [m] (< 0: penetration), sweep order (colored GS), count (W,).
    contact_key: wp.array2d(dtype=int)
    contact_point: wp.array2d(dtype=wp.vec3)
    contact_normal: wp.array2d(dtype=wp.vec3)
    contact_sep: wp.array2d(dtype=float)
    contact_order: wp.array2d(dtype=int)
    contact_color: wp.array2d(dtype=int)
    contact_count: wp.array(dtype=int)
    # The previous step's contacts, for warm start by matching keys: keys (W, C), impulses
    # (W, 3 C), count (W,), and the first previous contact of each candidate pair (W, P), -1: none.
    prev_key: wp.array2d(dtype=int)
    prev_lam: wp.array2d(dtype=float)
    prev_count: wp.array(dtype=int)
    pair_prev: wp.array2d(dtype=int)
    # Overflow report (W,): the most contacts and broad-phase pairs a step asked for.
    contact_demand: wp.array(dtype=int)
    pair_demand: wp.array(dtype=int)
    body_color: wp.array2d(dtype=int)  # (W, B) color bit set of each body while coloring contacts
    # (1,) 1 while the maximal lane kernel steps (kernels/step_lanes.py): write_contact records the
    # contact only, and the lane kernel builds its rows in lanes, straight into the contact slots.
    rows_in_slots: wp.array(dtype=int)
    slots: SlotWrite  # the lane kernel's slots, for write_contact (empty but there)


@wp.struct
class TreeArrays:
    """Joint-space tree of the reduced solver (warpphys/tree.py). Shared (topology) arrays have
    no W; per-world parameters lead with W. B bodies, NJ joints, NV dofs, NU actuators, NL limit
    rows, NF friction-loss rows, NT tendons (fixed and spatial)."""

    body_parent: wp.array(dtype=int)  # (B,) -1: the world
    body_pos: wp.array(dtype=wp.vec3)  # (B,) body frame in the parent frame at qpos0 [m]
    body_quat: wp.array(dtype=wp.quat)  # (B,)
    body_jnt_start: wp.array(dtype=int)  # (B,) first joint of the body (joints applied in order)
    body_jnt_count: wp.array(dtype=int)  # (B,)
    body_last_dof: wp.array(dtype=int)  # (B,) last dof moving the body (-1: none); parents via dof_parent
    body_root: wp.array(dtype=int)  # (B,) root body of the body's tree (its spatial origin)
    jnt_type: wp.array(dtype=int)  # (NJ,) MuJoCo mjtJoint: 0 free, 1 ball, 2 slide, 3 hinge
    jnt_qadr: wp.array(dtype=int)  # (NJ,) first coordinate in joint_q
    jnt_dadr: wp.array(dtype=int)  # (NJ,) first dof in joint_qd
    jnt_pos: wp.array(dtype=wp.vec3)  # (NJ,) anchor in the body frame [m]
    jnt_axis: wp.array(dtype=wp.vec3)  # (NJ,) unit axis in the body frame (hinge, slide)
    jnt_q0: wp.array(dtype=float)  # (NJ,) reference coordinate (MuJoCo qpos0) [rad or m]
    jnt_spring_ref: wp.array(dtype=float)  # (NJ,) spring rest coordinate (qpos_spring)
    jnt_spring_pos: wp.array(dtype=wp.vec3)  # (NJ,) free joint: spring rest position (qpos_spring) [m]
    jnt_spring_quat: wp.array(dtype=wp.quat)  # (NJ,) ball / free joint: spring rest orientation (x, y, z, w)
    body_gravcomp: wp.array(dtype=float)  # (B,) MuJoCo gravcomp: weight fraction cancelled at the COM
    dof_gravcomp: wp.array(dtype=float)  # (NV,) 1: the dof takes its gravcomp share; 0: dropped (actuatorgravcomp, no actuation)
    jnt_stiffness: wp.array2d(dtype=float)  # (W, NJ) [N m/rad or N/m]
    dof_body: wp.array(dtype=int)  # (NV,)
    dof_parent: wp.array(dtype=int)  # (NV,) -1: none
    dof_jnt: wp.array(dtype=int)  # (NV,)
    dof_armature: wp.array2d(dtype=float)  # (W, NV) [kg m^2 or kg]
    dof_damping: wp.array2d(dtype=float)  # (W, NV) [N m s/rad or N s/m]
    dof_frictionloss: wp.array2d(dtype=float)  # (W, NV) [N m or N]
    limit_jnt: wp.array(dtype=int)  # (NL,)
    limit_lower: wp.array(dtype=float)  # (NL,) raw coordinate bounds [rad or m]
    limit_upper: wp.array(dtype=float)
    limit_margin: wp.array(dtype=float)  # (NL,) distance at which the row activates [rad or m]
    limit_solref: wp.array(dtype=wp.vec2)  # (NL,) MJCF solref of the limit (joint_space.py)
    limit_solimp: wp.array(dtype=vec5)  # (NL,) MJCF solimp
    limit_invweight: wp.array(dtype=float)  # (NL,) MuJoCo's dof_invweight0 (its diagApprox)
    refsafe: float  # solref timeconst floor in steps (MuJoCo's refsafe: 2; 0 when disabled)
    cone_pyramidal: float  # 1: MuJoCo's pyramidal friction cone (option cone, the default), 0: elliptic
    # (solved as the pyramid, with the elliptic cone's normal compliance: joint_space.map_contact)
    impratio: float  # MuJoCo's option impratio: the pyramid's edge regularizer is divided by it
    friction_dof: wp.array(dtype=int)  # (NF,)
    act_dof: wp.array(dtype=int)  # (NU,) dof of the actuated hinge / slide (-1: tendon transmission)
    act_tendon: wp.array(dtype=int)  # (NU,) tendon of a tendon transmission (-1: joint transmission)
    act_gear: wp.array(dtype=float)  # (NU,)
    act_gain: wp.array2d(dtype=float)  # (W, NU) force = gain ctrl + bias . (1, length, velocity)
    act_bias: wp.array2d(dtype=wp.vec3)  # (W, NU)
    act_ctrl_lo: wp.array(dtype=float)  # (NU,) ctrl clamp (+-3e38 where not limited)
    act_ctrl_hi: wp.array(dtype=float)
    act_force_lo: wp.array(dtype=float)  # (NU,) force clamp [N or N m]
    act_force_hi: wp.array(dtype=float)
    # Actuator activations (kernels/activation.py; State.act (W, NA) holds them).
    act_adr: wp.array(dtype=int)  # (NU,) slot in State.act (-1: dyntype none, the force takes ctrl)
    act_dyn: wp.array(dtype=int)  # (NU,) MuJoCo mjtDyn: 0 none, 1 integrator, 2 filter, 3 filterexact
    act_tau: wp.array(dtype=float)  # (NU,) filter time constant dynprm[0] [s] (>= 1e-15)
    act_early: wp.array(dtype=int)  # (NU,) 1: the force takes the next act (MJCF actearly)
    act_lo: wp.array(dtype=float)  # (NU,) actrange clamp (+-3e38 where not actlimited)
    act_hi: wp.array(dtype=float)
    act_mdyn: wp.array(dtype=wp.vec3)  # (NU,) muscle dynamics (tau_act, tau_deact, tausmooth) [s]
    act_gaintype: wp.array(dtype=int)  # (NU,) MuJoCo mjtGain: 0 fixed, 1 affine, 2 muscle
    act_biastype: wp.array(dtype=int)  # (NU,) MuJoCo mjtBias: 0 none, 1 affine, 2 muscle
    act_gain_lv: wp.array(dtype=wp.vec2)  # (NU,) affine gain: gainprm[1] (length), gainprm[2] (velocity)
    act_mgain: wp.array(dtype=vec9)  # (NU,) muscle gain parameters (gainprm[0:9], kernels/muscle.py)
    act_mbias: wp.array(dtype=vec9)  # (NU,) muscle bias parameters (biasprm[0:9])
    act_lrange: wp.array(dtype=wp.vec2)  # (NU,) MuJoCo actuator_lengthrange
    act_acc0: wp.array(dtype=float)  # (NU,) MuJoCo actuator_acc0
    act_site: wp.array(dtype=int)  # (NU,) MuJoCo site of a site transmission (-1: none)
    act_site_body: wp.array(dtype=int)  # (NU,) that site's body (-1: the world or no site)
    act_site_pos: wp.array(dtype=wp.vec3)  # (NU,) the site's position in its body frame [m]
    act_site_quat: wp.array(dtype=wp.quat)  # (NU,) the site's orientation in its body frame
    act_gear_lin: wp.array(dtype=wp.vec3)  # (NU,) gear[0:3]: a site actuator's force direction (site frame)
    act_gear_rot: wp.array(dtype=wp.vec3)  # (NU,) gear[3:6]: its torque direction (site frame)
    # Fixed tendons (NT of them): length L = sum_k coef_k q_k over hinge / slide coordinates
    # (MuJoCo's raw qpos), velocity J . qd with a constant Jacobian (TreeScratch.ten_jacobian). Each tendon's
    # dofs (merged when a joint appears twice) are ten_dof[start .. start + count).
    ten_dof_start: wp.array(dtype=int)  # (NT,)
    ten_dof_count: wp.array(dtype=int)  # (NT,)
    ten_dof: wp.array(dtype=int)  # (NTD,)
    ten_dof_coef: wp.array(dtype=float)  # (NTD,) [m/rad or m/m: tendon length per coordinate]
    ten_stiffness: wp.array2d(dtype=float)  # (W, NT) spring outside ten_lengthspring [N/m]
    ten_lengthspring: wp.array(dtype=wp.vec2)  # (NT,) spring dead band (lower, upper) [m]
    ten_damping: wp.array2d(dtype=float)  # (W, NT) [N s/m]
    ten_armature: wp.array2d(dtype=float)  # (W, NT) inertia added as J^T a J [kg]
    ten_frictionloss: wp.array2d(dtype=float)  # (W, NT) [N]
    # Spatial tendons (NTS of them; kernels/tendon.py, warpphys/spatial.py): their ten_dof lists
    # hold every dof that moves one of their sites or wrap geoms (coefficients 0: the Jacobian is
    # computed each step into TreeScratch.ten_jacobian). NSG segments, site 0 -> site 1, maybe
    # over a wrap geom, in the order MuJoCo walks the path.
    spt_ten: wp.array(dtype=int)  # (NTS,) tendon index
    spt_seg_start: wp.array(dtype=int)  # (NTS,) first segment
    spt_seg_count: wp.array(dtype=int)  # (NTS,)
    seg_body0: wp.array(dtype=int)  # (NSG,) body of site 0 (-1: the world)
    seg_pos0: wp.array(dtype=wp.vec3)  # (NSG,) site 0 in its body frame [m]
    seg_body1: wp.array(dtype=int)  # (NSG,) body of site 1
    seg_pos1: wp.array(dtype=wp.vec3)  # (NSG,)
    seg_divisor: wp.array(dtype=float)  # (NSG,) divisor of the pulley branch (1 before any pulley)
    seg_geom_type: wp.array(dtype=int)  # (NSG,) 0 straight, 4 sphere, 5 cylinder (MuJoCo mjtWrap)
    seg_geom_body: wp.array(dtype=int)  # (NSG,) body of the wrap geom (-1: the world)
    seg_geom_pos: wp.array(dtype=wp.vec3)  # (NSG,) wrap geom frame in its body frame [m]
    seg_geom_quat: wp.array(dtype=wp.quat)  # (NSG,)
    seg_geom_radius: wp.array(dtype=float)  # (NSG,) [m]
    seg_side_body: wp.array(dtype=int)  # (NSG,) body of the side site (-1: the world, -2: none)
    seg_side_pos: wp.array(dtype=wp.vec3)  # (NSG,) side site in its body frame [m]
    # Tendon limit rows (NTL,) and friction-loss rows (NTF,), after the dof friction rows.
    tlimit_ten: wp.array(dtype=int)  # (NTL,)
    tlimit_lower: wp.array(dtype=float)  # (NTL,) tendon length range [m]
    tlimit_upper: wp.array(dtype=float)
    tlimit_margin: wp.array(dtype=float)  # (NTL,) [m]
    tlimit_solref: wp.array(dtype=wp.vec2)  # (NTL,)
    tlimit_solimp: wp.array(dtype=vec5)  # (NTL,)
    tlimit_invweight: wp.array(dtype=float)  # (NTL,) MuJoCo's tendon_invweight0 (its diagApprox)
    tfriction_ten: wp.array(dtype=int)  # (NTF,)
    tfriction_solref: wp.array(dtype=wp.vec2)  # (NTF,) MJCF solreffriction of the tendon
    tfriction_solimp: wp.array(dtype=vec5)  # (NTF,) MJCF solimpfriction
    tfriction_invweight: wp.array(dtype=float)  # (NTF,) tendon_invweight0
    # MJCF equality constraints (NE of them; kernels/equality.py, warpphys/equality.py): rows
    # eq_row[e] .. + 3 (connect), 6 (weld), 1 (joint, tendon) after the tendon rows.
    eq_type: wp.array(dtype=int)  # (NE,) MuJoCo mjtEq: 0 connect, 1 weld, 2 joint, 3 tendon
    eq_row: wp.array(dtype=int)  # (NE,) first row, counted from the first equality row
    eq_body_a: wp.array(dtype=int)  # (NE,) connect / weld bodies (-1: the world)
    eq_body_b: wp.array(dtype=int)
    eq_anchor_a: wp.array(dtype=wp.vec3)  # (NE,) anchor point in body a's / b's frame [m]
    eq_anchor_b: wp.array(dtype=wp.vec3)
    eq_quat_a: wp.array(dtype=wp.quat)  # (NE,) weld frame on body a / b (relpose or site frames)
    eq_quat_b: wp.array(dtype=wp.quat)
    eq_torquescale: wp.array(dtype=float)  # (NE,) weld rotation residual scale [m/rad]
    eq_obj_a: wp.array(dtype=int)  # (NE,) joint or fixed tendon a (joint, tendon equalities)
    eq_obj_b: wp.array(dtype=int)  # (NE,) joint or fixed tendon b (-1: none)
    eq_ref: wp.array(dtype=wp.vec2)  # (NE,) reference value of a and b (qpos0, tendon_length0)
    eq_poly: wp.array(dtype=vec5)  # (NE,) polynomial coefficients c0 .. c4
    eq_solref: wp.array(dtype=wp.vec2)  # (NE,) MJCF solref
    eq_solimp: wp.array(dtype=vec5)  # (NE,) MJCF solimp
    eq_invweight: wp.array(dtype=wp.vec2)  # (NE,) diagApprox (translational, rotational rows)
    eq_active: wp.array2d(dtype=int)  # (W, NE) 1: active (MJCF active, MuJoCo eq_active), 0: off


@wp.struct
class TreeScratch:
    """Per-world work arrays of the reduced step: spatial quantities are (angular, linear) pairs
    in world axes about the origin of the body's tree (its root body's frame origin at the step
    start), the convention of MuJoCo's com-based quantities with a per-tree point."""

    origin: wp.array2d(dtype=wp.vec3)  # (W, B) [m]
    cdof_ang: wp.array2d(dtype=wp.vec3)  # (W, NV) motion subspace of each dof
    cdof_lin: wp.array2d(dtype=wp.vec3)
    cdofdot_ang: wp.array2d(dtype=wp.vec3)  # (W, NV) its time derivative
    cdofdot_lin: wp.array2d(dtype=wp.vec3)
    cvel_ang: wp.array2d(dtype=wp.vec3)  # (W, B) body spatial velocity
    cvel_lin: wp.array2d(dtype=wp.vec3)
    cacc_ang: wp.array2d(dtype=wp.vec3)  # (W, B) body spatial acceleration (bias: qacc = 0, -g)
    cacc_lin: wp.array2d(dtype=wp.vec3)
    frc_ang: wp.array2d(dtype=wp.vec3)  # (W, B) RNE body forces, then subtree sums
    frc_lin: wp.array2d(dtype=wp.vec3)
    crb_m: wp.array2d(dtype=float)  # (W, B) composite rigid body: mass [kg],
    crb_h: wp.array2d(dtype=wp.vec3)  # first moment m (c - origin) [kg m],
    crb_i: wp.array2d(dtype=wp.mat33)  # rotational inertia about the origin [kg m^2]
    mass: wp.array3d(dtype=float)  # (W, NV, NV) M (+ implicit stiffness), then its L^T D L factor
    mass_hat: wp.array3d(dtype=float)  # (W, NV, NV) M + D (implicit damping), then its factor
    damp: wp.array2d(dtype=float)  # (W, NV) dt times the dof's implicit damping
    rhs: wp.array2d(dtype=float)  # (W, NV) dt f - dt^2 K u of the step
    qfrc: wp.array2d(dtype=float)  # (W, NV) generalized force of the step [N or N m]
    u: wp.array2d(dtype=float)  # (W, NV) velocity being solved
    stiff: wp.array2d(dtype=float)  # (W, NV) implicit stiffness of the step (dt^2 K goes into mass)
    jac: wp.array3d(dtype=float)  # (W, NR, NV) joint-space Jacobian of each constraint row
    minv_jt: wp.array3d(dtype=float)  # (W, NR + 1, NV) M^-1 J^T; the last slot is a work vector
    cone: wp.array3d(dtype=float)  # (W, C, CONE_FIELDS) each contact's friction pyramid of the
    # step (joint_space.map_contact): its 3x3 block of J M^-1 J^T, edge regularizer, mu, targets
    ten_length: wp.array2d(dtype=float)  # (W, NT) tendon length at the step start (after the last
    ten_velocity: wp.array2d(dtype=float)  # step: of the final state) [m], [m/s]
    ten_jacobian: wp.array3d(dtype=float)  # (W, NT, NV) tendon Jacobian dL/dqd: fixed tendons' constant
    # coefficients (set once), spatial tendons' rows recomputed with ten_length [m/rad or m/m]

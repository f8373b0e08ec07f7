"""Stability envelope: scenes at the extremes, each swept over one parameter until it fails.

``run_envelope(quick)`` returns one row (dict) per (case, solver, value) tried; ``envelope_table``
renders them as Markdown; ``python -m warpphys.envelope [--quick] [--json FILE]`` runs it from a
shell. Every scene is an MJCF string compiled by MuJoCo (``warpphys.load_mjcf``), so the same
model runs on the maximal solvers (jacobi, colored-gs, pgs), on the reduced solver (and, for the
stiffness cases, on the reduced solver with explicit springs: ``reduced-explicit``) and, as the
baseline of the same run, on MuJoCo's own ``mj_step`` (``mujoco``: the scenes' Euler integrator),
measured by the same code (MjRun fills a warpphys State from MuJoCo's data).

A value is *stable* when every numeric criterion of its case holds; the criterion is stated in
each row (``criterion``) and below. Always part of it: no world was flagged non-finite by the
step (``Solver.nonfinite_worlds``: NaN, inf or a state sum above 1e30). Sweeps run from the
gentle end to the extreme one: cases whose values are separate models stop at the first failure
(``last_stable`` is the value before it); cases whose values are worlds of one model (per-world
stiffness or initial velocity) run all values at once, and a failing world never disturbs the
others (world results are independent of each other, tests/test_envelope.py).

Cases (dt = 2 ms unless the case sweeps it; the tolerances are the engine's stated accuracy at
that step: README "Accuracy and speed, in short", 0.02-1 mm penetration, 1 cm joint sag at 1000:1).
Durations are the full sweep's; ``quick`` runs fewer values (``Case.quick_values``) and halves the
runs of the mass-ratio, stack, rod, spin and gimbal cases (each row carries its ``duration_s``):

=================  ===========================================  ====================================
case               scene                                        unstable when
=================  ===========================================  ====================================
mass_ratio_stack   box of r kg on a 1 kg box on the floor, 1 s  contact > 5 mm deep, or the top box
                                                                moved > 1 cm
mass_ratio_chain   4-link hinge chain, masses 1, r, 1, r;       joint anchors > 1 cm apart, or
                   dropped from horizontal, 2 s                 energy gain > 1% of the drop energy
spring             1 kg slide on a spring k, released 0.1 m     largest energy in the last quarter
                   from rest, dt 10 ms, 2 s (explicit: unstable  > 1.5 x the largest in the first
                   past omega dt = 2)                           (SPRING_GROWTH_MAX says why)
pd                 the same with a PD position drive of gain k  as spring
timestep           8 boxes dropped on the floor, 2 s            contact > 5 mm deep in the last
                                                                second, or a box faster than
                                                                0.05 m/s at the end
stack_height       n 0.2 m boxes stacked on the floor, 2 s      top box > 1 cm off horizontally,
                                                                or contact > 5 mm deep
thin_rod           0.5 m rod of radius r on a hinge, dropped    joint anchors > 1 cm apart, axis
                   from horizontal, 2 s                         > 0.05 rad off, or energy gain >
                                                                1% of m g L / 2
high_spin          free 0.1 x 0.2 x 0.3 m box spinning about    |L| (angular momentum) changed > 5%
                   its intermediate axis (1% off), 1 s, no      or kinetic energy gained > 1%
                   gravity
tunnelling         1 cm box at speed v against a 5 mm static    the box's centre ends past the
                   wall, no gravity                             wall's mid-plane, or contact > 5 mm
near_singular      gimbal: hinges x, y, then an axis delta      kinetic energy gain > 1%, joint
                   from x (delta -> 0: gimbal lock), spinning   anchors > 1 cm apart, or an axis
                   rotor, no gravity, 1 s                       > 0.05 rad off
=================  ===========================================  ====================================
"""

from __future__ import annotations

import argparse
import enum
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import WarpphysError
from .record import world_energy, world_joint_error
from .solver import Solver, SolverConfig
from .types import BroadPhase, Model, SolverType


@dataclass(frozen=True)
class Variant:
    """A solver as the envelope runs it: the SolverType and, for the reduced solver, where
    springs and position gains go implicit (SolverConfig.implicit_stiffness_ratio; inf: never,
    the explicit step)."""

    label: str
    solver: SolverType | None  # None: MuJoCo's own mj_step on the same MJCF (the baseline)
    implicit_stiffness_ratio: float = 1.0

    @property
    def joint_space(self) -> bool:
        """Steps joint coordinates (reduced solver, MuJoCo): initial velocities go to qvel."""
        return self.solver is None or self.solver == SolverType.REDUCED

    def config(self) -> SolverConfig:
        # All-pairs everywhere: one compiled kernel per scene family and solver whatever the box
        # count (AUTO would switch to SAP at 32 shapes and compile a second one for the
        # 40-box stack); at <= 41 shapes and one world all-pairs costs nothing that shows.
        return SolverConfig(
            solver=self.solver,
            implicit_stiffness_ratio=self.implicit_stiffness_ratio,
            broad_phase=BroadPhase.ALL_PAIRS,
        )


JACOBI = Variant("jacobi", SolverType.JACOBI)
COLORED_GS = Variant("colored-gs", SolverType.COLORED_GS)
PGS = Variant("pgs", SolverType.PGS)
REDUCED = Variant("reduced", SolverType.REDUCED)
REDUCED_EXPLICIT = Variant("reduced-explicit", SolverType.REDUCED, float("inf"))
# MuJoCo's mj_step (the model's integrator: Euler in every envelope scene) in the same run: the
# baseline each solver's envelope is read against.
MUJOCO = Variant("mujoco", None)
MAXIMAL = (JACOBI, COLORED_GS, PGS)
ALL = MAXIMAL + (REDUCED, MUJOCO)


class Sweep(enum.Enum):
    """How a case's values run: MODELS (one model per value, in order, stopping at the first
    failure) or WORLDS (one model, one world per value, all at once)."""

    MODELS = "models"
    WORLDS = "worlds"


@dataclass
class Case:
    name: str
    parameter: str  # what is swept, with its unit
    values: tuple  # full sweep, gentle to extreme
    quick_values: tuple
    variants: tuple
    criterion: str
    sweep: Sweep
    run: Callable  # (variant, values, quick) -> list[dict] of measured numbers + "stable"


# -- scenes ------------------------------------------------------------------------------------

_FLOOR = '<geom name="floor" type="plane" size="20 20 0.1"/>'
# Scenes of the box family keep one static box so that every one of them has the same pair
# types (box-plane, box-box) and so the same compiled step kernel per solver; the far box
# never meets anything (a step-kernel compile measured 2-6 s on this 2-core CPU, a quick sweep
# of one case and solver ~0.1-1 s).
_FAR_BOX = '<geom name="far" type="box" size="0.1 0.1 0.1" pos="15 15 0.1"/>'


def _box(name: str, pos, half, mass: float, quat=(1.0, 0.0, 0.0, 0.0)) -> str:
    """A free box body (MJCF quat: w first)."""
    p = " ".join(f"{x:.9g}" for x in pos)
    h = " ".join(f"{x:.9g}" for x in np.broadcast_to(half, 3))
    q = " ".join(f"{x:.9g}" for x in quat)
    return (
        f'<body name="{name}" pos="{p}" quat="{q}"><freejoint/>'
        f'<geom type="box" size="{h}" mass="{mass:.9g}"/></body>'
    )


def _mjcf(name: str, bodies: str, option: str = "", extra: str = "", timestep: float = 0.002) -> str:
    return (
        f'<mujoco model="{name}"><option timestep="{timestep:.9g}" {option}/>'
        f"<worldbody>{bodies}</worldbody>{extra}</mujoco>"
    )


def _load(xml: str, worlds: int = 1) -> Model:
    """The warpphys model of ``xml`` with ``worlds`` worlds; MuJoCo's compiled model rides along
    as ``model.envelope_mjmodel`` for the MuJoCo baseline."""
    from .mjcf import load_mjcf

    model, mjm = load_mjcf(xml, world_count=worlds, device="cpu", is_xml=True)
    model.envelope_mjmodel = mjm
    return model


# -- measurement -------------------------------------------------------------------------------


def deepest_contact(solver) -> np.ndarray:
    """(W,) depth [m] of each world's deepest contact found by the last step's narrow phase (0
    when none touches; speculative contacts still apart count as 0)."""
    C = solver.contact_capacity
    if C == 0:
        return np.zeros(solver.model.world_count)
    s = solver.scratch
    count = np.minimum(s.contact_count.numpy(), C)
    sep = s.contact_sep.numpy().astype(np.float64)
    live = np.arange(C)[None, :] < count[:, None]
    return np.maximum(np.where(live, -sep, 0.0).max(axis=1), 0.0)


def angular_momentum(model: Model, state) -> np.ndarray:
    """(W,) |sum over bodies of R I R^T w| [kg m^2/s] (about each body's COM; for one free body
    its angular momentum, conserved without torques)."""
    from .record import _qmat

    q = state.body_q.numpy().astype(np.float64)
    w = state.body_qd.numpy().astype(np.float64)[..., 3:]
    inertia = model.body_inertia.numpy().astype(np.float64)
    R = _qmat(q[..., 3:])
    L = np.einsum("nbij,nbjk,nblk,nbl->nbi", R, inertia, R, w)
    return np.linalg.norm(L.sum(axis=1), axis=-1)


def make_run(model: Model, variant: Variant):
    """A Run (warpphys solver) or, for the MUJOCO variant, an MjRun of ``model``."""
    return MjRun(model, variant) if variant.solver is None else Run(model, variant)


class Run:
    """Steps a model with one solver variant in chunks and samples it after each chunk."""

    def __init__(self, model: Model, variant: Variant):
        self.model = model
        self.variant = variant
        self.solver = Solver(model, variant.config())
        self.state, self.control = model.state(), model.control()

    def set_qvel(self, qvel: np.ndarray) -> None:
        """Start every world with MuJoCo ``qvel`` (W, nv) (joint-space variants only)."""
        self.state.joint_qd.assign(np.asarray(qvel, np.float32))
        self.solver.forward(self.state)

    def depth(self) -> np.ndarray:
        return deepest_contact(self.solver)

    def steps(self, dt: float, count: int, chunk: int, sample: Callable) -> list:
        """Step ``count`` steps of ``dt`` in launches of ``chunk`` steps; ``sample(run)`` after
        each launch (and once before the first); returns the samples. Stops early once every
        world is flagged non-finite."""
        out = [sample(self)]
        done = 0
        while done < count:
            k = min(chunk, count - done)
            self.solver.step(self.state, self.state, self.control, dt, steps=k)
            done += k
            out.append(sample(self))
            if len(self.solver.nonfinite_worlds()) == self.model.world_count:
                break
        return out

    def nonfinite(self) -> np.ndarray:
        """(W,) bool: flagged by the step, or a non-finite value in the state read back."""
        bad = np.zeros(self.model.world_count, bool)
        bad[self.solver.nonfinite_worlds()] = True
        q = self.state.body_q.numpy()
        qd = self.state.body_qd.numpy()
        bad |= ~np.isfinite(q).all(axis=(1, 2)) | ~np.isfinite(qd).all(axis=(1, 2))
        return bad


class MjRun:
    """The MuJoCo baseline with Run's interface: one MjData per world (one MjModel copy per world
    once a case sets per-world parameters), stepped with ``mj_step``; ``state`` holds MuJoCo's
    poses and twists in warpphys conventions (warpphys.oracle) after every chunk, so every
    measurement is the same code as for the warpphys solvers."""

    def __init__(self, model: Model, variant: Variant):
        import mujoco

        self.model = model
        self.variant = variant
        self.state = model.state()
        mjm = model.envelope_mjmodel
        self.mjmodels = [mjm] * model.world_count
        self.data = [mujoco.MjData(mjm) for _ in range(model.world_count)]
        for d in self.data:
            mujoco.mj_forward(mjm, d)
        self._sync()

    def per_world_models(self) -> list:
        """Give each world its own MjModel copy (to set per-world parameters) and return them."""
        import copy

        self.mjmodels = [copy.deepcopy(m) for m in self.mjmodels]
        return self.mjmodels

    def set_qvel(self, qvel: np.ndarray) -> None:
        import mujoco

        for m, d, v in zip(self.mjmodels, self.data, np.asarray(qvel, np.float64)):
            d.qvel[:] = v
            mujoco.mj_forward(m, d)
        self._sync()

    def _sync(self) -> None:
        import mujoco

        from .oracle import mj_body_q, mj_body_qd

        for m, d in zip(self.mjmodels, self.data):
            # mj_step leaves xpos / cvel at the step's start (its forward pass runs before the
            # integration): recompute them at the new qpos / qvel, as the warpphys solvers report
            # the state at the end of the step. Collision and the solve are left alone, so
            # d.contact stays the last step's (the start-of-step contacts, as Run.depth reads).
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
        self.state.body_q.assign(
            np.stack([mj_body_q(m, d) for m, d in zip(self.mjmodels, self.data)]).astype(np.float32)
        )
        self.state.body_qd.assign(
            np.stack([mj_body_qd(m, d) for m, d in zip(self.mjmodels, self.data)]).astype(np.float32)
        )

    def steps(self, dt: float, count: int, chunk: int, sample: Callable) -> list:
        import mujoco

        for m in self.mjmodels:
            m.opt.timestep = dt
        out = [sample(self)]
        done = 0
        while done < count:
            k = min(chunk, count - done)
            for m, d in zip(self.mjmodels, self.data):
                if not self._diverged(d):
                    for _ in range(k):
                        mujoco.mj_step(m, d)
            done += k
            self._sync()
            out.append(sample(self))
            if all(self._diverged(d) for d in self.data):
                break
        return out

    @staticmethod
    def _diverged(d) -> bool:
        import mujoco

        # MuJoCo resets a diverging simulation to qpos0 and counts a bad-qacc warning.
        return d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0

    def depth(self) -> np.ndarray:
        """(W,) deepest contact [m] of MuJoCo's last step (its contact dist; 0 when none)."""
        return np.array([max(0.0, -float(d.contact.dist.min())) if d.ncon else 0.0 for d in self.data])

    def nonfinite(self) -> np.ndarray:
        bad = np.array([self._diverged(d) or not np.isfinite(d.qpos).all() for d in self.data])
        return bad


def _finite_max(a, axis=0):
    a = np.asarray(a, dtype=np.float64)
    return np.where(
        np.isfinite(a).all(axis=axis), np.nanmax(np.where(np.isfinite(a), a, np.nan), axis=axis), np.inf
    )


# -- cases -------------------------------------------------------------------------------------

PENETRATION_MAX = 0.005  # [m]
DRIFT_MAX = 0.01  # [m]
ENERGY_GAIN_MAX = 0.01  # fraction
AXIS_MAX = 0.05  # [rad] hinge axis misalignment


def _run_mass_ratio_stack(variant: Variant, values, quick: bool) -> list:
    rows = []
    dt, T = 0.002, 0.5 if quick else 1.0
    for r in values:
        xml = _mjcf(
            "envelope_mass_stack",
            _FLOOR + _box("light", (0, 0, 0.1), 0.1, 1.0) + _box("heavy", (0, 0, 0.3), 0.1, float(r)),
        )
        run = make_run(_load(xml), variant)
        p0 = run.state.body_q.numpy()[0, 1, :3].astype(np.float64)
        samples = run.steps(
            dt, round(T / dt), 25, lambda r_: (r_.depth()[0], r_.state.body_q.numpy()[0, 1, :3])
        )
        depth = _finite_max([s[0] for s in samples])
        moved = _finite_max([np.linalg.norm(s[1] - p0) for s in samples])
        bad = bool(run.nonfinite()[0])
        rows.append(
            {
                "value": float(r),
                "nonfinite": bad,
                "penetration_m": float(depth),
                "drift_m": float(moved),
                "dt": dt,
                "duration_s": T,
                "stable": not bad and depth <= PENETRATION_MAX and moved <= DRIFT_MAX,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


def _chain_xml(masses, name="envelope_chain", link=0.25) -> str:
    # Links along +x from a pivot at the world origin (z = 1), hinges about y: dropped from
    # horizontal. Capsule geoms carry the mass; contype 0: no contacts (no collision stage).
    body = ""
    for i, m in enumerate(masses):
        pos = "0 0 1" if i == 0 else f"{link:.9g} 0 0"
        body += (
            f'<body name="l{i}" pos="{pos}"><joint name="j{i}" type="hinge" axis="0 1 0"/>'
            f'<geom type="capsule" fromto="0 0 0 {link:.9g} 0 0" size="0.02" mass="{m:.9g}"'
            ' contype="0" conaffinity="0"/>'
        )
    body += "</body>" * len(masses)
    return _mjcf(name, body)


def _chain_metrics(run: Run, dt: float, T: float, e_scale: float, chunk: int = 25):
    e0 = world_energy(run.model, run.state, [0])[0]

    def sample(r):
        sep, ang = world_joint_error(r.model, r.state, [0])
        return world_energy(r.model, r.state, [0])[0], sep[0], ang[0]

    samples = run.steps(dt, round(T / dt), chunk, sample)
    gain = (_finite_max([s[0] for s in samples]) - e0) / e_scale
    sep = _finite_max([s[1] for s in samples])
    ang = _finite_max([s[2] for s in samples])
    return float(gain), float(sep), float(ang), bool(run.nonfinite()[0])


def _run_mass_ratio_chain(variant: Variant, values, quick: bool) -> list:
    rows = []
    dt, T, link = 0.002, 1.0 if quick else 2.0, 0.25
    for r in values:
        masses = [1.0, float(r), 1.0, float(r)]
        run = make_run(_load(_chain_xml(masses)), variant)
        # Energy scale: what the horizontal chain can release falling to vertical, g sum m_i x_i
        # (x_i: the link COM's distance from the pivot).
        e_scale = 9.81 * sum(m * (i + 0.5) * link for i, m in enumerate(masses))
        gain, sep, ang, bad = _chain_metrics(run, dt, T, e_scale)
        rows.append(
            {
                "value": float(r),
                "nonfinite": bad,
                "energy_gain": gain,
                "drift_m": sep,
                "axis_error_rad": ang,
                "dt": dt,
                "duration_s": T,
                "stable": not bad and gain <= ENERGY_GAIN_MAX and sep <= DRIFT_MAX,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


SPRING_DT = 0.01  # [s] the "given dt" of the stiffness cases
SPRING_MASS = 1.0  # [kg]
SPRING_X0 = 0.1  # [m] initial stretch
# Energy growth limit: the largest energy over the last quarter of the run over the largest over
# the first quarter. Not the energy against its start: semi-implicit Euler is stable up to
# omega dt = 2 but its energy, read at one instant, swings up to 1 / (1 - omega dt / 2) times
# the start (1.33x at omega dt = 0.5) without growing; past omega dt = 2 the explicit step
# multiplies the amplitude by |lambda| = 1.9 per step (at omega dt = 2.1), so a stable and an
# unstable value differ by orders of magnitude and 1.5 sits safely between.
SPRING_GROWTH_MAX = 1.5


def _spring_xml(actuator: bool) -> str:
    # The slide starts at q = 0 with its rest point at q = springref = 0.1 (or the drive's
    # target 0.1): released 0.1 m from rest. Stiffness 1 as a placeholder: every world gets its
    # own k below (a zero stiffness would build the joint without its drive row).
    joint = (
        '<joint name="s" type="slide" axis="1 0 0"/>'
        if actuator
        else f'<joint name="s" type="slide" axis="1 0 0" stiffness="1" springref="{SPRING_X0}"/>'
    )
    body = (
        f'<body name="m" pos="0 0 1">{joint}<geom type="box" size="0.05 0.05 0.05" mass="{SPRING_MASS}"'
        ' contype="0" conaffinity="0"/></body>'
    )
    extra = '<actuator><position name="pd" joint="s" kp="1"/></actuator>' if actuator else ""
    return _mjcf("envelope_spring", body, 'gravity="0 0 0"', extra, SPRING_DT)


def _run_stiffness(variant: Variant, values, quick: bool, pd: bool) -> list:
    k = np.asarray(values, dtype=np.float64)
    W = len(k)
    reduced = variant.solver == SolverType.REDUCED
    model = _load(_spring_xml(pd and variant.joint_space), W)
    if variant.solver is None:
        pass  # MuJoCo: per-world model copies below
    elif reduced:
        t = model.tree.arrays
        if pd:
            # MuJoCo's position actuator: force = kp ctrl - kp q (gainprm[0] = kp, biasprm = (0, -kp, -kv)).
            t.act_gain.assign(k.reshape(W, 1).astype(np.float32))
            t.act_bias.assign(
                np.stack([np.zeros(W), -k, np.zeros(W)], axis=1).reshape(W, 1, 3).astype(np.float32)
            )
        else:
            t.jnt_stiffness.assign(k.reshape(W, 1).astype(np.float32))
    else:
        if pd:
            model.set_joint_param("joint_stiffness", "s", 0.0)
            model.set_joint_param("joint_target_ke", "s", k.astype(np.float32), list(range(W)))
        else:
            model.set_joint_param("joint_stiffness", "s", k.astype(np.float32), list(range(W)))
    run = make_run(model, variant)
    if variant.solver is None:
        for m, d, kw in zip(run.per_world_models(), run.data, k):
            if pd:
                m.actuator_gainprm[0, 0] = kw
                m.actuator_biasprm[0, :3] = (0.0, -kw, 0.0)
                d.ctrl[0] = SPRING_X0
            else:
                m.jnt_stiffness[0] = kw
    elif pd:
        if reduced:
            run.control.ctrl.fill_(SPRING_X0)
        else:
            run.control.joint_target_q.fill_(SPRING_X0)
    x_start = float(model.body_q0[0, 0])

    def energy(r):
        q = r.state.body_q.numpy()[:, 0, 0].astype(np.float64) - x_start
        v = r.state.body_qd.numpy()[:, 0, 0].astype(np.float64)
        return 0.5 * SPRING_MASS * v * v + 0.5 * k * (q - SPRING_X0) ** 2

    # 2 s in quick mode too (200 one-step launches of one body, ~0.1 s): each quarter of the run
    # must hold a whole period at the softest value swept (2 pi / (omega dt) = 12.6 steps at
    # k = 2500).
    T = 2.0
    samples = np.array(run.steps(SPRING_DT, round(T / SPRING_DT), 1, energy))
    bad = run.nonfinite()
    n = len(samples)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        growth = np.where(bad, np.inf, samples[-(n // 4) :].max(axis=0) / samples[: n // 4].max(axis=0))
    rows = []
    for w in range(W):
        g = float(growth[w])
        rows.append(
            {
                "value": float(k[w]),
                "omega_dt": float(np.sqrt(k[w] / SPRING_MASS) * SPRING_DT),
                "nonfinite": bool(bad[w]),
                "energy_growth": g,
                "dt": SPRING_DT,
                "duration_s": T,
                "stable": bool(not bad[w] and g <= SPRING_GROWTH_MAX),
            }
        )
    return rows


def _pile_xml() -> str:
    bodies = _FLOOR + _FAR_BOX
    rng = np.random.default_rng(7)
    for i in range(8):
        # Two columns of four, each box dropped from 2 cm above the one below, slightly turned
        # so that edges and faces meet.
        x, z = 0.25 * (i % 2), 0.12 + 0.22 * (i // 2)
        yaw = rng.uniform(-0.3, 0.3)
        bodies += _box(
            f"b{i}", (x, 0.02 * (i % 3), z), 0.1, 1.0, (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        )
    return _mjcf("envelope_pile", bodies)


def _run_timestep(variant: Variant, values, quick: bool) -> list:
    rows = []
    T = 2.0  # quick mode too: the pile needs ~1.5 s to come to rest
    for inv_dt in values:
        dt = 1.0 / float(inv_dt)
        run = make_run(_load(_pile_xml()), variant)
        n = round(T / dt)
        chunk = max(1, round(0.05 / dt))
        samples = run.steps(dt, n, chunk, lambda r: r.depth()[0])
        half = samples[len(samples) // 2 :]
        depth = _finite_max(half)
        qd = run.state.body_qd.numpy()[0].astype(np.float64)
        speed = float(np.linalg.norm(qd[:, :3], axis=1).max()) if np.isfinite(qd).all() else np.inf
        bad = bool(run.nonfinite()[0])
        rows.append(
            {
                "value": float(inv_dt),
                "dt": dt,
                "nonfinite": bad,
                "penetration_m": float(depth),
                "max_speed": speed,
                "duration_s": T,
                "stable": not bad and depth <= PENETRATION_MAX and speed <= 0.05,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


def _run_stack_height(variant: Variant, values, quick: bool) -> list:
    rows = []
    dt, T = 0.002, 1.0 if quick else 2.0
    for n in values:
        bodies = (
            _FLOOR + _FAR_BOX + "".join(_box(f"b{i}", (0, 0, 0.1 + 0.2 * i), 0.1, 1.0) for i in range(int(n)))
        )
        run = make_run(_load(_mjcf("envelope_stack", bodies)), variant)
        top0 = run.state.body_q.numpy()[0, -1, :3].astype(np.float64)
        samples = run.steps(
            dt, round(T / dt), 25, lambda r: (r.depth()[0], r.state.body_q.numpy()[0, -1, :3])
        )
        depth = _finite_max([s[0] for s in samples])
        # Standing = the top box stays over the stack (horizontal); the stack's compression, n
        # contacts' depths added up, is reported (sink_m) and bounded through the depth.
        moved = _finite_max([np.linalg.norm(s[1][:2] - top0[:2]) for s in samples])
        sink = _finite_max([top0[2] - s[1][2] for s in samples])
        bad = bool(run.nonfinite()[0])
        rows.append(
            {
                "value": float(n),
                "nonfinite": bad,
                "penetration_m": float(depth),
                "drift_m": float(moved),
                "sink_m": float(sink),
                "dt": dt,
                "duration_s": T,
                "stable": not bad and depth <= PENETRATION_MAX and moved <= DRIFT_MAX,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


def _run_thin_rod(variant: Variant, values, quick: bool) -> list:
    rows = []
    dt, T, L, m = 0.002, 1.0 if quick else 2.0, 0.5, 1.0
    for ratio in values:
        r = L / float(ratio)
        body = (
            f'<body name="rod" pos="0 0 1"><joint name="h" type="hinge" axis="0 1 0"/>'
            f'<geom type="capsule" fromto="0 0 0 {L} 0 0" size="{r:.9g}" mass="{m}" contype="0"'
            ' conaffinity="0"/></body>'
        )
        run = make_run(_load(_mjcf("envelope_rod", body)), variant)
        axial = float(np.linalg.eigvalsh(run.model.body_inertia.numpy()[0, 0])[0])
        gain, sep, ang, bad = _chain_metrics(run, dt, T, 9.81 * m * L / 2)
        rows.append(
            {
                "value": float(ratio),
                "radius_m": r,
                "axial_inertia": axial,
                "nonfinite": bad,
                "energy_gain": gain,
                "drift_m": sep,
                "axis_error_rad": ang,
                "dt": dt,
                "duration_s": T,
                "stable": not bad and gain <= ENERGY_GAIN_MAX and sep <= DRIFT_MAX and ang <= AXIS_MAX,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


def _run_high_spin(variant: Variant, values, quick: bool) -> list:
    omega = np.asarray(values, dtype=np.float64)
    W = len(omega)
    bodies = _FLOOR + _FAR_BOX + _box("rotor", (0, 0, 5), (0.05, 0.1, 0.15), 1.0)
    model = _load(_mjcf("envelope_spin", bodies, 'gravity="0 0 0"'), W)
    run = make_run(model, variant)
    # Intermediate principal axis (y: I_y between I_z and I_x) with 1% on the other two: the
    # body flips periodically (Dzhanibekov), exercising the whole gyroscopic term.
    axis = np.array([0.01, 1.0, 0.01]) / np.linalg.norm([0.01, 1.0, 0.01])
    w = omega[:, None] * axis[None, :]
    if variant.joint_space:
        qd = np.zeros((W, 6))
        qd[:, 3:] = w  # free joint: angular velocity in body axes (the body starts unrotated)
        run.set_qvel(qd)
    else:
        qd = run.state.body_qd.numpy()
        qd[:, 0, 3:] = w
        run.state.body_qd.assign(qd)
    dt, T = 0.002, 0.5 if quick else 1.0
    L0 = angular_momentum(model, run.state)
    e0 = world_energy(model, run.state, range(W))
    samples = run.steps(
        dt,
        round(T / dt),
        25,
        lambda r: (angular_momentum(model, r.state), world_energy(model, r.state, range(W))),
    )
    with np.errstate(invalid="ignore", over="ignore"):
        dL = _finite_max([np.abs(s[0] / L0 - 1.0) for s in samples])
        gain = _finite_max([s[1] / e0 - 1.0 for s in samples])
    bad = run.nonfinite()
    return [
        {
            "value": float(omega[i]),
            "omega_dt": float(omega[i] * dt),
            "nonfinite": bool(bad[i]),
            "momentum_change": float(dL[i]),
            "energy_gain": float(gain[i]),
            "dt": dt,
            "duration_s": T,
            "stable": bool(not bad[i] and dL[i] <= 0.05 and gain[i] <= ENERGY_GAIN_MAX),
        }
        for i in range(W)
    ]


def _run_tunnelling(variant: Variant, values, quick: bool) -> list:
    speed = np.asarray(values, dtype=np.float64)
    W = len(speed)
    # The wall: static, 5 mm thick (x in [-2.5, 2.5] mm), 1 m square; the box starts 0.5 m away.
    bodies = (
        _FLOOR
        + '<geom name="wall" type="box" size="0.0025 0.5 0.5" pos="0 0 1"/>'
        + _box("bullet", (-0.5, 0, 1), 0.005, 0.01)
    )
    model = _load(_mjcf("envelope_tunnel", bodies, 'gravity="0 0 0"'), W)
    run = make_run(model, variant)
    if variant.joint_space:
        qd = np.zeros((W, 6))
        qd[:, 0] = speed
        run.set_qvel(qd)
    else:
        qd = run.state.body_qd.numpy()
        qd[:, 0, 0] = speed
        run.state.body_qd.assign(qd)
    dt = 0.002
    # Long enough for the slowest to arrive (0.5 m) and then some.
    T = 0.6 / float(speed.min()) + 0.05
    samples = run.steps(dt, round(T / dt), 10, lambda r: (r.depth(), r.state.body_q.numpy()[:, 0, 0]))
    depth = _finite_max([s[0] for s in samples])
    x_end = run.state.body_q.numpy()[:, 0, 0].astype(np.float64)
    bad = run.nonfinite()
    return [
        {
            "value": float(speed[i]),
            "travel_per_step_m": float(speed[i] * dt),
            "nonfinite": bool(bad[i]),
            "penetration_m": float(depth[i]),
            "x_end_m": float(x_end[i]),
            "dt": dt,
            "duration_s": T,
            "stable": bool(
                not bad[i] and np.isfinite(x_end[i]) and x_end[i] < 0.0 and depth[i] <= PENETRATION_MAX
            ),
        }
        for i in range(W)
    ]


def _gimbal_xml(delta: float) -> str:
    # Outer ring (hinge x), inner ring (hinge y), rotor (hinge in the x-z plane at delta from x):
    # at delta = 0 the rotor's axis lines up with the outer ring's and one rotation is lost.
    # Every COM sits on the common anchor, so nothing translates.
    a3 = f"{np.cos(delta):.12g} 0 {np.sin(delta):.12g}"
    ring = '<geom type="sphere" size="0.03" mass="0.1" contype="0" conaffinity="0"/>'
    body = (
        f'<body name="outer" pos="0 0 1"><joint name="jx" type="hinge" axis="1 0 0"/>{ring}'
        f'<body name="inner"><joint name="jy" type="hinge" axis="0 1 0"/>{ring}'
        f'<body name="rotor"><joint name="jr" type="hinge" axis="{a3}"/>'
        '<geom type="box" size="0.05 0.1 0.15" mass="1" contype="0" conaffinity="0"/>'
        "</body></body></body>"
    )
    return _mjcf("envelope_gimbal", body, 'gravity="0 0 0"')


GIMBAL_SPIN = 5.0  # [rad/s] the rotor's initial angular velocity about world z


def _run_near_singular(variant: Variant, values, quick: bool) -> list:
    rows = []
    dt, T = 0.002, 0.5 if quick else 1.0
    for deg in values:
        delta = np.radians(float(deg))
        run = make_run(_load(_gimbal_xml(delta)), variant)
        # The rotor turns at GIMBAL_SPIN about world z: w = qd_x x + qd_r a3 with a3 = (cos, 0, sin)
        # needs qd_r = w / sin(delta), qd_x = -w cos(delta) / sin(delta): joint rates ~ 1 / delta.
        qr = GIMBAL_SPIN / np.sin(delta)
        qx = -GIMBAL_SPIN * np.cos(delta) / np.sin(delta)
        if variant.joint_space:
            run.set_qvel(np.array([[qx, 0.0, qr]]))
        else:
            qd = run.state.body_qd.numpy()
            qd[0, 0, 3:] = (qx, 0.0, 0.0)
            qd[0, 1, 3:] = (qx, 0.0, 0.0)
            qd[0, 2, 3:] = (0.0, 0.0, GIMBAL_SPIN)
            run.state.body_qd.assign(qd)
        e0 = world_energy(run.model, run.state, [0])[0]
        gain, sep, ang, bad = _chain_metrics(run, dt, T, e0)
        rows.append(
            {
                "value": float(deg),
                "joint_rate": float(abs(qr)),
                "nonfinite": bad,
                "energy_gain": gain,
                "drift_m": sep,
                "axis_error_rad": ang,
                "dt": dt,
                "duration_s": T,
                "stable": not bad and gain <= ENERGY_GAIN_MAX and sep <= DRIFT_MAX and ang <= AXIS_MAX,
            }
        )
        if not rows[-1]["stable"]:
            break
    return rows


_STIFF = (
    "largest energy 1/2 m v^2 + 1/2 k (x - x_rest)^2 over the last quarter <= 1.5 x the largest over the"
    " first quarter (released 0.1 m from rest, 2 s), finite"
)

CASES = (
    Case(
        "mass_ratio_stack",
        "top box mass / bottom box mass",
        (1, 10, 100, 1000, 10000),
        (10, 1000, 10000),
        ALL,
        "contact <= 5 mm deep, top box moved <= 1 cm, finite (dt 2 ms, 1 s)",
        Sweep.MODELS,
        _run_mass_ratio_stack,
    ),
    Case(
        "mass_ratio_chain",
        "heavy / light link mass (links 1, r, 1, r)",
        (1, 10, 100, 1000, 10000),
        (10, 1000, 10000),
        ALL,
        "joint anchors <= 1 cm apart, energy gain <= 1% of g sum m x, finite (dt 2 ms, 2 s)",
        Sweep.MODELS,
        _run_mass_ratio_chain,
    ),
    Case(
        "spring",
        "joint spring k [N/m] on 1 kg at dt 10 ms (omega dt = 0.01 sqrt(k))",
        (2500, 10000, 22500, 36100, 44100, 1e5, 1e6, 1e8),
        (2500, 36100, 44100, 1e6),
        MAXIMAL + (REDUCED, REDUCED_EXPLICIT, MUJOCO),
        _STIFF,
        Sweep.WORLDS,
        lambda v, vals, q: _run_stiffness(v, vals, q, False),
    ),
    Case(
        "pd",
        "PD position gain kp [N/m] on 1 kg at dt 10 ms",
        (2500, 10000, 22500, 36100, 44100, 1e5, 1e6, 1e8),
        (2500, 36100, 44100, 1e6),
        MAXIMAL + (REDUCED, REDUCED_EXPLICIT, MUJOCO),
        _STIFF,
        Sweep.WORLDS,
        lambda v, vals, q: _run_stiffness(v, vals, q, True),
    ),
    Case(
        "timestep",
        "box pile, 1 / dt [Hz]",
        (1000, 500, 240, 120, 60, 30),
        (500, 120, 60, 30),
        ALL,
        "contact <= 5 mm deep over the last half, every box slower than 0.05 m/s at the end, finite (2 s)",
        Sweep.MODELS,
        _run_timestep,
    ),
    Case(
        "stack_height",
        "boxes in the stack",
        (5, 10, 20, 30, 40),
        (5, 10, 20),
        ALL,
        "top box within 1 cm of its start horizontally, contact <= 5 mm deep, finite (dt 2 ms, 2 s)",
        Sweep.MODELS,
        _run_stack_height,
    ),
    Case(
        "thin_rod",
        "rod length / radius (0.5 m, 1 kg)",
        (10, 100, 1000, 10000),
        (10, 1000, 10000),
        ALL,
        "joint anchors <= 1 cm apart, axis <= 0.05 rad off, energy gain <= 1% of m g L/2, finite (dt 2 ms, 2 s)",
        Sweep.MODELS,
        _run_thin_rod,
    ),
    Case(
        "high_spin",
        "spin about the intermediate axis [rad/s]",
        (10, 100, 300, 1000, 3000),
        (10, 100, 1000),
        ALL,
        "|L| within 5%, kinetic energy gain <= 1%, finite (dt 2 ms, 1 s)",
        Sweep.WORLDS,
        _run_high_spin,
    ),
    Case(
        "tunnelling",
        "1 cm box speed [m/s] at a 5 mm wall",
        (1, 3, 10, 30, 100, 1000),
        (1, 10, 100, 1000),
        ALL,
        "ends before the wall's mid-plane, contact <= 5 mm deep, finite (dt 2 ms)",
        Sweep.WORLDS,
        _run_tunnelling,
    ),
    Case(
        "near_singular",
        "gimbal: rotor axis to outer axis [deg]",
        (30, 10, 3, 1, 0.3, 0.1),
        (10, 1, 0.1),
        ALL,
        "kinetic energy gain <= 1%, joint anchors <= 1 cm apart, hinge axes <= 0.05 rad off, finite (dt 2 ms, 1 s)",
        Sweep.MODELS,
        _run_near_singular,
    ),
)


def run_case(case: Case, variant: Variant, quick: bool) -> list:
    """Rows of one case and solver variant (see ``run_envelope``)."""
    values = case.quick_values if quick else case.values
    t0 = time.perf_counter()
    try:
        measured = case.run(variant, values, quick)
        error = None
    except WarpphysError as e:  # the scene is refused by this solver: one row saying why
        measured, error = [{"value": float(values[0]), "stable": False, "nonfinite": False}], str(e)
    wall = time.perf_counter() - t0
    rows = []
    for m in measured:
        row = {
            "case": case.name,
            "solver": variant.label,
            "parameter": case.parameter,
            "criterion": case.criterion,
            "sweep": case.sweep.value,
            "engine": "mujoco" if variant.solver is None else "warpphys",
        }
        row.update(m)
        row["stable"] = bool(row["stable"])
        if error:
            row["error"] = error
        row["wall_s"] = wall / len(measured)
        rows.append(row)
    return rows


def run_envelope(quick: bool = False, progress: Callable | None = None, cases=None, variants=None) -> list:
    """Run the stability envelope on the CPU.

    Args:
        quick: the short sweep (fewer values, shorter runs: about a minute with a warm kernel
            cache) instead of the full one.
        progress: called as ``progress(done, total, label)`` after each (case, solver) sweep.
        cases: names of the cases to run (default: all of ``CASES``).
        variants: solver labels to run (default: each case's own list).

    Returns:
        One dict per value tried: ``case``, ``solver``, ``engine`` ("warpphys", or "mujoco" for
        the MuJoCo baseline), ``parameter`` (what is swept, with its unit), ``value``, ``stable``
        (bool), ``criterion`` (the stated numeric rule), ``sweep``
        ("models": stopped at the first failure; "worlds": all values at once), ``nonfinite``
        (flagged by the step), the case's measured numbers (``penetration_m``, ``drift_m``,
        ``energy_gain``, ``energy_growth``, ``momentum_change``, ``axis_error_rad``, ...),
        ``dt`` [s], ``duration_s`` [s] and ``wall_s`` (host seconds per value, compile included).
    """
    chosen = [c for c in CASES if cases is None or c.name in cases]
    if cases is not None:
        unknown = set(cases) - {c.name for c in CASES}
        if unknown:
            raise WarpphysError(
                f"envelope: unknown case(s) {sorted(unknown)}; cases: {[c.name for c in CASES]}"
            )
    jobs = [(c, v) for c in chosen for v in c.variants if variants is None or v.label in variants]
    rows = []
    for i, (case, variant) in enumerate(jobs):
        rows += run_case(case, variant, quick)
        if progress is not None:
            progress(i + 1, len(jobs), f"{case.name} / {variant.label}")
    return rows


def summarize(rows: list) -> list:
    """One dict per (case, solver): ``last_stable`` (the largest value, in sweep order, before
    the first failure; None if the first value fails), ``first_unstable`` (None if none failed),
    ``values`` tried, ``why`` (the failing row's numbers)."""
    out = {}
    for r in rows:
        key = (r["case"], r["solver"])
        s = out.setdefault(
            key,
            {
                "case": r["case"],
                "solver": r["solver"],
                "parameter": r["parameter"],
                "criterion": r["criterion"],
                "last_stable": None,
                "first_unstable": None,
                "values": [],
                "why": None,
            },
        )
        s["values"].append(r["value"])
        if s["first_unstable"] is not None:
            continue
        if r["stable"]:
            s["last_stable"] = r["value"]
        else:
            s["first_unstable"] = r["value"]
            s["why"] = r.get("error") or _why(r)
    return list(out.values())


_NUMBERS = (
    ("nonfinite", "non-finite", None),
    ("penetration_m", "depth", "m"),
    ("drift_m", "drift", "m"),
    ("energy_gain", "energy gain", "%"),
    ("energy_growth", "energy x", ""),
    ("momentum_change", "|L| change", "%"),
    ("axis_error_rad", "axis", "rad"),
    ("max_speed", "speed", "m/s"),
    ("x_end_m", "x end", "m"),
)


def _fmt(v: float) -> str:
    if v is None:
        return "-"
    if not np.isfinite(v):
        return "inf" if v > 0 else "nan"
    return f"{v:.3g}"


def _why(r: dict) -> str:
    if r.get("nonfinite"):
        return "non-finite"
    parts = []
    for key, label, unit in _NUMBERS[1:]:
        if key in r:
            v = r[key]
            if unit == "%":
                parts.append(f"{label} {_fmt(100 * v)}%")
            else:
                parts.append(f"{label} {_fmt(v)}{(' ' + unit) if unit else ''}")
    return ", ".join(parts)


def envelope_table(rows: list) -> str:
    """Markdown: one line per (case, solver) with the last stable and first failing value and
    the failing value's numbers, then each case's stated criterion."""
    summary = summarize(rows)
    lines = [
        "| case | swept | solver | last stable | first unstable | why (at the first unstable value) |",
        "|---|---|---|---|---|---|",
    ]
    for s in summary:
        lines.append(
            f"| {s['case']} | {s['parameter']} | {s['solver']} | {_fmt(s['last_stable'])} |"
            f" {_fmt(s['first_unstable'])} | {s['why'] or 'stable over ' + ', '.join(map(_fmt, s['values']))} |"
        )
    lines.append("")
    lines.append("Criteria (a value is stable when all hold):")
    lines.append("")
    seen = []
    for s in summary:
        if s["case"] not in seen:
            seen.append(s["case"])
            lines.append(f"* {s['case']}: {s['criterion']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m warpphys.envelope", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="short sweep (about a minute, warm kernel cache)")
    p.add_argument(
        "--case", action="append", help="run only this case (repeatable): " + ", ".join(c.name for c in CASES)
    )
    p.add_argument("--solver", action="append", help="run only this solver label (repeatable)")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON lines")
    a = p.parse_args(argv)
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    t0 = time.perf_counter()

    def progress(i, n, label):
        print(f"[{i}/{n}] {label} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    try:
        rows = run_envelope(a.quick, progress, a.case, a.solver)
    except WarpphysError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(envelope_table(rows))
    print(
        f"\n{'quick' if a.quick else 'full'} envelope: {len(rows)} rows in {time.perf_counter() - t0:.1f} s"
    )
    if a.json:
        with open(a.json, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())

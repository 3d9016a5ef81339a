"""Loading and checking the Acrobot MJCF, and reading its dynamics terms.

`load_model` compiles an MJCF, checks that it is the paper's Acrobot (two hinges
about -y, a motor on the elbow only, no contacts) and reads the parameters back
from the compiled model: those parameters, not a second copy, feed the analytic
model and the LQR design.  `mass_and_bias` / `mjx_terms` return the 2x2 mass
matrix and the bias h + phi (MuJoCo's qfrc_bias - qfrc_passive) in paper
coordinates, for MuJoCo C (as Python floats) and MJX.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from spong_mj.coords import paper_to_mujoco
from spong_mj.errors import InputError
from spong_mj.params import AcrobotParams
from spong_mj.scalar import scalar_program
from spong_mj.xp import namespace

JOINTS = ("shoulder", "elbow")
BODIES = ("link1", "link2")
ACTUATOR = "elbow_motor"
TIP_SITE = "tip"
HINGE_AXIS = np.array([0.0, -1.0, 0.0])
_TOL = 1e-9


def default_model_path() -> Path:
    """models/acrobot.xml: the copy packaged in a wheel, else the source checkout's."""
    packaged = resources.files("spong_mj").joinpath("_models/acrobot.xml")
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "models" / "acrobot.xml"


def model_name(source: str | Path) -> str:
    """How a result file names its model, leaking no machine's layout: 'packaged default', or the
    path relative to the working directory (absolute only where none exists, e.g. another drive)."""
    path = Path(source).resolve()
    if path == default_model_path().resolve():
        return "packaged default"
    try:
        return os.path.relpath(path)
    except ValueError:
        return str(path)


@dataclasses.dataclass(frozen=True, eq=False)
class AcrobotModel:
    """A compiled, checked Acrobot model and what was read back from it.

    mj: the compiled MjModel.  params: read back from it.  torque_per_ctrl:
    joint torque per unit of ctrl (gear x gain).  torque_range: the elbow torque
    range implied by ctrlrange, or None.  xml: the MJCF text (overrides applied).
    """

    mj: mujoco.MjModel
    params: AcrobotParams
    source: str
    xml: str
    torque_per_ctrl: float
    torque_range: tuple[float, float] | None
    armature: tuple[float, float]
    damping: tuple[float, float]

    @cached_property
    def sha256(self) -> str:
        """Hash of the MJCF text (with any overrides applied)."""
        return hashlib.sha256(self.xml.encode()).hexdigest()

    @cached_property
    def physics_sha256(self) -> str:
        """Hash of what the dynamics depend on (inertials, joints, actuator, gravity, flags):
        unchanged by edits to materials, lights, cameras or geoms, which cannot change a result."""
        mj = self.mj
        h = hashlib.sha256()
        for a in (mj.body_mass, mj.body_inertia, mj.body_ipos, mj.body_iquat, mj.body_pos, mj.body_quat,
                  mj.body_parentid, mj.jnt_type, mj.jnt_axis, mj.jnt_pos, mj.jnt_stiffness, mj.dof_damping,
                  mj.dof_armature, mj.actuator_gear, mj.actuator_gainprm, mj.actuator_ctrlrange,
                  mj.actuator_ctrllimited, mj.opt.gravity,
                  np.array([mj.opt.disableflags, mj.opt.density, mj.opt.viscosity], dtype=float)):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def make_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.mj)


def load_model(
    path: str | Path | None = None, overrides: Mapping[str, float] | None = None
) -> AcrobotModel:
    """Compile and check an Acrobot MJCF (default: models/acrobot.xml).

    overrides: parameter values (names of `AcrobotParams`) written into the
    model before compiling, e.g. {"I1": 0.09}; the result is read back and
    checked against them.
    """
    path = Path(path) if path is not None else default_model_path()
    if not path.is_file():
        raise InputError(f"model file not found: {path}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        mj = spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
        detail = "; ".join(line.strip() for line in str(exc).strip().splitlines()) or type(exc).__name__
        raise InputError(f"cannot load MJCF {path}: {detail}") from None
    check_structure(mj, str(path))
    if overrides:
        params = params_from_model(mj, str(path)).replace(overrides)
        apply_params(spec, params)
        mj = spec.compile()
        got = params_from_model(mj, str(path))
        for name, value in params.as_dict().items():
            if not math.isclose(getattr(got, name), value, rel_tol=1e-12, abs_tol=1e-12):
                raise AssertionError(f"override {name}={value} read back as {getattr(got, name)}")
    xml = spec.to_xml() if overrides else path.read_text()
    return _wrap(mj, str(path), xml)


def _wrap(mj: mujoco.MjModel, source: str, xml: str) -> AcrobotModel:
    act = 0
    gear = float(mj.actuator_gear[act, 0]) * float(mj.actuator_gainprm[act, 0])
    torque_range = None
    if mj.actuator_ctrllimited[act]:
        lo, hi = sorted(float(v) * gear for v in mj.actuator_ctrlrange[act])
        torque_range = (lo, hi)
    dofs = [mj.jnt_dofadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS]
    return AcrobotModel(
        mj=mj,
        params=params_from_model(mj, source),
        source=source,
        xml=xml,
        torque_per_ctrl=gear,
        torque_range=torque_range,
        armature=tuple(float(mj.dof_armature[i]) for i in dofs),
        damping=tuple(float(mj.dof_damping[i]) for i in dofs),
    )


def _id(mj, kind, name: str, source: str) -> int:
    i = mujoco.mj_name2id(mj, kind, name)
    if i < 0:
        label = {mujoco.mjtObj.mjOBJ_JOINT: "joint", mujoco.mjtObj.mjOBJ_BODY: "body",
                 mujoco.mjtObj.mjOBJ_SITE: "site", mujoco.mjtObj.mjOBJ_ACTUATOR: "actuator"}[kind]
        raise InputError(f"{source}: no {label} named {name!r} (an Acrobot model needs it)")
    return i


def check_structure(mj: mujoco.MjModel, source: str) -> None:
    """Refuse a model that is not the planar, elbow-driven Acrobot spong_mj assumes."""
    if mj.nq != 2 or mj.nv != 2 or mj.njnt != 2:
        raise InputError(
            f"{source}: expected 2 hinge joints (nq = nv = 2), got nq={mj.nq}, nv={mj.nv}, njnt={mj.njnt}"
        )
    bodies = [_id(mj, mujoco.mjtObj.mjOBJ_BODY, b, source) for b in BODIES]
    if mj.body_parentid[bodies[0]] != 0 or mj.body_parentid[bodies[1]] != bodies[0]:
        raise InputError(f"{source}: body link2 must be the child of link1, itself a child of the world")
    for joint, body, qposadr in zip(JOINTS, bodies, (0, 1)):
        j = _id(mj, mujoco.mjtObj.mjOBJ_JOINT, joint, source)
        if mj.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"{source}: joint {joint!r} must be a hinge")
        if mj.jnt_bodyid[j] != body or mj.jnt_qposadr[j] != qposadr:
            raise InputError(f"{source}: joint {joint!r} must be joint {qposadr} of body {BODIES[qposadr]!r}")
        if not np.allclose(mj.jnt_axis[j], HINGE_AXIS, atol=_TOL) or not np.allclose(mj.jnt_pos[j], 0, atol=_TOL):
            raise InputError(
                f"{source}: joint {joint!r} must turn about axis (0, -1, 0) at its body's origin"
                f" (got axis {mj.jnt_axis[j].tolist()}, pos {mj.jnt_pos[j].tolist()})"
            )
        if not np.allclose(mj.body_quat[body], [1, 0, 0, 0], atol=_TOL):
            raise InputError(f"{source}: body {BODIES[qposadr]!r} must not be rotated (quat 1 0 0 0)")
    if mj.nu != 1:
        raise InputError(f"{source}: expected exactly one actuator, on the elbow; got nu={mj.nu}")
    _id(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATOR, source)
    elbow = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, "elbow")
    if mj.actuator_trntype[0] != mujoco.mjtTrn.mjTRN_JOINT or mj.actuator_trnid[0, 0] != elbow:
        raise InputError(f"{source}: actuator {ACTUATOR!r} must drive joint 'elbow' (the shoulder is passive)")
    if (mj.actuator_gaintype[0] != mujoco.mjtGain.mjGAIN_FIXED
            or mj.actuator_biastype[0] != mujoco.mjtBias.mjBIAS_NONE
            or mj.actuator_dyntype[0] != mujoco.mjtDyn.mjDYN_NONE):
        raise InputError(f"{source}: actuator {ACTUATOR!r} must be a plain <motor> (torque = gear * ctrl)")
    if mj.actuator_gear[0, 0] * mj.actuator_gainprm[0, 0] == 0:
        raise InputError(f"{source}: actuator {ACTUATOR!r} has zero gear")
    contacts_off = mj.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    if not contacts_off and np.any((mj.geom_contype | mj.geom_conaffinity) != 0):
        raise InputError(f"{source}: contacts must be off (flag contact=\"disable\" or contype=conaffinity=0)")
    if mj.neq or mj.ntendon or np.any(mj.jnt_limited) or np.any(mj.dof_frictionloss):
        raise InputError(
            f"{source}: constraints (equality, tendons, joint limits, frictionloss) are not supported:"
            " the controllers and rollouts assume M qacc + bias = tau"
        )
    _id(mj, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE, source)


def params_from_model(mj: mujoco.MjModel, source: str = "model") -> AcrobotParams:
    """Read m, l, lc, I and g back from a compiled Acrobot model (checked geometry)."""
    b1, b2 = (mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES)
    tip = _id(mj, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE, source)
    if mj.site_bodyid[tip] != b2:
        raise InputError(f"{source}: site {TIP_SITE!r} must belong to body link2")

    def along_link(vec, what) -> float:
        vec = np.asarray(vec, dtype=float)
        if abs(vec[0]) > _TOL or abs(vec[1]) > _TOL or vec[2] >= 0:
            raise InputError(f"{source}: {what} must lie on the link's -z axis, got {vec.tolist()}")
        return float(-vec[2])

    def inertia_about_axis(body) -> float:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, mj.body_iquat[body])
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(mj.body_inertia[body]) @ rot.T
        return float(HINGE_AXIS @ inertia @ HINGE_AXIS)

    grav = np.asarray(mj.opt.gravity, dtype=float)
    if abs(grav[0]) > _TOL or abs(grav[1]) > _TOL or grav[2] >= 0:
        raise InputError(f"{source}: gravity must point along -z, got {grav.tolist()}")
    try:
        return AcrobotParams(
            m1=float(mj.body_mass[b1]),
            m2=float(mj.body_mass[b2]),
            l1=along_link(mj.body_pos[b2], "the elbow (body link2's position)"),
            l2=along_link(mj.site_pos[tip], f"site {TIP_SITE!r}"),
            lc1=along_link(mj.body_ipos[b1], "link1's centre of mass"),
            lc2=along_link(mj.body_ipos[b2], "link2's centre of mass"),
            I1=inertia_about_axis(b1),
            I2=inertia_about_axis(b2),
            g=float(-grav[2]),
        )
    except InputError as exc:
        if str(exc).startswith(source):
            raise
        raise InputError(f"{source}: {exc}") from None


def apply_params(spec: mujoco.MjSpec, params: AcrobotParams) -> None:
    """Write parameters into an Acrobot MjSpec (inertials, elbow and tip positions, gravity, link geoms)."""
    link1, link2 = spec.body("link1"), spec.body("link2")
    for body, m, lc, inertia in ((link1, params.m1, params.lc1, params.I1),
                                 (link2, params.m2, params.lc2, params.I2)):
        body.explicitinertial = True
        body.mass = m
        body.ipos = [0.0, 0.0, -lc]
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        # principal inertias (I, I, small) about (x, y, z); the hinge axis is y
        body.inertia = [inertia, inertia, min(1e-3, inertia)]
    link2.pos = [0.0, 0.0, -params.l1]
    spec.site("elbow").pos = [0.0, 0.0, -params.l1]
    spec.site(TIP_SITE).pos = [0.0, 0.0, -params.l2]
    for name, length in (("link1", params.l1), ("link2", params.l2)):
        geom = spec.geom(name)
        if geom is not None:
            geom.fromto = [0.0, 0.0, 0.0, 0.0, 0.0, -length]
    spec.option.gravity = [0.0, 0.0, -params.g]


# --- dynamics terms from MuJoCo C ------------------------------------------------


# paper_to_mujoco on four numbers, compiled to plain floats
_paper_to_mujoco = scalar_program(paper_to_mujoco, [0.0] * 4)

_FROM_VELOCITY_STAGE = int(mujoco.mjtStage.mjSTAGE_VEL)  # mj_forwardSkip from it: actuation, acceleration, constraint


class BoundData:
    """An MjData with its arrays bound once, as memoryviews, to functions of Python floats: cheap
    enough for every RK4 stage of the MuJoCo C loop (a memoryview's item costs half a NumPy array's).

    forward(q1, q2, dq1, dq2): write qpos = (q1, q2), qvel = (dq1, dq2) (MuJoCo coordinates),
      run the position and velocity stages and return `read()`.
    read(): M00, M10, M11 (data.M: M's lower triangle), then qfrc_bias, then qfrc_passive
      where `reads_passive`, as one list (see `split`).
    accelerate(ctrl): qacc, as a list, by the actuation, acceleration and constraint stages
      under ctrl, at the state whose position and velocity stages data holds.
    step(ctrl): one mj_step under ctrl; qpos and qvel after it, as one list.

    reads_passive: whether the model has passive forces (`has_passive_forces`) or an mjcb_passive
    callback is set; without, qfrc_passive stays +0.0 and h + phi = qfrc_bias exactly.
    """

    def __init__(self, mj: mujoco.MjModel, data: mujoco.MjData):
        if mj.M_colind.tolist() != [0, 0, 1]:
            raise InputError("BoundData reads data.M as (M00, M10, M11): the elbow's dof must be the child of"
                             " the shoulder's")
        self.mj, self.data = mj, data
        self.reads_passive = has_passive_forces(mj) or mujoco.get_mjcb_passive() is not None
        qpos, qvel, ctrl, qacc, M, bias = map(memoryview, (data.qpos, data.qvel, data.ctrl, data.qacc, data.M,
                                                           data.qfrc_bias))
        passive = memoryview(data.qfrc_passive)[:mj.nv if self.reads_passive else 0]
        fwd_position, fwd_velocity, forward_skip, mj_step = (
            mujoco.mj_fwdPosition, mujoco.mj_fwdVelocity, mujoco.mj_forwardSkip, mujoco.mj_step)

        def read() -> list:
            return M.tolist() + bias.tolist() + passive.tolist()

        def forward(q1, q2, dq1, dq2) -> list:
            qpos[0] = q1
            qpos[1] = q2
            qvel[0] = dq1
            qvel[1] = dq2
            fwd_position(mj, data)
            fwd_velocity(mj, data)
            return read()

        def accelerate(u) -> list:
            ctrl[0] = u
            forward_skip(mj, data, _FROM_VELOCITY_STAGE, True)
            return qacc.tolist()

        def step(u) -> list:
            ctrl[0] = u
            mj_step(mj, data)
            return qpos.tolist() + qvel.tolist()

        self.read, self.forward, self.accelerate, self.step = read, forward, accelerate, step

    def split(self, reading) -> tuple[list, list]:
        """(M, h + phi) of a `read()` (floats, or traced numbers): M a list of rows, h + phi a list.

        The bias in the paper's sense is qfrc_bias - qfrc_passive (MuJoCo solves
        M qacc + qfrc_bias = qfrc_passive + qfrc_actuator); the coordinate offset of
        `spong_mj.coords` leaves both unchanged.
        """
        m00, m10, m11, *forces = reading
        bias = [forces[0] - forces[2], forces[1] - forces[3]] if self.reads_passive else forces
        return [[m00, m10], [m10, m11]], bias

    def set_state(self, x) -> None:
        """Write x = (q1, q2, dq1, dq2) (paper coordinates, 4 numbers) and run the
        position and velocity stages (mass matrix, bias and passive forces)."""
        qpos, qvel = _paper_to_mujoco(x)
        self.forward(*qpos, *qvel)

    def mass_and_bias(self) -> tuple[list, list]:
        """(M, h + phi) once the position/velocity stages have run, as Python floats: `split`
        of `read()` (np.asarray gives the arrays)."""
        return self.split(self.read())


def mujoco_accelerations(M, bias, joint_torque):
    """qacc = M^-1 ((0, joint_torque) - (h + phi)) as MuJoCo's acceleration stage computes it, in
    its order of operations (mj_factorM: L = M10 / M11 as M10 (1 / M11), D0 = M00 - L M10; then
    mj_solveM with the reciprocals of D), so that on (M, h + phi) read by `BoundData` it gives
    MuJoCo's qacc bit for bit.  joint_torque: the elbow's qfrc_actuator (gear x (gain x ctrl));
    numbers, or a scalar program's traced numbers."""
    (m00, m10), (_, m11) = M
    b0, b1 = bias
    inverse_d1 = 1.0 / m11
    lower = m10 * inverse_d1
    rhs1 = joint_torque - b1
    qdd0 = (-b0 - lower * rhs1) * (1.0 / (m00 - lower * m10))
    return namespace(qdd0).stack([qdd0, rhs1 * inverse_d1 - lower * qdd0], -1)


def mass_and_bias(mj: mujoco.MjModel, data: mujoco.MjData) -> tuple[list, list]:
    """`BoundData.mass_and_bias` of an MjData whose position/velocity stages have run."""
    return BoundData(mj, data).mass_and_bias()


def set_state(mj: mujoco.MjModel, data: mujoco.MjData, x) -> None:
    """`BoundData.set_state` on data: write x (paper coordinates), run the position and velocity stages."""
    BoundData(mj, data).set_state(x)


def terms_at(model: AcrobotModel, data: mujoco.MjData, x) -> tuple[np.ndarray, np.ndarray]:
    """(M, h + phi) of MuJoCo C at state x (paper coordinates)."""
    set_state(model.mj, data, x)
    M, b = mass_and_bias(model.mj, data)
    return np.asarray(M), np.asarray(b)


def accelerations_from_terms(mj: mujoco.MjModel) -> bool:
    """Whether MuJoCo's acceleration stages give qacc = M^-1 ((0, tau) - (h + phi)) for mj, M and
    h + phi as `BoundData` reads them (eqs. 1-2): no constraint can arise (`check_structure`'s
    rule, checked again for a model edited since), the motor's torque is gear x gain x ctrl,
    neither clamped nor disabled, no control callback is set and nothing can fall asleep.
    Where it holds, the C loop solves that 2 x 2 system itself at each RK4 stage instead of
    calling MuJoCo's acceleration stages (`spong_mj.cloop`)."""
    disabled, flags = mj.opt.disableflags, mujoco.mjtDisableBit
    contacts_off = disabled & flags.mjDSBL_CONTACT or not np.any((mj.geom_contype | mj.geom_conaffinity) != 0)
    no_constraints = disabled & flags.mjDSBL_CONSTRAINT or (
        contacts_off and not (mj.neq or mj.ntendon or mj.nflex or np.any(mj.jnt_limited)
                              or np.any(mj.dof_frictionloss)))
    plain_motor = (
        mj.nu == 1 and mj.actuator_gaintype[0] == mujoco.mjtGain.mjGAIN_FIXED
        and mj.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_NONE
        and mj.actuator_dyntype[0] == mujoco.mjtDyn.mjDYN_NONE
        and not (mj.actuator_ctrllimited[0] or mj.actuator_forcelimited[0] or np.any(mj.jnt_actfrclimited))
        and not disabled & flags.mjDSBL_ACTUATION and not mj.opt.disableactuator >> mj.actuator_group[0] & 1)
    return bool(no_constraints and plain_motor and mujoco.get_mjcb_control() is None
                and not mj.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP)


def has_passive_forces(mj: mujoco.MjModel) -> bool:
    """Whether mj_passive can make qfrc_passive non-zero: joint springs and dof dampers (linear,
    polynomial, or an actuator's damping), tendons, flexes, gravity compensation, fluid forces,
    adhesion or plugins (MuJoCo 3.17's sources).  False: qfrc_passive is +0.0, whatever the state
    (an mjcb_passive callback aside)."""
    return bool(
        np.any(mj.jnt_stiffness) or np.any(mj.jnt_stiffnesspoly) or np.any(mj.dof_damping)
        or np.any(mj.dof_dampingpoly) or np.any(mj.actuator_damping) or np.any(mj.actuator_dampingpoly)
        or mj.ntendon or mj.nflex or np.any(mj.body_gravcomp) or mj.opt.density or mj.opt.viscosity
        or mj.flg_adhesion or mj.nplugin
    )

"""millsim's plant adapter: thin functions over MuJoCo's Python bindings.

Each function takes MuJoCo objects and does one thing. Every number returned is computed by
MuJoCo itself (mj_inverse, mj_fullM, mj_jac, mj_applyFT, mj_local2Global, ...), never
re-derived here, so that the Rust side can compare its own dynamics against MuJoCo's.

Results cross into Rust as plain Python values: floats, lists of floats, and row-major nested
lists for matrices (the embedding uses no numpy on the Rust side).

Conventions (MuJoCo's): quaternions are (w, x, y, z); the Jacobian is 6 x nv, linear rows
first, then angular, both in the world frame; body lists exclude the world body (id 0) and
are in body id order.

Checked against the documentation shipped with mujoco 4.0.1 (mujoco/doc/ in the package):
  mj_inverse(m, d)                                  qacc must be set before the call
  mj_fullM(m, d, dst)                               MuJoCo 4 takes the data (MjData.qM removed)
  mj_jac(m, d, jacp, jacr, point, body)             point in world coordinates, on the body
  mj_applyFT(m, d, force, torque, point, body, qfrc_target)   adds into qfrc_target
  <compiler fusestatic=... discardvisual=...>       both default to "true" for URDF
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from typing import Any, Sequence

import mujoco
import numpy as np

from millsim_refusal import ModelRefused

_OBJ_BODY = mujoco.mjtObj.mjOBJ_BODY
_OBJ_JOINT = mujoco.mjtObj.mjOBJ_JOINT
_OBJ_SITE = mujoco.mjtObj.mjOBJ_SITE

_JOINT_TYPE_NAMES = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}

_INTEGRATOR_NAMES = {
    int(mujoco.mjtIntegrator.mjINT_EULER): "euler",
    int(mujoco.mjtIntegrator.mjINT_RK4): "rk4",
    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): "implicit",
    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): "implicitfast",
}

# Compiler settings injected into every URDF: keep each link a MuJoCo body of the same name
# (fusestatic defaults to "true" for URDF and would merge fixed links, e.g. a tool flange,
# into their parent), and drop purely visual elements.
_URDF_COMPILER = {"fusestatic": "false", "discardvisual": "true"}


# --- loading -------------------------------------------------------------------------------


def load_mjcf(path: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile an MJCF file as it is; returns (model, data). ModelRefused (one line naming
    the element) when MuJoCo refuses it."""
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as error:
        # `from None`: the refusal is the model's fault; MuJoCo's own exception and this
        # frame add nothing for the user.
        raise ModelRefused(mujoco_refusal(str(error))) from None
    return model, mujoco.MjData(model)


def urdf_for_dynamics(urdf_text: str) -> str:
    """The URDF text with every <visual> and <collision> element removed and the millsim
    compiler settings injected into the <mujoco> extension element.

    Real URDFs reference meshes (package://...) that cannot be resolved here, and the dynamics
    need none of them. Without geometry MuJoCo also cannot infer an inertia from geoms for a
    link that has no <inertial>: such a link is massless, as it is for Pinocchio.
    Other settings of an existing <mujoco><compiler> extension are kept.
    """
    root = ET.fromstring(urdf_text)
    if root.tag != "robot":
        raise ValueError(f"not a URDF: the root element is <{root.tag}>, not <robot>")
    for parent in root.iter():
        for child in list(parent):
            if child.tag in ("visual", "collision"):
                parent.remove(child)
    extension = root.find("mujoco")
    if extension is None:
        extension = ET.Element("mujoco")
        root.insert(0, extension)
    compiler = extension.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(extension, "compiler")
    for key, value in _URDF_COMPILER.items():
        compiler.set(key, value)
    return ET.tostring(root, encoding="unicode")


def load_urdf(path: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile a URDF file with MuJoCo's own URDF parser, geometry stripped (see
    urdf_for_dynamics); returns (model, data). Every URDF link is a body of the same name."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    rewritten = urdf_for_dynamics(text)
    try:
        model = mujoco.MjModel.from_xml_string(rewritten)
    except ValueError as error:
        raise ModelRefused(mujoco_refusal(str(error), urdf_text=text)) from None
    return model, mujoco.MjData(model)


def load_urdf_plant(path: str, mount: dict[str, Any]) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The closed-loop plant of a URDF robot: the URDF compiled by MuJoCo's own URDF parser
    (geometry stripped, every link a body, as load_urdf), then, through mujoco.MjSpec, what
    the loop needs mounted on it; returns (model, data) compiled from that spec.

    `mount` keys: tool_link (body the tool is fixed to), site_name, site_pos (m) and site_quat
    (w, x, y, z) of the tool tip in that body's frame, joints (the moving joints in the
    controllers' dof order: one motor each, gear 1, named like the joint), torque_limits
    (True: each motor saturates at the joint's URDF effort, which MuJoCo's import puts in the
    joint's actuatorfrcrange; False: no saturation), timestep (s), gravity (m/s^2), scene
    (visual-only boxes: name, pos, quat, size as half extents, rgba) and record (a path where
    the spec is written as MJCF for the user to read; MuJoCo writes 6 significant digits
    there, so the plant is the compiled spec, never that file read back).

    Euler integrator, as the emitted MJCF of the Table 1 robot. ModelRefused (one line naming
    the link or joint) when MuJoCo refuses the URDF or the mounted spec.
    """
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        spec = mujoco.MjSpec.from_string(urdf_for_dynamics(text))
    except ValueError as error:
        raise ModelRefused(mujoco_refusal(str(error), urdf_text=text)) from None
    tool = spec.body(mount["tool_link"])
    if tool is None:
        raise ModelRefused(f"MuJoCo's import has no body for the tool link '{mount['tool_link']}'")
    tool.add_site(
        name=mount["site_name"],
        pos=[float(x) for x in mount["site_pos"]],
        quat=[float(x) for x in mount["site_quat"]],
        size=[0.004, 0.004, 0.004],
        rgba=[0.9, 0.1, 0.1, 1.0],
        group=2,
    )
    limited = bool(mount["torque_limits"])
    for name in mount["joints"]:
        joint = spec.joint(name)
        if joint is None:
            raise ModelRefused(f"MuJoCo's import has no joint '{name}'")
        if not limited:
            joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        motor = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.gainprm[0] = 1.0
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for box in mount["scene"]:
        spec.worldbody.add_geom(
            name=box["name"],
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[float(x) for x in box["pos"]],
            quat=[float(x) for x in box["quat"]],
            size=[float(x) for x in box["size"]],
            rgba=[float(x) for x in box["rgba"]],
            contype=0,
            conaffinity=0,
            group=1,
        )
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.timestep = float(mount["timestep"])
    spec.option.gravity = [float(x) for x in mount["gravity"]]
    try:
        model = spec.compile()
    except ValueError as error:
        raise ModelRefused(mujoco_refusal(str(error), urdf_text=text)) from None
    record = mount.get("record")
    if record:
        with open(record, "w", encoding="utf-8") as f:
            f.write(spec.to_xml())
    return model, mujoco.MjData(model)


# MuJoCo's compiler names the object at fault on a line of its own (mjCError in MuJoCo's
# user_objects.cc): "Element name '<name>', id <id>" with ", <info>" (e.g. "line 12") when
# the object came from an XML file. Its XML reader says "Element '<tag>', line <n>".
_COMPILER_ELEMENT = re.compile(
    r"^Element name '(?P<name>.*)', id (?P<id>-?\d+)(?:, (?P<info>.*))?$"
)
_XML_ELEMENT = re.compile(r"^Element '(?P<tag>[^']*)', line (?P<line>\d+)$")
_MESSAGE_PREFIXES = ("XML Error: ", "Error: ")


def mujoco_refusal(message: str, urdf_text: str | None = None) -> str:
    """MuJoCo's refusal (the text of the ValueError its compiler raises) as one line:
    "<what MuJoCo says> (<the element>)", further lines of MuJoCo's appended after "; ".

    For a URDF (`urdf_text`: the file as the user wrote it) a compiler element is named as
    the URDF's link or joint of that name, and line numbers are dropped: MuJoCo read the
    rewritten text of urdf_for_dynamics, whose lines are not the file's. For an MJCF file
    MuJoCo's element and line are kept as they are.
    """
    lines = [line.strip() for line in message.strip().splitlines() if line.strip()]
    if not lines:
        return "MuJoCo gave no reason"
    what = lines[0]
    for prefix in _MESSAGE_PREFIXES:
        if what.startswith(prefix):
            what = what[len(prefix) :]
            break
    where, rest = None, []
    for line in lines[1:]:
        compiler = _COMPILER_ELEMENT.match(line)
        xml = _XML_ELEMENT.match(line)
        if where is None and compiler is not None:
            where = _compiler_element(compiler, urdf_text)
        elif where is None and xml is not None:
            where = f"<{xml['tag']}> element"
            if urdf_text is None:
                where += f", line {xml['line']}"
        else:
            rest.append(line)
    text = what if where is None else f"{what} ({where})"
    return "; ".join([text, *rest])


def _compiler_element(match: re.Match, urdf_text: str | None) -> str:
    name, info = match["name"], match["info"]
    if not name:
        where = f"element id {match['id']}"
    elif urdf_text is None:
        where = f"element '{name}'"
    else:
        links, joints = _urdf_names(urdf_text)
        kinds = [kind for kind, names in (("link", links), ("joint", joints)) if name in names]
        where = f"{' or '.join(kinds) or 'element'} '{name}'"
    if info and urdf_text is None:
        where += f", {info}"
    return where


def _urdf_names(urdf_text: str) -> tuple[set[str], set[str]]:
    """Names of the URDF's links and joints (empty when the text does not parse)."""
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError:
        return set(), set()
    return (
        {e.get("name", "") for e in root.findall("link")},
        {e.get("name", "") for e in root.findall("joint")},
    )


def make_rigid_body(model: mujoco.MjModel) -> None:
    """Reduce the model, in place, to the rigid-body dynamics M(q) qdd + c(q, qd) + g(q).

    mj_inverse returns the total generalized force, passive and constraint terms included, and
    MuJoCo's URDF import turns <dynamics damping friction> into joint damping and friction loss
    and <limit> into limited ranges. Removed here: joint damping, friction loss, armature (it
    adds to the mass matrix diagonal), joint springs, gravity compensation, joint limits
    (jnt_limited), contacts and all other constraint forces, fluid forces. The integrator is
    set to Euler (mj_inverse is not consistent with RK4).
    """
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.jnt_stiffness[:] = 0.0
    model.body_gravcomp[:] = 0.0
    model.jnt_limited[:] = 0
    model.opt.density = 0.0
    model.opt.viscosity = 0.0
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)


# --- names ---------------------------------------------------------------------------------


def _name(model: mujoco.MjModel, obj: Any, index: int) -> str:
    return mujoco.mj_id2name(model, obj, index) or ""


def body_id(model: mujoco.MjModel, name: str) -> int:
    """The id of the body called `name`; KeyError naming the known bodies otherwise."""
    index = mujoco.mj_name2id(model, _OBJ_BODY, name)
    if index < 0:
        raise KeyError(f"no body named {name!r}; bodies: {body_names(model)}")
    return index


def body_names(model: mujoco.MjModel) -> list[str]:
    """Names of all bodies except the world, in body id order."""
    return [_name(model, _OBJ_BODY, i) for i in range(1, model.nbody)]


def info(model: mujoco.MjModel) -> dict[str, Any]:
    """Sizes and names: nq, nv, nu, bodies (world excluded, id order), the joints that have a
    dof (in dof order, one entry per joint) with their type, sites, and the MuJoCo version."""
    joints = sorted(
        (j for j in range(model.njnt) if model.jnt_dofadr[j] >= 0),
        key=lambda j: int(model.jnt_dofadr[j]),
    )
    return {
        "nq": int(model.nq),
        "nv": int(model.nv),
        "nu": int(model.nu),
        "body_names": body_names(model),
        "body_parent_ids": [int(model.body_parentid[i]) for i in range(1, model.nbody)],
        "joint_names": [_name(model, _OBJ_JOINT, j) for j in joints],
        "joint_types": [_JOINT_TYPE_NAMES.get(int(model.jnt_type[j]), "unknown") for j in joints],
        "joint_body_ids": [int(model.jnt_bodyid[j]) for j in joints],
        "site_names": [_name(model, _OBJ_SITE, s) for s in range(model.nsite)],
        "timestep": float(model.opt.timestep),
        "gravity": [float(x) for x in model.opt.gravity],
        "integrator": _INTEGRATOR_NAMES.get(int(model.opt.integrator), "unknown"),
        "mujoco_version": mujoco.mj_versionString(),
    }


def site_frame(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> dict[str, Any]:
    """The body a site is attached to and the site's pose in that body's frame (model
    constants site_pos, site_quat (w, x, y, z)). `data` is unused; kept for a uniform API."""
    del data
    index = mujoco.mj_name2id(model, _OBJ_SITE, name)
    if index < 0:
        sites = [_name(model, _OBJ_SITE, s) for s in range(model.nsite)]
        raise KeyError(f"no site named {name!r}; sites: {sites}")
    body = int(model.site_bodyid[index])
    return {
        "body_name": _name(model, _OBJ_BODY, body),
        "pos": [float(x) for x in model.site_pos[index]],
        "quat": [float(x) for x in model.site_quat[index]],
    }


# --- evaluation ----------------------------------------------------------------------------


def _vector(values: Sequence[float], size: int, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape[0] != size:
        raise ValueError(f"{what} has {array.shape[0]} entries, the model needs {size}")
    return array


def evaluate(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    q: Sequence[float],
    qd: Sequence[float],
    qdd: Sequence[float],
    body_name: str,
    point_in_body: Sequence[float],
    force_world: Sequence[float],
    torque_world: Sequence[float],
) -> dict[str, Any]:
    """MuJoCo's dynamics and kinematics at one state, as plain lists.

    Keys: qfrc_inverse (mj_inverse at q, qd, qdd), mass_matrix (mj_fullM, nv x nv), bias
    (qfrc_bias at q, qd), gravity (qfrc_bias at q, qd = 0), body_pos / body_quat (xpos,
    xquat of every body but the world), point_world (the point on `body_name` given in that
    body's frame), jacobian (6 x nv at that point: linear rows, then angular), wrench_qfrc
    (mj_applyFT of force_world at the point and torque_world, i.e. J^T [f; t]).

    Overwrites data.qpos, qvel, qacc and leaves data at (q, qd, qdd).
    """
    q = _vector(q, model.nq, "q")
    qd = _vector(qd, model.nv, "qd")
    qdd = _vector(qdd, model.nv, "qdd")
    point_in_body = _vector(point_in_body, 3, "point_in_body")
    force_world = _vector(force_world, 3, "force_world")
    torque_world = _vector(torque_world, 3, "torque_world")
    body = body_id(model, body_name)

    # Gravity: qfrc_bias with zero velocity (mj_inverse runs position and velocity stages).
    data.qpos[:] = q
    data.qvel[:] = 0.0
    data.qacc[:] = 0.0
    mujoco.mj_inverse(model, data)
    gravity = data.qfrc_bias.tolist()

    # The state asked for.
    data.qvel[:] = qd
    data.qacc[:] = qdd
    mujoco.mj_inverse(model, data)
    qfrc_inverse = data.qfrc_inverse.tolist()
    bias = data.qfrc_bias.tolist()

    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)

    point_world = np.zeros(3)
    frame_unused = np.zeros(9)
    mujoco.mj_local2Global(
        data, point_world, frame_unused, point_in_body, np.array([1.0, 0.0, 0.0, 0.0]), body, 0
    )

    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, jacr, point_world, body)

    wrench_qfrc = np.zeros(model.nv)
    mujoco.mj_applyFT(model, data, force_world, torque_world, point_world, body, wrench_qfrc)

    return {
        "qfrc_inverse": qfrc_inverse,
        "mass_matrix": mass_matrix.tolist(),
        "bias": bias,
        "gravity": gravity,
        "body_pos": data.xpos[1:].tolist(),
        "body_quat": data.xquat[1:].tolist(),
        "point_world": point_world.tolist(),
        "jacobian": np.vstack([jacp, jacr]).tolist(),
        "wrench_qfrc": wrench_qfrc.tolist(),
    }


# --- stepping ------------------------------------------------------------------------------
#
# The lockstep loop drives mj_step1 / mj_step2 itself (see src/plant/stepping.rs). The
# functions here set the plant up; the per-step work is two calls, mj_step1(model, data) and
# mj_step2(model, data), with Rust reading and writing the numpy views returned by
# stepping_views directly (they alias mjData memory, so no Python code runs for that).
#
# Checked against the documentation shipped with mujoco 4.0.1 (and, where marked, by
# experiment with that version):
#   mj_step1 / mj_step2       not for RK4 (mj_step2 then integrates with Euler)
#   mj_checkPos/Vel/Acc       reset the state (mj_resetData) when a value is NaN or above
#                             mjMAXVAL = 1e10 and raise mjWARN_BADQPOS/QVEL/QACC; the reset
#                             zeroes every warning counter before counting the new one
#                             (experiment), so a counter can also go down
#   mjWARN_BADCTRL            (experiment) a ctrl that is NaN or above 1e10 is ignored for that
#                             step: zero actuator force, no reset, the step goes on
#   xfrc_applied              (force, torque) per body, acting at the body's centre of mass
#                             xipos; persists between steps (mj_resetData clears it)
#   mujoco.FatalError         what the bindings raise when MuJoCo calls mju_error

_DIVERGENCE_WARNINGS = {
    "mjWARN_BADQPOS": int(mujoco.mjtWarning.mjWARN_BADQPOS),
    "mjWARN_BADQVEL": int(mujoco.mjtWarning.mjWARN_BADQVEL),
    "mjWARN_BADQACC": int(mujoco.mjtWarning.mjWARN_BADQACC),
    "mjWARN_BADCTRL": int(mujoco.mjtWarning.mjWARN_BADCTRL),
}


def set_timestep(model: mujoco.MjModel, dt: float) -> None:
    """opt.timestep = dt (s); dt must be finite and positive."""
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"timestep {dt!r}: must be a finite positive number of seconds")
    model.opt.timestep = dt


def set_gravity(model: mujoco.MjModel, gravity: Sequence[float]) -> None:
    """opt.gravity = gravity (m/s^2, world frame)."""
    model.opt.gravity[:] = _vector(gravity, 3, "gravity")


def reset(
    model: mujoco.MjModel, data: mujoco.MjData, q: Sequence[float], qd: Sequence[float]
) -> None:
    """mj_resetData (time = 0; ctrl, applied forces, warnings and solver state cleared), then
    qpos = q, qvel = qd and mj_forward, so every derived quantity matches the new state."""
    q = _vector(q, model.nq, "q")
    qd = _vector(qd, model.nv, "qd")
    mujoco.mj_resetData(model, data)
    data.qpos[:] = q
    data.qvel[:] = qd
    mujoco.mj_forward(model, data)


def quiet_log() -> None:
    """Stop MuJoCo's default log handler writing MUJOCO_LOG.TXT into the current directory
    and printing its warnings (it does both for every warning): the stepping loop reads the
    warning counters after each step and reports what MuJoCo raised with the run, the
    controller and the time it belongs to. Process-wide."""
    config = mujoco.MjLogConfig.get()
    config.logto_file = False
    config.logto_console = False
    config.set()


def stepping_views(model: mujoco.MjModel, data: mujoco.MjData, site_name: str) -> dict[str, Any]:
    """What the Rust stepping loop needs, for the tool site `site_name`.

    Numpy views into mjData (valid while `data` lives; MuJoCo never reallocates them):
    qpos, qvel, qacc, ctrl; site_xpos (3) and site_xmat (9, row-major) of the site;
    body_xipos (3, the centre of mass) and body_xfrc_applied (6: force, torque) of the
    site's body; warning_number and warning_lastinfo (int32, one per mjtWarning);
    joint_xaxis and joint_xanchor (njnt x 3: each joint's axis and anchor in the world after
    the position stage). Also the step functions, whether the Euler step damps implicitly (mujoco.mj_step1, mujoco.mj_step2), the
    indices of the divergence warnings by name, the site's body name, the actuator names,
    and the joint id and type of every dof.
    """
    site = mujoco.mj_name2id(model, _OBJ_SITE, site_name)
    if site < 0:
        sites = [_name(model, _OBJ_SITE, s) for s in range(model.nsite)]
        raise KeyError(f"no site named {site_name!r}; sites: {sites}")
    body = int(model.site_bodyid[site])
    return {
        "step1": mujoco.mj_step1,
        "step2": mujoco.mj_step2,
        "qpos": data.qpos,
        "qvel": data.qvel,
        "qacc": data.qacc,
        "ctrl": data.ctrl,
        "site_xpos": data.site_xpos[site],
        "site_xmat": data.site_xmat[site],
        "body_xipos": data.xipos[body],
        "body_xfrc_applied": data.xfrc_applied[body],
        "warning_number": data.warning.number,
        "warning_lastinfo": data.warning.lastinfo,
        "divergence_warnings": dict(_DIVERGENCE_WARNINGS),
        "warning_names": [mujoco.mjtWarning(i).name for i in range(int(mujoco.mjtWarning.mjNWARNING))],
        "body_name": _name(model, _OBJ_BODY, body),
        "actuator_names": [
            _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(model.nu)
        ],
        "njnt": int(model.njnt),
        "joint_xaxis": data.xaxis,
        "joint_xanchor": data.xanchor,
        # Euler integrates joint damping implicitly unless eulerdamp is disabled: qacc after a
        # step is then not the acceleration that moved the state (computation chapter,
        # "Integrators").
        "implicit_damping": bool(
            int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_EULER)
            and bool((model.dof_damping > 0).any())
            and not (int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP))
        ),
        "dof_joint_ids": [int(model.dof_jntid[i]) for i in range(model.nv)],
        "dof_joint_types": [
            _JOINT_TYPE_NAMES.get(int(model.jnt_type[model.dof_jntid[i]]), "unknown")
            for i in range(model.nv)
        ],
    }

"""An independent reference for the plant: Pinocchio's rigid-body algorithms on a URDF.

`evaluate_urdf` returns the same dict as `millsim_plant.evaluate`, in MuJoCo's ordering, so
the two can be compared entry by entry:
  qfrc_inverse  rnea(q, v, a)
  mass_matrix   crba(q), upper triangle symmetrised (Pinocchio fills only the upper part)
  bias          nonLinearEffects(q, v)
  gravity       computeGeneralizedGravity(q)
  body_pos/quat placements (oMf) of the BODY frames named like the MuJoCo bodies
  jacobian      getFrameJacobian(..., LOCAL_WORLD_ALIGNED) at an operational frame added at
                the tool point: linear rows first, then angular, world axes
  wrench_qfrc   J^T [f; t]

Joint order and configuration differ from MuJoCo's and are mapped by joint name: Pinocchio
orders joints its own way and represents a continuous (unbounded revolute) joint with two
configuration numbers (cos, sin) where MuJoCo has one angle. Only 1-dof joints are mapped
(revolute, continuous, prismatic; axis-aligned or not).

When Pinocchio cannot build the model, or its model does not line up with MuJoCo's (a link
or joint missing, a joint of more than one dof), ModelRefused says so in one line naming the
element.

Requires the test requirements (`python/setup.sh --test`).
"""

from __future__ import annotations

import os
import sys
import tempfile
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from millsim_refusal import ModelRefused

_TOOL_FRAME = "millsim_tool_point"

# Cache of built models: (path, mtime, link, point) -> (model, data, tool frame id).
_CACHE: dict[tuple, tuple[Any, Any, int]] = {}


def _model_with_tool_frame(path: str, link: str, point_in_body: Sequence[float]):
    key = (os.path.abspath(path), os.path.getmtime(path), link, tuple(float(x) for x in point_in_body))
    cached = _CACHE.get(key)
    if cached is not None:
        return cached
    model = _build_model(path)
    link_id = _body_frame_id(model, link)
    link_frame = model.frames[link_id]
    placement = link_frame.placement * pin.SE3(np.eye(3), np.asarray(point_in_body, dtype=float))
    tool_id = model.addFrame(
        pin.Frame(_TOOL_FRAME, link_frame.parentJoint, link_id, placement, pin.FrameType.OP_FRAME)
    )
    entry = (model, model.createData(), tool_id)
    _CACHE[key] = entry
    return entry


def _build_model(path: str):
    """pin.buildModelFromUrdf(path); ModelRefused with urdfdom's reason when it fails.

    Pinocchio's exception then only says the file "does not contain a valid URDF model"; the
    reason (e.g. "No name given for the robot.") is what urdfdom wrote to the C stderr (fd 2)
    just before, with its own source file and line. So fd 2 is sent to a temporary file for
    the call: on failure its "Error:" lines become the message, on success whatever urdfdom
    wrote (warnings) goes on to stderr as before.
    """
    sys.stderr.flush()
    with tempfile.TemporaryFile() as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            model, failure = pin.buildModelFromUrdf(path), None
        except (RuntimeError, ValueError) as error:
            model, failure = None, error
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        sink.seek(0)
        console = sink.read().decode("utf-8", errors="replace")
    if failure is None:
        if console:
            os.write(2, console.encode("utf-8"))
        return model
    raise ModelRefused(_urdfdom_reason(console) or str(failure).strip()) from None


def _urdfdom_reason(console: str) -> str:
    """urdfdom's "Error:" messages as one line, without their "at line N in <file>" (a place
    in urdfdom's sources, not in the URDF)."""
    reasons = []
    for line in console.splitlines():
        line = line.strip()
        if line.startswith("Error:"):
            reasons.append(line[len("Error:") :].strip())
    return "; ".join(r for r in reasons if r)


def _body_frame_id(model, name: str) -> int:
    if not model.existFrame(name, pin.FrameType.BODY):
        bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ModelRefused(
            f"no link (BODY frame) named '{name}' (its links: {', '.join(bodies)})"
        )
    return model.getFrameId(name, pin.FrameType.BODY)


def joint_layout(model, joint_names: Sequence[str]) -> list[tuple[int, int, int]]:
    """For each MuJoCo joint (1 dof, in MuJoCo dof order): (Pinocchio idx_q, nq, idx_v).
    Every Pinocchio joint must be among them; ModelRefused otherwise."""
    known = ", ".join(list(model.names)[1:]) or "none"
    layout = []
    for name in joint_names:
        if not model.existJointName(name):
            raise ModelRefused(f"no joint named '{name}' (its joints: {known})")
        joint = model.joints[model.getJointId(name)]
        if joint.nv != 1 or joint.nq not in (1, 2):
            raise ModelRefused(
                f"joint '{name}' is {joint.shortname()} (nq={joint.nq}, nv={joint.nv}); "
                "only 1-dof joints are mapped"
            )
        layout.append((joint.idx_q, joint.nq, joint.idx_v))
    if len(layout) != model.nv or len({v for _, _, v in layout}) != model.nv:
        raise ModelRefused(
            f"MuJoCo lists {len(layout)} joints, Pinocchio has {model.nv} dofs "
            f"(its joints: {known})"
        )
    return layout


def _tool_jacobian(model, data, tool_id: int, q_pin: np.ndarray) -> np.ndarray:
    """getFrameJacobian(..., LOCAL_WORLD_ALIGNED) of the tool frame: 6 x model.nv.

    A frame on the universe joint (joint 0: the link is the root or welded to it by fixed
    joints) moves with no dof, so its Jacobian is zero, exactly; it is returned as such
    without asking Pinocchio. Pinocchio 4.1.0 cannot be asked when the model has no dof:
    translateJointJacobian (pinocchio/src/algorithm/jacobian.hxx) takes joint 0 for a mimic
    joint (mimic_joint_supports[0] is [0]) and reads data.non_mimic_parents_fromRow[0], a
    vector with one entry per dof, here none; the process dies of a segmentation fault at
    address 0 (measured with gdb on hector's quadrotor_base.urdf and iris_simple.urdf of
    example-robot-data). With dofs Pinocchio returns the same zeros.
    """
    if model.frames[tool_id].parentJoint == 0:
        return np.zeros((6, model.nv))
    pin.computeJointJacobians(model, data, q_pin)
    jacobian = pin.getFrameJacobian(model, data, tool_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    # eigenpy returns a 6 x 1 matrix (a model with one dof) as a 1-D array of 6.
    return np.asarray(jacobian).reshape(6, model.nv)


def evaluate_urdf(
    path: str,
    joint_names: Sequence[str],
    q: Sequence[float],
    qd: Sequence[float],
    qdd: Sequence[float],
    body_names: Sequence[str],
    link_name: str,
    point_in_body: Sequence[float],
    force_world: Sequence[float],
    torque_world: Sequence[float],
    gravity: Sequence[float],
) -> dict[str, Any]:
    """Pinocchio's evaluation of the URDF at MuJoCo's (q, qd, qdd) (MuJoCo's joint order and
    one angle per joint), in MuJoCo's ordering. `body_names` lists the MuJoCo bodies (URDF
    links) whose poses to return; `gravity` is the MuJoCo model's opt.gravity."""
    model, data, tool_id = _model_with_tool_frame(path, link_name, point_in_body)
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    layout = joint_layout(model, joint_names)
    n = len(layout)
    for what, values in (("q", q), ("qd", qd), ("qdd", qdd)):
        if len(values) != n:
            raise ValueError(f"{what} has {len(values)} entries, the model needs {n}")

    q_pin = np.zeros(model.nq)
    v_pin = np.zeros(model.nv)
    a_pin = np.zeros(model.nv)
    for k, (idx_q, nq, idx_v) in enumerate(layout):
        if nq == 1:
            q_pin[idx_q] = q[k]
        else:  # continuous joint: (cos, sin)
            q_pin[idx_q] = np.cos(q[k])
            q_pin[idx_q + 1] = np.sin(q[k])
        v_pin[idx_v] = qd[k]
        a_pin[idx_v] = qdd[k]
    order = [idx_v for _, _, idx_v in layout]  # MuJoCo dof k is Pinocchio dof order[k]

    tau = pin.rnea(model, data, q_pin, v_pin, a_pin).copy()
    mass = np.asarray(pin.crba(model, data, q_pin)).reshape(model.nv, model.nv).copy()
    mass = np.triu(mass) + np.triu(mass, 1).T
    bias = pin.nonLinearEffects(model, data, q_pin, v_pin).copy()
    gravity_torque = pin.computeGeneralizedGravity(model, data, q_pin).copy()

    pin.forwardKinematics(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    jacobian = _tool_jacobian(model, data, tool_id, q_pin)[:, order]
    wrench = np.concatenate([np.asarray(force_world, float), np.asarray(torque_world, float)])

    body_pos, body_quat = [], []
    for name in body_names:
        placement = data.oMf[_body_frame_id(model, name)]
        x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
        body_pos.append(placement.translation.tolist())
        body_quat.append([float(w), float(x), float(y), float(z)])

    return {
        "qfrc_inverse": tau[order].tolist(),
        "mass_matrix": mass[np.ix_(order, order)].tolist(),
        "bias": bias[order].tolist(),
        "gravity": gravity_torque[order].tolist(),
        "body_pos": body_pos,
        "body_quat": body_quat,
        "point_world": data.oMf[tool_id].translation.tolist(),
        "jacobian": jacobian.tolist(),
        "wrench_qfrc": (jacobian.T @ wrench).tolist(),
    }


def check_loads(path: str) -> int:
    """Builds the URDF's model (cached by nothing); ModelRefused with urdfdom's reason when
    Pinocchio cannot. Returns the model's nv."""
    return int(_build_model(path).nv)

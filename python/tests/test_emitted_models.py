"""The emitted MJCF and URDF of the Table 1 robot, read by MuJoCo (and Pinocchio).

The files are the committed `models/table1_milling_robot.{xml,urdf}` (a Rust test checks
that `millsim emit` reproduces them byte for byte). What is checked here:

- MuJoCo reads the MJCF's numbers exactly (the decimal text round-trips);
- the MJCF and the URDF, both read by MuJoCo, are the same robot;
- masses, centres of mass and inertias, and the DH frames and tool frame E at several
  configurations, against a standard-DH computation straight from the TOML model file
  (independent of the Rust code);
- the scene geoms are visual only; the options and actuators are what the harness needs;
- Pinocchio (urdfdom) reads the URDF to the same mass matrix, when it is installed.

Run with the project venv: `.venv/bin/python -m pytest python/tests/test_emitted_models.py`.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
MODEL_TOML = REPO / "models" / "table1_robot.toml"
MJCF = REPO / "models" / "table1_milling_robot.xml"
URDF = REPO / "models" / "table1_milling_robot.urdf"

MM = 1e-3
KG_MM2 = 1e-6
LINKS = [f"link{i}" for i in range(1, 7)]

# Tolerances, each with its reason.
# Poses composed through up to 8 rigid transforms with entries of O(1 m) and O(1): each
# product rounds at ~1e-16 relative, and the DH reference here multiplies matrices in a
# different order than MuJoCo (quaternions): a few 1e-16 m per step, 1e-14 is ample and
# still catches any wrong sign, unit or offset by 11 orders of magnitude.
POSE_TOL = 1e-14
# MuJoCo diagonalises `fullinertia` (eigen decomposition, then a quaternion); rebuilding
# the tensor from principal moments and axes loses a few ulps of the largest moment.
INERTIA_REL_TOL = 1e-13
# URDF orientations are rpy angles: atan2 on our side, sin/cos on MuJoCo's side.
RPY_QUAT_TOL = 1e-15
# Mass matrices of the two files: the same algorithm on data that differ by the rpy
# roundings above and by the inertia diagonalisation, relative to the largest entry.
MASS_MATRIX_REL_TOL = 1e-13


@pytest.fixture(scope="module")
def model_file() -> dict:
    with MODEL_TOML.open("rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module")
def mjcf() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MJCF))


def load_urdf(keep_frames: bool) -> mujoco.MjModel:
    """The URDF through MuJoCo's URDF parser. With `keep_frames`, the massless frame links
    stay bodies (MuJoCo fuses static bodies of a URDF into their parents by default)."""
    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.compiler.fusestatic = not keep_frames
    return spec.compile()


@pytest.fixture(scope="module")
def urdf_fused() -> mujoco.MjModel:
    return load_urdf(keep_frames=False)


@pytest.fixture(scope="module")
def urdf_frames() -> mujoco.MjModel:
    return load_urdf(keep_frames=True)


# --- standard DH straight from the TOML file -------------------------------------------


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def homogeneous(rotation: np.ndarray, translation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def dh_frames(model_file: dict, q: np.ndarray) -> list[np.ndarray]:
    """World poses of DH frames 1..6: T_{i-1,i} = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    frames = []
    pose = np.eye(4)
    for link, qi in zip(model_file["link"], q):
        theta = qi + math.radians(link.get("theta_offset_deg", 0.0))
        step = (
            homogeneous(rot_z(theta), [0, 0, 0])
            @ homogeneous(np.eye(3), [link["a_mm"] * MM, 0, link["d_mm"] * MM])
            @ homogeneous(rot_x(math.radians(link["alpha_deg"])), [0, 0, 0])
        )
        pose = pose @ step
        frames.append(pose)
    return frames


def tool_frame(model_file: dict, q: np.ndarray) -> np.ndarray:
    """World pose of frame E: frame 6, then the position and Cardan x-y'-z'' angles."""
    tf = model_file["tool_frame"]
    a, b, c = (math.radians(v) for v in tf["cardan_xyz_deg"])
    six_from_tool = homogeneous(rot_x(a) @ rot_y(b) @ rot_z(c), np.array(tf["position_mm"]) * MM)
    return dh_frames(model_file, q)[-1] @ six_from_tool


def inertia_tensor_si(link: dict, convention: str) -> np.ndarray:
    xx, yy, zz, xy, yz, zx = (v * KG_MM2 for v in link["inertia_kg_mm2"])
    if convention == "product_integral":
        xy, yz, zx = -xy, -yz, -zx
    return np.array([[xx, xy, zx], [xy, yy, yz], [zx, yz, zz]])


def configurations(count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(20240601)
    return [np.zeros(6)] + [rng.uniform(-math.pi, math.pi, 6) for _ in range(count)]


def mujoco_tensor(m: mujoco.MjModel, body: int) -> np.ndarray:
    """Rotational inertia about the centre of mass in body axes, rebuilt from MuJoCo's
    principal moments and principal axes."""
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, m.body_iquat[body])
    rotation = rotation.reshape(3, 3)
    return rotation @ np.diag(m.body_inertia[body]) @ rotation.T


def body_ids(m: mujoco.MjModel, names) -> list[int]:
    return [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names]


# --- tests -------------------------------------------------------------------------------


def test_mujoco_reads_the_mjcf_numbers_exactly(mjcf):
    """Python's float() and MuJoCo's parser both round correctly, so equality here means
    MuJoCo holds the very doubles the Rust emitter wrote (a Rust test checks that the text
    parses back to the model's doubles)."""
    root = ET.parse(MJCF).getroot()

    def floats(text: str) -> np.ndarray:
        return np.array([float(v) for v in text.split()])

    for element in root.iter("body"):
        body = mjcf.body(element.get("name"))
        assert np.array_equal(mjcf.body_pos[body.id], floats(element.get("pos")))
        inertial = element.find("inertial")
        assert mjcf.body_mass[body.id] == float(inertial.get("mass"))
        assert np.array_equal(mjcf.body_ipos[body.id], floats(inertial.get("pos")))
        # Quaternions are normalised by MuJoCo; ours are unit to an ulp.
        quat = floats(element.get("quat"))
        assert np.max(np.abs(mjcf.body_quat[body.id] - quat / np.linalg.norm(quat))) <= 2.3e-16
        full = floats(inertial.get("fullinertia"))
        expected = np.array(
            [
                [full[0], full[3], full[4]],
                [full[3], full[1], full[5]],
                [full[4], full[5], full[2]],
            ]
        )
        scale = np.max(np.abs(expected))
        assert np.max(np.abs(mujoco_tensor(mjcf, body.id) - expected)) <= INERTIA_REL_TOL * scale
    option = root.find("option")
    assert mjcf.opt.timestep == float(option.get("timestep"))
    assert np.array_equal(mjcf.opt.gravity, floats(option.get("gravity")))


def test_options_joints_and_actuators(mjcf, model_file):
    assert mjcf.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert np.array_equal(mjcf.opt.gravity, model_file["robot"]["gravity_m_per_s2"])
    assert mjcf.nq == mjcf.nv == mjcf.nu == 6
    assert mjcf.nbody == 7
    for i, link in enumerate(model_file["link"]):
        joint = mjcf.joint(f"joint{i + 1}")
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert not mjcf.jnt_limited[joint.id] and not mjcf.jnt_actfrclimited[joint.id]
        assert mjcf.body(f"link{i + 1}").id == i + 1  # our body order is MuJoCo's
        assert mjcf.jnt_dofadr[joint.id] == i
        assert mjcf.dof_armature[i] == link.get("armature_kg_m2", 0.0)
        assert mjcf.dof_damping[i] == link.get("damping_nms_per_rad", 0.0)
        assert mjcf.dof_frictionloss[i] == link.get("friction_nm", 0.0)
        actuator = mjcf.actuator(f"joint{i + 1}")
        assert mjcf.actuator_trntype[actuator.id] == mujoco.mjtTrn.mjTRN_JOINT
        assert mjcf.actuator_trnid[actuator.id, 0] == joint.id
        assert mjcf.actuator_gear[actuator.id, 0] == 1.0
        assert not mjcf.actuator_ctrllimited[actuator.id]
        assert not mjcf.actuator_forcelimited[actuator.id]
        assert mjcf.actuator_gaintype[actuator.id] == mujoco.mjtGain.mjGAIN_FIXED
        assert mjcf.actuator_biastype[actuator.id] == mujoco.mjtBias.mjBIAS_NONE
    # A torque motor: qfrc_actuator equals ctrl.
    data = mujoco.MjData(mjcf)
    data.ctrl[:] = [1e4, -2e4, 3e3, -4e2, 50.0, -6.0]
    mujoco.mj_forward(mjcf, data)
    assert np.array_equal(data.qfrc_actuator, data.ctrl)


def test_visual_geoms_neither_collide_nor_weigh(mjcf, model_file):
    names = {mjcf.geom(i).name for i in range(mjcf.ngeom)}
    assert names == {"workpiece", "platform", "tool_flutes", "tool_shank"}
    assert np.all(mjcf.geom_contype == 0) and np.all(mjcf.geom_conaffinity == 0)
    assert np.all(mjcf.geom_group == 1)
    masses = [link["mass_kg"] for link in model_file["link"]]
    assert np.array_equal(mjcf.body_mass[1:], masses)


def test_scene_geometry_matches_the_model_file(mjcf, model_file):
    data = mujoco.MjData(mjcf)
    mujoco.mj_kinematics(mjcf, data)
    for name in ("workpiece", "platform"):
        section = model_file[name]
        geom = mjcf.geom(name)
        size = np.array(section["size_mm"]) * MM
        assert np.allclose(mjcf.geom_size[geom.id], size / 2, rtol=0, atol=1e-16)
        top = np.array(section["top_face_center_mm"]) * MM
        top_of_geom = data.geom_xpos[geom.id] + np.array([0, 0, size[2] / 2])
        assert np.max(np.abs(top_of_geom - top)) <= POSE_TOL
    tool = model_file["tool"]
    flutes, shank = mjcf.geom("tool_flutes"), mjcf.geom("tool_shank")
    assert mjcf.geom_size[flutes.id, 0] == tool["cutting_diameter_mm"] * MM / 2
    assert mjcf.geom_size[shank.id, 0] == tool["shank_diameter_mm"] * MM / 2
    tip = mjcf.site("tool_tip").id
    axis = data.site_xmat[tip].reshape(3, 3)[:, 2]
    # The flutes run from the tip to L_2 along z_E, the shank from L_2 to L_1.
    flute_length = tool["flute_length_mm"] * MM
    overall = tool["overall_length_mm"] * MM
    for geom, start, end in ((flutes, 0.0, flute_length), (shank, flute_length, overall)):
        center = data.site_xpos[tip] + axis * (start + end) / 2
        assert np.max(np.abs(data.geom_xpos[geom.id] - center)) <= POSE_TOL
        assert abs(mjcf.geom_size[geom.id, 1] - (end - start) / 2) <= 1e-17
        geom_axis = data.geom_xmat[geom.id].reshape(3, 3)[:, 2]
        assert np.max(np.abs(geom_axis - axis)) <= 1e-15


def test_masses_and_inertias_match_the_model_file(mjcf, model_file):
    """World centre of mass and world inertia of every link at q = 0, against the TOML
    values (frame i, mm, kg*mm^2) placed with standard DH."""
    data = mujoco.MjData(mjcf)
    mujoco.mj_kinematics(mjcf, data)
    frames = dh_frames(model_file, np.zeros(6))
    convention = model_file["robot"]["inertia_products"]
    for link, pose, body in zip(model_file["link"], frames, body_ids(mjcf, LINKS)):
        assert mjcf.body_mass[body] == link["mass_kg"]
        com = pose[:3, :3] @ (np.array(link["com_mm"]) * MM) + pose[:3, 3]
        assert np.max(np.abs(data.xipos[body] - com)) <= POSE_TOL
        expected = pose[:3, :3] @ inertia_tensor_si(link, convention) @ pose[:3, :3].T
        principal_axes = data.ximat[body].reshape(3, 3)
        actual = principal_axes @ np.diag(mjcf.body_inertia[body]) @ principal_axes.T
        assert np.max(np.abs(actual - expected)) <= INERTIA_REL_TOL * np.max(np.abs(expected))


@pytest.mark.parametrize("q", configurations(8), ids=lambda q: "q=" + ",".join(f"{v:.2f}" for v in q))
def test_dh_frames_and_tool_site_follow_the_model_file(mjcf, model_file, q):
    data = mujoco.MjData(mjcf)
    data.qpos[:] = q
    mujoco.mj_kinematics(mjcf, data)
    expected = dh_frames(model_file, q) + [tool_frame(model_file, q)]
    for name, pose in zip([f"frame{i}" for i in range(1, 7)] + ["tool_tip"], expected):
        site = mjcf.site(name).id
        assert np.max(np.abs(data.site_xpos[site] - pose[:3, 3])) <= POSE_TOL, name
        assert np.max(np.abs(data.site_xmat[site].reshape(3, 3) - pose[:3, :3])) <= POSE_TOL, name


def test_tool_tip_at_q0_is_frame_six_origin_with_z_e_along_x6(mjcf, model_file):
    """The reading of the garbled tool-frame cell: tip at the origin of frame 6, tool axis
    z_E along +x_6 (where link 6's centre of mass lies)."""
    data = mujoco.MjData(mjcf)
    mujoco.mj_kinematics(mjcf, data)
    tip = mjcf.site("tool_tip").id
    six = mjcf.site("frame6").id
    assert np.max(np.abs(data.site_xpos[tip] - data.site_xpos[six])) <= POSE_TOL
    z_e = data.site_xmat[tip].reshape(3, 3)[:, 2]
    x_6 = data.site_xmat[six].reshape(3, 3)[:, 0]
    assert np.max(np.abs(z_e - x_6)) <= 1e-15


def test_mjcf_and_urdf_are_the_same_robot(mjcf, urdf_fused):
    """MuJoCo reads both files to the same bodies, inertias, placements and joints."""
    mj_bodies = body_ids(mjcf, LINKS)
    ur_bodies = body_ids(urdf_fused, LINKS)
    assert urdf_fused.nbody == mjcf.nbody and urdf_fused.nv == mjcf.nv == 6
    for a, b in zip(mj_bodies, ur_bodies):
        assert mjcf.body_mass[a] == urdf_fused.body_mass[b]
        assert np.array_equal(mjcf.body_ipos[a], urdf_fused.body_ipos[b])
        assert np.array_equal(mjcf.body_pos[a], urdf_fused.body_pos[b])
        # q and -q are the same rotation.
        qa, qb = mjcf.body_quat[a], urdf_fused.body_quat[b]
        assert min(np.max(np.abs(qa - qb)), np.max(np.abs(qa + qb))) <= RPY_QUAT_TOL
        ta, tb = mujoco_tensor(mjcf, a), mujoco_tensor(urdf_fused, b)
        assert np.max(np.abs(ta - tb)) <= INERTIA_REL_TOL * np.max(np.abs(ta))
    for j in range(6):
        name = f"joint{j + 1}"
        ja, jb = mjcf.joint(name).id, urdf_fused.joint(name).id
        assert np.array_equal(mjcf.jnt_axis[ja], urdf_fused.jnt_axis[jb])
        assert urdf_fused.jnt_type[jb] == mujoco.mjtJoint.mjJNT_HINGE
        # continuous: no range, and `effort="0"` is not read as a force limit
        assert not urdf_fused.jnt_limited[jb] and not urdf_fused.jnt_actfrclimited[jb]
        assert urdf_fused.dof_damping[jb] == 0 and urdf_fused.dof_frictionloss[jb] == 0
        assert urdf_fused.dof_armature[jb] == 0


@pytest.mark.parametrize("q", configurations(6), ids=lambda q: "q=" + ",".join(f"{v:.2f}" for v in q))
def test_mjcf_and_urdf_have_the_same_dynamics(mjcf, urdf_fused, urdf_frames, q):
    rng = np.random.default_rng(int(abs(q[0]) * 1e6))
    qvel = rng.uniform(-1.5, 1.5, 6)
    results = []
    for m in (mjcf, urdf_fused):
        data = mujoco.MjData(m)
        data.qpos[:] = q
        data.qvel[:] = qvel
        mujoco.mj_forward(m, data)
        mass_matrix = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, mass_matrix)
        results.append((mass_matrix, data.qfrc_bias.copy()))
    (ma, ba), (mb, bb) = results
    assert np.max(np.abs(ma - mb)) <= MASS_MATRIX_REL_TOL * np.max(np.abs(ma))
    assert np.max(np.abs(ba - bb)) <= MASS_MATRIX_REL_TOL * np.max(np.abs(ba))
    # The URDF's frame links (kept as bodies) sit where the MJCF's sites are.
    data_mjcf = mujoco.MjData(mjcf)
    data_urdf = mujoco.MjData(urdf_frames)
    data_mjcf.qpos[:] = q
    data_urdf.qpos[:] = q
    mujoco.mj_kinematics(mjcf, data_mjcf)
    mujoco.mj_kinematics(urdf_frames, data_urdf)
    for name in [f"frame{i}" for i in range(1, 7)] + ["tool_tip"]:
        site = mjcf.site(name).id
        body = urdf_frames.body(name).id
        assert np.max(np.abs(data_urdf.xpos[body] - data_mjcf.site_xpos[site])) <= POSE_TOL, name
        rot_diff = data_urdf.xmat[body] - data_mjcf.site_xmat[site]
        assert np.max(np.abs(rot_diff)) <= POSE_TOL, name


def test_pinocchio_reads_the_urdf_to_the_same_mass_matrix(mjcf):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(URDF))
    data = model.createData()
    assert model.nv == 6
    masses = [model.inertias[model.getJointId(f"joint{i}")].mass for i in range(1, 7)]
    assert np.array_equal(masses, mjcf.body_mass[1:])
    for q in configurations(4):
        # Pinocchio's continuous joints carry (cos q, sin q).
        q_pin = np.concatenate([[math.cos(v), math.sin(v)] for v in q])
        mass_pin = pin.crba(model, data, q_pin)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        mj_data = mujoco.MjData(mjcf)
        mj_data.qpos[:] = q
        mujoco.mj_forward(mjcf, mj_data)
        mass_mj = np.zeros((6, 6))
        mujoco.mj_fullM(mjcf, mj_data, mass_mj)
        # Two libraries, two CRBA implementations: rounding of the order of 1e-15 relative.
        assert np.max(np.abs(mass_pin - mass_mj)) <= MASS_MATRIX_REL_TOL * np.max(np.abs(mass_mj))
        pin.framesForwardKinematics(model, data, q_pin)
        tip = data.oMf[model.getFrameId("tool_tip")]
        site = mjcf.site("tool_tip").id
        assert np.max(np.abs(tip.translation - mj_data.site_xpos[site])) <= POSE_TOL
        assert np.max(np.abs(tip.rotation - mj_data.site_xmat[site].reshape(3, 3))) <= POSE_TOL

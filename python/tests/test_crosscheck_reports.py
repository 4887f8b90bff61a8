"""`millsim crosscheck --urdf-dir` reports for CI, and the emitted URDF read by urdfdom and
Pinocchio.

The JUnit file is read with `xml.etree` following the JUnit XML schema (`testsuites` >
`testsuite` > `testcase` with `failure` / `error` / `skipped` / `system-out`): no JUnit
reader package (junitparser or similar) is installed in the shared venv, so the schema's
structure and counts are checked here directly.

The binary is the release build (`cargo build --release`); the tests are skipped, saying
so, when it is missing.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BINARY = REPO / "target" / "release" / "millsim"
FIXTURES = REPO / "tests" / "fixtures"
EMITTED_URDF = REPO / "models" / "table1_milling_robot.urdf"
QUANTITIES = [
    "body_position",
    "body_orientation",
    "tool_position",
    "tool_orientation",
    "tool_jacobian",
    "mass_matrix",
    "bias",
    "gravity",
    "coriolis",
    "inverse_dynamics",
    "inverse_dynamics_tip_wrench",
]


def _binary() -> Path:
    if not BINARY.exists():
        pytest.skip(f"{BINARY} missing: run `cargo build --release`")
    return BINARY


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> dict:
    """The batch over a directory of three fixtures: one loaded by both references, one
    refused by MuJoCo (a moving massless link), one by Pinocchio (a nameless robot)."""
    root = tmp_path_factory.mktemp("urdf_dir")
    (root / "arms").mkdir()
    for name in ("three_joint_arm.urdf", "massless_link.urdf", "unnamed_robot.urdf"):
        shutil.copy(FIXTURES / name, root / "arms" / name)
    junit = root / "report.xml"
    report = root / "report.json"
    done = subprocess.run(
        [str(_binary()), "crosscheck", "--urdf-dir", str(root), "--samples", "5",
         "--junit", str(junit), "--json", str(report)],
        capture_output=True, text=True, check=False,
    )
    return {"root": root, "run": done, "junit": junit, "json": report}


def _cases(suite: ET.Element) -> list[ET.Element]:
    return suite.findall("testcase")


def test_junit_follows_the_schema_one_case_per_robot_and_quantity(batch):
    run = batch["run"]
    assert run.returncode == 0, run.stdout + run.stderr
    tree = ET.parse(batch["junit"])
    root = tree.getroot()
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    names = sorted(s.get("name") for s in suites)
    assert names == [
        "arms/massless_link.urdf",
        "arms/three_joint_arm.urdf",
        "arms/unnamed_robot.urdf",
    ]
    total = 0
    for suite in suites:
        cases = _cases(suite)
        # Counts of the suite are those of its cases.
        assert int(suite.get("tests")) == len(cases) == len(QUANTITIES)
        for kind in ("failure", "error", "skipped"):
            counted = sum(1 for c in cases if c.find(kind) is not None)
            assert int(suite.get(kind + "s" if kind != "skipped" else "skipped")) == counted
        assert [c.get("name") for c in cases] == QUANTITIES
        assert all(c.get("classname") == suite.get("name") for c in cases)
        assert all(float(c.get("time")) >= 0.0 for c in cases)
        total += len(cases)
    assert int(root.get("tests")) == total == 3 * len(QUANTITIES)
    assert root.get("failures") == "0" and root.get("errors") == "0"

    by_name = {s.get("name"): s for s in suites}
    # MuJoCo's refusal is stated in every case of the file it refused.
    for case in _cases(by_name["arms/massless_link.urdf"]):
        out = case.find("system-out").text
        assert "mujoco refused the model: mass and inertia of moving bodies" in out
        assert "pinocchio: max abs" in out and "mujoco: max abs" not in out
    for case in _cases(by_name["arms/unnamed_robot.urdf"]):
        assert "pinocchio refused the model: No name given for the robot." in case.find(
            "system-out"
        ).text


def test_summary_and_json_name_the_references(batch):
    text = batch["run"].stdout
    assert "3 files: 3 pass, 0 fail, 0 skipped" in text
    assert "pinocchio (mujoco refused [" in text
    results = json.loads(batch["json"].read_text())
    verdicts = {r["file"]: (r["verdict"], r["references"]) for r in results}
    assert verdicts["arms/three_joint_arm.urdf"] == ("pass", ["mujoco", "pinocchio"])
    assert verdicts["arms/massless_link.urdf"] == ("pass", ["pinocchio"])
    assert verdicts["arms/unnamed_robot.urdf"] == ("pass", ["mujoco"])


def test_a_failing_row_is_a_junit_failure_and_a_nonzero_exit(batch, tmp_path):
    junit = tmp_path / "fail.xml"
    done = subprocess.run(
        [str(_binary()), "crosscheck", "--urdf-dir", str(batch["root"] / "arms"),
         "--samples", "3", "--tolerance", "1e-300", "--junit", str(junit)],
        capture_output=True, text=True, check=False,
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "crosscheck failed on" in done.stderr
    root = ET.parse(junit).getroot()
    failures = root.findall("testsuite/testcase/failure")
    assert int(root.get("failures")) == len(failures) > 0
    assert all("> tolerance 1e-300" in f.get("message") for f in failures)


def test_emitted_urdf_passes_check_urdf():
    check_urdf = shutil.which("check_urdf")
    if check_urdf is None:
        pytest.skip("urdfdom's check_urdf is not installed (Debian: apt-get install liburdfdom-tools)")
    done = subprocess.run([check_urdf, str(EMITTED_URDF)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Successfully Parsed XML" in done.stdout
    assert "root Link: base_link" in done.stdout


def test_emitted_urdf_joints_claim_no_limits_and_pinocchio_reads_their_types():
    root = ET.parse(EMITTED_URDF).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name in (f"joint{i}" for i in range(1, 7)):
        # The Table 1 model file gives no joint range: continuous, without a <limit>.
        assert joints[name].get("type") == "continuous"
        assert joints[name].find("limit") is None
    fixed = [j for j in joints.values() if j.get("type") == "fixed"]
    assert fixed, "the DH frames and the tool tip hang on fixed joints"
    for joint in fixed:
        assert joint.find("limit") is None and joint.find("axis") is None

    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(EMITTED_URDF))
    assert model.nq == 12 and model.nv == 6  # continuous: (cos, sin) per joint
    for name in (f"joint{i}" for i in range(1, 7)):
        # Revolute, unbounded, about the joint frame's z axis.
        assert model.joints[model.getJointId(name)].shortname() == "JointModelRUBZ"
    for joint in fixed:
        assert model.existFrame(joint.get("name"), pin.FrameType.FIXED_JOINT)

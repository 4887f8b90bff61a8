"""pinocchio_ref on URDFs whose tool frame is on the universe joint, in particular URDFs
without a movable joint (hector's quadrotor body, iris: only fixed joints). Pinocchio 4.1.0's
getFrameJacobian kills the process with SIGSEGV on such a model (nv = 0); pinocchio_ref must
not ask it, and the Jacobian it returns instead (zero, 6 x nv) is Pinocchio's own answer
wherever Pinocchio can give one.

Run with the project venv: `.venv/bin/python -m pytest python/tests/test_pinocchio_zero_dof.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))

FIXTURES = REPO / "tests" / "fixtures"


@pytest.fixture(scope="module")
def pinocchio_ref():
    pytest.importorskip("pinocchio", reason="Pinocchio is in the test set: setup.sh --test")
    import pinocchio_ref

    return pinocchio_ref


def _robot_data(relative: str) -> Path:
    root = Path(sys.prefix) / "lib/python3.11/site-packages/cmeel.prefix/share"
    path = root / "example-robot-data/robots" / relative
    if not path.exists():
        pytest.skip(f"{path} missing: python/setup.sh --test installs example-robot-data")
    return path


@pytest.mark.parametrize(
    ("relative", "link", "bodies"),
    [
        ("hector_description/robots/quadrotor_base.urdf", "base_link", ["base_link"]),
        (
            "iris_description/robots/iris_simple.urdf",
            "iris__rotor_0",
            ["iris__base_link", "iris__rotor_0", "iris__/imu_link"],
        ),
    ],
)
def test_zero_dof_urdf_evaluates_with_empty_joint_space(
    pinocchio_ref, relative, link, bodies
) -> None:
    # Pinocchio 4.1.0 killed this process here (SIGSEGV in getFrameJacobian).
    result = pinocchio_ref.evaluate_urdf(
        str(_robot_data(relative)), [], [], [], [], bodies, link, [0.1, 0.0, 0.0],
        [1.0, 2.0, 3.0], [0.0, 0.0, 1.0], [0.0, 0.0, -9.81],
    )
    assert result["jacobian"] == [[] for _ in range(6)]
    for key in ("qfrc_inverse", "bias", "gravity", "wrench_qfrc", "mass_matrix"):
        assert result[key] == [], key
    assert len(result["body_pos"]) == len(bodies)


def test_universe_frame_jacobian_is_zero_as_pinocchio_gives_it(pinocchio_ref) -> None:
    # The root link of an arm is on joint 0 too: its Jacobian is zero, 6 x nv, which is also
    # what Pinocchio itself returns once the model has dofs.
    import pinocchio as pin

    urdf = str(FIXTURES / "three_joint_arm.urdf")
    model, data, tool_id = pinocchio_ref._model_with_tool_frame(urdf, "base_link", [0.1, 0, 0])
    assert model.nv == 3 and model.frames[tool_id].parentJoint == 0
    q = pin.neutral(model)
    jacobian = pinocchio_ref._tool_jacobian(model, data, tool_id, q)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    asked = pin.getFrameJacobian(model, data, tool_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    assert jacobian.shape == (6, 3) and not jacobian.any()
    assert np.array_equal(jacobian, asked)

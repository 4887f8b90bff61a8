"""How the adapters report a model that MuJoCo or Pinocchio refuses.

- millsim_plant.mujoco_refusal turns MuJoCo's multi-line compiler and XML errors into one
  line naming the element (a URDF's link or joint; an MJCF element with its line);
- load_urdf / load_mjcf raise ModelRefused with that line;
- pinocchio_ref raises ModelRefused with urdfdom's reason when Pinocchio cannot build the
  URDF.

Run with the project venv: `.venv/bin/python -m pytest python/tests/test_refusals.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))

import millsim_plant  # noqa: E402
from millsim_refusal import ModelRefused  # noqa: E402

FIXTURES = REPO / "tests" / "fixtures"
MJMINVAL = "mass and inertia of moving bodies must be larger than mjMINVAL"

URDF_TEXT = """<robot name="r"><link name="base"/><link name="arm"/><link name="both"/>
<joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/></joint>
<joint name="both" type="fixed"><parent link="arm"/><child link="both"/></joint></robot>"""


# --- MuJoCo's messages -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("message", "expected"),
    [
        # Compiler errors (mjCError): the element by name, as the URDF's link or joint.
        (f"Error: {MJMINVAL}\nElement name 'arm', id 2", f"{MJMINVAL} (link 'arm')"),
        ("Error: bad axis\nElement name 'shoulder', id 1", "bad axis (joint 'shoulder')"),
        ("Error: clash\nElement name 'both', id 3", "clash (link or joint 'both')"),
        ("Error: odd\nElement name 'world', id 0", "odd (element 'world')"),
        ("Error: odd\nElement name '', id 4", "odd (element id 4)"),
        # XML reader errors: line numbers are those of the rewritten text, so dropped.
        (
            "XML Error: invalid joint type in URDF joint definition\nElement 'joint', line 1\n",
            "invalid joint type in URDF joint definition (<joint> element)",
        ),
        # Further lines are kept, after "; ".
        (
            f"Error: {MJMINVAL}\nElement name 'arm', id 1\nThe static bodies were fused.",
            f"{MJMINVAL} (link 'arm'); The static bodies were fused.",
        ),
        ("", "MuJoCo gave no reason"),
    ],
)
def test_urdf_refusal_is_one_line_naming_the_link_or_joint(message, expected) -> None:
    assert millsim_plant.mujoco_refusal(message, urdf_text=URDF_TEXT) == expected


def test_mjcf_refusal_keeps_mujocos_element_and_line() -> None:
    refusal = millsim_plant.mujoco_refusal
    assert refusal(f"Error: {MJMINVAL}\nElement name 'b', id 1, line 7") == (
        f"{MJMINVAL} (element 'b', line 7)"
    )
    message = "XML Error: Schema violation: unrecognized attribute: 'bogus'\nElement 'geom', line 3"
    assert refusal(message) == (
        "Schema violation: unrecognized attribute: 'bogus' (<geom> element, line 3)"
    )


def test_load_urdf_raises_model_refused_naming_the_link() -> None:
    with pytest.raises(ModelRefused) as refused:
        millsim_plant.load_urdf(str(FIXTURES / "massless_link.urdf"))
    assert str(refused.value) == f"{MJMINVAL} (link 'arm')"
    assert refused.value.__cause__ is None and refused.value.__suppress_context__


def test_load_mjcf_raises_model_refused(tmp_path) -> None:
    path = tmp_path / "massless.xml"
    path.write_text(
        "<mujoco>\n<worldbody>\n<body name='b'><joint type='hinge'/></body>\n"
        "</worldbody>\n</mujoco>\n"
    )
    with pytest.raises(ModelRefused) as refused:
        millsim_plant.load_mjcf(str(path))
    assert str(refused.value) == f"{MJMINVAL} (element 'b', line 3)"


def test_a_file_that_is_not_a_urdf_is_not_a_refusal(tmp_path) -> None:
    # Not MuJoCo's verdict on a model: the adapter's own check, a plain ValueError.
    path = tmp_path / "scene.urdf"
    path.write_text("<mujoco/>")
    with pytest.raises(ValueError) as error:
        millsim_plant.load_urdf(str(path))
    assert not isinstance(error.value, ModelRefused)


# --- Pinocchio -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pinocchio_ref():
    pytest.importorskip("pinocchio", reason="Pinocchio is in the test set: setup.sh --test")
    import pinocchio_ref

    return pinocchio_ref


def test_pinocchio_refusal_carries_urdfdoms_reason(pinocchio_ref, capfd) -> None:
    with pytest.raises(ModelRefused) as refused:
        pinocchio_ref._build_model(str(FIXTURES / "unnamed_robot.urdf"))
    assert str(refused.value) == "No name given for the robot."
    # urdfdom's console lines were captured, not printed.
    assert "model.cpp" not in capfd.readouterr().err


def test_urdfdom_reason_drops_its_source_location(pinocchio_ref) -> None:
    console = (
        "Error:   No name given for the robot.\n"
        "         at line 121 in /project/urdfdom/urdf_parser/src/model.cpp\n"
    )
    assert pinocchio_ref._urdfdom_reason(console) == "No name given for the robot."
    assert pinocchio_ref._urdfdom_reason("") == ""

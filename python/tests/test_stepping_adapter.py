"""The stepping helpers of millsim_plant.py, and the MuJoCo behaviour the Rust stepping loop
(src/plant/stepping.rs) relies on, pinned so that a MuJoCo upgrade that changes it fails here.

Run with the project venv: `.venv/bin/python -m pytest python/tests/test_stepping_adapter.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python"))

import millsim_plant  # noqa: E402

MJCF = REPO / "models" / "table1_milling_robot.xml"
Q0 = np.array([0.31, -0.52, 0.83, 0.44, -0.61, 1.12])
W = mujoco.mjtWarning


@pytest.fixture(autouse=True, scope="module")
def no_log_file() -> None:
    # The warnings provoked below would otherwise append to ./MUJOCO_LOG.TXT.
    millsim_plant.quiet_log()
    assert not mujoco.MjLogConfig.get().logto_file


@pytest.fixture()
def plant() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model, data = millsim_plant.load_mjcf(str(MJCF))
    millsim_plant.reset(model, data, Q0, np.zeros(6))
    return model, data


def test_views_alias_mjdata(plant) -> None:
    model, data = plant
    views = millsim_plant.stepping_views(model, data, "tool_tip")
    views["ctrl"][:] = 7.0
    views["body_xfrc_applied"][:] = 3.0
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, views["body_name"])
    assert views["body_name"] == "link6"
    assert np.all(data.ctrl == 7.0) and np.all(data.xfrc_applied[body] == 3.0)
    mujoco.mj_step1(model, data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool_tip")
    np.testing.assert_array_equal(views["site_xpos"], data.site_xpos[site])
    np.testing.assert_array_equal(views["site_xmat"], data.site_xmat[site])
    np.testing.assert_array_equal(views["body_xipos"], data.xipos[body])
    for name in ("qpos", "qvel", "qacc", "warning_number", "warning_lastinfo"):
        assert not views[name].flags.owndata, name
    assert views["actuator_names"] == [f"joint{i}" for i in range(1, 7)]
    with pytest.raises(KeyError, match="spindle"):
        millsim_plant.stepping_views(model, data, "spindle")


def test_reset_clears_time_inputs_and_warnings(plant) -> None:
    model, data = plant
    for _ in range(3):
        mujoco.mj_step(model, data)
    data.ctrl[:] = 1e30  # a warning
    data.xfrc_applied[:] = 1.0
    mujoco.mj_step(model, data)
    assert data.warning[W.mjWARN_BADCTRL].number == 1
    qd = np.linspace(-1.0, 1.0, 6)
    millsim_plant.reset(model, data, Q0, qd)
    assert data.time == 0.0
    np.testing.assert_array_equal(data.qpos, Q0)
    np.testing.assert_array_equal(data.qvel, qd)
    assert not data.ctrl.any() and not data.xfrc_applied.any()
    assert not data.warning.number.any()


def test_a_bad_ctrl_is_dropped_for_the_step_without_a_reset(plant) -> None:
    model, data = plant
    mujoco.mj_step1(model, data)
    data.ctrl[:] = 0.0
    data.ctrl[2] = 1e30
    mujoco.mj_step2(model, data)
    assert data.warning[W.mjWARN_BADCTRL].number == 1
    assert data.warning[W.mjWARN_BADCTRL].lastinfo == 2
    assert data.time == model.opt.timestep  # stepped on
    qacc_bad = data.qacc.copy()
    millsim_plant.reset(model, data, Q0, np.zeros(6))
    mujoco.mj_step(model, data)
    np.testing.assert_array_equal(qacc_bad, data.qacc)  # as with ctrl = 0


def test_a_bad_qacc_resets_the_state_and_every_other_counter(plant) -> None:
    model, data = plant
    for _ in range(4):
        mujoco.mj_step(model, data)
    data.ctrl[:] = 1e30
    mujoco.mj_step(model, data)  # BADCTRL counted
    data.ctrl[:] = 0.0
    mujoco.mj_step1(model, data)
    data.xfrc_applied[6, 0] = 1e30
    mujoco.mj_step2(model, data)
    # mj_checkAcc: mj_resetData (counters zeroed, xfrc_applied cleared), count the warning,
    # mj_forward, then the integrator runs from qpos0: time is one step, not six.
    assert data.warning[W.mjWARN_BADQACC].number == 1
    assert data.warning[W.mjWARN_BADCTRL].number == 0
    assert data.time == model.opt.timestep
    assert not data.xfrc_applied.any()
    assert np.abs(data.qpos).max() < 1e-3


def test_timestep_and_gravity_setters(plant) -> None:
    model, _ = plant
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="timestep"):
            millsim_plant.set_timestep(model, bad)
    millsim_plant.set_timestep(model, 5e-4)
    assert model.opt.timestep == 5e-4
    millsim_plant.set_gravity(model, [0.0, 0.0, 0.0])
    assert not model.opt.gravity.any()


def test_fatal_errors_of_the_step_functions_raise() -> None:
    # What src/plant/stepping.rs maps to PlantError::MujocoFatal instead of an exit.
    model, data = millsim_plant.load_mjcf(str(MJCF))
    model.jnt_type[0] = 9
    with pytest.raises(mujoco.FatalError, match="joint type"):
        mujoco.mj_step1(model, data)

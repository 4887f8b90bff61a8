//! Lockstep stepping of the plant: MuJoCo's split step with a Rust controller in the seam.
//!
//! One control period is
//!
//! 1. [`MujocoPlant::begin_step`]: `mj_step1` (position and velocity stages at the current
//!    state `(q, q')`), then the sensors: `time`, `q`, `q'`, the tool pose, and `q''` of the
//!    previous step;
//! 2. the controller computes `U` from the sensors;
//! 3. [`MujocoPlant::finish_step`]`(U, W_E)`: sets `ctrl = U` and the wrench `W_E` acting on
//!    the robot at the tool site, runs `mj_step2` (actuation, acceleration, integration), and
//!    checks the new state.
//!
//! With MuJoCo's `Euler` integrator and no joint damping the step is semi-implicit Euler,
//!
//! `q''_k = M(q_k)^{-1} (U_k - psi(q_k, q'_k) - G(q_k) + J_E(q_k)^T W_E)`   (eq. 1, `Q = -J_E^T W_E`)
//! `q'_{k+1} = q'_k + h q''_k`,  `q_{k+1} = q_k + h q'_{k+1}`,
//!
//! and MuJoCo leaves `q''_k` in `qacc` after the step: [`PlantSensors::qdd_last`] is exactly
//! the acceleration that produced the last step (what IDPD-HC's eq. 10 needs). With joint
//! damping the Euler integrator integrates `(M + h D)^{-1} ...` instead and `qacc` keeps the
//! explicit value; the plant then reports `(q'_{k+1} - q'_k) / h`, the acceleration the step
//! applied (friction loss acts through the constraint solver, whose force `qacc` includes).
//!
//! The wrench is applied through `xfrc_applied` of the site's body, which MuJoCo applies at
//! that body's centre of mass `xipos`: the moment is moved there,
//! `n_com = n_tip + (p_tip - p_com) x f`, with both points of the current step (after
//! `mj_step1`), and the body's row is written every step because MuJoCo keeps applied
//! forces from one step to the next.
//!
//! Per step the Rust side allocates nothing: numpy views that alias `mjData` (from
//! `millsim_plant.stepping_views`) are held as Python buffers, whose memory is copied into
//! and out of preallocated vectors. Who runs `mj_step1` and `mj_step2` is the plant's
//! [`Bridge`]: with [`Bridge::Python`] they are the only Python calls of a step (plus reading
//! `data.time`); with [`Bridge::Direct`] Rust calls MuJoCo's C entry points on the same
//! `mjModel` / `mjData` (`direct.rs`) and a step makes no Python call at all. Both bridges
//! share everything else here, so their trajectories are bitwise identical.
//!
//! Divergence: MuJoCo resets the state silently (`mj_resetData`, then it carries on) when
//! `qpos`, `qvel` or `qacc` holds a NaN or a value above `mjMAXVAL` = 1e10, and ignores a
//! bad `ctrl` for the step. Every such event, and any non-finite or out-of-range value in
//! the new state, is a [`PlantError::Diverged`] naming the time and step it started from;
//! after it, and after a MuJoCo fatal error, the plant refuses to step until
//! [`MujocoPlant::reset`].

use std::path::Path;

use nalgebra::Vector3;
use pyo3::prelude::*;

use super::model::{MujocoModel, DEFAULT_TOOL_SITE};
use super::stepper::Stepper;
use super::{
    Bridge, Evaluation, PlantError, PlantInfo, PlantSensors, SiteFrame, ToolPoint, UrdfPlantMount,
};
use crate::spatial::Wrench;

/// A MuJoCo model stepped in lockstep with a controller: the [`MujocoModel`] below, and the
/// stepping workspace made on first use.
///
/// The model is reached only through [`MujocoPlant::model`] (reading) and two private
/// accessors that tell the stepper what happened: one for operations that move the state
/// (evaluation, bare steps: the plant must be reset before it steps again), one for changes
/// of the model itself (the workspace is made again). So an evaluation cannot leave a
/// stepper reading a state it did not step.
pub struct MujocoPlant {
    model: MujocoModel,
    /// The site where the stepping API reads the tool pose and applies the tool wrench.
    tool_site: String,
    /// Who calls MuJoCo's step functions ([`MujocoPlant::set_bridge`]).
    bridge: Bridge,
    /// Views and buffers of the stepping API, made on first use.
    stepper: Option<Stepper>,
}

impl std::fmt::Debug for MujocoPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoPlant")
            .field("model", &self.model)
            .field("tool_site", &self.tool_site)
            .field("bridge", &self.bridge)
            .finish_non_exhaustive()
    }
}

impl From<MujocoModel> for MujocoPlant {
    fn from(model: MujocoModel) -> Self {
        Self {
            model,
            tool_site: DEFAULT_TOOL_SITE.to_owned(),
            bridge: Bridge::default(),
            stepper: None,
        }
    }
}

impl MujocoPlant {
    /// Compiles an MJCF file as it is ([`MujocoModel::load_mjcf`]).
    pub fn load_mjcf(path: &Path) -> Result<Self, PlantError> {
        MujocoModel::load_mjcf(path).map(Self::from)
    }

    /// Compiles a URDF file with MuJoCo's own parser ([`MujocoModel::load_urdf`]).
    pub fn load_urdf(path: &Path) -> Result<Self, PlantError> {
        MujocoModel::load_urdf(path).map(Self::from)
    }

    /// A URDF arm mounted as the plant of a run ([`MujocoModel::load_urdf_plant`]).
    pub fn load_urdf_plant(path: &Path, mount: &UrdfPlantMount) -> Result<Self, PlantError> {
        MujocoModel::load_urdf_plant(path, mount).map(Self::from)
    }

    /// The model, for reading.
    pub fn model(&self) -> &MujocoModel {
        &self.model
    }

    /// The model for an operation that moves the data's state: a stepper is told, and
    /// refuses to step until [`MujocoPlant::reset`].
    fn model_moving_state(&mut self, by: &'static str) -> &mut MujocoModel {
        if let Some(stepper) = self.stepper.as_mut() {
            stepper.state_overwritten(by);
        }
        &mut self.model
    }

    /// The model for a change of the model itself: the stepping workspace, whose views and
    /// flags were read from the model, is made again on next use.
    fn model_changing(&mut self) -> &mut MujocoModel {
        self.stepper = None;
        &mut self.model
    }

    /// Sizes and names of the model.
    pub fn info(&self) -> &PlantInfo {
        self.model.info()
    }

    /// The file the model was loaded from.
    pub fn source(&self) -> &Path {
        self.model.source()
    }

    /// [`MujocoModel::make_rigid_body`]; the stepping workspace is made again.
    pub fn make_rigid_body(&mut self) -> Result<(), PlantError> {
        self.model_changing().make_rigid_body()
    }

    /// The body a site is attached to and its pose in that body.
    pub fn site_frame(&self, name: &str) -> Result<SiteFrame, PlantError> {
        self.model.site_frame(name)
    }

    /// [`MujocoModel::evaluate`]. Leaves the plant's data at that state, so a stepping plant
    /// must be [`MujocoPlant::reset`] before its next step.
    pub fn evaluate(
        &mut self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        tool: &ToolPoint,
        force_world: [f64; 3],
        torque_world: [f64; 3],
    ) -> Result<Evaluation, PlantError> {
        self.model_moving_state(
            "evaluate() moved the plant's state: reset() the plant before stepping again",
        )
        .evaluate(q, qd, qdd, tool, force_world, torque_world)
    }

    /// The stepping workspace, made on first use.
    fn stepper(&mut self) -> Result<&mut Stepper, PlantError> {
        if self.stepper.is_none() {
            let stepper =
                Python::attach(|py| Stepper::new(&self.model, &self.tool_site, self.bridge, py))?;
            self.stepper = Some(stepper);
        }
        self.stepper.as_mut().ok_or(PlantError::StepSequence {
            detail: "the stepping workspace could not be made",
        })
    }

    /// Chooses who calls MuJoCo's step functions, from the next step on (the state, the step
    /// count and any pending error are kept). [`Bridge::Direct`] opens the library the Python
    /// package loaded and checks it first: [`PlantError::MujocoAbi`] for a MuJoCo release the
    /// bridge was not checked against, [`PlantError::DirectBridge`] when the library cannot
    /// be reached or a global MuJoCo callback is set. On an error the bridge is unchanged.
    pub fn set_bridge(&mut self, bridge: Bridge) -> Result<(), PlantError> {
        let direct = match bridge {
            Bridge::Python => None,
            Bridge::Direct => Some(self.model.direct_calls()?),
        };
        if let Some(stepper) = self.stepper.as_mut() {
            stepper.direct = direct;
        }
        self.bridge = bridge;
        Ok(())
    }

    /// Who calls MuJoCo's step functions (default [`Bridge::Python`]).
    pub fn bridge(&self) -> Bridge {
        self.bridge
    }

    /// [`MujocoModel::run_bare_steps`] on the plant as it stands: the floor a lockstep step
    /// is measured against (`millsim bench`). Moves the state: a stepping plant must be
    /// [`MujocoPlant::reset`] before its next step.
    pub fn run_bare_steps(
        &mut self,
        steps: usize,
        profiling_timer: bool,
    ) -> Result<(), PlantError> {
        self.model_moving_state(
            "run_bare_steps() moved the plant's state: reset() the plant before stepping again",
        )
        .run_bare_steps(steps, profiling_timer)
    }

    /// The site where the stepping API reads the tool pose and applies the tool wrench
    /// (default [`DEFAULT_TOOL_SITE`]). Takes effect from the next step; the step count and
    /// state are kept.
    pub fn set_tool_site(&mut self, name: &str) -> Result<(), PlantError> {
        let info = self.model.info();
        if !info.site_names.iter().any(|s| s == name) {
            return Err(PlantError::UnknownSite {
                name: name.to_owned(),
                known: info.site_names.clone(),
            });
        }
        if self.tool_site != name {
            self.tool_site = name.to_owned();
            if let Some(old) = self.stepper.take() {
                let mut stepper =
                    Python::attach(|py| Stepper::new(&self.model, name, self.bridge, py))?;
                stepper.carry_over(old);
                self.stepper = Some(stepper);
            }
        }
        Ok(())
    }

    /// The tool site of the stepping API.
    pub fn tool_site(&self) -> &str {
        &self.tool_site
    }

    /// `opt.timestep = dt` (s), from the next step on; `dt` must be finite and positive.
    pub fn set_timestep(&mut self, dt: f64) -> Result<(), PlantError> {
        self.model.set_timestep(dt)
    }

    /// `opt.gravity = gravity` (m/s^2, world frame), from the next step on.
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) -> Result<(), PlantError> {
        self.model.set_gravity(gravity)
    }

    /// Puts the plant at `(q, q')` with time 0 and step 0 ([`MujocoModel::reset_state`]).
    /// Clears a divergence. [`PlantSensors::qdd_last`] becomes zeros.
    pub fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), PlantError> {
        self.model.reset_state(q, qd)?;
        self.stepper()?.restart()
    }

    /// The warnings other than divergence MuJoCo raised since the last reset (a full
    /// contact or constraint buffer, a bad inertia, ...): their names and counts and the time
    /// of the first, for the run to report (MuJoCo's own console print is off); `None` if
    /// none.
    pub fn other_warnings(&mut self) -> Option<String> {
        self.stepper.as_mut()?.raised_other_warnings()
    }

    /// The first half of a step: `mj_step1` at the current state, then the sensors.
    ///
    /// Errors: [`PlantError::Diverged`] when MuJoCo found `qpos` or `qvel` bad (and reset
    /// the state); [`PlantError::MujocoFatal`] when MuJoCo failed; the stored error again
    /// while the plant awaits [`MujocoPlant::reset`]. Calling it twice re-runs `mj_step1`
    /// at the same state.
    pub fn begin_step(&mut self) -> Result<&PlantSensors, PlantError> {
        let stepper = self.stepper()?;
        stepper.begin()?;
        Ok(stepper.sensors())
    }

    /// The second half of a step: `ctrl = ctrl` (one entry per actuator, MuJoCo's order),
    /// the wrench `tip_wrench` (force, and moment about the tool site, world axes, acting on
    /// the robot) applied at the tool site, then `mj_step2`, then the new state is checked.
    ///
    /// Errors: [`PlantError::StepSequence`] without a [`MujocoPlant::begin_step`] first;
    /// [`PlantError::Dimension`] for a `ctrl` of the wrong length; [`PlantError::Diverged`]
    /// for a non-finite input (the plant is then not stepped), a divergence warning of
    /// MuJoCo, or a new state with a NaN or a magnitude above [`super::MUJOCO_MAX_VALUE`];
    /// [`PlantError::MujocoFatal`] when MuJoCo failed.
    pub fn finish_step(&mut self, ctrl: &[f64], tip_wrench: &Wrench) -> Result<(), PlantError> {
        let timestep = self.model.info().timestep;
        self.stepper()?.finish(ctrl, tip_wrench, timestep)
    }

    /// `J_E^T W` for a wrench `W` on the robot at the tool site (force, and moment about the
    /// site, world axes) at the state of the step begun: the generalized force MuJoCo applies
    /// for it, from MuJoCo's own joint axes and anchors (`xaxis`, `xanchor`) and tool site, per
    /// dof, `u . (n + (p_site - a) x f)` for a hinge and `u . f` for a slide (MuJoCo's dof
    /// order; the paper's load is `Q = -J_E^T W`). No allocation.
    ///
    /// Errors: [`PlantError::StepSequence`] unless a step has begun;
    /// [`PlantError::Dimension`] for an `out` of the wrong length;
    /// [`PlantError::InvalidInput`] when a dof is not a hinge's or a slide's.
    pub fn tool_wrench_generalized_force(
        &self,
        wrench: &Wrench,
        out: &mut [f64],
    ) -> Result<(), PlantError> {
        let Some(stepper) = self.stepper.as_ref() else {
            return Err(PlantError::StepSequence {
                detail: "tool_wrench_generalized_force before begin_step",
            });
        };
        stepper.tool_wrench_generalized_force(wrench, out)
    }

    /// The sensors as of the last [`MujocoPlant::begin_step`], [`MujocoPlant::finish_step`]
    /// (state after the step; the tool pose is refreshed by the next `begin_step`) or
    /// [`MujocoPlant::reset`]; `None` before the plant has stepped or been reset.
    pub fn sensors(&self) -> Option<&PlantSensors> {
        self.stepper.as_ref().map(Stepper::sensors)
    }

    /// Steps completed since the last reset (or the load).
    pub fn step_count(&self) -> u64 {
        self.stepper.as_ref().map_or(0, |s| s.sensors().step)
    }

    /// MuJoCo's `time` (s) as of the last step or reset (0 before either).
    pub fn time(&self) -> f64 {
        self.stepper.as_ref().map_or(0.0, |s| s.sensors().time)
    }
}

#[cfg(test)]
mod tests {
    //! MuJoCo's fatal errors through the stepping API. Needs the project venv
    //! (`python/setup.sh`), like `tests/plant_stepping.rs`; it lives here because it reaches
    //! into the plant's MjModel to provoke `mju_error`.

    use super::*;

    fn table1_plant() -> MujocoPlant {
        let path = std::path::Path::new(env!("MILLSIM_SOURCE_DIR"))
            .join("models/table1_milling_robot.xml");
        MujocoPlant::load_mjcf(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    fn set_joint_type(plant: &MujocoPlant, joint_type: i32) {
        Python::attach(|py| {
            plant
                .model()
                .handles(py)
                .1
                .getattr("jnt_type")
                .and_then(|types| types.set_item(0, joint_type))
                .unwrap_or_else(|e| panic!("{e}"));
        });
    }

    #[test]
    fn the_default_tool_site_is_the_emitted_one() {
        assert_eq!(DEFAULT_TOOL_SITE, crate::emit::TOOL_TIP);
    }

    #[test]
    fn a_mujoco_fatal_error_is_an_error_not_an_exit() {
        // The Python bindings turn mju_error into mujoco.FatalError; the direct bridge's
        // guard (mj_guard.c) turns it into the same error, without a longjmp through Rust.
        for bridge in [Bridge::Python, Bridge::Direct] {
            fatal_error_case(bridge);
        }
    }

    fn fatal_error_case(bridge: Bridge) {
        let mut plant = table1_plant();
        plant.set_bridge(bridge).unwrap();
        let q = [0.1; 6];
        plant.reset(&q, &[0.0; 6]).unwrap();
        plant.begin_step().unwrap();
        plant.finish_step(&[0.0; 6], &Wrench::default()).unwrap();
        // An unknown joint type makes mj_kinematics call mju_error ("unknown joint type"):
        // MuJoCo's default handler would exit the process; the bindings raise FatalError.
        set_joint_type(&plant, 9);
        let err = plant.begin_step().map(|_| ()).unwrap_err();
        assert!(
            matches!(&err, PlantError::MujocoFatal { during, message }
                if during == "running mj_step1" && message.contains("joint type")),
            "{bridge} bridge: {err}"
        );
        // The plant stays failed until reset.
        set_joint_type(&plant, 3); // mjJNT_HINGE
        let again = plant.begin_step().map(|_| ()).unwrap_err();
        assert_eq!(again.to_string(), err.to_string());
        plant.reset(&q, &[0.0; 6]).unwrap();
        plant.begin_step().unwrap();
        plant.finish_step(&[0.0; 6], &Wrench::default()).unwrap();
        assert_eq!(plant.step_count(), 1);
    }
}

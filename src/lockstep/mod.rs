//! The closed loop: our controller and the MuJoCo plant stepping together, one plant step at
//! a time (MuJoCo's `mj_step1` / `mj_step2` split is the seam):
//!
//! 1. sensors from the plant: q, q' now, and the q'' the previous step produced; then the
//!    joint sensing stage ([`JointSensing`]: ideal, or encoder and estimators) turns them into
//!    what the controller measures;
//! 2. the reference from the path: q_d, q'_d, q''_d and the desired tool pose;
//! 3. the controller's U (every `control_period_steps` plant steps; held in between);
//! 4. the plant's inputs: U through the motors, and the true cutting wrench at the tool tip
//!    (the process's coefficients, the plant's actual tool pose, the spindle angle; with a
//!    regenerative chip, the tip's deviation from the path now against one tooth period ago,
//!    [`crate::cutting::Regeneration`]);
//! 5. the step; then every sink (metrics, plots, logs) sees the step's record.
//!
//! The controller only ever sees [`Measurement`]s; the metrics and the tool pose use the
//! plant's truth. The loop also runs the self-check of the
//! chain: a controller that reconstructs the previous step's load (IDPD-HC) must find the
//! generalized force the plant applied, `Q_{k-1} = -J_E(q_{k-1})^T W_{k-1}`, which the plant
//! computes from its own joint axes ([`MujocoPlant::tool_wrench_generalized_force`]).

pub mod coordinates;

use crate::control::{Controller, Desired, LastStep, LoadEstimate, Measurement};
use crate::cutting::{CuttingModel, Regeneration};
use crate::model::RobotModel;
use crate::path::{JointReference, PlannedPath, ToolReference};
use crate::plant::{MujocoPlant, PlantError, PlantSensors};
use crate::sensing::{JointSensing, MeasuredJoints};
use crate::spatial::Wrench;
use coordinates::PlantCoordinates;
use nalgebra::{Isometry3, UnitQuaternion};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};

/// The fixed inputs of a run.
pub struct RunSetup<'a> {
    pub model: &'a RobotModel,
    pub path: &'a PlannedPath,
    /// The process as the plant cuts it (the true coefficients).
    pub plant_cutting: &'a CuttingModel,
    pub steps: usize,
    pub control_period_steps: u32,
    /// q(0) = q_d(0) - offset.
    pub initial_offset: &'a [f64],
    /// The spring stiffness of each joint of a plant with elastic joints, N*m/rad (`inf`:
    /// rigid); empty for a rigid plant. The run starts with every spring at its static
    /// deflection.
    pub joint_stiffness: &'a [f64],
    /// The chip regenerates (`[process] regenerative = true`).
    pub regenerative: bool,
    /// The plant's step, s (the regeneration's delay in steps).
    pub plant_dt_s: f64,
}

/// Everything one step produced, for the sinks.
pub struct StepRecord<'a> {
    pub step: usize,
    pub time: f64,
    /// The plant's true q, q' and q'' of the previous step (zeros on the first).
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub qdd_last: &'a [f64],
    /// The joint error of the true q, e = q_d - q.
    pub joint_error: &'a [f64],
    /// What the controller measured, when sensing is not ideal (`None`: the truth above).
    pub measured: Option<&'a MeasuredJoints>,
    /// The cutting coefficients a controller identifies (`idpd-rls`), when it does.
    pub identified_coefficients: Option<&'a [f64]>,
    pub desired: &'a JointReference,
    pub torque: &'a [f64],
    /// The controller's load estimate: NaN when it reports none (`estimate_reported`).
    pub estimate: &'a LoadEstimate,
    pub estimate_reported: bool,
    /// The wrench the plant applies on the tool this step (at the tip, world axes).
    pub true_wrench: &'a Wrench,
    /// The paper's Q of the true wrench, `-J_E^T W`.
    pub true_load: &'a [f64],
    pub spindle_angle: f64,
    pub tool_actual: &'a Isometry3<f64>,
    pub tool_desired: &'a Isometry3<f64>,
    /// The self-check, when the controller reconstructed the previous step's load:
    /// `|Q_rec - Q_applied|_inf / max(|Q_applied|_inf, 1 N*m)`.
    pub reconstruction_rel_error: Option<f64>,
    /// The part program's line being travelled (`None` on the spiral).
    pub line: Option<u32>,
    /// With a regenerative chip: the tip's deviation from the path in the feed frame (x, y),
    /// m, what chatter shows in.
    pub tip_deviation_in_feed: Option<[f64; 2]>,
}

/// A consumer of step records (metrics, plot series, the MCAP log, a progress bar).
pub trait StepSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error>;
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Completed,
    /// Stopped by a signal before `step`.
    Interrupted {
        step: usize,
    },
    /// The plant or the controller produced a non-finite or huge value at `step`.
    Diverged {
        step: usize,
        time: f64,
        detail: String,
    },
}

impl Outcome {
    pub fn label(&self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Interrupted { .. } => "interrupted",
            Outcome::Diverged { .. } => "diverged",
        }
    }
}

/// Floor of the reconstruction check's scale, N*m: the joint loads are ~1e2 N*m while a
/// tooth is in cut, and zero between teeth.
pub const RECONSTRUCTION_SCALE_FLOOR: f64 = 1.0;

/// Runs one controller on the plant. The plant must be loaded from the MJCF emitted from
/// `setup.model` (same joints, same order) with its timestep set. Each step is the five
/// steps of the module's docs; [`LoopState`] holds what they compute, once per step.
pub fn run(
    setup: &RunSetup,
    plant: &mut MujocoPlant,
    sensing: &mut JointSensing,
    controller: &mut dyn Controller,
    sinks: &mut [&mut dyn StepSink],
    interrupt: &AtomicBool,
) -> Result<Outcome, crate::Error> {
    let mut state = LoopState::start(setup, plant, sensing)?;
    for step in 0..setup.steps {
        if interrupt.load(Ordering::Relaxed) {
            return Ok(Outcome::Interrupted { step });
        }
        // 1. Sensors: the plant's truth, and what the joint sensors make of it.
        let (time, tool_actual) = match plant.begin_step() {
            Ok(sensors) => state.sense(sensors, sensing),
            Err(e) => return diverged(step, e),
        };
        let measured = sensing.measured();
        // 2. Reference, and the feed direction it prescribes relative to the tool.
        let (tool_reference, desired) = setup.path.reference(time);
        state.joint_errors(&desired);
        let feed_in_tool = tool_reference.feed_frame_in_tool();
        // 3. Controller, every control period (U held in between).
        let mut reconstruction_rel_error = None;
        if step % state.period == 0 {
            let measurement = Measurement {
                time,
                q: &measured.q,
                qd: &measured.qd,
                last_step: state.last_step.as_ref(),
            };
            let reference = Desired {
                q: &desired.q.as_slice()[..state.n],
                qd: &desired.qd.as_slice()[..state.n],
                qdd: &desired.qdd.as_slice()[..state.n],
                feed_in_tool,
                cutting: tool_reference.cutting,
            };
            if let Some(outcome) = control(
                step,
                &measurement,
                &reference,
                controller,
                &mut state.torque,
            )? {
                return Ok(outcome);
            }
            reconstruction_rel_error = state.reconstruction_error(controller);
        }
        // 4. The plant's inputs: the true wrench at the actual tool pose, its feed frame
        //    turned from the actual tool frame as the path prescribes, and its Q.
        let world_from_feed = tool_actual.rotation * feed_in_tool;
        let (true_wrench, tip_deviation_in_feed) =
            state.cutting_wrench(setup, time, &tool_actual, &tool_reference, &world_from_feed);
        state.true_load_of(plant, &true_wrench)?;
        // 5. Sinks, then the step; then what the controller will know at the next one.
        let estimate = controller.load_estimate();
        let record = StepRecord {
            step,
            time,
            q: &state.q,
            qd: &state.qd,
            qdd_last: &state.qdd_last,
            joint_error: &state.joint_error,
            measured: (!sensing.is_ideal()).then_some(measured),
            identified_coefficients: controller.identified_coefficients(),
            desired: &desired,
            torque: &state.torque,
            estimate: estimate.unwrap_or(&state.unreported),
            estimate_reported: estimate.is_some(),
            true_wrench: &true_wrench,
            true_load: &state.true_load,
            spindle_angle: setup.plant_cutting.spindle().angle_at(time),
            tool_actual: &tool_actual,
            tool_desired: &tool_reference.world_from_tool,
            reconstruction_rel_error,
            line: tool_reference.line,
            tip_deviation_in_feed,
        };
        for sink in sinks.iter_mut() {
            sink.record(&record)?;
        }
        if let Err(e) = plant.finish_step(&state.torque, &true_wrench) {
            return diverged(step, e);
        }
        state.remember(time, feed_in_tool, tool_reference.cutting, measured);
    }
    Ok(Outcome::Completed)
}

/// A divergence of the plant is how the run ended; any other plant error is an error.
fn diverged(step: usize, error: PlantError) -> Result<Outcome, crate::Error> {
    match error {
        PlantError::Diverged { detail, time, .. } => Ok(Outcome::Diverged { step, time, detail }),
        e => Err(e.into()),
    }
}

/// Step 3: U from the controller into `torque`; a non-finite U ends the run as diverged.
fn control(
    step: usize,
    measurement: &Measurement,
    reference: &Desired,
    controller: &mut dyn Controller,
    torque: &mut [f64],
) -> Result<Option<Outcome>, crate::Error> {
    let time = measurement.time;
    controller
        .update(measurement, reference, torque)
        .map_err(|source| crate::Error::ControlStep { step, time, source })?;
    Ok(torque
        .iter()
        .position(|u| !u.is_finite())
        .map(|bad| Outcome::Diverged {
            step,
            time,
            detail: format!(
                "controller '{}' produced U[{bad}] = {} (joint {})",
                controller.name(),
                torque[bad],
                bad + 1
            ),
        }))
}

/// What one run's steps compute, each quantity once per step into a buffer of its own
/// (reused: a step allocates nothing), and what carries over to the next step.
struct LoopState {
    n: usize,
    /// Plant steps per control update.
    period: usize,
    coordinates: PlantCoordinates,
    /// The plant's truth in our joint order: q, q', the q'' the previous step produced, and
    /// the motor angles the encoders read.
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd_last: Vec<f64>,
    motor_angle: Vec<f64>,
    /// e = q_d - q of the true q.
    joint_error: Vec<f64>,
    /// U, held between control updates.
    torque: Vec<f64>,
    /// The paper's Q of the true wrench, -J_E^T W.
    true_load: Vec<f64>,
    /// What the sinks see of a controller that reports no load estimate.
    unreported: LoadEstimate,
    /// The step the controller's next measurement describes (`None` before the first).
    last_step: Option<LastStep>,
    /// The true load of that step, for the reconstruction's self-check.
    previous_true_load: Option<Vec<f64>>,
    /// A measurement delayed by d > 0 steps describes step k - d: the controller pairs it
    /// with the U it applied then (sensor data are time-stamped), so eq. (10) stays
    /// consistent and the delay costs only the age of the estimate. The last d + 1 steps'
    /// applied values, oldest first; empty without a delay.
    delayed: VecDeque<Applied>,
    delay: usize,
    regeneration: Option<Regeneration>,
}

impl LoopState {
    /// Puts the plant at the start state (q(0) = q_d(0) - offset, q'(0) = q'_d(0), every
    /// spring at its static deflection) and the sensors at it.
    fn start(
        setup: &RunSetup,
        plant: &mut MujocoPlant,
        sensing: &mut JointSensing,
    ) -> Result<Self, crate::Error> {
        let model = setup.model;
        let n = model.dof_count();
        let coordinates = PlantCoordinates::of(model, plant)?;
        let (_, start) = setup.path.reference(0.0);
        let q0: Vec<f64> = (0..n)
            .map(|i| start.q[i] - setup.initial_offset[i])
            .collect();
        let qd0: Vec<f64> = (0..n).map(|i| start.qd[i]).collect();
        let deflection = if coordinates.is_rigid() {
            None
        } else {
            Some(coordinates.static_deflection(plant, &q0, setup.joint_stiffness)?)
        };
        let (plant_q0, plant_qd0) = coordinates.plant_state(&q0, &qd0, deflection.as_deref());
        plant.reset(&plant_q0, &plant_qd0)?;
        // What the encoder reads at the start: the motor angles.
        let motor0: Vec<f64> = match &deflection {
            Some(d) => (0..n).map(|i| q0[i] - d[i]).collect(),
            None => q0.clone(),
        };
        sensing.reset(&motor0, &qd0);
        let delay = sensing.delay_steps();
        Ok(Self {
            n,
            period: setup.control_period_steps.max(1) as usize,
            coordinates,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            qdd_last: vec![0.0; n],
            motor_angle: vec![0.0; n],
            joint_error: vec![0.0; n],
            torque: vec![0.0; n],
            true_load: vec![0.0; n],
            unreported: LoadEstimate::not_reported(n),
            last_step: None,
            previous_true_load: None,
            delayed: VecDeque::with_capacity(if delay > 0 { delay + 1 } else { 0 }),
            delay,
            regeneration: setup.regenerative.then(|| {
                Regeneration::new(
                    setup.plant_cutting.spindle().tooth_period(),
                    setup.plant_dt_s,
                )
            }),
        })
    }

    /// Step 1: the plant's sensors into our joints, then the measurement; the q'' the
    /// previous step produced completes what the controller knows of it. The step's time
    /// and the actual tool pose.
    fn sense(
        &mut self,
        sensors: &PlantSensors,
        sensing: &mut JointSensing,
    ) -> (f64, Isometry3<f64>) {
        self.coordinates.joints_from_plant(
            sensors,
            &mut self.q,
            &mut self.qd,
            &mut self.qdd_last,
            &mut self.motor_angle,
        );
        sensing.measure(&self.q, &self.qd, &self.qdd_last, &self.motor_angle);
        if let Some(last) = self.last_step.as_mut() {
            last.qdd.copy_from_slice(&sensing.measured().qdd_last);
        }
        (sensors.time, sensors.world_from_tool)
    }

    /// Step 2's joint errors, e = q_d - q.
    fn joint_errors(&mut self, desired: &JointReference) {
        for ((e, q_d), q) in self
            .joint_error
            .iter_mut()
            .zip(desired.q.iter())
            .zip(&self.q)
        {
            *e = q_d - q;
        }
    }

    /// The self-check of a controller that reconstructed the previous step's load.
    fn reconstruction_error(&self, controller: &dyn Controller) -> Option<f64> {
        let reconstructed = controller.reconstructed_load()?;
        let applied = self.previous_true_load.as_ref()?;
        Some(relative_difference(reconstructed, applied))
    }

    /// Step 4: the true wrench on the tool, and with a regenerative chip the tip's deviation
    /// from the path in the feed frame.
    fn cutting_wrench(
        &mut self,
        setup: &RunSetup,
        time: f64,
        tool_actual: &Isometry3<f64>,
        tool_reference: &ToolReference,
        world_from_feed: &UnitQuaternion<f64>,
    ) -> (Wrench, Option<[f64; 2]>) {
        let mut tip_deviation_in_feed = None;
        let regenerative_delta = self.regeneration.as_mut().map(|r| {
            let deviation =
                tool_actual.translation.vector - tool_reference.world_from_tool.translation.vector;
            let in_feed = world_from_feed.inverse_transform_vector(&deviation);
            tip_deviation_in_feed = Some([in_feed.x, in_feed.y]);
            r.advance(deviation, world_from_feed)
        });
        let cutting = &setup.plant_cutting;
        let wrench = match (tool_reference.cutting, regenerative_delta) {
            (false, _) => Wrench::default(),
            (true, None) => cutting.wrench_on_tool(time, world_from_feed),
            (true, Some(delta)) => {
                cutting.regenerative_wrench_on_tool(time, world_from_feed, delta)
            }
        };
        (wrench, tip_deviation_in_feed)
    }

    /// Step 4's Q = -J_E^T W as the plant applies it: MuJoCo's joint axes at this step's
    /// state.
    fn true_load_of(&mut self, plant: &MujocoPlant, wrench: &Wrench) -> Result<(), crate::Error> {
        self.coordinates
            .tool_wrench_generalized_force(plant, wrench, &mut self.true_load)?;
        for value in self.true_load.iter_mut() {
            *value = -*value;
        }
        Ok(())
    }

    /// After the step: what the controller will know at the next one, this measurement
    /// (which describes step `k - delay`) and what was applied at the step it describes.
    fn remember(
        &mut self,
        time: f64,
        feed_in_tool: UnitQuaternion<f64>,
        cutting: bool,
        measured: &MeasuredJoints,
    ) {
        let n = self.n;
        if self.delay > 0 {
            // The oldest entry's buffers are reused once the ring is full.
            let full = self.delayed.len() > self.delay;
            let mut entry = full
                .then(|| self.delayed.pop_front())
                .flatten()
                .unwrap_or_else(|| Applied::zeros(n));
            entry.time = time;
            entry.feed_in_tool = feed_in_tool;
            entry.cutting = cutting;
            entry.torque.copy_from_slice(&self.torque);
            entry.true_load.copy_from_slice(&self.true_load);
            self.delayed.push_back(entry);
            if self.delayed.len() <= self.delay {
                return;
            }
        }
        // The step described: the oldest kept with a delay, this very step without one.
        let (time, feed_in_tool, cutting, torque, true_load) = match self.delayed.front() {
            Some(d) => (d.time, d.feed_in_tool, d.cutting, &d.torque, &d.true_load),
            None => (time, feed_in_tool, cutting, &self.torque, &self.true_load),
        };
        let last = self.last_step.get_or_insert_with(|| LastStep {
            time,
            feed_in_tool,
            cutting,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            qdd: vec![0.0; n],
            torque: vec![0.0; n],
        });
        last.time = time;
        last.feed_in_tool = feed_in_tool;
        last.cutting = cutting;
        last.q.copy_from_slice(&measured.q);
        last.qd.copy_from_slice(&measured.qd);
        last.torque.copy_from_slice(torque);
        self.previous_true_load
            .get_or_insert_with(|| vec![0.0; n])
            .copy_from_slice(true_load);
    }
}

/// What the loop applied at one step, kept while a delayed measurement may refer to it.
struct Applied {
    time: f64,
    feed_in_tool: UnitQuaternion<f64>,
    cutting: bool,
    torque: Vec<f64>,
    true_load: Vec<f64>,
}

impl Applied {
    fn zeros(n: usize) -> Self {
        Self {
            time: 0.0,
            feed_in_tool: UnitQuaternion::identity(),
            cutting: false,
            torque: vec![0.0; n],
            true_load: vec![0.0; n],
        }
    }
}

/// `|a - b|_inf / max(|b|_inf, RECONSTRUCTION_SCALE_FLOOR)`.
pub fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let scale = b
        .iter()
        .fold(RECONSTRUCTION_SCALE_FLOOR, |m, v| m.max(v.abs()));
    let error = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    error / scale
}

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
use crate::path::{JointReference, PlannedPath};
use crate::plant::{MujocoPlant, PlantError};
use crate::sensing::{JointSensing, MeasuredJoints};
use crate::spatial::Wrench;
use coordinates::PlantCoordinates;
use nalgebra::Isometry3;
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
/// `setup.model` (same joints, same order) with its timestep set.
pub fn run(
    setup: &RunSetup,
    plant: &mut MujocoPlant,
    sensing: &mut JointSensing,
    controller: &mut dyn Controller,
    sinks: &mut [&mut dyn StepSink],
    interrupt: &AtomicBool,
) -> Result<Outcome, crate::Error> {
    let model = setup.model;
    let n = model.dof_count();
    let mut coordinates = PlantCoordinates::of(model, plant)?;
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
    let mut motor_angle = vec![0.0; n];
    // What the encoder reads at the start: the motor angles.
    let motor0: Vec<f64> = match &deflection {
        Some(d) => (0..n).map(|i| q0[i] - d[i]).collect(),
        None => q0.clone(),
    };
    sensing.reset(&motor0, &qd0);

    let mut torque = vec![0.0; n];
    // What the sinks see of a controller that reports no load estimate.
    let unreported = LoadEstimate::not_reported(n);
    let mut true_load = vec![0.0; n];
    let mut previous_true_load: Option<Vec<f64>> = None;
    let mut last_step: Option<LastStep> = None;
    // A measurement delayed by d steps describes step k - d: the controller pairs it with the
    // U it applied then (sensor data are time-stamped), so eq. (10) stays consistent and the
    // delay costs only the age of the estimate. `applied` holds the last d + 1 steps' time,
    // feed frame, U and true load, oldest first, in reused buffers.
    let delay = sensing.delay_steps();
    let mut applied: std::collections::VecDeque<Applied> =
        std::collections::VecDeque::with_capacity(delay + 1);
    let (mut q, mut qd, mut qdd_last) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let period = setup.control_period_steps.max(1) as usize;
    let mut regeneration = setup.regenerative.then(|| {
        Regeneration::new(
            setup.plant_cutting.spindle().tooth_period(),
            setup.plant_dt_s,
        )
    });

    for step in 0..setup.steps {
        if interrupt.load(Ordering::Relaxed) {
            return Ok(Outcome::Interrupted { step });
        }
        // 1. Sensors.
        let sensors = match plant.begin_step() {
            Ok(sensors) => sensors,
            Err(PlantError::Diverged { detail, time, .. }) => {
                return Ok(Outcome::Diverged { step, time, detail })
            }
            Err(e) => return Err(e.into()),
        };
        let time = sensors.time;
        coordinates.joints_from_plant(sensors, &mut q, &mut qd, &mut qdd_last, &mut motor_angle);
        let tool_actual = sensors.world_from_tool;
        sensing.measure(&q, &qd, &qdd_last, &motor_angle);
        let measured = sensing.measured();
        if let Some(last) = last_step.as_mut() {
            last.qdd.copy_from_slice(&measured.qdd_last);
        }
        // 2. Reference, and the feed direction it prescribes relative to the tool.
        let (tool_reference, desired) = setup.path.reference(time);
        let feed_in_tool = tool_reference.feed_frame_in_tool();
        // 3. Controller.
        let mut reconstruction_rel_error = None;
        if step % period == 0 {
            let measurement = Measurement {
                time,
                q: &measured.q,
                qd: &measured.qd,
                last_step: last_step.as_ref(),
            };
            let reference = Desired {
                q: &desired.q.as_slice()[..n],
                qd: &desired.qd.as_slice()[..n],
                qdd: &desired.qdd.as_slice()[..n],
                feed_in_tool,
                cutting: tool_reference.cutting,
            };
            controller
                .update(&measurement, &reference, &mut torque)
                .map_err(|source| crate::Error::ControlStep { step, time, source })?;
            if let Some(bad) = torque.iter().position(|u| !u.is_finite()) {
                return Ok(Outcome::Diverged {
                    step,
                    time,
                    detail: format!(
                        "controller '{}' produced U[{bad}] = {} (joint {})",
                        controller.name(),
                        torque[bad],
                        bad + 1
                    ),
                });
            }
            if let (Some(reconstructed), Some(applied)) =
                (controller.reconstructed_load(), previous_true_load.as_ref())
            {
                reconstruction_rel_error = Some(relative_difference(reconstructed, applied));
            }
        }
        // 4. The plant's inputs: the true wrench at the actual tool pose, its feed frame
        //    turned from the actual tool frame as the path prescribes.
        let world_from_feed = tool_actual.rotation * feed_in_tool;
        let mut tip_deviation_in_feed = None;
        let regenerative_delta = regeneration.as_mut().map(|r| {
            let deviation =
                tool_actual.translation.vector - tool_reference.world_from_tool.translation.vector;
            let in_feed = world_from_feed.inverse_transform_vector(&deviation);
            tip_deviation_in_feed = Some([in_feed.x, in_feed.y]);
            r.advance(deviation, &world_from_feed)
        });
        let true_wrench = match (tool_reference.cutting, regenerative_delta) {
            (false, _) => Wrench::default(),
            (true, None) => setup.plant_cutting.wrench_on_tool(time, &world_from_feed),
            (true, Some(delta)) => {
                setup
                    .plant_cutting
                    .regenerative_wrench_on_tool(time, &world_from_feed, delta)
            }
        };
        // Q = -J_E^T W as the plant applies it: MuJoCo's joint axes at this step's state.
        coordinates.tool_wrench_generalized_force(plant, &true_wrench, &mut true_load)?;
        for value in true_load.iter_mut() {
            *value = -*value;
        }
        // 5. Sinks, then the step.
        let estimate = controller.load_estimate();
        let record = StepRecord {
            step,
            time,
            q: &q,
            qd: &qd,
            qdd_last: &qdd_last,
            measured: (!sensing.is_ideal()).then_some(measured),
            identified_coefficients: controller.identified_coefficients(),
            desired: &desired,
            torque: &torque,
            estimate: estimate.unwrap_or(&unreported),
            estimate_reported: estimate.is_some(),
            true_wrench: &true_wrench,
            true_load: &true_load,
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
        match plant.finish_step(&torque, &true_wrench) {
            Ok(()) => {}
            Err(PlantError::Diverged { detail, time, .. }) => {
                return Ok(Outcome::Diverged { step, time, detail })
            }
            Err(e) => return Err(e.into()),
        }
        // What the controller will know at the next step: this measurement (which describes
        // step `step - delay`) and what was applied at the step it describes.
        let mut entry = if applied.len() > delay {
            applied.pop_front()
        } else {
            None
        }
        .unwrap_or_else(|| Applied {
            time,
            feed_in_tool,
            cutting: tool_reference.cutting,
            torque: vec![0.0; n],
            true_load: vec![0.0; n],
        });
        entry.time = time;
        entry.feed_in_tool = feed_in_tool;
        entry.cutting = tool_reference.cutting;
        entry.torque.copy_from_slice(&torque);
        entry.true_load.copy_from_slice(&true_load);
        applied.push_back(entry);
        if applied.len() <= delay {
            continue;
        }
        let described = &applied[0];
        match last_step.as_mut() {
            Some(last) => {
                last.time = described.time;
                last.feed_in_tool = described.feed_in_tool;
                last.cutting = described.cutting;
                last.q.copy_from_slice(&measured.q);
                last.qd.copy_from_slice(&measured.qd);
                last.torque.copy_from_slice(&described.torque);
            }
            None => {
                last_step = Some(LastStep {
                    time: described.time,
                    feed_in_tool: described.feed_in_tool,
                    cutting: described.cutting,
                    q: measured.q.clone(),
                    qd: measured.qd.clone(),
                    qdd: vec![0.0; n],
                    torque: described.torque.clone(),
                })
            }
        }
        match previous_true_load.as_mut() {
            Some(previous) => previous.copy_from_slice(&described.true_load),
            None => previous_true_load = Some(described.true_load.clone()),
        }
    }
    Ok(Outcome::Completed)
}

/// What the loop applied at one step, kept while a delayed measurement may refer to it.
struct Applied {
    time: f64,
    feed_in_tool: nalgebra::UnitQuaternion<f64>,
    cutting: bool,
    torque: Vec<f64>,
    true_load: Vec<f64>,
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

//! A log's metrics and Fig. 7 series in one streaming pass ([`super::stream`]): each
//! `/step` message is fed to the same [`MetricsAccumulator`] the run used, with the same
//! numbers in the same order (so the metrics are the run's bit for bit), and every
//! `plot_every`-th step's joint errors are kept for the plot; nothing else of a step
//! outlives its message. Peak memory is the reader's chunk, the attachments and the
//! plot's points (at most `points` of them), whatever the log's length.

use super::schema::{self, proto};
use super::stream::{stream_reader, LogInfo};
use super::LogError;
use crate::metrics::{MetricsAccumulator, RunHeader, RunMetrics, StepErrors};
use crate::report::joint_errors_plot::JOINTS;
use crate::sinks::tool_pose_errors;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::path::Path;

/// The outcome a log's metrics carry when the log was not finished.
pub const UNFINISHED: &str = "unfinished";

/// What [`digest_log`] keeps of a log.
#[derive(Debug)]
pub struct LogDigest {
    pub info: LogInfo,
    /// The metrics of the logged steps (of every step when `log_every` is 1).
    pub metrics: RunMetrics,
    /// Times (s) and the first [`JOINTS`] joint errors (rad) of the plotted steps.
    pub plot_time_s: Vec<f64>,
    pub plot_errors: Vec<[f64; JOINTS]>,
}

/// Reads `path` once: its metrics and at most `points` steps' joint errors for the plot.
/// An unfinished log gives the metrics of its complete chunks (outcome [`UNFINISHED`]);
/// `info.unfinished()` says why it stops.
pub fn digest_log(path: &Path, points: usize) -> Result<LogDigest, LogError> {
    let file = std::fs::File::open(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        context: "cannot open the log",
        source,
    })?;
    digest_reader(path, file, points)
}

/// As [`digest_log`], from any reader; `path` labels the messages.
pub fn digest_reader(
    path: &Path,
    reader: impl std::io::Read,
    points: usize,
) -> Result<LogDigest, LogError> {
    let mut state: Option<(StepMetrics, u64)> = None;
    let (mut plot_time_s, mut plot_errors) = (Vec::new(), Vec::new());
    let info = stream_reader(path, reader, |info, step| {
        let (metrics, every) = match &mut state {
            Some(s) => s,
            None => state.insert((StepMetrics::new(info)?, plot_every(info, points)?)),
        };
        let k = info.steps;
        // `stream_log` checked that every group is there.
        let (joints, control, cutting, tool) = (
            step.joints.unwrap_or_default(),
            step.control.unwrap_or_default(),
            step.cutting.unwrap_or_default(),
            step.tool.unwrap_or_default(),
        );
        metrics.add(
            info,
            k,
            step.time,
            &joints,
            &control,
            &cutting,
            &tool,
            step.program_line,
        )?;
        if k as u64 % *every == 0 {
            plot_time_s.push(step.time);
            plot_errors.push(first_joints(&joints.error));
        }
        Ok(())
    })?;
    let metrics = match state {
        Some((metrics, _)) => metrics.finish(&info)?,
        None => StepMetrics::new(&info)?.finish(&info)?,
    };
    Ok(LogDigest {
        info,
        metrics,
        plot_time_s,
        plot_errors,
    })
}

/// Every how many `/step` messages the plot keeps one, for at most about `points`.
pub(super) fn plot_every(info: &LogInfo, points: usize) -> Result<u64, LogError> {
    let messages = info.planned_steps()?.div_ceil(info.log_every()? as usize);
    Ok(messages.div_ceil(points.max(1)).max(1) as u64)
}

pub(super) fn first_joints(error: &[f64]) -> [f64; JOINTS] {
    let mut e = [0.0; JOINTS];
    for (value, logged) in e.iter_mut().zip(error) {
        *value = *logged;
    }
    e
}

/// The run's metrics accumulated from logged steps.
pub(super) struct StepMetrics {
    dof: usize,
    accumulator: MetricsAccumulator,
}

impl StepMetrics {
    pub(super) fn new(info: &LogInfo) -> Result<Self, LogError> {
        let dof: usize = info.meta_parse("dof")?;
        let transient_s: f64 = info.meta_parse("transient_s")?;
        Ok(Self {
            dof,
            accumulator: MetricsAccumulator::new(dof, transient_s),
        })
    }

    /// Step `k`'s errors, as the run's `MetricsSink` computed them. The tool errors from the
    /// logged poses (as the run did, from the same doubles) or, in a lean log that has no
    /// poses, the logged norms the writer computed with the same function on the same poses.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn add(
        &mut self,
        info: &LogInfo,
        k: usize,
        time: f64,
        joints: &proto::Joints,
        control: &proto::Control,
        cutting: &proto::Cutting,
        tool: &proto::Tool,
        program_line: Option<u32>,
    ) -> Result<(), LogError> {
        if joints.error.len() != self.dof {
            return Err(info.content(format!(
                "step {k}: {}.joints has {} joint errors, the robot {} joints",
                schema::STEP,
                joints.error.len(),
                self.dof
            )));
        }
        // A controller that reports no estimate has none in the log: NaN, as in the run.
        let (estimate_force, estimate_moment) = match &control.wrench_estimate_base {
            Some(_) => wrench_parts(&control.wrench_estimate_base),
            None => (Vector3::repeat(f64::NAN), Vector3::repeat(f64::NAN)),
        };
        let (true_force, true_moment) = wrench_parts(&cutting.wrench_base);
        let (position, orientation) = match (&tool.actual, &tool.desired) {
            (Some(_), Some(_)) => {
                tool_pose_errors(&isometry(&tool.actual), &isometry(&tool.desired))
            }
            _ => (tool.position_error_norm, tool.orientation_error_angle),
        };
        self.accumulator.add(&StepErrors {
            time,
            joint_error: &joints.error,
            tool_position_error_m: position,
            tool_orientation_error_rad: orientation,
            wrench_force_error_n: (estimate_force - true_force).norm(),
            wrench_moment_error_nm: (estimate_moment - true_moment).norm(),
            reconstruction_rel_error: control.reconstruction_rel_error,
            program_line,
        });
        Ok(())
    }

    pub(super) fn finish(&self, info: &LogInfo) -> Result<RunMetrics, LogError> {
        let outcome = match (&info.status, info.is_finished()) {
            (Some(status), true) => status.outcome.clone(),
            _ => UNFINISHED.to_string(),
        };
        Ok(self.accumulator.finish(RunHeader {
            controller: info.controller()?.to_string(),
            plant_dt_s: info.meta_parse("plant_dt_s")?,
            control_period_steps: info.meta_parse("control_period_steps")?,
            duration_s: info.meta_parse("duration_s")?,
            outcome,
        }))
    }
}

fn vector(v: &Option<proto::Vector3>) -> Vector3<f64> {
    v.as_ref()
        .map_or_else(Vector3::zeros, |v| Vector3::new(v.x, v.y, v.z))
}

fn isometry(p: &Option<proto::Pose>) -> Isometry3<f64> {
    let Some(p) = p else {
        return Isometry3::identity();
    };
    let q = p.orientation.unwrap_or_default();
    // The logged components as they were: no renormalisation, so the angle computed from
    // them is the run's to the bit.
    Isometry3::from_parts(
        Translation3::from(vector(&p.position)),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

fn wrench_parts(w: &Option<proto::Wrench>) -> (Vector3<f64>, Vector3<f64>) {
    w.as_ref()
        .map_or((Vector3::zeros(), Vector3::zeros()), |w| {
            (vector(&w.force), vector(&w.moment))
        })
}

//! A log file back into messages, every step kept in memory: for tests and tools that look
//! at individual fields. Commands that only need the metrics and the plot read a log with
//! [`super::digest`] instead, in memory that does not grow with the log.

use super::digest::StepMetrics;
use super::schema::proto;
use super::stream::{stream_log, LogInfo};
use super::LogError;
use crate::metrics::RunMetrics;
use crate::report::joint_errors_plot::JOINTS;
use std::path::Path;

pub use super::stream::SCENARIO_ATTACHMENT;

/// Everything a log file holds, decoded. Its metadata, attachments and status are those of
/// [`LogInfo`] (through `Deref`).
#[derive(Debug, Default)]
pub struct LoggedRun {
    pub info: LogInfo,
    /// The parts of every `/step` message, one entry per message in each: simulated time
    /// (s), and the five groups.
    pub time: Vec<f64>,
    pub joints: Vec<proto::Joints>,
    pub reference: Vec<proto::Reference>,
    pub control: Vec<proto::Control>,
    pub cutting: Vec<proto::Cutting>,
    pub tool: Vec<proto::Tool>,
    /// The part-program line of each step (`None`: the built-in spiral).
    pub program_line: Vec<Option<u32>>,
}

impl std::ops::Deref for LoggedRun {
    type Target = LogInfo;
    fn deref(&self) -> &LogInfo {
        &self.info
    }
}

/// Reads a finished log whole: one whose run ended and whose file was finished. An
/// unfinished one (a killed run) is refused here; [`super::digest::digest_log`] reads its
/// complete chunks.
pub fn read_log(path: &Path) -> Result<LoggedRun, LogError> {
    let mut run = LoggedRun::default();
    run.info = stream_log(path, |_, step| {
        // `stream_log` checked that every group is there.
        run.time.push(step.time);
        run.joints.push(step.joints.unwrap_or_default());
        run.reference.push(step.reference.unwrap_or_default());
        run.control.push(step.control.unwrap_or_default());
        run.cutting.push(step.cutting.unwrap_or_default());
        run.tool.push(step.tool.unwrap_or_default());
        run.program_line.push(step.program_line);
        Ok(())
    })?;
    if let Some(why) = run.info.unfinished() {
        return Err(run.info.content(format!(
            "the log was not finished, {why}; it has no summary section and holds {} steps: \
             `millsim report` reads what it holds",
            run.time.len()
        )));
    }
    Ok(run)
}

impl LoggedRun {
    /// Messages on `/step`.
    pub fn steps(&self) -> usize {
        self.time.len()
    }

    /// The run's metrics recomputed from the logged messages alone.
    pub fn metrics(&self) -> Result<RunMetrics, LogError> {
        let mut metrics = StepMetrics::new(&self.info)?;
        for k in 0..self.steps() {
            metrics.add(
                &self.info,
                k,
                self.time[k],
                &self.joints[k],
                &self.control[k],
                &self.cutting[k],
                &self.tool[k],
                self.program_line[k],
            )?;
        }
        metrics.finish(&self.info)
    }

    /// The joint errors of the Fig. 7 plot, as [`super::digest::digest_log`] keeps them.
    pub fn error_series(&self, points: usize) -> Result<(Vec<f64>, Vec<[f64; JOINTS]>), LogError> {
        let every = super::digest::plot_every(&self.info, points)?;
        let (mut time, mut errors) = (Vec::new(), Vec::new());
        for (k, j) in self.joints.iter().enumerate() {
            if k as u64 % every == 0 {
                time.push(self.time[k]);
                errors.push(super::digest::first_joints(&j.error));
            }
        }
        Ok((time, errors))
    }
}

//! Step sinks of the lockstep loop: the metrics accumulator, the decimated joint-error
//! series for the Fig. 7 plot, and a progress bar.

use crate::crosscheck::compare::rotation_angle;
use crate::lockstep::{StepRecord, StepSink};
use crate::metrics::{EffortLimits, MetricsAccumulator, StepErrors};
use crate::model::RobotModel;
use nalgebra::Isometry3;

/// The tool errors the metrics take: `|p_actual - p_desired|`, m, and the angle of
/// `R_actual R_desired^T`, rad. `millsim report` recomputes them from the logged poses with
/// this same function, so its metrics equal the run's bit for bit.
pub fn tool_pose_errors(actual: &Isometry3<f64>, desired: &Isometry3<f64>) -> (f64, f64) {
    (
        (actual.translation.vector - desired.translation.vector).norm(),
        rotation_angle(&actual.rotation, &desired.rotation),
    )
}

/// Feeds [`MetricsAccumulator`].
pub struct MetricsSink {
    pub accumulator: MetricsAccumulator,
}

impl MetricsSink {
    pub fn new(dof: usize, transient_s: f64) -> Self {
        Self {
            accumulator: MetricsAccumulator::new(dof, transient_s),
        }
    }
}

impl StepSink for MetricsSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        let (position, orientation) = tool_pose_errors(step.tool_actual, step.tool_desired);
        let estimate = &step.estimate.wrench;
        self.accumulator.add(&StepErrors {
            time: step.time,
            joint_error: step.joint_error,
            tool_position_error_m: position,
            tool_orientation_error_rad: orientation,
            wrench_force_error_n: (estimate.force - step.true_wrench.force).norm(),
            wrench_moment_error_nm: (estimate.moment - step.true_wrench.moment).norm(),
            reconstruction_rel_error: step.reconstruction_rel_error,
            program_line: step.line,
        });
        Ok(())
    }
}

/// Every `every`-th step's joint errors, for plots.
pub struct ErrorSeriesSink {
    every: usize,
    pub time_s: Vec<f64>,
    pub errors: Vec<[f64; 6]>,
}

impl ErrorSeriesSink {
    /// Keeps at most about `points` samples of a run of `steps` steps.
    pub fn new(steps: usize, points: usize) -> Self {
        let every = steps.div_ceil(points.max(1)).max(1);
        Self {
            every,
            time_s: Vec::with_capacity(steps / every + 1),
            errors: Vec::with_capacity(steps / every + 1),
        }
    }
}

impl StepSink for ErrorSeriesSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        if step.step % self.every == 0 {
            let mut e = [0.0; 6];
            for (value, error) in e.iter_mut().zip(step.joint_error) {
                *value = *error;
            }
            self.time_s.push(step.time);
            self.errors.push(e);
        }
        Ok(())
    }
}

/// The tip's deviation after the transient, for [`crate::vibration`] (regenerative runs).
pub struct VibrationSink {
    pub record: crate::vibration::VibrationRecord,
    transient_s: f64,
}

impl VibrationSink {
    /// For the plant cutting with `cutting`, at plant step `plant_dt_s`.
    pub fn new(cutting: &crate::cutting::CuttingModel, plant_dt_s: f64, transient_s: f64) -> Self {
        let spindle = cutting.spindle();
        Self {
            record: crate::vibration::VibrationRecord {
                plant_dt_s,
                tooth_period_s: spindle.tooth_period(),
                start_s: f64::NAN,
                deviation_m: Vec::new(),
                spindle_angle: Vec::new(),
                finishing_angle: cutting.finishing_angle(),
                pitch: std::f64::consts::TAU / spindle.teeth as f64,
            },
            transient_s,
        }
    }
}

impl StepSink for VibrationSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        let Some(deviation) = step.tip_deviation_in_feed else {
            return Ok(());
        };
        if step.time < self.transient_s {
            return Ok(());
        }
        let r = &mut self.record;
        if r.deviation_m.len() == crate::vibration::MAX_SAMPLES {
            // The oldest half goes: a run longer than the cap keeps its end.
            let half = crate::vibration::MAX_SAMPLES / 2;
            r.deviation_m.drain(..half);
            r.spindle_angle.drain(..half);
            r.start_s += half as f64 * r.plant_dt_s;
        }
        if r.deviation_m.is_empty() {
            r.start_s = step.time;
        }
        r.deviation_m.push(deviation);
        r.spindle_angle.push(step.spindle_angle);
        Ok(())
    }
}

/// A progress bar on stderr, updated every 1% of the run.
pub struct ProgressSink {
    bar: indicatif::ProgressBar,
    every: usize,
}

/// A progress bar on stderr in the style of every long command (`run`, `sweep`, `lobes`):
/// `PREFIX [=====>   ] POS/LEN UNIT (elapsed, eta)`, the prefix right-aligned to
/// `prefix_width` characters.
pub fn progress_bar(
    total: u64,
    prefix: &str,
    prefix_width: usize,
    unit: &str,
) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    let style = indicatif::ProgressStyle::with_template(&progress_template(prefix_width, unit))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(prefix.to_string());
    bar
}

/// The template of [`progress_bar`].
fn progress_template(prefix_width: usize, unit: &str) -> String {
    format!(
        "{{prefix:>{prefix_width}}} [{{bar:40}}] {{pos}}/{{len}} {unit} ({{elapsed}}, eta {{eta}})"
    )
}

impl ProgressSink {
    pub fn new(label: &str, steps: usize) -> Self {
        let bar = progress_bar(steps as u64, label, 8, "steps");
        Self {
            bar,
            every: (steps / 100).max(1),
        }
    }

    pub fn finish(&self) {
        self.bar.finish();
    }
}

impl StepSink for ProgressSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        if step.step % self.every == 0 {
            self.bar.set_position(step.step as u64);
        }
        Ok(())
    }
}

/// Counts the commanded torques over the joints' effort limits ([`EffortLimits`]).
pub struct EffortLimitSink {
    names: Vec<String>,
    limits: Vec<Option<f64>>,
    steps_over: Vec<usize>,
    worst: (f64, usize, f64),
}

impl EffortLimitSink {
    /// `None` when no joint of `model` states an effort limit.
    pub fn new(model: &RobotModel) -> Option<Self> {
        let mut names = vec![String::new(); model.dof_count()];
        let mut limits = vec![None; model.dof_count()];
        for body in &model.bodies {
            if let Some(dof) = body.dof {
                names[dof] = body.joint.name.clone();
                limits[dof] = body.joint.drive.effort;
            }
        }
        limits.iter().any(Option::is_some).then(|| Self {
            names,
            steps_over: vec![0; limits.len()],
            limits,
            worst: (0.0, 0, 0.0),
        })
    }

    pub fn finish(&self) -> EffortLimits {
        let (ratio, joint, time) = self.worst;
        EffortLimits {
            limit_nm: self.limits.clone(),
            steps_over: self.steps_over.clone(),
            worst_ratio: ratio,
            worst_joint: self.names.get(joint).cloned().unwrap_or_default(),
            worst_time_s: time,
        }
    }
}

impl StepSink for EffortLimitSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        for (i, limit) in self.limits.iter().enumerate() {
            let (Some(limit), Some(u)) = (limit, step.torque.get(i)) else {
                continue;
            };
            let ratio = u.abs() / limit;
            if ratio > 1.0 {
                self.steps_over[i] += 1;
            }
            if ratio > self.worst.0 {
                self.worst = (ratio, i, step.time);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    /// The shared template parses at every width the commands use (a template that does not
    /// would fall back to indicatif's default bar without a word).
    #[test]
    fn the_progress_template_parses() {
        for (width, unit) in [(0, "runs"), (4, "speeds"), (8, "steps")] {
            let template = super::progress_template(width, unit);
            assert!(
                indicatif::ProgressStyle::with_template(&template).is_ok(),
                "{template}"
            );
        }
    }
}

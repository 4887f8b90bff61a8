//! Metrics of a closed-loop run, accumulated step by step (no storage of the whole run):
//! joint errors (RMS and max after the transient and overall), convergence time, tool-tip
//! position and orientation errors, the error of the controller's load estimate, and the
//! IDPD-HC reconstruction self-check.

use serde::{Deserialize, Serialize};

/// The fraction of the initial joint error the error must stay under to count as converged.
pub const CONVERGENCE_FRACTION: f64 = 0.05;

/// What one run measured. Units in the names; joint arrays in dof order.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunMetrics {
    pub controller: String,
    pub steps: usize,
    pub plant_dt_s: f64,
    pub control_period_steps: u32,
    pub duration_s: f64,
    pub transient_s: f64,
    /// How the run ended: "completed", "interrupted" or "diverged".
    pub outcome: String,
    /// Per joint, after the transient.
    pub rms_error_rad: Vec<f64>,
    pub max_error_rad: Vec<f64>,
    /// Per joint, the whole run.
    pub rms_error_overall_rad: Vec<f64>,
    pub max_error_overall_rad: Vec<f64>,
    /// The last time max_i |e_i| exceeded `CONVERGENCE_FRACTION` of its value at t = 0;
    /// `None` if it still did at the end.
    pub convergence_time_s: Option<f64>,
    /// |p_tool - p_tool_desired| after the transient, mm.
    pub tool_position_rms_mm: f64,
    pub tool_position_max_mm: f64,
    /// Angle of R_tool R_desired^T after the transient, mrad.
    pub tool_orientation_rms_mrad: f64,
    pub tool_orientation_max_mrad: f64,
    /// |F_estimated - F_true| and |M_estimated - M_true| of the wrench on the tool, after the
    /// transient, N and N*m.
    pub wrench_force_error_rms_n: f64,
    pub wrench_moment_error_rms_nm: f64,
    /// IDPD-HC self-check: max over steps of |Q_reconstructed(k-1) - Q_applied(k-1)|_inf /
    /// max(|Q_applied(k-1)|_inf, 1 N*m); `None` for a controller that does not reconstruct.
    pub reconstruction_rel_error_max: Option<f64>,
    /// For a robot whose joints state an effort limit (a URDF arm): the commanded torques
    /// over it. Absent for the robot file's arm, which states none. Counted by the run from
    /// U; a log does not recompute it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effort_limits: Option<EffortLimits>,
    /// For a part program: per program line, the steps spent on it and the tool position
    /// error there (the whole run, transient included), in the order the path first reaches
    /// the lines. Recomputed from a log as the other errors are (its `/step` carries the
    /// line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_lines: Option<Vec<PathLineErrors>>,
    /// With a regenerative chip (`[process] regenerative = true`): what the tool tip's
    /// vibration shows ([`crate::vibration`]). The run's alone: a log does not recompute it
    /// (its `outcome` metadata carries the run's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chatter: Option<crate::vibration::ChatterMetrics>,
}

/// The tool position error while the path travelled one program line.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PathLineErrors {
    /// The program's `N` number, or the file line where there is none.
    pub line: u32,
    pub steps: usize,
    pub tool_position_rms_mm: f64,
    pub tool_position_max_mm: f64,
}

/// Commanded joint torques against the joints' effort limits, the whole run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EffortLimits {
    /// Per joint: the limit, N*m (`None`: the joint states none).
    pub limit_nm: Vec<Option<f64>>,
    /// Per joint: steps whose |U_i| exceeded the limit.
    pub steps_over: Vec<usize>,
    /// Largest |U_i| / limit_i over joints and steps, and where.
    pub worst_ratio: f64,
    pub worst_joint: String,
    pub worst_time_s: f64,
}

/// One step's errors, as the loop hands them to the accumulator.
pub struct StepErrors<'a> {
    pub time: f64,
    pub joint_error: &'a [f64],
    pub tool_position_error_m: f64,
    pub tool_orientation_error_rad: f64,
    pub wrench_force_error_n: f64,
    pub wrench_moment_error_nm: f64,
    pub reconstruction_rel_error: Option<f64>,
    /// The part-program line the path is on (`None`: the built-in spiral).
    pub program_line: Option<u32>,
}

#[derive(Clone, Debug)]
pub struct MetricsAccumulator {
    transient_s: f64,
    initial_error: Option<f64>,
    last_unconverged: Option<f64>,
    steps: usize,
    steps_after: usize,
    sum_sq: Vec<f64>,
    max_abs: Vec<f64>,
    sum_sq_all: Vec<f64>,
    max_abs_all: Vec<f64>,
    position_sq: f64,
    position_max: f64,
    orientation_sq: f64,
    orientation_max: f64,
    force_sq: f64,
    moment_sq: f64,
    reconstruction_max: Option<f64>,
    final_time: f64,
    path_lines: PathLineAccumulator,
}

impl MetricsAccumulator {
    pub fn new(dof: usize, transient_s: f64) -> Self {
        Self {
            transient_s,
            initial_error: None,
            last_unconverged: None,
            steps: 0,
            steps_after: 0,
            sum_sq: vec![0.0; dof],
            max_abs: vec![0.0; dof],
            sum_sq_all: vec![0.0; dof],
            max_abs_all: vec![0.0; dof],
            position_sq: 0.0,
            position_max: 0.0,
            orientation_sq: 0.0,
            orientation_max: 0.0,
            force_sq: 0.0,
            moment_sq: 0.0,
            reconstruction_max: None,
            final_time: 0.0,
            path_lines: PathLineAccumulator::default(),
        }
    }

    pub fn add(&mut self, step: &StepErrors) {
        let worst = step.joint_error.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        let initial = *self.initial_error.get_or_insert(worst);
        if worst > CONVERGENCE_FRACTION * initial {
            self.last_unconverged = Some(step.time);
        }
        self.steps += 1;
        self.final_time = step.time;
        for (i, e) in step.joint_error.iter().enumerate() {
            self.sum_sq_all[i] += e * e;
            self.max_abs_all[i] = self.max_abs_all[i].max(e.abs());
        }
        if let Some(r) = step.reconstruction_rel_error {
            self.reconstruction_max = Some(self.reconstruction_max.map_or(r, |m: f64| m.max(r)));
        }
        if let Some(line) = step.program_line {
            self.path_lines.add(line, step.tool_position_error_m);
        }
        if step.time < self.transient_s {
            return;
        }
        self.steps_after += 1;
        for (i, e) in step.joint_error.iter().enumerate() {
            self.sum_sq[i] += e * e;
            self.max_abs[i] = self.max_abs[i].max(e.abs());
        }
        self.position_sq += step.tool_position_error_m.powi(2);
        self.position_max = self.position_max.max(step.tool_position_error_m);
        self.orientation_sq += step.tool_orientation_error_rad.powi(2);
        self.orientation_max = self.orientation_max.max(step.tool_orientation_error_rad);
        self.force_sq += step.wrench_force_error_n.powi(2);
        self.moment_sq += step.wrench_moment_error_nm.powi(2);
    }

    pub fn finish(&self, header: RunHeader) -> RunMetrics {
        let rms = |sum: f64, n: usize| {
            if n == 0 {
                f64::NAN
            } else {
                (sum / n as f64).sqrt()
            }
        };
        let after = self.steps_after;
        // The largest of no sample is no number (as the RMS of none), not zero.
        let max = |value: f64, n: usize| if n == 0 { f64::NAN } else { value };
        let maxima =
            |values: &[f64], n: usize| -> Vec<f64> { values.iter().map(|v| max(*v, n)).collect() };
        RunMetrics {
            controller: header.controller,
            steps: self.steps,
            plant_dt_s: header.plant_dt_s,
            control_period_steps: header.control_period_steps,
            duration_s: header.duration_s,
            transient_s: self.transient_s,
            outcome: header.outcome,
            rms_error_rad: self.sum_sq.iter().map(|s| rms(*s, after)).collect(),
            max_error_rad: maxima(&self.max_abs, after),
            rms_error_overall_rad: self
                .sum_sq_all
                .iter()
                .map(|s| rms(*s, self.steps))
                .collect(),
            max_error_overall_rad: maxima(&self.max_abs_all, self.steps),
            convergence_time_s: match self.last_unconverged {
                Some(t) if t >= self.final_time => None,
                other => Some(other.unwrap_or(0.0)),
            },
            tool_position_rms_mm: 1e3 * rms(self.position_sq, after),
            tool_position_max_mm: 1e3 * max(self.position_max, after),
            tool_orientation_rms_mrad: 1e3 * rms(self.orientation_sq, after),
            tool_orientation_max_mrad: 1e3 * max(self.orientation_max, after),
            wrench_force_error_rms_n: rms(self.force_sq, after),
            wrench_moment_error_rms_nm: rms(self.moment_sq, after),
            reconstruction_rel_error_max: self.reconstruction_max,
            effort_limits: None,
            path_lines: self.path_lines.finish(),
            chatter: None,
        }
    }
}

/// The tool position error per part-program line ([`PathLineErrors`]), lines in the order
/// the path first reaches them.
#[derive(Clone, Debug, Default)]
struct PathLineAccumulator {
    /// (line, steps, sum of squares m^2, max m).
    lines: Vec<(u32, usize, f64, f64)>,
    /// Where each line is in `lines`.
    index: std::collections::HashMap<u32, usize>,
}

impl PathLineAccumulator {
    fn add(&mut self, line: u32, position_error_m: f64) {
        let next = self.lines.len();
        let slot = *self.index.entry(line).or_insert(next);
        if slot == next {
            self.lines.push((line, 0, 0.0, 0.0));
        }
        let entry = &mut self.lines[slot];
        entry.1 += 1;
        entry.2 += position_error_m * position_error_m;
        entry.3 = entry.3.max(position_error_m);
    }

    /// `None` when no step was on a program line (the built-in spiral).
    fn finish(&self) -> Option<Vec<PathLineErrors>> {
        (!self.lines.is_empty()).then(|| {
            self.lines
                .iter()
                .map(|&(line, steps, sum_sq, max)| PathLineErrors {
                    line,
                    steps,
                    tool_position_rms_mm: 1e3 * (sum_sq / steps as f64).sqrt(),
                    tool_position_max_mm: 1e3 * max,
                })
                .collect()
        })
    }
}

/// The run's identity, given to [`MetricsAccumulator::finish`].
#[derive(Clone)]
pub struct RunHeader {
    pub controller: String,
    pub plant_dt_s: f64,
    pub control_period_steps: u32,
    pub duration_s: f64,
    pub outcome: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_lines_in_the_order_first_reached_with_their_rms_and_max() {
        let mut acc = MetricsAccumulator::new(1, 0.0);
        // Line 7, then 3, then 7 again; the transient does not apply to the table.
        for (k, (line, error)) in [(7, 3e-3), (7, 4e-3), (3, 1e-3), (7, 0.0)]
            .iter()
            .enumerate()
        {
            acc.add(&StepErrors {
                time: k as f64,
                joint_error: &[0.0],
                tool_position_error_m: *error,
                tool_orientation_error_rad: 0.0,
                wrench_force_error_n: 0.0,
                wrench_moment_error_nm: 0.0,
                reconstruction_rel_error: None,
                program_line: Some(*line),
            });
        }
        let header = RunHeader {
            controller: "x".into(),
            plant_dt_s: 1.0,
            control_period_steps: 1,
            duration_s: 4.0,
            outcome: "completed".into(),
        };
        let lines = acc.finish(header.clone()).path_lines.unwrap();
        assert_eq!(lines.len(), 2);
        assert_eq!((lines[0].line, lines[0].steps), (7, 3));
        assert_eq!((lines[1].line, lines[1].steps), (3, 1));
        // sqrt((9 + 16 + 0) / 3) mm; max 4 mm; line 3: 1 mm.
        assert!((lines[0].tool_position_rms_mm - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((lines[0].tool_position_max_mm - 4.0).abs() < 1e-12);
        assert!((lines[1].tool_position_rms_mm - 1.0).abs() < 1e-12);
        // No line on any step (the spiral): no table.
        let spiral = MetricsAccumulator::new(1, 0.0);
        assert!(spiral.finish(header).path_lines.is_none());
    }

    #[test]
    fn rms_max_and_convergence_of_a_decaying_error() {
        let mut acc = MetricsAccumulator::new(2, 0.5);
        for k in 0..100 {
            let t = k as f64 * 0.01;
            let e = [(-10.0 * t).exp(), -0.5 * (-10.0 * t).exp()];
            acc.add(&StepErrors {
                time: t,
                joint_error: &e,
                tool_position_error_m: 1e-3,
                tool_orientation_error_rad: 2e-3,
                wrench_force_error_n: 3.0,
                wrench_moment_error_nm: 4.0,
                reconstruction_rel_error: None,
                program_line: None,
            });
        }
        let m = acc.finish(RunHeader {
            controller: "x".into(),
            plant_dt_s: 0.01,
            control_period_steps: 1,
            duration_s: 1.0,
            outcome: "completed".into(),
        });
        // exp(-10 t) < 0.05 from t > ln(20)/10 = 0.2996 s: the last step above is t = 0.29.
        assert_eq!(m.convergence_time_s, Some(0.29));
        assert!((m.max_error_rad[0] - (-5.0f64).exp()).abs() < 1e-15);
        assert!((m.max_error_overall_rad[1] - 0.5).abs() < 1e-15);
        assert!((m.tool_position_rms_mm - 1.0).abs() < 1e-12);
        assert!((m.tool_orientation_max_mrad - 2.0).abs() < 1e-12);
        assert_eq!(m.reconstruction_rel_error_max, None);
        assert_eq!(m.steps, 100);
    }
}

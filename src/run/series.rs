//! The time series of a run, decimated, for callers that want arrays rather than a log
//! (the Python package): time, the plant's q, the joint error e = q_d - q, the applied U,
//! and the true and estimated loads as the paper's Q (eq. 1: `Q = -J_E^T W`).

use crate::lockstep::{StepRecord, StepSink};

/// Every `every`-th step of a run; each joint array is row-major, `time_s.len()` rows of
/// `dof` values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSeries {
    pub dof: usize,
    /// Plant steps between two samples.
    pub every: usize,
    pub time_s: Vec<f64>,
    /// The plant's true joint positions, rad.
    pub q: Vec<f64>,
    /// e = q_d - q, rad.
    pub e: Vec<f64>,
    /// U, the joint torques the controller applied, N*m.
    pub u: Vec<f64>,
    /// The true load Q of the cutting wrench on the plant, N*m.
    pub true_load: Vec<f64>,
    /// The controller's estimate of Q, N*m.
    pub estimated_load: Vec<f64>,
}

/// Feeds [`RunSeries`]; preallocated so that the loop does not allocate.
pub struct SeriesSink {
    series: RunSeries,
}

impl SeriesSink {
    /// Keeps about `points` samples (at least the first step) of a run of `steps` steps.
    pub fn new(dof: usize, steps: usize, points: usize) -> Self {
        Self::every(dof, steps, steps.div_ceil(points.max(1)))
    }

    /// Keeps every `every`-th step (0 is taken as 1) of a run of `steps` steps.
    pub fn every(dof: usize, steps: usize, every: usize) -> Self {
        let every = every.max(1);
        let rows = steps / every + 1;
        Self {
            series: RunSeries {
                dof,
                every,
                time_s: Vec::with_capacity(rows),
                q: Vec::with_capacity(rows * dof),
                e: Vec::with_capacity(rows * dof),
                u: Vec::with_capacity(rows * dof),
                true_load: Vec::with_capacity(rows * dof),
                estimated_load: Vec::with_capacity(rows * dof),
            },
        }
    }

    pub fn finish(self) -> RunSeries {
        self.series
    }
}

impl StepSink for SeriesSink {
    fn record(&mut self, step: &StepRecord) -> Result<(), crate::Error> {
        if step.step % self.series.every != 0 {
            return Ok(());
        }
        let s = &mut self.series;
        s.time_s.push(step.time);
        for i in 0..s.dof {
            s.q.push(step.q[i]);
            s.e.push(step.joint_error[i]);
            s.u.push(step.torque[i]);
            s.true_load.push(step.true_load[i]);
            s.estimated_load.push(step.estimate.generalized[i]);
        }
        Ok(())
    }
}

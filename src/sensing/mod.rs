//! The joint sensors: the stage of the loop between the plant's true state and the
//! controller's [`crate::control::Measurement`].
//!
//! - **ideal** (the default): the controller reads the plant's q, q' and the q'' of the
//!   previous step, exactly (the harness before this stage existed, bit for bit).
//! - **encoder**: positions are read by a motor-side encoder ([`encoder`]: grid, noise,
//!   seed), delayed by `delay_steps`, and q', q'' are estimated from them ([`estimate`]:
//!   backward differences, a Butterworth low-pass or a Kalman filter).
//!
//! The metrics keep using the truth; the log holds both (`Joints.measured_*`).
//!
//! Before the first step the estimators assume the robot was moving at its initial velocity
//! q'(0) with zero acceleration (the run's initial condition, known to the controller as
//! q'_d(0)): the sample history is `q(0) - j h q'(0)`.

pub mod encoder;
pub mod estimate;

pub use crate::scenario::sensing::{EstimatorKind, SensingMode, SensingSection, SensingSpec};

use encoder::Encoder;
use estimate::{Kalman, Lowpass};
use std::collections::VecDeque;

/// What the controller is given about the joints at a step.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredJoints {
    /// rad
    pub q: Vec<f64>,
    /// rad/s
    pub qd: Vec<f64>,
    /// q'' of the previous step, rad/s^2.
    pub qdd_last: Vec<f64>,
}

/// The encoder chain: encoder, delay line, estimators.
struct EncoderChain {
    encoder: Encoder,
    h: f64,
    /// Samples y_{k-d} .. y_k, oldest first (d + 1 entries).
    delay: VecDeque<Vec<f64>>,
    velocity_kind: EstimatorKind,
    acceleration_kind: EstimatorKind,
    /// The delayed sample and velocity estimate of the previous step.
    previous_sample: Vec<f64>,
    previous_velocity: Vec<f64>,
    velocity_lowpass: Vec<Lowpass>,
    acceleration_lowpass: Vec<Lowpass>,
    kalman: Vec<Kalman>,
    reading: Vec<f64>,
}

enum Stage {
    Ideal,
    Encoder(Box<EncoderChain>),
}

pub struct JointSensing {
    stage: Stage,
    measured: MeasuredJoints,
}

impl JointSensing {
    /// The sensors of `spec` for `dof` joints at plant step `h` (s). The spec is checked
    /// already (`crate::scenario::sensing::resolve`): nothing here can fail.
    pub fn new(spec: &SensingSpec, dof: usize, h: f64) -> Self {
        let measured = MeasuredJoints {
            q: vec![0.0; dof],
            qd: vec![0.0; dof],
            qdd_last: vec![0.0; dof],
        };
        let SensingSpec::Encoder(spec) = spec else {
            return Self {
                stage: Stage::Ideal,
                measured,
            };
        };
        let encoder = Encoder::new(
            &spec.counts_per_rev,
            &spec.gear_ratio,
            spec.noise_rad,
            spec.seed,
        );
        let noise = spec.noise_rad;
        let kalman = encoder
            .resolution()
            .iter()
            .map(|r| Kalman::new(h, spec.kalman_jerk_psd, r * r / 12.0 + noise * noise))
            .collect();
        // Filters only for the estimators that use them (the cutoff is checked for those).
        let lowpass = |kind: EstimatorKind| {
            if kind == EstimatorKind::Lowpass {
                vec![Lowpass::new(spec.lowpass_cutoff_hz, h); dof]
            } else {
                Vec::new()
            }
        };
        let delay_steps = spec.delay_steps;
        let mut chain = Box::new(EncoderChain {
            encoder,
            h,
            delay: VecDeque::with_capacity(delay_steps + 1),
            velocity_kind: spec.velocity_estimate,
            acceleration_kind: spec.acceleration_estimate,
            previous_sample: vec![0.0; dof],
            previous_velocity: vec![0.0; dof],
            velocity_lowpass: lowpass(spec.velocity_estimate),
            acceleration_lowpass: lowpass(spec.acceleration_estimate),
            kalman,
            reading: vec![0.0; dof],
        });
        chain.delay.resize(delay_steps + 1, vec![0.0; dof]);
        Self {
            stage: Stage::Encoder(chain),
            measured,
        }
    }

    /// How many steps old a measurement is (0 in ideal mode).
    pub fn delay_steps(&self) -> usize {
        match &self.stage {
            Stage::Ideal => 0,
            Stage::Encoder(chain) => chain.delay.len() - 1,
        }
    }

    pub fn is_ideal(&self) -> bool {
        matches!(self.stage, Stage::Ideal)
    }

    /// The joint-side encoder resolution per joint, rad (`None` in ideal mode; 0 for an
    /// unquantized joint).
    pub fn resolution(&self) -> Option<&[f64]> {
        match &self.stage {
            Stage::Ideal => None,
            Stage::Encoder(chain) => Some(chain.encoder.resolution()),
        }
    }

    /// Starts the estimators at the run's initial state (see the module docs).
    pub fn reset(&mut self, q0: &[f64], qd0: &[f64]) {
        let Stage::Encoder(chain) = &mut self.stage else {
            return;
        };
        let (h, d) = (chain.h, chain.delay.len() - 1);
        // delay[j] holds y_{j-d-1}: the d + 1 samples before step 0, so that step k, having
        // pushed y_k and dropped the oldest, reads y_{k-d}.
        for (j, sample) in chain.delay.iter_mut().enumerate() {
            let back = (d + 1 - j) as f64;
            for i in 0..q0.len() {
                sample[i] = q0[i] - back * h * qd0[i];
            }
        }
        for i in 0..q0.len() {
            chain.previous_sample[i] = q0[i] - (d as f64 + 1.0) * h * qd0[i];
            chain.previous_velocity[i] = qd0[i];
            chain.kalman[i].reset(chain.previous_sample[i], qd0[i]);
        }
        for (filter, v0) in chain.velocity_lowpass.iter_mut().zip(qd0) {
            filter.reset(*v0);
        }
        for filter in chain.acceleration_lowpass.iter_mut() {
            filter.reset(0.0);
        }
    }

    /// The last measurement made.
    pub fn measured(&self) -> &MeasuredJoints {
        &self.measured
    }

    /// The measurement of the step from the plant's true q, q' and previous q'', and the
    /// motor angles the encoder sits on (the link's q for a rigid joint)
    /// ([`JointSensing::measured`] then holds it).
    pub fn measure(&mut self, q: &[f64], qd: &[f64], qdd_last: &[f64], motor_angle: &[f64]) {
        let m = &mut self.measured;
        let chain = match &mut self.stage {
            Stage::Ideal => {
                m.q.copy_from_slice(q);
                m.qd.copy_from_slice(qd);
                m.qdd_last.copy_from_slice(qdd_last);
                return;
            }
            Stage::Encoder(chain) => chain,
        };
        // The reading of this step joins the delay line; the controller gets the oldest.
        let mut slot = chain
            .delay
            .pop_front()
            .unwrap_or_else(|| vec![0.0; q.len()]);
        chain.encoder.read(motor_angle, &mut chain.reading);
        slot.copy_from_slice(&chain.reading);
        chain.delay.push_back(slot);
        let h = chain.h;
        let sample = &chain.delay[0];
        for (i, &y) in sample.iter().enumerate() {
            let difference = (y - chain.previous_sample[i]) / h;
            let needs_kalman = chain.velocity_kind == EstimatorKind::Kalman
                || chain.acceleration_kind == EstimatorKind::Kalman;
            let kalman = if needs_kalman {
                chain.kalman[i].update(y)
            } else {
                (0.0, 0.0)
            };
            let velocity = match chain.velocity_kind {
                EstimatorKind::Difference => difference,
                EstimatorKind::Lowpass => chain.velocity_lowpass[i].filter(difference),
                EstimatorKind::Kalman => kalman.0,
            };
            let rate = (velocity - chain.previous_velocity[i]) / h;
            let acceleration = match chain.acceleration_kind {
                EstimatorKind::Difference => rate,
                EstimatorKind::Lowpass => chain.acceleration_lowpass[i].filter(rate),
                EstimatorKind::Kalman => kalman.1,
            };
            m.q[i] = y;
            m.qd[i] = velocity;
            m.qdd_last[i] = acceleration;
            chain.previous_sample[i] = y;
            chain.previous_velocity[i] = velocity;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoder_section() -> SensingSection {
        SensingSection {
            mode: SensingMode::Encoder,
            counts_per_rev: Some(crate::model::PerJoint::One(f64::INFINITY)),
            ..Default::default()
        }
    }

    fn sensing(section: &SensingSection, h: f64) -> JointSensing {
        let spec = crate::scenario::sensing::resolve(Some(section), 1, h, "test").unwrap();
        JointSensing::new(&spec, 1, h)
    }

    /// Semi-implicit Euler positions: unlimited resolution and differences give back the
    /// plant's q' and previous q'' to the rounding the differences amplify.
    #[test]
    fn differences_of_exact_euler_positions_are_the_plants_rates() {
        let h = 1e-4;
        let mut sensing = sensing(&encoder_section(), h);
        let (mut q, mut v) = (0.7, 0.05);
        sensing.reset(&[q], &[v]);
        let mut previous_acceleration = 0.0;
        for k in 0..5000 {
            sensing.measure(&[q], &[v], &[previous_acceleration], &[q]);
            let m = sensing.measured().clone();
            // y ~ 1 rad: rounding 1.1e-16 becomes 2.2e-12 rad/s in v and 4.4e-8 rad/s^2 in a.
            assert!((m.qd[0] - v).abs() < 1e-11, "step {k}: {} vs {v}", m.qd[0]);
            assert!((m.qdd_last[0] - previous_acceleration).abs() < 1e-7);
            let a = 3.0 * (1e-3 * k as f64).sin();
            v += h * a;
            q += h * v;
            previous_acceleration = a;
        }
    }

    #[test]
    fn a_delay_hands_over_the_sample_of_d_steps_before() {
        let mut section = encoder_section();
        section.delay_steps = Some(3);
        let mut sensing = sensing(&section, 1e-3);
        sensing.reset(&[0.0], &[0.0]);
        for k in 0..10 {
            sensing.measure(&[k as f64], &[0.0], &[0.0], &[k as f64]);
            let m = sensing.measured();
            let expected = if k >= 3 { (k - 3) as f64 } else { 0.0 };
            assert_eq!(m.q[0], expected);
        }
    }
}

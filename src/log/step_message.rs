//! One step of a run as the log's `/step` message: the numbers copied out of the loop's
//! record ([`StepSample`], checked finite), and the protobuf message filled from them, every
//! field ([`full_step`]) or the lean set ([`lean_step`]). Shared by the MCAP writer and the
//! live view, so that both send the same bytes for a step.

use super::options::LogFields;
use super::schema::proto;
use super::LogError;
use crate::lockstep::StepRecord;
use crate::sinks::tool_pose_errors;
use nalgebra::{Isometry3, Vector3};

/// One step's numbers, as the loop hands them over.
#[derive(Clone, Debug)]
pub(super) struct StepSample {
    pub(super) step: u64,
    pub(super) time: f64,
    /// The joint vectors, one block of dof values each, in [`Block`] order: contiguous, so
    /// the copy in and the read on the other core stream through the cache.
    pub(super) joints: Vec<f64>,
    pub(super) wrench_estimate: [Vector3<f64>; 2],
    pub(super) reconstructed: bool,
    pub(super) reconstruction_rel_error: Option<f64>,
    pub(super) true_wrench: [Vector3<f64>; 2],
    pub(super) spindle_angle: f64,
    pub(super) tool_actual: Isometry3<f64>,
    pub(super) tool_desired: Isometry3<f64>,
    /// The measured q, q', q'' (three blocks of dof values) when sensing is not ideal.
    pub(super) measured: Vec<f64>,
    pub(super) has_measured: bool,
    pub(super) identified: [f64; 6],
    pub(super) has_identified: bool,
    /// False for a controller that reports no load estimate: its fields are left out of
    /// `/step` (the log's metadata says so).
    pub(super) estimate_reported: bool,
    /// The part program's line, when the path is one.
    pub(super) program_line: Option<u32>,
}

/// The joint blocks of a [`StepSample`].
#[derive(Clone, Copy)]
pub(super) enum Block {
    Q,
    Qd,
    Qdd,
    QDesired,
    QdDesired,
    QddDesired,
    Torque,
    LoadEstimate,
    TrueLoad,
}

const BLOCKS: [(Block, &str); 9] = [
    (Block::Q, "q"),
    (Block::Qd, "q'"),
    (Block::Qdd, "q''"),
    (Block::QDesired, "q_d"),
    (Block::QdDesired, "q'_d"),
    (Block::QddDesired, "q''_d"),
    (Block::Torque, "U"),
    (Block::LoadEstimate, "Q_hat"),
    (Block::TrueLoad, "Q"),
];

impl StepSample {
    pub(super) fn new(dof: usize) -> Self {
        Self {
            step: 0,
            time: 0.0,
            joints: vec![0.0; BLOCKS.len() * dof],
            wrench_estimate: [Vector3::zeros(); 2],
            reconstructed: false,
            reconstruction_rel_error: None,
            true_wrench: [Vector3::zeros(); 2],
            spindle_angle: 0.0,
            tool_actual: Isometry3::identity(),
            tool_desired: Isometry3::identity(),
            measured: vec![0.0; 3 * dof],
            has_measured: false,
            identified: [0.0; 6],
            has_identified: false,
            estimate_reported: true,
            program_line: None,
        }
    }

    pub(super) fn dof(&self) -> usize {
        self.joints.len() / BLOCKS.len()
    }

    pub(super) fn block(&self, block: Block) -> &[f64] {
        let n = self.dof();
        &self.joints[block as usize * n..(block as usize + 1) * n]
    }

    fn block_mut(&mut self, block: Block) -> &mut [f64] {
        let n = self.dof();
        &mut self.joints[block as usize * n..(block as usize + 1) * n]
    }

    /// Copies a record (no allocation) and refuses one with a non-finite number, so a log
    /// never holds a NaN.
    pub(super) fn fill(&mut self, r: &StepRecord) -> Result<(), LogError> {
        let n = self.dof();
        self.step = r.step as u64;
        self.time = r.time;
        let sources: [&[f64]; 9] = [
            r.q,
            r.qd,
            r.qdd_last,
            &r.desired.q.as_slice()[..n],
            &r.desired.qd.as_slice()[..n],
            &r.desired.qdd.as_slice()[..n],
            r.torque,
            &r.estimate.generalized[..n],
            r.true_load,
        ];
        for ((block, _), source) in BLOCKS.iter().zip(sources) {
            self.block_mut(*block).copy_from_slice(source);
        }
        self.estimate_reported = r.estimate_reported;
        self.wrench_estimate = [r.estimate.wrench.force, r.estimate.wrench.moment];
        if !r.estimate_reported {
            // NaN in the record: never written (see `full_step`), so not checked.
            self.block_mut(Block::LoadEstimate).fill(0.0);
            self.wrench_estimate = [Vector3::zeros(); 2];
        }
        self.reconstructed = r.estimate.reconstructed;
        self.reconstruction_rel_error = r.reconstruction_rel_error;
        self.true_wrench = [r.true_wrench.force, r.true_wrench.moment];
        self.spindle_angle = r.spindle_angle;
        self.program_line = r.line;
        self.tool_actual = *r.tool_actual;
        self.tool_desired = *r.tool_desired;
        self.has_measured = r.measured.is_some();
        if let Some(m) = r.measured {
            for (k, source) in [&m.q, &m.qd, &m.qdd_last].into_iter().enumerate() {
                self.measured[k * n..(k + 1) * n].copy_from_slice(source);
            }
        }
        self.has_identified = false;
        if let Some(k) = r.identified_coefficients {
            if k.len() == 6 {
                self.identified.copy_from_slice(k);
                self.has_identified = true;
            }
        }
        self.check_finite(r.step)
    }

    fn check_finite(&self, step: usize) -> Result<(), LogError> {
        if let Some(k) = self.joints.iter().position(|v| !v.is_finite()) {
            return Err(LogError::NonFinite {
                step,
                field: BLOCKS[k / self.dof()].1,
                value: self.joints[k],
            });
        }
        if self.has_measured {
            if let Some(v) = self.measured.iter().find(|v| !v.is_finite()) {
                return Err(LogError::NonFinite {
                    step,
                    field: "the measured joint state",
                    value: *v,
                });
            }
        }
        if let Some(v) = self.identified.iter().find(|v| !v.is_finite()) {
            return Err(LogError::NonFinite {
                step,
                field: "the identified coefficients",
                value: *v,
            });
        }
        let scalars = [
            ("t", self.time),
            ("the spindle angle", self.spindle_angle),
            (
                "reconstruction error",
                self.reconstruction_rel_error.unwrap_or(0.0),
            ),
            ("W_hat", self.wrench_estimate[0].norm_squared()),
            ("W_hat", self.wrench_estimate[1].norm_squared()),
            ("W", self.true_wrench[0].norm_squared()),
            ("W", self.true_wrench[1].norm_squared()),
            (
                "the tool pose",
                self.tool_actual.translation.vector.norm_squared(),
            ),
            (
                "the tool pose",
                self.tool_actual.rotation.coords.norm_squared(),
            ),
            (
                "the desired tool pose",
                self.tool_desired.translation.vector.norm_squared(),
            ),
            (
                "the desired tool pose",
                self.tool_desired.rotation.coords.norm_squared(),
            ),
        ];
        match scalars.iter().find(|(_, v)| !v.is_finite()) {
            Some((field, value)) => Err(LogError::NonFinite {
                step,
                field,
                value: *value,
            }),
            None => Ok(()),
        }
    }
}

fn fill(dst: &mut Vec<f64>, src: &[f64]) {
    dst.clear();
    dst.extend_from_slice(src);
}

/// `dst` = `minuend` - `subtrahend`, element by element (a joint error), reusing `dst`.
fn fill_difference(dst: &mut Vec<f64>, minuend: &[f64], subtrahend: &[f64]) {
    dst.clear();
    dst.extend(minuend.iter().zip(subtrahend).map(|(a, b)| a - b));
}

/// The tool's pose errors (desired against actual), in both the full and the lean record.
fn fill_tool_errors(t: &mut proto::Tool, s: &StepSample) {
    let (position_error, orientation_error) = tool_pose_errors(&s.tool_actual, &s.tool_desired);
    t.position_error =
        vector(&(s.tool_desired.translation.vector - s.tool_actual.translation.vector));
    t.position_error_norm = position_error;
    t.orientation_error =
        vector(&(s.tool_actual.rotation * s.tool_desired.rotation.inverse()).scaled_axis());
    t.orientation_error_angle = orientation_error;
}

fn vector(v: &Vector3<f64>) -> Option<proto::Vector3> {
    Some(proto::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    })
}

fn pose(p: &Isometry3<f64>) -> Option<proto::Pose> {
    let q = &p.rotation.coords; // i, j, k, w
    Some(proto::Pose {
        position: vector(&p.translation.vector),
        orientation: Some(proto::Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    })
}

fn wrench(force: &Vector3<f64>, moment: &Vector3<f64>) -> Option<proto::Wrench> {
    Some(proto::Wrench {
        force: vector(force),
        moment: vector(moment),
    })
}

/// Every field of the step into the reused message `m` (`LogFields::Full`).
fn full_step(m: &mut proto::Step, s: &StepSample) {
    if let Some(j) = m.joints.as_mut() {
        fill(&mut j.position, s.block(Block::Q));
        fill(&mut j.velocity, s.block(Block::Qd));
        fill(&mut j.acceleration, s.block(Block::Qdd));
        fill_difference(&mut j.error, s.block(Block::QDesired), s.block(Block::Q));
        fill_difference(
            &mut j.error_rate,
            s.block(Block::QdDesired),
            s.block(Block::Qd),
        );
        if s.has_measured {
            let n = s.dof();
            fill(&mut j.measured_position, &s.measured[..n]);
            fill(&mut j.measured_velocity, &s.measured[n..2 * n]);
            fill(&mut j.measured_acceleration, &s.measured[2 * n..]);
        } else {
            j.measured_position.clear();
            j.measured_velocity.clear();
            j.measured_acceleration.clear();
        }
    }
    if let Some(r) = m.reference.as_mut() {
        fill(&mut r.position, s.block(Block::QDesired));
        fill(&mut r.velocity, s.block(Block::QdDesired));
        fill(&mut r.acceleration, s.block(Block::QddDesired));
    }
    if let Some(c) = m.control.as_mut() {
        fill(&mut c.torque, s.block(Block::Torque));
        fill_estimate(c, s);
        c.reconstructed = s.reconstructed;
        c.reconstruction_rel_error = s.reconstruction_rel_error;
        if s.has_identified {
            fill(&mut c.identified_coefficients, &s.identified);
        } else {
            c.identified_coefficients.clear();
        }
    }
    if let Some(k) = m.cutting.as_mut() {
        k.spindle_angle = s.spindle_angle;
        let [force, moment] = &s.true_wrench;
        k.wrench_base = wrench(force, moment);
        // Tool axes of the actual tool pose; still about the tip (the same point).
        let to_tool = |v: &Vector3<f64>| s.tool_actual.rotation.inverse_transform_vector(v);
        k.wrench_tool = wrench(&to_tool(force), &to_tool(moment));
        fill(&mut k.load, s.block(Block::TrueLoad));
    }
    if let Some(t) = m.tool.as_mut() {
        t.actual = pose(&s.tool_actual);
        t.desired = pose(&s.tool_desired);
        fill_tool_errors(t, s);
    }
}

/// The load estimate into `c`, or nothing for a controller that reports none.
fn fill_estimate(c: &mut proto::Control, s: &StepSample) {
    if s.estimate_reported {
        fill(&mut c.load_estimate, s.block(Block::LoadEstimate));
        c.wrench_estimate_base = wrench(&s.wrench_estimate[0], &s.wrench_estimate[1]);
    } else {
        c.load_estimate.clear();
        c.wrench_estimate_base = None;
    }
}

/// The lean record into `m` (`LogFields::Lean`): the fields the metrics and the plot read,
/// and the controller's output. The other fields are never filled in a lean log's reused
/// message, so they stay empty.
fn lean_step(m: &mut proto::Step, s: &StepSample) {
    if let Some(j) = m.joints.as_mut() {
        fill(&mut j.position, s.block(Block::Q));
        fill_difference(&mut j.error, s.block(Block::QDesired), s.block(Block::Q));
    }
    if let Some(c) = m.control.as_mut() {
        fill(&mut c.torque, s.block(Block::Torque));
        fill_estimate(c, s);
        c.reconstructed = s.reconstructed;
        c.reconstruction_rel_error = s.reconstruction_rel_error;
    }
    if let Some(k) = m.cutting.as_mut() {
        let [force, moment] = &s.true_wrench;
        k.wrench_base = wrench(force, moment);
        fill(&mut k.load, s.block(Block::TrueLoad));
    }
    if let Some(t) = m.tool.as_mut() {
        // The same numbers `full_step` writes.
        fill_tool_errors(t, s);
    }
}

/// A `/step` message with every group present, to be filled step after step (its vectors
/// keep their capacity).
pub(super) fn empty_step() -> proto::Step {
    proto::Step {
        joints: Some(Default::default()),
        reference: Some(Default::default()),
        control: Some(Default::default()),
        cutting: Some(Default::default()),
        tool: Some(Default::default()),
        ..Default::default()
    }
}

/// The step `s` into the reused message `m`: its time, number and program line, and the
/// `fields` chosen.
pub(super) fn fill_step(m: &mut proto::Step, s: &StepSample, fields: LogFields) {
    m.time = s.time;
    m.step = s.step;
    m.program_line = s.program_line;
    match fields {
        LogFields::Full => full_step(m, s),
        LogFields::Lean => lean_step(m, s),
    }
}

//! `millsim crosscheck`: our kinematics and dynamics against MuJoCo (and Pinocchio when it
//! is installed) on seeded random states.
//!
//! For each sample (q, q', q'', W_E) both sides evaluate FK of every body and named frame
//! (every URDF link), of the tool frame, the tool Jacobian, M(q), psi + G (MuJoCo's
//! `qfrc_bias`), G, and the inverse dynamics with and without the tip wrench. Errors are
//! compared per quantity as
//!
//! `abs = max_i |ours_i - ref_i|`,  `rel = abs / max(max_i |ref_i|, scale)`
//!
//! over all entries of the quantity in that sample, and the row keeps the worst sample. A row
//! passes when `rel <= tolerance` for every reference that loads the model. `scale` is the
//! magnitude of the terms the quantity is made of ([`TermScales`]), so that a reference
//! that is exactly zero (iris's bias: rotors spinning about their own symmetry axes) is
//! judged against what its terms could have produced, not against itself. Orientations are
//! compared as the angle of `R_ours R_ref^T` (rad, relative to 1 rad).

pub mod api;
pub mod compare;
pub mod excitation;
pub mod reference;
pub mod sampling;
pub mod twin;
pub mod twin_batch;
pub mod urdf;

use crate::dynamics::{bias_forces, gravity_forces, mass_matrix, rnea, Dynamics};
use crate::kinematics::{forward_kinematics, frame_jacobian, frame_pose};
use crate::model::RobotModel;
use crate::spatial::Wrench;
use compare::{rotation_angle, Accumulator};
use reference::{Reference, ReferenceSample};
use sampling::Sample;
use serde::Serialize;

/// Default relative tolerance: two double-precision codes on a 6-DOF arm agree to ~1e-13;
/// 1e-10 leaves three orders of magnitude for conditioning, and a unit or sign mistake
/// shows as O(1).
pub const DEFAULT_TOLERANCE: f64 = 1e-10;

/// The quantities compared, in table order.
pub const QUANTITIES: [&str; 11] = [
    "body_position",
    "body_orientation",
    "tool_position",
    "tool_orientation",
    "tool_jacobian",
    "mass_matrix",
    "bias",
    "gravity",
    "coriolis",
    "inverse_dynamics",
    "inverse_dynamics_tip_wrench",
];

/// One reference's figures for one quantity.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Agreement {
    pub reference: String,
    pub max_abs_error: f64,
    pub max_rel_error: f64,
    pub pass: bool,
}

/// One row of the report. `max_abs_error`, `max_rel_error` and `pass` are MuJoCo's (the
/// plant); `references` lists every reference, MuJoCo first.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Row {
    pub quantity: String,
    /// Samples times compared entities (bodies for `body_*`).
    pub samples: usize,
    pub max_abs_error: f64,
    pub max_rel_error: f64,
    pub tolerance: f64,
    pub pass: bool,
    pub references: Vec<Agreement>,
}

/// A reference that did not load the model, and its reason (one line naming the element).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Refusal {
    pub reference: String,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Report {
    pub robot: String,
    pub samples: usize,
    pub seed: u64,
    /// Of our model. With none (only fixed joints: a single link, a drone body) the
    /// joint-space rows compare empty arrays and pass vacuously; the table says so.
    pub degrees_of_freedom: usize,
    pub pass: bool,
    /// Bodies and named frames (URDF links) compared by name (the others exist on one side
    /// only).
    pub bodies_compared: Vec<String>,
    pub rows: Vec<Row>,
    /// References that refused the model (the rows compare against the others).
    pub refused: Vec<Refusal>,
    /// What our import accepted with a remark (unphysical inertias, moving bodies without
    /// mass).
    pub warnings: Vec<String>,
}

/// Magnitudes of the terms each quantity is made of, at one sample (SI units). Norms are
/// max-abs norms over entries.
///
/// - `length`: the reach of the model, the longest chain of joint offsets, centre-of-mass
///   offsets and prismatic travel from the world ([`reach`]): positions are at most that.
/// - `jacobian`: `max(length, 1)`: a revolute column's angular rows and a prismatic
///   column's linear rows are unit axes; a revolute column's linear rows are at most the
///   reach.
/// - `mass_matrix`: `|M|` of the reference (its own norm).
/// - `gravity`: `max_k sum_{i in subtree(k)} m_i |g| l_ik`, the sum of the magnitudes of
///   the bodies' gravity torques about joint k (`l_ik` the distance of body i's centre of
///   mass from joint k's origin; 1 for a prismatic joint, a force).
/// - `coriolis`: `|M| |q'|^2`; `bias` = coriolis + gravity;
///   `inverse_dynamics` = `|M| |q''|` + bias; with the tip wrench `+ |J| |W|`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TermScales {
    pub length: f64,
    pub jacobian: f64,
    pub mass_matrix: f64,
    pub gravity: f64,
    pub coriolis: f64,
    pub bias: f64,
    pub inverse_dynamics: f64,
    pub inverse_dynamics_tip_wrench: f64,
}

fn max_abs(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// The longest chain from the world to any body origin, centre of mass or frame origin:
/// the sum of the joint offsets along it, plus the largest prismatic travel (its limits,
/// or the sampling range of 0.5 m without), m.
pub fn reach(model: &RobotModel) -> f64 {
    let mut to_body = vec![0.0; model.bodies.len()];
    let mut longest: f64 = 0.0;
    for (i, body) in model.bodies.iter().enumerate() {
        let base = body.parent.map_or(0.0, |p| to_body[p]);
        let travel = match &body.joint.kind {
            crate::model::JointKind::Prismatic { limits_m, .. } => {
                limits_m.map_or(0.5, |(lo, hi)| lo.abs().max(hi.abs()))
            }
            _ => 0.0,
        };
        to_body[i] = base + body.parent_from_joint.translation.vector.norm() + travel;
        longest = longest.max(to_body[i] + body.inertia.com.norm());
    }
    for frame in &model.frames {
        longest =
            longest.max(to_body[frame.body] + frame.body_from_frame.translation.vector.norm());
    }
    longest
}

/// `max_k sum_{i in subtree(k)} m_i |g| l_ik` at the pose in `kinematics` (see
/// [`TermScales`]).
fn gravity_terms(model: &RobotModel, kinematics: &crate::kinematics::Kinematics) -> f64 {
    let g = model.gravity.norm();
    let mut per_dof = vec![0.0; model.dof_count()];
    for (i, body) in model.bodies.iter().enumerate() {
        let com = kinematics.world_from_body[i] * nalgebra::Point3::from(body.inertia.com);
        let mut ancestor = Some(i);
        while let Some(a) = ancestor {
            let joint_body = &model.bodies[a];
            if let Some(k) = joint_body.dof {
                let lever = match joint_body.joint.kind {
                    crate::model::JointKind::Prismatic { .. } => 1.0,
                    _ => (com.coords - kinematics.world_from_body[a].translation.vector).norm(),
                };
                per_dof[k] += body.inertia.mass * g * lever;
            }
            ancestor = joint_body.parent;
        }
    }
    max_abs(&per_dof)
}

impl TermScales {
    fn new(
        model: &RobotModel,
        kinematics: &crate::kinematics::Kinematics,
        sample: &Sample,
        theirs: &ReferenceSample,
        length: f64,
    ) -> Self {
        let mass_matrix = max_abs(theirs.mass_matrix.as_slice());
        let gravity = gravity_terms(model, kinematics);
        let qd = max_abs(&sample.qd);
        let coriolis = mass_matrix * qd * qd;
        let bias = coriolis + gravity;
        let inverse_dynamics = mass_matrix * max_abs(&sample.qdd) + bias;
        let wrench = max_abs(&sample.tool_force).max(max_abs(&sample.tool_moment));
        Self {
            length,
            jacobian: length.max(1.0),
            mass_matrix,
            gravity,
            coriolis,
            bias,
            inverse_dynamics,
            inverse_dynamics_tip_wrench: inverse_dynamics
                + max_abs(theirs.jacobian.as_slice()) * wrench,
        }
    }
}

/// Everything our side computes for one sample, in our dof order.
struct OurSample {
    body_poses: Vec<nalgebra::Isometry3<f64>>,
    tool_pose: nalgebra::Isometry3<f64>,
    jacobian: nalgebra::DMatrix<f64>,
    mass_matrix: nalgebra::DMatrix<f64>,
    bias: Vec<f64>,
    gravity: Vec<f64>,
    coriolis: Vec<f64>,
    inverse: Vec<f64>,
    inverse_with_wrench: Vec<f64>,
}

fn evaluate_ours(model: &RobotModel, data: &mut Dynamics, sample: &Sample) -> OurSample {
    let (q, qd, qdd) = (&sample.q, &sample.qd, &sample.qdd);
    let wrench = Wrench {
        force: sample.tool_force.into(),
        moment: sample.tool_moment.into(),
    };
    let inverse = rnea(model, data, q, qd, qdd, None).to_vec();
    let inverse_with_wrench = rnea(model, data, q, qd, qdd, Some(&wrench)).to_vec();
    let coriolis = bias_forces(model, data, q, qd).to_vec();
    let gravity = gravity_forces(model, data, q).to_vec();
    let bias = coriolis.iter().zip(&gravity).map(|(c, g)| c + g).collect();
    let mass_matrix = mass_matrix(model, data, q).clone();
    forward_kinematics(model, q, &mut data.kinematics);
    OurSample {
        body_poses: data.kinematics.world_from_body.clone(),
        tool_pose: frame_pose(&data.kinematics, model.tool()),
        jacobian: frame_jacobian(model, &data.kinematics, model.tool()),
        mass_matrix,
        bias,
        gravity,
        coriolis,
        inverse,
        inverse_with_wrench,
    }
}

/// Runs the comparison over `samples` and returns the report (the caller prints it).
pub fn run(
    model: &RobotModel,
    references: &mut [Box<dyn Reference>],
    samples: &[Sample],
    seed: u64,
    tolerance: f64,
) -> Result<Report, crate::Error> {
    let mut data = Dynamics::new(model);
    let length = reach(model);
    // Poses compared: bodies, then named frames of other names (merged URDF links, DH
    // frames), each as (name, body, body_from_entity), kept when every reference knows a
    // body of that name.
    let mut entities: Vec<(String, usize, nalgebra::Isometry3<f64>)> = model
        .bodies
        .iter()
        .enumerate()
        .map(|(b, body)| (body.name.clone(), b, nalgebra::Isometry3::identity()))
        .collect();
    for frame in &model.frames {
        if !entities.iter().any(|(name, _, _)| *name == frame.name) {
            entities.push((frame.name.clone(), frame.body, frame.body_from_frame));
        }
    }
    entities.retain(|(name, _, _)| references.iter().all(|r| r.body_index(name).is_some()));
    let mut accumulators: Vec<Vec<Accumulator>> = references
        .iter()
        .map(|_| QUANTITIES.iter().map(|_| Accumulator::default()).collect())
        .collect();
    for sample in samples {
        let ours = evaluate_ours(model, &mut data, sample);
        for (reference, acc) in references.iter_mut().zip(accumulators.iter_mut()) {
            let theirs: ReferenceSample = reference.evaluate(sample)?;
            let scale = TermScales::new(model, &data.kinematics, sample, &theirs, length);
            for (name, b, body_from_entity) in &entities {
                let Some(index) = reference.body_index(name) else {
                    continue;
                };
                let mine = ours.body_poses[*b] * body_from_entity;
                let other = &theirs.body_poses[index];
                acc[0].add_vectors(
                    mine.translation.vector.as_slice(),
                    other.translation.vector.as_slice(),
                    scale.length,
                );
                acc[1].add_angle(rotation_angle(&mine.rotation, &other.rotation));
            }
            acc[2].add_vectors(
                ours.tool_pose.translation.vector.as_slice(),
                theirs.tool_pose.translation.vector.as_slice(),
                scale.length,
            );
            acc[3].add_angle(rotation_angle(
                &ours.tool_pose.rotation,
                &theirs.tool_pose.rotation,
            ));
            acc[4].add_vectors(
                ours.jacobian.as_slice(),
                theirs.jacobian.as_slice(),
                scale.jacobian,
            );
            acc[5].add_vectors(
                ours.mass_matrix.as_slice(),
                theirs.mass_matrix.as_slice(),
                scale.mass_matrix,
            );
            acc[6].add_vectors(&ours.bias, &theirs.bias, scale.bias);
            acc[7].add_vectors(&ours.gravity, &theirs.gravity, scale.gravity);
            acc[8].add_vectors(&ours.coriolis, &theirs.coriolis, scale.coriolis);
            acc[9].add_vectors(&ours.inverse, &theirs.inverse, scale.inverse_dynamics);
            acc[10].add_vectors(
                &ours.inverse_with_wrench,
                &theirs.inverse_with_wrench,
                scale.inverse_dynamics_tip_wrench,
            );
        }
    }
    let rows: Vec<Row> = QUANTITIES
        .iter()
        .enumerate()
        .map(|(k, quantity)| {
            let agreements: Vec<Agreement> = references
                .iter()
                .zip(&accumulators)
                .map(|(r, acc)| Agreement {
                    reference: r.name().to_string(),
                    max_abs_error: acc[k].max_abs,
                    max_rel_error: acc[k].max_rel,
                    pass: acc[k].count > 0 && acc[k].max_rel <= tolerance,
                })
                .collect();
            let plant = agreements.first();
            Row {
                quantity: quantity.to_string(),
                samples: accumulators.first().map_or(0, |acc| acc[k].count),
                max_abs_error: plant.map_or(f64::NAN, |a| a.max_abs_error),
                max_rel_error: plant.map_or(f64::NAN, |a| a.max_rel_error),
                tolerance,
                pass: !agreements.is_empty() && agreements.iter().all(|a| a.pass),
                references: agreements,
            }
        })
        .collect();
    Ok(Report {
        robot: model.name.clone(),
        samples: samples.len(),
        seed,
        degrees_of_freedom: model.dof_count(),
        pass: rows.iter().all(|r| r.pass),
        bodies_compared: entities.into_iter().map(|(name, _, _)| name).collect(),
        rows,
        refused: Vec::new(),
        warnings: Vec::new(),
    })
}

/// The report as a fixed-width table.
pub fn format_table(report: &Report) -> String {
    use std::fmt::Write;
    let names: Vec<&str> = report
        .rows
        .first()
        .map(|r| r.references.iter().map(|a| a.reference.as_str()).collect())
        .unwrap_or_default();
    let mut out = String::new();
    let _ = write!(out, "{:<28} {:>7}", "quantity", "samples");
    for name in &names {
        let _ = write!(
            out,
            " {:>13} {:>13}",
            format!("{name} abs"),
            format!("{name} rel")
        );
    }
    let _ = writeln!(out, " {:>9}  result", "tolerance");
    for row in &report.rows {
        let _ = write!(out, "{:<28} {:>7}", row.quantity, row.samples);
        for a in &row.references {
            let _ = write!(
                out,
                " {:>13.3e} {:>13.3e}",
                a.max_abs_error, a.max_rel_error
            );
        }
        let _ = writeln!(
            out,
            " {:>9.1e}  {}",
            row.tolerance,
            if row.pass { "pass" } else { "FAIL" }
        );
    }
    let _ = writeln!(
        out,
        "{}: {} samples (seed {}), {} bodies compared by name: {}",
        if report.pass { "PASS" } else { "FAIL" },
        report.samples,
        report.seed,
        report.bodies_compared.len(),
        report.bodies_compared.join(", ")
    );
    for refusal in &report.refused {
        let _ = writeln!(
            out,
            "not compared with {}: it refused the model: {}",
            refusal.reference, refusal.reason
        );
    }
    if report.degrees_of_freedom == 0 {
        let _ = writeln!(
            out,
            "note: the model has no movable joints (0 degrees of freedom): only the body and \
             tool poses were compared; the Jacobian, mass matrix, bias, gravity, Coriolis and \
             inverse dynamics rows compare empty arrays"
        );
    }
    out
}

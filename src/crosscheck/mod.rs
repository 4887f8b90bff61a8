//! `millsim crosscheck`: our kinematics and dynamics against MuJoCo (and Pinocchio when it
//! is installed) on seeded random states.
//!
//! For each sample (q, q', q'', W_E) both sides evaluate FK of every body and of the tool
//! frame, the tool Jacobian, M(q), psi + G (MuJoCo's `qfrc_bias`), G, and the inverse
//! dynamics with and without the tip wrench. Errors are compared per quantity as
//!
//! `abs = max_i |ours_i - ref_i|`,  `rel = abs / max(max_i |ref_i|, floor)`
//!
//! over all entries of the quantity in that sample, and the row keeps the worst sample. A row
//! passes when `rel <= tolerance` for every reference. Orientations are compared as the angle
//! of `R_ours R_ref^T` (rad, `floor` 1 rad).

pub mod compare;
pub mod reference;
pub mod sampling;
pub mod twin;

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

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Report {
    pub robot: String,
    pub samples: usize,
    pub seed: u64,
    /// Of our model. With none (only fixed joints: a single link, a drone body) the
    /// joint-space rows compare empty arrays and pass vacuously; the table says so.
    pub degrees_of_freedom: usize,
    pub pass: bool,
    /// Bodies compared by name (the others exist on one side only: fused or frame links).
    pub bodies_compared: Vec<String>,
    pub rows: Vec<Row>,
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
    // Bodies compared: those every reference knows by name.
    let bodies_compared: Vec<usize> = (0..model.bodies.len())
        .filter(|&b| {
            references
                .iter()
                .all(|r| r.body_index(&model.bodies[b].name).is_some())
        })
        .collect();
    let mut accumulators: Vec<Vec<Accumulator>> = references
        .iter()
        .map(|_| QUANTITIES.iter().map(|_| Accumulator::default()).collect())
        .collect();
    for sample in samples {
        let ours = evaluate_ours(model, &mut data, sample);
        for (reference, acc) in references.iter_mut().zip(accumulators.iter_mut()) {
            let theirs: ReferenceSample = reference.evaluate(sample)?;
            for &b in &bodies_compared {
                let Some(index) = reference.body_index(&model.bodies[b].name) else {
                    continue;
                };
                let (mine, other) = (&ours.body_poses[b], &theirs.body_poses[index]);
                acc[0].add_vectors(
                    mine.translation.vector.as_slice(),
                    other.translation.vector.as_slice(),
                    1.0,
                );
                acc[1].add_angle(rotation_angle(&mine.rotation, &other.rotation));
            }
            acc[2].add_vectors(
                ours.tool_pose.translation.vector.as_slice(),
                theirs.tool_pose.translation.vector.as_slice(),
                1.0,
            );
            acc[3].add_angle(rotation_angle(
                &ours.tool_pose.rotation,
                &theirs.tool_pose.rotation,
            ));
            acc[4].add_vectors(ours.jacobian.as_slice(), theirs.jacobian.as_slice(), 0.0);
            acc[5].add_vectors(
                ours.mass_matrix.as_slice(),
                theirs.mass_matrix.as_slice(),
                0.0,
            );
            acc[6].add_vectors(&ours.bias, &theirs.bias, 0.0);
            acc[7].add_vectors(&ours.gravity, &theirs.gravity, 0.0);
            acc[8].add_vectors(&ours.coriolis, &theirs.coriolis, 0.0);
            acc[9].add_vectors(&ours.inverse, &theirs.inverse, 0.0);
            acc[10].add_vectors(&ours.inverse_with_wrench, &theirs.inverse_with_wrench, 0.0);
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
        bodies_compared: bodies_compared
            .iter()
            .map(|&b| model.bodies[b].name.clone())
            .collect(),
        rows,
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

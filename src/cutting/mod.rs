//! The mechanistic milling-force model (Altintas, *Manufacturing Automation*, ch. 2) with
//! the coefficients of Table 2, and the timing of the process.
//!
//! A tooth element of height dz at immersion angle phi cuts a chip of thickness
//! `h = c sin(phi)` (c: feed per tooth) and feels
//!
//! ```text
//! dFt = (Ktc h + Kte) dz     tangential, against the cutting speed
//! dFr = (Krc h + Kre) dz     radial, toward the tool axis
//! dFa = (Kac h + Kae) dz     axial
//! ```
//!
//! which in the feed frame are
//!
//! ```text
//! dFx = -dFt cos(phi) - dFr sin(phi)
//! dFy = +dFt sin(phi) - dFr cos(phi)
//! dFz = +dFa
//! dMz = (D/2) dFt
//! ```
//!
//! summed over every tooth and every axial slice in cut ([`force`]).
//!
//! # Frames and signs
//!
//! - **Feed frame F** (origin at the tool tip, the centre of the end face): `x_F` is the
//!   feed direction (the velocity of the tool relative to the workpiece), `z_F` is the tool
//!   axis pointing from the tip into the spindle (= `z_E` of the tool frame E), and
//!   `y_F = z_F x x_F` (the normal direction). F is fixed to the spindle housing; it does not
//!   turn with the tool.
//! - **Rotation**: the tool turns clockwise seen from the spindle looking at the tip (a
//!   right-hand cutter, M03): its angular velocity is `-Omega z_F`.
//! - **Immersion angle phi**: the angle of a tooth point from `+y_F`, counted in the direction
//!   of rotation (from `+y_F` toward `+x_F`); the point is at `(D/2) (sin phi, cos phi, z)`.
//!   The chip is thickest at phi = pi/2, where the tooth faces the feed. Up milling cuts
//!   over `0 .. arccos(1 - 2B/D)` (material on the `+y_F` side), down milling over
//!   `pi - arccos(1 - 2B/D) .. pi` (material on the `-y_F` side) ([`engagement`]).
//! - **Spindle angle**: the immersion angle of tooth 0 at the tip (z = 0). Tooth j at height
//!   z sits at `phi + j 2 pi / Z - k_beta z`, `k_beta = 2 tan(beta) / D`: a right-hand helix
//!   makes the upper part of a flute lag.
//! - **The forces are those the workpiece exerts on the tool**. `Fx, Fy, Fz` are their
//!   components in F (feed, normal, axial). `Mz` is the torque on the tool about `+z_F`,
//!   `Mz = (D/2) sum dFt`: positive, since it opposes the rotation (the spindle supplies
//!   `-Mz`). The radial and axial forces have no moment about the axis.
//! - **Reference point**: the wrench is taken about the tool tip with Mx = My = 0, as in the
//!   paper ("Mx, My are very small, so they should be ignored"): the moments of the forces
//!   about the tip, from lever arms of up to D/2 radially and a (the axial depth) along the
//!   axis, are neglected. [`wrench`] turns it into the tool frame E or the base frame.
//!
//! SI inside: m, s, rad, N, N*m, N/m^2, N/m. The force evaluation allocates nothing.
//!
//! ```
//! use millsim::cutting::{average_load, cutting_load, AverageInputs, Cutter, SpindleTiming};
//! use millsim::model::process::load_process;
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
//! let process = load_process(std::path::Path::new(path)).unwrap();
//! let cutter = Cutter::from_process(&process).unwrap();
//! let spindle = SpindleTiming::from_process(&process);
//! assert!((spindle.speed_rpm() - 1946.15).abs() < 0.01); // n = 1000 v_c / (pi D)
//!
//! // The load 1 ms into the cut, case 1 of Table 2: the torque opposes the rotation.
//! let k = process.case(1).unwrap().coefficients;
//! let load = cutting_load(&cutter, &k, spindle.angle_at(1e-3));
//! assert!(load.mz > 0.0);
//!
//! // The mean over a revolution, closed form: Mz = 0.9987 N*m for the Table 1 cut.
//! let spec = cutter.spec();
//! let mean = average_load(
//!     &AverageInputs {
//!         teeth: spec.teeth,
//!         diameter: spec.diameter,
//!         axial_depth: spec.axial_depth,
//!         feed_per_tooth: spec.feed_per_tooth,
//!         entry: cutter.entry_angle(),
//!         exit: cutter.exit_angle(),
//!     },
//!     &k,
//! );
//! assert!((mean.mz - 0.9987).abs() < 1e-4);
//! ```

pub mod average;
pub mod engagement;
pub mod force;
pub mod load_model;
pub mod regeneration;
pub mod timing;
pub mod wrench;

pub use average::{average_load, AverageInputs};
pub use engagement::{immersion_angles, Cutter};
pub use force::{cutting_load, CuttingLoad};
pub use load_model::CuttingModel;
pub use regeneration::Regeneration;
pub use timing::SpindleTiming;

/// Errors of the process model: parameters given in code (not through the model file,
/// whose loader reports [`crate::model::ModelError`]) and requests it cannot serve.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProcessError {
    #[error("process parameter `{name}` = {value}: {reason}")]
    BadParameter {
        name: &'static str,
        value: f64,
        reason: String,
    },
    #[error("no cutting case {case} in the model (cases: {available:?})")]
    UnknownCase { case: u32, available: Vec<u32> },
    #[error(
        "feed direction {direction:?} has no component across the tool axis: the feed frame is undefined"
    )]
    FeedAlongToolAxis { direction: [f64; 3] },
}

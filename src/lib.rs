//! millsim: a MuJoCo-backed validation harness for robotic milling controllers.
//!
//! The tree mirrors the architecture:
//! - [`model`]: the robot as data (Table 1 TOML file, URDF import), validated, in SI.
//! - [`spatial`]: spatial (6D) vector algebra shared by kinematics and dynamics.
//! - [`kinematics`]: forward kinematics, Jacobians.
//! - [`dynamics`]: RNEA, mass matrix, bias and gravity terms, external wrenches.
//! - [`cutting`]: the mechanistic milling force model (Table 2) and process timing.
//! - [`chatter`]: regenerative chatter: stability lobes by ZOA and semi-discretization.
//! - [`emit`]: MJCF and URDF emission of a model.
//! - [`control`]: the controllers, and the extension point for one's own
//!   (`docs/controllers.md`).
//! - [`path`]: the tool path (inward spiral on the workpiece) and its inverse kinematics.
//! - [`sensing`]: the joint sensors between the plant and the controller (ideal, encoder).
//! - [`mismatch`]: the plant's robot as the nominal model plus the scenario's mismatch.
//! - [`plant`]: the MuJoCo bridge; with `control::python` (a controller written in Python),
//!   the only modules that touch pyo3.
//! - [`log`]: every step of a closed-loop run to an MCAP file, and back.
//! - [`output`]: one command per output directory (a lock), files that appear whole.
//! - [`resources`]: where the built-in files are (the checkout, or the installed package).
//! - [`crosscheck`]: our dynamics against MuJoCo (and Pinocchio).
//! - [`run`]: the run API (a request in, a report out) every front end calls.
//! - [`sweep`]: many runs on a pool of worker processes or on Ray, resumable, one table.
//! - [`bench`]: the measuring tools of `millsim bench`.
//! - [`cli`]: the `millsim` command line.

pub mod bench;
pub mod chatter;
pub mod cli;
pub mod control;
pub mod crosscheck;
pub mod cutting;
pub mod dynamics;
pub mod emit;
pub mod error;
pub mod kinematics;
pub mod lockstep;
pub mod log;
pub mod metrics;
pub mod mismatch;
pub mod model;
pub mod output;
pub mod path;
pub mod plant;
pub mod report;
pub mod resources;
pub mod run;
pub mod scenario;
pub mod sensing;
pub mod sinks;
pub mod spatial;
pub mod sweep;
pub mod vibration;

pub use error::Error;

/// The commit this crate was built from (`git rev-parse HEAD`, "unknown" outside a checkout).
pub const GIT_COMMIT: &str = env!("MILLSIM_GIT_COMMIT");

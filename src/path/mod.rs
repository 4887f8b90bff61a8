//! The tool path of section 4 of the seed paper and the joint reference that follows it.
//!
//! The forming curve C_i is run "from outside to inside" on the workpiece's top face: here an
//! inward Archimedean spiral ([`curve`]) whose pitch is the radial width of cut B, travelled
//! at the feed velocity v_r with a smooth start and stop ([`timing`]). The tool frame E
//! follows it with its axis z_E on the face normal (+z, the spindle above the tip) and x_E
//! along the feed, so E is the feed frame of [`crate::cutting`] ([`trajectory`]):
//!
//! ```text
//! x_d(t) = (p(s(t)), Rz(psi(s(t))))      x'_d = [s' T; kappa s' z]
//! x''_d  = [s'' T + kappa s'^2 N; (kappa s'' + kappa' s'^2) z]
//! ```
//!
//! The inverse kinematics ([`ik`]) turns it into `q_d, q'_d = J^-1 x'_d,
//! q''_d = J^-1 (x''_d - J' q'_d)` by Newton's method on the full pose, seeded from a
//! documented configuration and warm-started along the path so the branch never changes;
//! [`plan`] samples it on a uniform grid, runs the checks of [`checks`] (reach, convergence
//! to 1e-12 m and 1e-12 rad, distance from singularities, branch) and keeps the table
//! ([`table`]) that the lockstep loop samples at any time by quintic Hermite interpolation.
//! [`spec`] reads all of it from the model file (`[path]`, `[workpiece]`, `[process]`).
//!
//! SI inside (m, s, rad); world = the robot's base frame (z up).
//!
//! # Use
//!
//! ```no_run
//! use millsim::model::robot_file;
//! use millsim::path::{plan, PathSpec};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let file = robot_file::load("models/table1_robot.toml".as_ref())?;
//! let spec = PathSpec::from_file(&file, "models/table1_robot.toml")?;
//! let path = plan(&file.robot, &spec, 100.0)?; // IK at 100 nodes per second, checked
//! let (tool, joints) = path.reference(12.5); // x_d, x'_d, x''_d and q_d, q'_d, q''_d
//! # let _ = (tool, joints);
//! # Ok(()) }
//! ```

pub mod checks;
pub mod curve;
pub mod gcode;
pub mod ik;
pub mod placement;
pub mod plan;
pub mod program_path;
pub mod spec;
pub mod table;
pub mod timing;
pub mod trajectory;

pub use checks::{Located, PathReport};
pub use curve::{CurvePoint, Spiral, Turn};
pub use ik::{Branch, BranchIndicators, IkSettings, Joints, PoseIk};
pub use plan::{plan, PlannedPath};
pub use spec::PathSpec;
pub use table::{JointReference, JointSample, JointTrajectory};
pub use timing::{PathProgress, SpeedRamp};
pub use trajectory::{ToolHeading, ToolReference, ToolTrajectory};

use crate::model::ModelError;

/// Where on the path something happened: time, arc length and the point (mm in messages).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPlace {
    /// t, s.
    pub time_s: f64,
    /// s along the path, mm.
    pub arc_length_mm: f64,
    /// The tool tip's desired position, base frame, mm.
    pub position_mm: [f64; 3],
}

impl std::fmt::Display for PathPlace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "t = {:.3} s, s = {:.3} mm along the path, tip at ({:.3}, {:.3}, {:.3}) mm",
            self.time_s,
            self.arc_length_mm,
            self.position_mm[0],
            self.position_mm[1],
            self.position_mm[2]
        )
    }
}

/// Errors of building and checking a path. Messages name the key of the model file to
/// change where one is to blame.
#[derive(Debug, thiserror::Error)]
pub enum PathError {
    /// The model file could not be read, or `[process]` / `[tool]` are bad.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The part program is malformed (file:line:column in the message).
    #[error(transparent)]
    Gcode(#[from] gcode::GcodeError),
    #[error("cannot read the part program {file}: {reason}")]
    ProgramFile { file: String, reason: String },
    #[error("{file}: `{key}` = {value}: {reason}")]
    BadValue {
        file: String,
        key: String,
        value: String,
        reason: String,
    },
    /// The path is so long that its table would not fit in memory.
    #[error(
        "{file}: the path takes {duration_s:.6e} s at its feeds, {nodes:.3e} table nodes at \
         {samples_per_second} per second, more than the {max} a table may hold (each node \
         holds the joints' q, q', q'' and the tool's pose: gigabytes); shorten the path \
         (a coarser path.pitch_mm, a smaller region, a shorter program)"
    )]
    TooLong {
        file: String,
        duration_s: f64,
        nodes: f64,
        samples_per_second: f64,
        max: usize,
    },
    /// A parameter given in code (not through the model file) is out of range.
    #[error("path parameter `{name}` = {value}: {reason}")]
    Parameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error(
        "the speed ramps cover {:.3} mm but the path is only {:.3} mm long",
        .ramp_length_m * 1e3,
        .length_m * 1e3
    )]
    RampsTooLong { length_m: f64, ramp_length_m: f64 },
    #[error(
        "model `{model}` has {dof} degrees of freedom: the path's inverse kinematics needs a \
         serial chain of six revolute joints"
    )]
    NotSixRevolute { model: String, dof: usize },
    #[error(
        "{file}: the path leaves the workspace at {place}: the tip would be {:.3} m from the \
         robot's base, beyond the arm's reach of {:.3} m (the sum of its link lengths); \
         move `{parameter}` = {value} toward the robot",
        .distance_m,
        .reach_m
    )]
    OutOfReach {
        file: String,
        place: PathPlace,
        distance_m: f64,
        reach_m: f64,
        parameter: &'static str,
        value: String,
    },
    #[error(
        "{file}: no joint configuration reaches the tool pose at {place} (tool axis vertical): \
         Newton's method stopped {:.3} mm and {:.3} deg away after {iterations} iterations; \
         the path leaves the workspace, check `workpiece.top_face_center_mm` and \
         `path.start_radius_mm`",
        .position_error_m * 1e3,
        .orientation_error_rad.to_degrees()
    )]
    Unreachable {
        file: String,
        place: PathPlace,
        position_error_m: f64,
        orientation_error_rad: f64,
        iterations: usize,
    },
    #[error(
        "{file}: the path comes too close to a singularity at {place}: the smallest singular \
         value of the scaled Jacobian is {sigma_min:.4}, below the margin \
         `path.singular_value_margin` = {margin} (linear rows scaled by 1/L, L = \
         `path.characteristic_length_mm` = {:.1} mm); branch indicators there: \
         shoulder {shoulder_m:.4} m, elbow {elbow:.4}, wrist {wrist:.4}",
        .characteristic_length_m * 1e3
    )]
    NearSingular {
        file: String,
        place: PathPlace,
        sigma_min: f64,
        margin: f64,
        characteristic_length_m: f64,
        shoulder_m: f64,
        elbow: f64,
        wrist: f64,
    },
    #[error("{file}: the configuration changes branch at {place}: from {expected} to {found}")]
    BranchFlip {
        file: String,
        place: PathPlace,
        expected: String,
        found: String,
    },
    #[error(
        "{file}: `path.seed_joint_deg` = {seed_deg:?} is on the branch {found}, not the declared \
         {declared} (`path.shoulder`, `path.elbow`, `path.wrist`)"
    )]
    SeedBranch {
        file: String,
        seed_deg: [f64; 6],
        declared: String,
        found: String,
    },
    #[error(
        "{file}: joint `{joint}` reaches {:.3} deg at {place}, outside its limits \
         [{:.3}, {:.3}] deg",
        .value_rad.to_degrees(),
        .lower_rad.to_degrees(),
        .upper_rad.to_degrees()
    )]
    JointLimit {
        file: String,
        place: PathPlace,
        joint: String,
        value_rad: f64,
        lower_rad: f64,
        upper_rad: f64,
    },
    #[error(
        "{file}: joint `{joint}` would turn at {:.3} deg/s at {place}, above its velocity limit \
         {:.3} deg/s; lower the feed (process.feed_velocity_mm_per_s) or move the workpiece",
        .speed_rad_per_s.to_degrees(),
        .limit_rad_per_s.to_degrees()
    )]
    VelocityLimit {
        file: String,
        place: PathPlace,
        joint: String,
        speed_rad_per_s: f64,
        limit_rad_per_s: f64,
    },
    #[error(
        "{file}: the Jacobian is singular to working precision at {place}: q'_d cannot be solved"
    )]
    SingularJacobian { file: String, place: PathPlace },
    #[error(
        "{file}: no placement of the workpiece among {candidates} tried (35-75% of the reach \
         {reach_m:.3} m, 8 directions, 4 heights) keeps the whole path reachable inside the \
         joint limits and away from singularities; place it yourself with \
         workpiece.top_face_center_mm in the scenario"
    )]
    NoPlacement {
        file: String,
        candidates: usize,
        reach_m: f64,
    },
    #[error(
        "{file}: with the workpiece at workpiece.top_face_center_mm = {placement_mm:?}, no \
         joint configuration inside the joint limits reaches the path's first point (tool axis \
         vertical; Newton's method from 10 seeds); move the workpiece, or leave \
         [workpiece] out to have it placed"
    )]
    NoSeed {
        file: String,
        placement_mm: [f64; 3],
    },
}

//! The robot as data: a kinematic tree of rigid bodies in flat arrays with parent
//! indices (the layout of MuJoCo and Pinocchio), immutable after loading.
//!
//! Conventions (SI throughout: m, kg, kg*m^2, rad):
//! - Body `i`'s frame is its joint frame. Its pose is
//!   `world_from_body[i] = world_from_body[parent] * parent_from_joint * joint_motion(q_i)`,
//!   as in URDF, MJCF and Pinocchio.
//! - Bodies are stored so that a parent always precedes its children.
//! - A body's inertia is its mass, its centre of mass and its rotational inertia about the
//!   centre of mass, all expressed in the body frame.
//! - `frames` are extra named frames fixed to a body (the DH frames of the paper, the
//!   tool frame E): they carry no mass.
//!
//! Loaders: [`robot_file`] (the Table 1 TOML file, standard DH) and [`urdf_import`]. The
//! other sections of the TOML file each have one reader beside their data types:
//! [`process`] (`[tool]`, `[process]`, `[[cutting_case]]`) and [`workcell`] (`[workpiece]`,
//! `[platform]`).

pub mod inertia;
pub mod per_joint;
pub mod process;
pub mod robot_file;
pub mod tool_mode;
pub mod urdf_arm;
pub mod urdf_import;
pub mod urdf_text;
pub mod workcell;

use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

pub use inertia::RigidInertia;
pub use per_joint::{ElasticJoint, PerJoint};

/// The motion a joint allows between its parent and its body.
#[derive(Clone, Debug, PartialEq)]
pub enum JointKind {
    /// Rotation about `axis` (unit, in the joint frame). `limits_rad` is `None` for a
    /// continuous joint.
    Revolute {
        axis: Unit<Vector3<f64>>,
        limits_rad: Option<(f64, f64)>,
    },
    /// Translation along `axis` (unit, in the joint frame).
    Prismatic {
        axis: Unit<Vector3<f64>>,
        limits_m: Option<(f64, f64)>,
    },
    /// No motion: the body is welded to its parent.
    Fixed,
}

/// The passive joint terms MuJoCo would add. The harness compares rigid-body dynamics,
/// so they are carried as data (and emitted when asked for) but not part of RNEA.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointPassive {
    /// Viscous damping, N*m*s/rad (or N*s/m).
    pub damping: f64,
    /// Coulomb friction, N*m (or N).
    pub friction: f64,
    /// Rotor inertia reflected to the joint, kg*m^2 (or kg).
    pub armature: f64,
}

/// What the joint's drive may do, as a URDF `<limit>` states it (`None`: not stated). The
/// position range lives in [`JointKind`]; these two are checked against the path (velocity)
/// and counted in a run (effort), never part of the dynamics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DriveLimits {
    /// Largest |q'|, rad/s (or m/s).
    pub velocity: Option<f64>,
    /// Largest |tau|, N*m (or N).
    pub effort: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub passive: JointPassive,
    pub drive: DriveLimits,
}

impl Joint {
    /// Number of velocity coordinates this joint contributes (0 or 1).
    pub fn dof_count(&self) -> usize {
        match self.kind {
            JointKind::Fixed => 0,
            _ => 1,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    pub name: String,
    /// Index of the parent body, `None` for a body attached to the world.
    pub parent: Option<usize>,
    /// Pose of the joint frame (= this body's frame at zero joint motion) in the parent's
    /// frame (or the world frame).
    pub parent_from_joint: Isometry3<f64>,
    pub joint: Joint,
    pub inertia: RigidInertia,
    /// Index of this body's velocity coordinate in q, q', tau, if it has one.
    pub dof: Option<usize>,
}

/// A named frame fixed to a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub name: String,
    pub body: usize,
    pub body_from_frame: Isometry3<f64>,
}

/// A kinematic tree of rigid bodies. Construct it with [`RobotModel::new`], which checks
/// the ordering and numbers the degrees of freedom.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    pub name: String,
    pub bodies: Vec<Body>,
    pub frames: Vec<Frame>,
    /// Gravitational acceleration in the world frame, m/s^2.
    pub gravity: Vector3<f64>,
    /// Index in `frames` of the tool frame E (the point where the cutting wrench acts).
    pub tool_frame: usize,
    dof_count: usize,
}

impl RobotModel {
    /// Builds a model, numbering the degrees of freedom in body order.
    ///
    /// Panics are avoided: an out-of-order parent or a bad tool index is a
    /// [`ModelError::Structure`].
    pub fn new(
        name: String,
        mut bodies: Vec<Body>,
        frames: Vec<Frame>,
        gravity: Vector3<f64>,
        tool_frame: usize,
    ) -> Result<Self, ModelError> {
        let mut dof_count = 0;
        for (index, body) in bodies.iter_mut().enumerate() {
            if let Some(parent) = body.parent {
                if parent >= index {
                    return Err(ModelError::Structure(format!(
                        "body '{}' (index {index}) has parent index {parent}: parents must come first",
                        body.name
                    )));
                }
            }
            body.dof = if body.joint.dof_count() == 1 {
                dof_count += 1;
                Some(dof_count - 1)
            } else {
                None
            };
        }
        if tool_frame >= frames.len() {
            return Err(ModelError::Structure(format!(
                "tool frame index {tool_frame} but the model has {} frames",
                frames.len()
            )));
        }
        if let Some(frame) = frames.iter().find(|f| f.body >= bodies.len()) {
            return Err(ModelError::Structure(format!(
                "frame '{}' is attached to body index {} but the model has {} bodies",
                frame.name,
                frame.body,
                bodies.len()
            )));
        }
        Ok(Self {
            name,
            bodies,
            frames,
            gravity,
            tool_frame,
            dof_count,
        })
    }

    /// Number of velocity coordinates (the length of q, q', q'', tau).
    pub fn dof_count(&self) -> usize {
        self.dof_count
    }

    pub fn tool(&self) -> &Frame {
        &self.frames[self.tool_frame]
    }

    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Names of the joints that carry a degree of freedom, in dof order.
    pub fn dof_joint_names(&self) -> Vec<&str> {
        self.bodies
            .iter()
            .filter(|b| b.dof.is_some())
            .map(|b| b.joint.name.as_str())
            .collect()
    }

    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.mass).sum()
    }
}

/// Skew-symmetric matrix of `v`: `skew(v) * w == v.cross(&w)`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Errors of loading and validating a model. Messages name the file, the key and the value.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file that cannot be read, said as what it is (`what`: "robot file", "URDF file",
    /// "sweep spec", ...).
    #[error("cannot read {what} {path}: {source}")]
    Io {
        what: &'static str,
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A scenario file that cannot be read: said as what it is, with the fix.
    #[error("cannot read scenario file {path}: {source} (--scenario takes a scenario TOML; the paper's is models/paper_scenario.toml)")]
    ScenarioIo {
        path: String,
        #[source]
        source: std::io::Error,
    },
    // Fields that echo the user's text go through `one_line`: a message is one line even
    // when a name or a value in the file holds a line break.
    #[error("{path}: {}", one_line(.message))]
    Syntax { path: String, message: String },
    #[error("{path}: `{}` = {}: {}", one_line(.key), one_line(.value), one_line(.reason))]
    BadValue {
        path: String,
        key: String,
        value: String,
        reason: String,
    },
    #[error("{path}: {}", one_line(.message))]
    Urdf { path: String, message: String },
    /// A URDF without a single `<link>` (example-robot-data's `ur3.urdf` is one).
    #[error("{path}: the file defines no <link>: there is no robot to import")]
    NoLinks { path: String },
    #[error("model structure: {}", one_line(.0))]
    Structure(String),
}

/// A TOML error of `text` as one line: where (line, column), the line itself (which names
/// the key and the value), and what is wrong; the toml crate's own text spans several lines
/// (a snippet with a caret under it).
pub fn toml_error(error: &toml::de::Error, text: &str) -> String {
    let message = one_line(error.message().trim());
    let Some(span) = error.span() else {
        return message;
    };
    let start = span.start.min(text.len());
    let before = &text.as_bytes()[..start];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let column = start - line_start + 1;
    let source_line = text[line_start..].lines().next().unwrap_or("").trim();
    if source_line.is_empty() {
        format!("line {line}, column {column}: {message}")
    } else {
        format!("line {line}, column {column}, `{source_line}`: {message}")
    }
}

/// `text` on one line: line breaks and other control characters escaped as Rust writes
/// them (`\n`, `\u{1b}`), so that a message echoing a value stays one line.
pub fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

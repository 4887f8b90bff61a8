//! The path as the model file describes it: `[path]` (the spiral, the ramps, the seed
//! configuration and its branch, the checks' scaling and margin), the face it lies on
//! (`[workpiece]` through [`crate::model::workcell`]) and the process numbers it uses
//! (`[process]` through [`crate::model::process`]: the feed velocity v_r, the radial width B
//! as the default pitch, the axial depth as the default tip depth; `[tool]`: the diameter).
//! Converted to SI once; every value is checked, and a bad one is refused with the key as
//! written in the file (`path.start_radius_mm`) and its value.

use super::curve::{Spiral, Turn};
use super::ik::{Branch, IkSettings, Joints};
use super::program_path::PartProgram;
use super::program_path::ProgramPath;
use super::timing::SpeedRamp;
use super::trajectory::{SpiralTrajectory, ToolHeading, ToolTrajectory};
use super::PathError;
use crate::model::process::{process_from_table, MillingMode};
use crate::model::robot_file::{section, RobotFile};
use crate::model::workcell::{workcell_from_table, WorkBox};
use crate::model::ModelError;
use nalgebra::Vector3;
use serde::Deserialize;

const MM: f64 = 1e-3;

/// `[path]` as written in the file.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PathSection {
    pub start_radius_mm: f64,
    pub end_radius_mm: f64,
    /// Default: `process.radial_width_mm` (B).
    #[serde(default)]
    pub pitch_mm: Option<f64>,
    pub start_angle_deg: f64,
    /// "clockwise" or "counterclockwise", seen from above.
    pub turn: String,
    /// "feed" (x_E along the tangent) or "fixed" (x_E at `fixed_heading_deg`).
    pub tool_heading: String,
    /// Heading of x_E from +x of the base for `tool_heading = "fixed"`.
    #[serde(default)]
    pub fixed_heading_deg: Option<f64>,
    pub ramp_up_s: f64,
    pub ramp_down_s: f64,
    /// Depth of the tool tip below the top face. Default: `process.axial_depth_mm`.
    #[serde(default)]
    pub tip_depth_mm: Option<f64>,
    pub seed_joint_deg: [f64; 6],
    /// "front" or "back".
    pub shoulder: String,
    /// "up" or "down".
    pub elbow: String,
    /// "positive" or "negative" (sign of sin theta_5).
    pub wrist: String,
    pub characteristic_length_mm: f64,
    pub singular_value_margin: f64,
}

/// Everything needed to build the path and check it, SI, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct PathSpec {
    /// The model file, to label messages.
    pub file: String,
    /// The workpiece box, base frame; the path lies on its top face.
    pub workpiece: WorkBox,
    /// Centre of the spiral: the top face centre lowered by the tip depth, m.
    pub centre: Vector3<f64>,
    pub start_radius: f64,
    pub end_radius: f64,
    /// m per turn.
    pub pitch: f64,
    /// Where `pitch` came from (`path.pitch_mm` or `process.radial_width_mm`).
    pub pitch_key: &'static str,
    /// Polar angle of the start point about the centre, from +x of the base, rad.
    pub start_angle: f64,
    pub turn: Turn,
    /// How E turns about its axis.
    pub heading: ToolHeading,
    /// v_r, m/s.
    pub feed_velocity: f64,
    pub ramp_up: f64,
    pub ramp_down: f64,
    /// Depth of the tip below the top face, m.
    pub tip_depth: f64,
    pub tip_depth_key: &'static str,
    /// D, m.
    pub tool_diameter: f64,
    pub milling_mode: MillingMode,
    /// Seed of Newton's method at the first point, rad.
    pub seed: Joints,
    /// The declared branch, which the seed and every sample must be on.
    pub branch: Branch,
    /// L of the Jacobian scaling, m.
    pub characteristic_length: f64,
    /// Smallest admissible singular value of the scaled Jacobian.
    pub singular_value_margin: f64,
    /// A part program in place of the spiral (`[path] file` of the scenario), timed, in the
    /// workpiece frame ([`super::program_path`]).
    pub program: Option<std::sync::Arc<PartProgram>>,
}

impl PathSpec {
    /// Reads the path out of a loaded model file; `file` labels the messages.
    pub fn from_file(robot_file: &RobotFile, file: &str) -> Result<Self, PathError> {
        let table = &robot_file.table;
        let keys: PathSection = section(table, "path", file)?;
        let workpiece =
            workcell_from_table(table, file)?
                .workpiece
                .ok_or_else(|| ModelError::Syntax {
                    path: file.to_string(),
                    message: "the path needs `[workpiece]` with `size_mm` and \
                              `top_face_center_mm`: it lies on the workpiece's top face"
                        .to_string(),
                })?;
        let process = process_from_table(table, file)?;
        let bad = |key: &str, value: String, reason: &str| PathError::BadValue {
            file: file.to_string(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        };
        let finite = |key: &str, value: f64| -> Result<f64, PathError> {
            if value.is_finite() {
                Ok(value)
            } else {
                Err(bad(key, value.to_string(), "must be a finite number"))
            }
        };
        let positive = |key: &str, value: f64| -> Result<f64, PathError> {
            if finite(key, value)? > 0.0 {
                Ok(value)
            } else {
                Err(bad(key, value.to_string(), "must be positive"))
            }
        };

        // [path]
        let start_radius = positive("path.start_radius_mm", keys.start_radius_mm)? * MM;
        let end_radius = positive("path.end_radius_mm", keys.end_radius_mm)? * MM;
        if end_radius >= start_radius {
            return Err(bad(
                "path.end_radius_mm",
                keys.end_radius_mm.to_string(),
                &format!(
                    "must be smaller than path.start_radius_mm = {}: the spiral runs from \
                     outside to inside",
                    keys.start_radius_mm
                ),
            ));
        }
        let (pitch, pitch_key) = match keys.pitch_mm {
            Some(p) => (positive("path.pitch_mm", p)? * MM, "path.pitch_mm"),
            None => (process.radial_width, "process.radial_width_mm"),
        };
        let start_angle = finite("path.start_angle_deg", keys.start_angle_deg)?.to_radians();
        let turn = match keys.turn.as_str() {
            "clockwise" => Turn::Clockwise,
            "counterclockwise" => Turn::Counterclockwise,
            other => {
                return Err(bad(
                    "path.turn",
                    format!("{other:?}"),
                    "must be \"clockwise\" or \"counterclockwise\" (seen from above)",
                ))
            }
        };
        let heading = match (keys.tool_heading.as_str(), keys.fixed_heading_deg) {
            ("feed", _) => ToolHeading::Feed,
            ("fixed", Some(deg)) => {
                ToolHeading::Fixed(finite("path.fixed_heading_deg", deg)?.to_radians())
            }
            ("fixed", None) => {
                return Err(bad(
                    "path.fixed_heading_deg",
                    "(missing)".into(),
                    "is needed with path.tool_heading = \"fixed\"",
                ))
            }
            (other, _) => {
                return Err(bad(
                    "path.tool_heading",
                    format!("{other:?}"),
                    "must be \"feed\" (x_E along the feed) or \"fixed\" (x_E at \
                     path.fixed_heading_deg)",
                ))
            }
        };
        let ramp_up = positive("path.ramp_up_s", keys.ramp_up_s)?;
        let ramp_down = positive("path.ramp_down_s", keys.ramp_down_s)?;
        let (tip_depth, tip_depth_key) = match keys.tip_depth_mm {
            Some(d) => {
                if finite("path.tip_depth_mm", d)? < 0.0 {
                    return Err(bad(
                        "path.tip_depth_mm",
                        d.to_string(),
                        "must be zero (tip on the top face) or positive (below it)",
                    ));
                }
                (d * MM, "path.tip_depth_mm")
            }
            None => (process.axial_depth, "process.axial_depth_mm"),
        };
        if tip_depth >= workpiece.size.z {
            return Err(bad(
                tip_depth_key,
                (tip_depth / MM).to_string(),
                &format!(
                    "the tip would pass through the workpiece (workpiece.size_mm[2] = {})",
                    workpiece.size.z / MM
                ),
            ));
        }
        // The tool's edge stays on the face: r_start + D/2 within the half-width.
        let half_face = 0.5 * workpiece.size.x.min(workpiece.size.y);
        let tool_diameter = process.tool.diameter;
        if start_radius + 0.5 * tool_diameter > half_face + 1e-12 {
            return Err(bad(
                "path.start_radius_mm",
                keys.start_radius_mm.to_string(),
                &format!(
                    "the tool (D = {} mm) would leave the top face, {} mm from its centre to \
                     the nearest edge (workpiece.size_mm)",
                    tool_diameter / MM,
                    half_face / MM
                ),
            ));
        }
        let mut seed = Joints::zeros();
        for (i, v) in keys.seed_joint_deg.iter().enumerate() {
            seed[i] = finite(&format!("path.seed_joint_deg[{i}]"), *v)?.to_radians();
        }
        let choice = |key: &str, value: &str, yes: &str, no: &str| -> Result<bool, PathError> {
            if value == yes {
                Ok(true)
            } else if value == no {
                Ok(false)
            } else {
                Err(bad(
                    key,
                    format!("{value:?}"),
                    &format!("must be \"{yes}\" or \"{no}\""),
                ))
            }
        };
        let branch = Branch {
            shoulder_front: choice("path.shoulder", &keys.shoulder, "front", "back")?,
            elbow_up: choice("path.elbow", &keys.elbow, "up", "down")?,
            wrist_positive: choice("path.wrist", &keys.wrist, "positive", "negative")?,
        };
        let characteristic_length = positive(
            "path.characteristic_length_mm",
            keys.characteristic_length_mm,
        )? * MM;
        let margin = positive("path.singular_value_margin", keys.singular_value_margin)?;

        let centre = workpiece.top_face_center - Vector3::z() * tip_depth;
        let spec = Self {
            file: file.to_string(),
            workpiece,
            centre,
            start_radius,
            end_radius,
            pitch,
            pitch_key,
            start_angle,
            turn,
            heading,
            feed_velocity: process.feed_velocity,
            ramp_up,
            ramp_down,
            tip_depth,
            tip_depth_key,
            tool_diameter,
            milling_mode: process.mode,
            seed,
            branch,
            characteristic_length,
            singular_value_margin: margin,
            program: None,
        };
        // The ramps must fit on the spiral: say which keys to change.
        let curve = spec.curve()?;
        let ramps = spec.feed_velocity * (ramp_up + ramp_down) / 2.0;
        if ramps > curve.length() {
            return Err(bad(
                "path.ramp_up_s",
                keys.ramp_up_s.to_string(),
                &format!(
                    "the ramps (path.ramp_up_s + path.ramp_down_s at v_r = {} mm/s) cover {:.3} \
                     mm, more than the spiral's {:.3} mm",
                    spec.feed_velocity / MM,
                    ramps / MM,
                    curve.length() / MM
                ),
            ));
        }
        Ok(spec)
    }

    /// This spec with the workpiece's top face centre at `top_face_center` (base frame, m):
    /// the path moves with it, its shape and depth below the face unchanged.
    pub fn placed_at(&self, top_face_center: Vector3<f64>) -> PathSpec {
        let shift = top_face_center - self.workpiece.top_face_center;
        let mut placed = self.clone();
        placed.workpiece.top_face_center = top_face_center;
        placed.centre += shift;
        placed
    }

    /// The spiral of this spec.
    pub fn curve(&self) -> Result<Spiral, PathError> {
        Spiral::new(
            self.centre,
            self.start_radius,
            self.end_radius,
            self.pitch,
            self.start_angle,
            self.turn,
        )
    }

    /// The desired motion of the tool frame E: the part program when there is one (E at a
    /// fixed heading: a feed-following heading is taken as the fixed heading 0), else the
    /// spiral.
    pub fn trajectory(&self) -> Result<ToolTrajectory, PathError> {
        if let Some(program) = &self.program {
            let heading = match self.heading {
                ToolHeading::Fixed(psi) => psi,
                ToolHeading::Feed => 0.0,
            };
            return Ok(ToolTrajectory::Program(Box::new(ProgramPath::new(
                (**program).clone(),
                self.workpiece,
                heading,
            ))));
        }
        let curve = self.curve()?;
        let timing = SpeedRamp::new(
            curve.length(),
            self.feed_velocity,
            self.ramp_up,
            self.ramp_down,
        )?;
        Ok(ToolTrajectory::Spiral(SpiralTrajectory {
            curve,
            timing,
            heading: self.heading,
        }))
    }

    /// The Newton settings of this spec (tolerances 1e-12 m and 1e-12 rad).
    pub fn ik_settings(&self) -> IkSettings {
        IkSettings::new(self.characteristic_length)
    }

    /// Whether the sense of travel puts the uncut material on the side the milling mode
    /// needs. Travelling inward, the uncut material is toward the centre; down milling with
    /// the right-hand cutter of [`crate::cutting`] needs it on the right of the feed
    /// (-y_F), i.e. clockwise; up milling needs counterclockwise.
    pub fn turn_matches_milling_mode(&self) -> bool {
        matches!(
            (self.turn, self.milling_mode),
            (Turn::Clockwise, MillingMode::Down) | (Turn::Counterclockwise, MillingMode::Up)
        )
    }
}

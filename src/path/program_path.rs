//! A part program (G-code, [`super::gcode`]) as the desired motion of the tool frame E, in
//! the robot's base frame, with where the tool cuts.
//!
//! Frames: the program's coordinates are the workpiece frame, its origin at the centre of the
//! stock's top face (`workpiece.top_face_center_mm`), its axes along the base axes; so
//! `Z0` is the top face and a cut at depth d runs at `Z-d`. The tool axis stays vertical
//! (3-axis milling, z_E up the spindle) and E keeps a fixed heading about it (the rule that
//! changes the orientation least between points: not at all), so the IK stays continuous
//! whatever the program does.
//!
//! Where it cuts: on a feed move (not a rapid) with the spindle on, while the tip is inside
//! the stock box (below the top face, above the bottom, the tool axis over the footprint),
//! and not on a pure plunge (a move whose horizontal speed is below
//! [`PLUNGE_HORIZONTAL_FRACTION`] of its speed: the side-milling model of Table 2 does not
//! describe drilling). Engagement is then the process's radial width and axial depth,
//! constant, as the spiral's is: the model does not track the material already removed.
//!
//! The feed direction (for the cutting model's feed frame) is the horizontal part of the
//! tangent; on a vertical move it is held from the nearest move with a horizontal part.

use super::curve::CurvePoint;
use super::gcode::{parse_program, plan_program, MotionLimits, Spindle, TimedProgram};
use super::timing::PathProgress;
use super::PathError;
use crate::model::workcell::WorkBox;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

/// Below this ratio of horizontal to total speed a feed move is a plunge (cos 84 degrees).
pub const PLUNGE_HORIZONTAL_FRACTION: f64 = 0.1;

/// The program placed on the workpiece.
#[derive(Clone, Debug)]
pub struct ProgramPath {
    pub program: TimedProgram,
    /// The stock, base frame.
    pub stock: WorkBox,
    /// psi_E, rad from +x of the base.
    pub tool_heading: f64,
    /// Arc length at the start of each move, m.
    offsets: Vec<f64>,
    /// The feed heading of each move (held over vertical moves), rad.
    headings: Vec<f64>,
}

impl PartialEq for ProgramPath {
    fn eq(&self, other: &Self) -> bool {
        self.stock == other.stock
            && self.tool_heading == other.tool_heading
            && self.offsets == other.offsets
            && self.program.duration() == other.program.duration()
            && self.program.moves() == other.program.moves()
    }
}

/// One sample of the program: what the trajectory needs beyond the pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProgramPoint {
    pub progress: PathProgress,
    pub curve: CurvePoint,
    pub world_from_tool: Isometry3<f64>,
    pub twist: Vector6<f64>,
    pub acceleration: Vector6<f64>,
    /// Whether the tool cuts now (see the module docs).
    pub cutting: bool,
    /// The program line: its `N` number, or the file line.
    pub line: u32,
}

fn horizontal_heading(v: &Vector3<f64>) -> Option<f64> {
    let h = (v.x * v.x + v.y * v.y).sqrt();
    (h > PLUNGE_HORIZONTAL_FRACTION * v.norm() && h > 0.0).then(|| v.y.atan2(v.x))
}

impl ProgramPath {
    pub fn new(program: TimedProgram, stock: WorkBox, tool_heading: f64) -> Self {
        let mut offsets = Vec::with_capacity(program.moves().len());
        let mut total = 0.0;
        for mv in program.moves() {
            offsets.push(total);
            total += mv.length();
        }
        // Each move's feed heading at its start; vertical moves hold the previous one (the
        // first ones take the first horizontal move's).
        let raw: Vec<Option<f64>> = program
            .moves()
            .iter()
            .map(|mv| horizontal_heading(&mv.point_at(0.0).tangent))
            .collect();
        let first = raw.iter().flatten().next().copied().unwrap_or(0.0);
        let mut held = first;
        let headings = raw
            .iter()
            .map(|h| {
                if let Some(h) = h {
                    held = *h;
                }
                held
            })
            .collect();
        Self {
            program,
            stock,
            tool_heading,
            offsets,
            headings,
        }
    }

    pub fn duration(&self) -> f64 {
        self.program.duration()
    }

    /// Total length of the moves, m.
    pub fn length(&self) -> f64 {
        self.program.moves().iter().map(|m| m.length()).sum()
    }

    /// The program's point `p` (m, program frame) in the base frame.
    pub fn to_base(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.stock.top_face_center + p
    }

    /// Whether a tip at `tip` (base frame) is inside the stock box.
    fn in_stock(&self, tip: &Vector3<f64>) -> bool {
        let d = tip - self.stock.center();
        let half = self.stock.size * 0.5;
        d.x.abs() <= half.x && d.y.abs() <= half.y && d.z < half.z && d.z > -half.z
    }

    /// E at time `t` (at rest before 0 and after the end).
    pub fn at(&self, t: f64) -> ProgramPoint {
        let sample = self.program.at(t);
        let index = sample.move_index;
        let offset = self.offsets.get(index).copied().unwrap_or(0.0);
        let position = self.to_base(&sample.position);
        let heading = horizontal_heading(&sample.tangent)
            .unwrap_or_else(|| self.headings.get(index).copied().unwrap_or(0.0));
        let (sin, cos) = heading.sin_cos();
        let tangent = Vector3::new(cos, sin, 0.0);
        let normal = Vector3::new(-sin, cos, 0.0);
        // Signed curvature about +z of the horizontal projection (arcs of G17); lines 0.
        let a = sample.acceleration;
        let v = sample.velocity;
        let horizontal_speed = (v.x * v.x + v.y * v.y).sqrt();
        let curvature = if horizontal_speed > 0.0 {
            (v.x * a.y - v.y * a.x) / horizontal_speed.powi(3)
        } else {
            0.0
        };
        let curve = CurvePoint {
            arc_length: offset + sample.distance_in_move,
            radius: (position - self.stock.top_face_center).norm(),
            position,
            tangent,
            normal,
            heading,
            curvature,
            curvature_rate: 0.0,
        };
        let cutting = !sample.rapid
            && sample.spindle != Spindle::Off
            && horizontal_heading(&sample.tangent).is_some()
            && self.in_stock(&position);
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.tool_heading);
        ProgramPoint {
            progress: PathProgress {
                s: offset + sample.distance_in_move,
                speed: sample.speed,
                acceleration: sample.tangential_acceleration,
            },
            curve,
            world_from_tool: Isometry3::from_parts(Translation3::from(position), rotation),
            twist: Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0),
            acceleration: Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0),
            cutting,
            line: sample.label,
        }
    }
}

/// A part program read from `file`, parsed and timed under `limits`; its warnings (harmless
/// words it ignored), one line each.
pub fn load_part_program(
    file: &std::path::Path,
    limits: &MotionLimits,
) -> Result<(TimedProgram, Vec<String>), PathError> {
    let label = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|e| PathError::ProgramFile {
        file: label.clone(),
        reason: e.to_string(),
    })?;
    let program = parse_program(&text, &label)?;
    let timed = plan_program(&program, limits)?;
    Ok((timed, program.warnings))
}

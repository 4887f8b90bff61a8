//! A part program (G-code, [`super::gcode`]) or a table of tool poses (a CSV of
//! `t,x,y,z[,i,j,k]` from the user's own planner, [`super::gcode::csv_poses`]) as the desired
//! motion of the tool frame E, in the robot's base frame, with where the tool cuts. A pose
//! table has no rapids and no spindle words: its tool cuts wherever the rules below let it,
//! its line is the table's data row (1 for the first row after the header), and its tool
//! axis, when given, must be the vertical one (3-axis only, checked row by row).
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
use super::gcode::{
    parse_pose_csv, parse_program, plan_program, MotionLimits, PoseTable, Spindle, TimedProgram,
};
use super::timing::PathProgress;
use super::PathError;
use crate::model::workcell::WorkBox;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

/// Below this ratio of horizontal to total speed a feed move is a plunge (cos 84 degrees).
pub const PLUNGE_HORIZONTAL_FRACTION: f64 = 0.1;

/// What the user gave: a timed G-code program or a table of poses.
#[derive(Clone, Debug, PartialEq)]
pub enum PartProgram {
    Gcode(TimedProgram),
    Poses(PoseTable),
}

/// The tool's motion at one time, whichever the source (program frame, SI).
struct Motion {
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
    tangent: Vector3<f64>,
    /// Distance along the path from its start, m.
    distance: f64,
    speed: f64,
    tangential_acceleration: f64,
    feed_move: bool,
    /// The move (program) or the row interval (table) it is on.
    index: usize,
    line: u32,
}

impl PartProgram {
    pub fn duration(&self) -> f64 {
        match self {
            PartProgram::Gcode(p) => p.duration(),
            PartProgram::Poses(t) => t.time_range().1,
        }
    }

    /// Start of each segment (move or row interval) along the path, m, and the feed heading
    /// of each at its start (`None` for a vertical one).
    fn segments(&self) -> (Vec<f64>, Vec<Option<f64>>) {
        let mut offsets = Vec::new();
        let mut headings = Vec::new();
        let mut total = 0.0;
        match self {
            PartProgram::Gcode(program) => {
                for mv in program.moves() {
                    offsets.push(total);
                    headings.push(horizontal_heading(&mv.point_at(0.0).tangent));
                    total += mv.length();
                }
            }
            PartProgram::Poses(table) => {
                for pair in table.positions().windows(2) {
                    offsets.push(total);
                    headings.push(horizontal_heading(&(pair[1] - pair[0])));
                    total += (pair[1] - pair[0]).norm();
                }
            }
        }
        (offsets, headings)
    }

    fn motion(&self, t: f64, offsets: &[f64]) -> Motion {
        match self {
            PartProgram::Gcode(program) => {
                let s = program.at(t);
                Motion {
                    position: s.position,
                    velocity: s.velocity,
                    acceleration: s.acceleration,
                    tangent: s.tangent,
                    distance: offsets.get(s.move_index).copied().unwrap_or(0.0)
                        + s.distance_in_move,
                    speed: s.speed,
                    tangential_acceleration: s.tangential_acceleration,
                    feed_move: !s.rapid && s.spindle != Spindle::Off,
                    index: s.move_index,
                    line: s.label,
                }
            }
            PartProgram::Poses(table) => {
                let p = table.at(t);
                let row = table.times().partition_point(|&r| r <= t).saturating_sub(1);
                let row = row.min(offsets.len().saturating_sub(1));
                let start = table.positions().get(row).copied().unwrap_or(p.position);
                let speed = p.velocity.norm();
                let tangent = if speed > 0.0 {
                    p.velocity / speed
                } else {
                    Vector3::zeros()
                };
                Motion {
                    position: p.position,
                    velocity: p.velocity,
                    acceleration: p.acceleration,
                    tangent,
                    distance: offsets.get(row).copied().unwrap_or(0.0)
                        + (p.position - start).norm(),
                    speed,
                    tangential_acceleration: p.acceleration.dot(&tangent),
                    feed_move: true,
                    index: row,
                    line: row as u32 + 1,
                }
            }
        }
    }

    /// Total length, m.
    pub fn length(&self) -> f64 {
        match self {
            PartProgram::Gcode(p) => p.moves().iter().map(|m| m.length()).sum(),
            PartProgram::Poses(t) => t.positions().windows(2).map(|w| (w[1] - w[0]).norm()).sum(),
        }
    }
}

/// The program placed on the workpiece.
#[derive(Clone, Debug)]
pub struct ProgramPath {
    pub program: PartProgram,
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
            && self.program == other.program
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
    pub fn new(program: PartProgram, stock: WorkBox, tool_heading: f64) -> Self {
        // Each segment's feed heading at its start; vertical ones hold the previous one (the
        // first ones take the first horizontal segment's).
        let (offsets, raw) = program.segments();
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

    /// Total length of the path, m.
    pub fn length(&self) -> f64 {
        self.program.length()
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
        let sample = self.program.motion(t, &self.offsets);
        let index = sample.index;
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
            arc_length: sample.distance,
            radius: (position - self.stock.top_face_center).norm(),
            position,
            tangent,
            normal,
            heading,
            curvature,
            curvature_rate: 0.0,
        };
        let cutting = sample.feed_move
            && horizontal_heading(&sample.tangent).is_some()
            && self.in_stock(&position);
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.tool_heading);
        ProgramPoint {
            progress: PathProgress {
                s: sample.distance,
                speed: sample.speed,
                acceleration: sample.tangential_acceleration,
            },
            curve,
            world_from_tool: Isometry3::from_parts(Translation3::from(position), rotation),
            twist: Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0),
            acceleration: Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0),
            cutting,
            line: sample.line,
        }
    }
}

/// Largest angle between a pose table's tool axis and the vertical, rad: the axis is a
/// direction written with a few decimals (1e-6 of a unit vector), and 3-axis milling is all
/// the loop does.
pub const AXIS_TOLERANCE_RAD: f64 = 1e-6;

/// A part program read from `file`: a pose table (`.csv`) or G-code (any other name), parsed
/// and, for G-code, timed under `limits`; its warnings (harmless words it ignored), one line
/// each.
pub fn load_part_program(
    file: &std::path::Path,
    limits: &MotionLimits,
) -> Result<(PartProgram, Vec<String>), PathError> {
    let label = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|e| PathError::ProgramFile {
        file: label.clone(),
        reason: e.to_string(),
    })?;
    if file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    {
        let table = parse_pose_csv(&text, &label)?;
        if let Some(axes) = table.axes() {
            for (row, axis) in axes.iter().enumerate() {
                let angle = axis.angle(&Vector3::z());
                if angle.is_nan() || angle > AXIS_TOLERANCE_RAD {
                    return Err(PathError::ProgramFile {
                        file: label,
                        reason: format!(
                            "data row {}: the tool axis ({:.6}, {:.6}, {:.6}) is {:.3e} rad off \
                             the vertical (0, 0, 1): the loop mills with a vertical tool axis \
                             only; drop the i,j,k columns or make them 0,0,1",
                            row + 1,
                            axis.x,
                            axis.y,
                            axis.z,
                            angle
                        ),
                    });
                }
            }
        }
        return Ok((PartProgram::Poses(table), Vec::new()));
    }
    let program = parse_program(&text, &label)?;
    let timed = plan_program(&program, limits)?;
    Ok((PartProgram::Gcode(timed), program.warnings))
}

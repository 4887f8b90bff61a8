//! `millsim path`: the tool path of the model file (an inward spiral on the workpiece's top
//! face) and its inverse kinematics, checked; prints the checks, and writes a CSV of the
//! joint reference and a plot (path on the workpiece, q_d(t)) when asked.

use crate::model::robot_file;
use crate::path::{plan, PathSpec, PlannedPath, ToolHeading};
use crate::report::path_plot::{plot_path, PathFigure};
use crate::report::plot_common::PlotFormat;
use crate::report::ReportError;
use crate::Error;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The header of `--csv`: one row per table node.
pub const CSV_HEADER: &str = "time_s,arc_length_m,x_m,y_m,z_m,tool_heading_rad,feed_heading_rad,\
q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad,\
qd1_rad_per_s,qd2_rad_per_s,qd3_rad_per_s,qd4_rad_per_s,qd5_rad_per_s,qd6_rad_per_s,\
qdd1_rad_per_s2,qdd2_rad_per_s2,qdd3_rad_per_s2,qdd4_rad_per_s2,qdd5_rad_per_s2,qdd6_rad_per_s2,\
sigma_min";

#[derive(clap::Args, Debug)]
#[command(long_about = "The tool path and its inverse kinematics, checked.\n\n\
        Builds the forming curve of the model file's [path] section: an inward Archimedean \
        spiral on the workpiece's top face (pitch = the radial width of cut B unless \
        path.pitch_mm is set), travelled at the feed velocity v_r with quintic speed ramps \
        at both ends, the tool axis on the face normal. Solves the inverse kinematics of \
        the full tool pose (Newton, 1e-12 m and 1e-12 rad) at K nodes per second, seeded \
        from path.seed_joint_deg and warm-started along the path, with \
        q'_d = J^-1 x'_d and q''_d = J^-1 (x''_d - J' q'_d).\n\n\
        Prints the checks (reach, convergence, branch, smallest singular value of the \
        scaled Jacobian against path.singular_value_margin), the peak joint speed and \
        acceleration per joint, the peak heading rates, the path's length and duration. \
        Exits non-zero, saying where and why, when the path leaves the workspace or comes \
        within the margin of a singularity.")]
pub struct Args {
    /// Model file with the [path], [workpiece], [process] and [tool] sections.
    #[arg(long, value_name = "FILE", default_value = crate::resources::arg::default_model())]
    pub model: PathBuf,

    /// Draw the path on the workpiece (top view, mm) and q_d(t) of the six joints (deg) to
    /// this file; the format follows the extension (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,

    /// Write the joint reference at every node to this CSV file, columns
    /// time_s, arc_length_m, x_m, y_m, z_m (tool tip, base frame), tool_heading_rad,
    /// feed_heading_rad, q1_rad..q6_rad, qd1_rad_per_s.., qdd1_rad_per_s2.., sigma_min.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,

    /// Nodes of the inverse kinematics per second of path (the table the simulation
    /// interpolates, and where the checks look). The default, 100, puts a node every
    /// 67 µm of path at v_r = 6.7 mm/s.
    #[arg(
        long,
        value_name = "K",
        default_value_t = 100,
        value_parser = clap::value_parser!(u32).range(1..=100_000)
    )]
    pub samples_per_second: u32,

    /// A part program (G-code) instead of the model file's spiral: it is parsed and timed
    /// (programmed feeds, jerk-limited corners, rapids at the rapid feed), its moves are
    /// printed, and --csv writes the planned tool path in the program's coordinates with
    /// columns t_s, x_mm, y_mm, z_mm, line (the N number, or the file line), K rows per
    /// second. The robot's inverse kinematics along it is checked by `run --path`.
    #[arg(long, value_name = "FILE")]
    pub path: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    if let Some(program) = &args.path {
        return run_program(&args, program);
    }
    // Refuse a bad plot name before computing anything.
    if let Some(plot) = &args.plot {
        PlotFormat::from_path(plot).map_err(report_error)?;
    }
    let _outputs = crate::output::OutputDirs::for_files(&[
        (args.csv.as_deref(), "--csv"),
        (args.plot.as_deref(), "--plot"),
    ])?;
    let file_label = args.model.display().to_string();
    let file = robot_file::load(&args.model)?;
    let spec = PathSpec::from_file(&file, &file_label)?;
    let planned = plan(&file.robot, &spec, f64::from(args.samples_per_second))?;
    print!(
        "{}",
        summary(&args, &planned, &file.robot.dof_joint_names())
    );

    if let Some(path) = &args.csv {
        write_csv(path, &planned)?;
        println!("wrote {} ({} rows)", path.display(), planned.report.samples);
    }
    if let Some(path) = &args.plot {
        draw(path, &planned, &file.robot.dof_joint_names())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `path --path FILE`: the part program timed with the default limits, its moves, its CSV.
fn run_program(args: &Args, program: &Path) -> Result<(), Error> {
    if args.plot.is_some() {
        return Err(Error::Usage(
            "--plot draws the model file's spiral; with --path, write --csv and plot that".into(),
        ));
    }
    let mut outputs = crate::output::OutputDirs::default();
    if let Some(csv) = &args.csv {
        outputs.claim_parent_of(csv, "--csv")?;
    }
    let limits = crate::path::gcode::MotionLimits::default();
    let (loaded, warnings) = crate::path::program_path::load_part_program(program, &limits)?;
    let crate::path::program_path::PartProgram::Gcode(timed) = loaded else {
        return Err(Error::Usage(
            "millsim path --path takes G-code; a pose table (.csv) is already a planned path"
                .into(),
        ));
    };
    for warning in &warnings {
        eprintln!("millsim: warning: {warning}");
    }
    let mm = |v: f64| round6(v * 1e3);
    println!("millsim path: {}", program.display());
    println!(
        "  timing    rapids {} mm/s, tool acceleration <= {} m/s^2, jerk <= {} m/s^3, exact \
         stop where the direction turns by more than {} deg",
        mm(limits.rapid_feed_m_per_s),
        limits.max_acceleration_m_per_s2,
        limits.max_jerk_m_per_s3,
        round6(limits.corner_tolerance_rad.to_degrees())
    );
    println!("  line  kind     length mm  feed mm/s  start s    end s   peak mm/s");
    for (mv, timing) in timed.moves().iter().zip(timed.timings()) {
        let kind = match mv.kind {
            crate::path::gcode::MoveKind::Rapid => "rapid",
            crate::path::gcode::MoveKind::Linear => "line",
            crate::path::gcode::MoveKind::Arc {
                clockwise: true, ..
            } => "arc cw",
            crate::path::gcode::MoveKind::Arc { .. } => "arc ccw",
        };
        println!(
            "  {:>4}  {kind:<7} {:>10.3} {:>10.3} {:>8.3} {:>8.3} {:>10.3}",
            mv.label,
            mv.length() * 1e3,
            mv.feed_m_per_s.unwrap_or(limits.rapid_feed_m_per_s) * 1e3,
            timing.start_time,
            timing.end_time,
            timing.peak_speed * 1e3
        );
    }
    let length: f64 = timed.moves().iter().map(|m| m.length()).sum();
    println!(
        "  {} moves, {:.3} mm, {:.3} s",
        timed.moves().len(),
        length * 1e3,
        timed.duration()
    );
    if let Some(csv) = &args.csv {
        let text = crate::path::gcode::sample_csv(&timed, 1.0 / f64::from(args.samples_per_second));
        crate::output::write_file(csv, text.as_bytes())?;
        println!(
            "wrote {} ({} rows)",
            csv.display(),
            text.lines().count().saturating_sub(1)
        );
    }
    Ok(())
}

/// Removes the noise of unit conversion (2.2e-3 * 1e3 = 2.2000000000000003) for display.
fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

fn heading_text(heading: ToolHeading) -> String {
    match heading {
        ToolHeading::Feed => "x_E along the feed (path.tool_heading = \"feed\")".to_string(),
        ToolHeading::Fixed(psi) => format!(
            "x_E fixed at {}° from +x (path.tool_heading = \"fixed\")",
            round6(psi.to_degrees())
        ),
    }
}

fn summary(args: &Args, planned: &PlannedPath, joint_names: &[&str]) -> String {
    let spec = &planned.spec;
    let r = &planned.report;
    // The robot file's path is its spiral (a part program goes through `--path`).
    let curve = match spec.curve() {
        Ok(curve) => curve,
        Err(e) => return format!("millsim path: {e}\n"),
    };
    let mm = |v: f64| round6(v * 1e3);
    let mut out = String::new();
    let _ = writeln!(out, "millsim path: {}", args.model.display());
    let c = spec.workpiece.top_face_center;
    let _ = writeln!(
        out,
        "  curve     inward Archimedean spiral about the top face centre ({}, {}) mm, \
         r = {} -> {} mm, pitch {} mm ({}), {:.2} turns {} from {}°",
        mm(c.x),
        mm(c.y),
        mm(spec.start_radius),
        mm(spec.end_radius),
        mm(spec.pitch),
        spec.pitch_key,
        r.turns,
        spec.turn.as_str(),
        round6(spec.start_angle.to_degrees())
    );
    let _ = writeln!(
        out,
        "            tip {} mm below the top face ({}), z = {} mm",
        mm(spec.tip_depth),
        spec.tip_depth_key,
        mm(spec.centre.z)
    );
    let _ = writeln!(
        out,
        "  tool      z_E = +z (face normal, spindle above the tip); {}",
        heading_text(spec.heading)
    );
    let _ = writeln!(
        out,
        "  timing    v_r = {} mm/s, quintic ramps {} s up and {} s down; length {:.3} mm, \
         duration {:.3} s",
        mm(spec.feed_velocity),
        round6(spec.ramp_up),
        round6(spec.ramp_down),
        r.length * 1e3,
        r.duration
    );
    let _ = writeln!(
        out,
        "  sampling  {} nodes, one every {:.3} ms ({} per second)",
        r.samples,
        r.step * 1e3,
        args.samples_per_second
    );
    let _ = writeln!(
        out,
        "  milling   {} inward: the uncut material is on the {} of the feed; process.milling_mode \
         = \"{}\" {}",
        spec.turn.as_str(),
        match spec.turn {
            crate::path::Turn::Clockwise => "right (-y_F)",
            crate::path::Turn::Counterclockwise => "left (+y_F)",
        },
        spec.milling_mode.as_str(),
        if spec.turn_matches_milling_mode() {
            "(consistent)"
        } else {
            "(inconsistent: the cut would be the other milling mode)"
        }
    );
    let _ = writeln!(out);
    let _ = writeln!(out, "Checks (all passed):");
    let _ = writeln!(
        out,
        "  reach        farthest tip {:.4} m from joint 1's origin; arm reach (sum of link \
         lengths) {:.4} m",
        r.farthest, r.reach
    );
    let _ = writeln!(
        out,
        "  convergence  every node within 1e-12 m and 1e-12 rad: worst |p_d - FK(q_d)| = {:.2e} m, \
         angle {:.2e} rad; {} Newton iterations from the seed, at most {} per warm start",
        r.max_position_residual, r.max_orientation_residual, r.seed_iterations, r.max_iterations
    );
    let _ = writeln!(
        out,
        "  branch       {} at every node; smallest |indicator|: shoulder {:.3} m, elbow {:.3}, \
         wrist (sin theta_5) {:.3}",
        r.branch.describe(),
        r.min_shoulder,
        r.min_elbow,
        r.min_wrist
    );
    let _ = writeln!(
        out,
        "  singularity  smallest singular value of the scaled Jacobian {:.4} >= margin {} \
         (linear rows / L, L = {} mm), at {}",
        r.sigma_min.value,
        r.singular_value_margin,
        mm(r.characteristic_length),
        r.sigma_min.place
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Joint reference: {:>26} {:>14} {:>10} {:>16} {:>10}",
        "range of q_d [deg]", "peak |q'_d|", "at t [s]", "peak |q''_d|", "at t [s]"
    );
    for j in 0..6 {
        let name = joint_names.get(j).copied().unwrap_or("?");
        let _ = writeln!(
            out,
            "  {:<14} {:>12.3} .. {:>10.3} {:>10.5} rad/s {:>10.3} {:>10.5} rad/s² {:>10.3}",
            name,
            r.q_min[j].to_degrees(),
            r.q_max[j].to_degrees(),
            r.peak_qd[j].value,
            r.peak_qd[j].place.time_s,
            r.peak_qdd[j].value,
            r.peak_qdd[j].place.time_s
        );
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Tool: peak heading rate of E about its axis {:.4} rad/s (acceleration {:.4} rad/s²)",
        r.peak_heading_rate.value, r.peak_heading_acceleration.value
    );
    let feed_radius = curve
        .at(r.peak_feed_turn_rate.place.arc_length_mm * 1e-3)
        .radius;
    let _ = writeln!(
        out,
        "      peak turn rate of the feed direction {:.4} rad/s at r = {:.3} mm ({}); \
         acceleration {:.4} rad/s²",
        r.peak_feed_turn_rate.value,
        feed_radius * 1e3,
        r.peak_feed_turn_rate.place,
        r.peak_feed_turn_acceleration.value
    );
    out
}

fn write_csv(path: &Path, planned: &PlannedPath) -> Result<(), Error> {
    // Built in memory and written whole: a reader never meets half a table.
    let mut out = Vec::new();
    let mut write = || -> std::io::Result<()> {
        writeln!(out, "{CSV_HEADER}")?;
        for (node, sigma) in planned.joints.samples().iter().zip(&planned.sigma_min) {
            let x = planned.tool.at(node.time);
            let p = x.world_from_tool.translation.vector;
            // `{}` prints the shortest text that reads back to the same f64.
            write!(
                out,
                "{},{},{},{},{},{},{}",
                node.time, x.progress.s, p.x, p.y, p.z, x.tool_heading, x.curve.heading
            )?;
            for v in node.q.iter().chain(node.qd.iter()).chain(node.qdd.iter()) {
                write!(out, ",{v}")?;
            }
            writeln!(out, ",{sigma}")?;
        }
        Ok(())
    };
    // Writing into a Vec cannot fail.
    let _ = write();
    Ok(crate::output::write_file(path, &out)?)
}

fn draw(path: &Path, planned: &PlannedPath, joint_names: &[&str]) -> Result<(), Error> {
    let spec = &planned.spec;
    let r = &planned.report;
    let nodes = planned.joints.samples();
    let path_mm: Vec<(f64, f64)> = nodes
        .iter()
        .map(|n| {
            let p = planned.tool.at(n.time).world_from_tool.translation.vector * 1e3;
            (p.x, p.y)
        })
        .collect();
    let time_s: Vec<f64> = nodes.iter().map(|n| n.time).collect();
    let joints_deg: Vec<[f64; 6]> = nodes
        .iter()
        .map(|n| std::array::from_fn(|j| n.q[j].to_degrees()))
        .collect();
    let c = spec.workpiece.top_face_center * 1e3;
    let size = spec.workpiece.size * 1e3;
    let figure = PathFigure {
        title: "Tool path: inward spiral on the workpiece's top face, and its inverse kinematics"
            .to_string(),
        notes: vec![
            format!(
                "r = {} -> {} mm, pitch {} mm, {:.2} turns {}, v_r = {} mm/s; length {:.1} mm, \
                 duration {:.2} s; tool axis vertical, {}",
                round6(spec.start_radius * 1e3),
                round6(spec.end_radius * 1e3),
                round6(spec.pitch * 1e3),
                r.turns,
                spec.turn.as_str(),
                round6(spec.feed_velocity * 1e3),
                r.length * 1e3,
                r.duration,
                heading_text(spec.heading)
            ),
            format!(
                "{}; smallest singular value of the scaled Jacobian {:.3} (margin {}, L = {} mm); \
                 peak |q'_d| {:.4} rad/s",
                r.branch.describe(),
                r.sigma_min.value,
                r.singular_value_margin,
                round6(r.characteristic_length * 1e3),
                r.peak_qd.iter().map(|l| l.value).fold(0.0, f64::max)
            ),
        ],
        face_center_mm: [c.x, c.y],
        face_size_mm: [size.x, size.y],
        base_mm: [0.0, 0.0],
        path_mm: &path_mm,
        tool_diameter_mm: round6(spec.tool_diameter * 1e3),
        time_s: &time_s,
        joints_deg: &joints_deg,
        joint_labels: std::array::from_fn(|j| {
            joint_names
                .get(j)
                .map_or_else(|| format!("joint{}", j + 1), |n| n.to_string())
        }),
    };
    plot_path(path, &figure).map_err(report_error)
}

pub(super) fn report_error(error: ReportError) -> Error {
    match error {
        ReportError::UnsupportedFormat { .. } => Error::Usage(error.to_string()),
        ReportError::Draw { path, message } => {
            Error::io(format!("drawing {path}"), std::io::Error::other(message))
        }
        ReportError::Output(error) => Error::Output(error),
    }
}

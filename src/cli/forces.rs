//! `millsim forces`: the cutting load of the mechanistic model over spindle revolutions for
//! the Table 2 cases, with per-revolution means against the closed-form averages, a CSV of
//! every sample and a Fig. 6-style plot.

use crate::cutting::{
    average_load, timing, AverageInputs, Cutter, CuttingLoad, ProcessError, SpindleTiming,
};
use crate::model::process::{load_process, CuttingCase, MillingProcess};
use crate::report::forces_plot::{plot_forces, ForceSeries, ForcesFigure};
use crate::report::plot_common::PlotFormat;
use crate::report::ReportError;
use crate::Error;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The header of `--csv`: one row per sample, forces on the tool in the feed frame.
pub const CSV_HEADER: &str = "case,time_s,spindle_angle_rad,fx_n,fy_n,fz_n,mz_nm";

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model file with the [tool], [process] and [[cutting_case]] sections.
    #[arg(long, value_name = "FILE", default_value = crate::resources::arg::default_model())]
    pub model: PathBuf,

    /// Which cutting-coefficient case of the model file to evaluate: a case number
    /// (Table 2 has 1 and 2) or `both` for every case in the file.
    #[arg(long, value_name = "1|2|both", default_value = "both")]
    pub case: CaseChoice,

    /// Number of spindle revolutions to evaluate (from the spindle angle at t = 0).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 2,
        value_parser = clap::value_parser!(u32).range(1..=10_000)
    )]
    pub revolutions: u32,

    /// Samples per revolution, evenly spaced in time and angle. The default, 3600
    /// (0.1 degree), puts the means of a helical tool within 0.5% of the closed form; a
    /// straight-flute tool in up milling needs about 36000 (the edge-force jumps at entry
    /// and exit are sampled, not integrated).
    #[arg(
        long,
        value_name = "K",
        default_value_t = 3600,
        value_parser = clap::value_parser!(u32).range(8..=1_000_000)
    )]
    pub samples_per_revolution: u32,

    /// Write every sample to this CSV file, columns
    /// case,time_s,spindle_angle_rad,fx_n,fy_n,fz_n,mz_nm (forces on the tool in the feed
    /// frame; the angle is not wrapped: it grows by 2 pi per revolution).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,

    /// Draw Fx, Fy, Fz and Mz over time for every case to this file; the format follows the
    /// extension (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// `--case`: one case number or every case in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaseChoice {
    Both,
    One(u32),
}

impl FromStr for CaseChoice {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "both" | "all" => Ok(CaseChoice::Both),
            _ => match text.parse::<u32>() {
                Ok(n) if n >= 1 => Ok(CaseChoice::One(n)),
                _ => Err(format!(
                    "`{text}` is not a case: give a case number (1, 2) or `both`"
                )),
            },
        }
    }
}

/// The samples of one case.
struct CaseRun<'a> {
    case: &'a CuttingCase,
    time: Vec<f64>,
    angle: Vec<f64>,
    loads: Vec<CuttingLoad>,
}

pub fn run(args: Args) -> Result<(), Error> {
    // Refuse a bad plot name before computing anything.
    if let Some(plot) = &args.plot {
        PlotFormat::from_path(plot).map_err(report_error)?;
    }
    // Held until the files are written: no other millsim writes there meanwhile.
    let _outputs = crate::output::OutputDirs::for_files(&[
        (args.csv.as_deref(), "--csv"),
        (args.plot.as_deref(), "--plot"),
    ])?;
    let process = load_process(&args.model)?;
    let cases = select_cases(&process, args.case)?;
    let cutter = Cutter::from_process(&process)?;
    let spindle = SpindleTiming::from_process(&process);
    let per_rev = args.samples_per_revolution as usize;
    let total = per_rev * args.revolutions as usize;

    let runs: Vec<CaseRun> = cases
        .into_iter()
        .map(|case| sample_case(case, &cutter, &spindle, per_rev, total))
        .collect();

    print!("{}", summary(&args, &process, &cutter, &spindle, &runs));

    if let Some(path) = &args.csv {
        write_csv(path, &runs)?;
        println!("wrote {} ({} rows)", path.display(), runs.len() * total);
    }
    if let Some(path) = &args.plot {
        let figure = ForcesFigure {
            title: "Cutting load on the tool, mechanistic milling model (Table 2 coefficients)"
                .to_string(),
            notes: plot_notes(&process, &cutter, &spindle, &runs),
            revolution_period: Some(spindle.revolution_period()),
            series: runs
                .iter()
                .map(|r| ForceSeries {
                    label: format!("case {}", r.case.number),
                    time: &r.time,
                    loads: &r.loads,
                })
                .collect(),
        };
        plot_forces(path, &figure).map_err(report_error)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn select_cases(process: &MillingProcess, choice: CaseChoice) -> Result<Vec<&CuttingCase>, Error> {
    match choice {
        CaseChoice::Both => Ok(process.cases.iter().collect()),
        CaseChoice::One(n) => match process.case(n) {
            Some(case) => Ok(vec![case]),
            None => Err(ProcessError::UnknownCase {
                case: n,
                available: process.cases.iter().map(|c| c.number).collect(),
            }
            .into()),
        },
    }
}

fn sample_case<'a>(
    case: &'a CuttingCase,
    cutter: &Cutter,
    spindle: &SpindleTiming,
    per_rev: usize,
    total: usize,
) -> CaseRun<'a> {
    let dt = spindle.revolution_period() / per_rev as f64;
    let time: Vec<f64> = (0..total).map(|i| i as f64 * dt).collect();
    let angle: Vec<f64> = time.iter().map(|&t| spindle.angle_at(t)).collect();
    let loads = angle
        .iter()
        .map(|&phi| crate::cutting::cutting_load(cutter, &case.coefficients, phi))
        .collect();
    CaseRun {
        case,
        time,
        angle,
        loads,
    }
}

fn mean(loads: &[CuttingLoad]) -> [f64; 4] {
    let mut sum = [0.0; 4];
    for load in loads {
        for (s, v) in sum.iter_mut().zip(load.as_array()) {
            *s += v;
        }
    }
    sum.map(|s| s / loads.len() as f64)
}

fn case_label(case: &CuttingCase) -> String {
    let k = &case.coefficients;
    format!(
        "case {}: Ktc {} Krc {} Kac {} N/mm², Kte {} Kre {} Kae {} N/mm",
        case.number,
        k.ktc / 1e6,
        k.krc / 1e6,
        k.kac / 1e6,
        k.kte / 1e3,
        k.kre / 1e3,
        k.kae / 1e3
    )
}

fn plot_notes(
    process: &MillingProcess,
    cutter: &Cutter,
    spindle: &SpindleTiming,
    runs: &[CaseRun],
) -> Vec<String> {
    let mut notes = vec![
        format!(
            "{} milling of {}: D = {} mm, Z = {}, helix {}°, B = {} mm, a = {} mm, c = {} mm, \
             n = {:.1} rpm (one revolution = {:.2} ms)",
            process.mode.as_str(),
            process.workpiece_material,
            round6(process.tool.diameter * 1e3),
            process.tool.teeth,
            round6(process.helix_angle.to_degrees()),
            round6(process.radial_width * 1e3),
            round6(process.axial_depth * 1e3),
            round6(cutter.spec().feed_per_tooth * 1e3),
            spindle.speed_rpm(),
            spindle.revolution_period() * 1e3,
        ),
        "Feed frame: x along the feed, y normal, z along the tool axis toward the spindle; \
         forces on the tool; Mz about +z, at the tool tip"
            .to_string(),
    ];
    notes.extend(runs.iter().map(|r| case_label(r.case)));
    notes
}

/// Removes the noise of unit conversion (2.2e-3 * 1e3 = 2.2000000000000003) for display.
fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

fn summary(
    args: &Args,
    process: &MillingProcess,
    cutter: &Cutter,
    spindle: &SpindleTiming,
    runs: &[CaseRun],
) -> String {
    let per_rev = args.samples_per_revolution as usize;
    let spec = cutter.spec();
    let mut out = String::new();
    let _ = writeln!(out, "millsim forces: {}", args.model.display());
    let _ = writeln!(
        out,
        "  tool     D = {} mm, Z = {}, helix {}° (lag across the cut {:.2}°, {} axial slice{})",
        round6(spec.diameter * 1e3),
        spec.teeth,
        round6(spec.helix_angle.to_degrees()),
        cutter.lag_across_cut().to_degrees(),
        cutter.slices(),
        if cutter.slices() == 1 { "" } else { "s" }
    );
    let _ = writeln!(
        out,
        "  cut      {} milling, B = {} mm, a = {} mm, tooth in cut from {:.2}° to {:.2}°",
        process.mode.as_str(),
        round6(spec.radial_width * 1e3),
        round6(spec.axial_depth * 1e3),
        cutter.entry_angle().to_degrees(),
        cutter.exit_angle().to_degrees()
    );
    let rpm = spindle.speed_rpm();
    let _ = writeln!(
        out,
        "  spindle  n = {rpm:.2} rpm from v_c = {} m/min; tooth passing {:.2} Hz; one revolution {:.3} ms",
        round6(process.cutting_speed * 60.0),
        spindle.tooth_passing_frequency(),
        spindle.revolution_period() * 1e3
    );
    let from_velocity =
        timing::feed_per_tooth_from_feed_velocity(process.feed_velocity, process.tool.teeth, rpm);
    let _ = writeln!(
        out,
        "  chip     c = {:.4} mm (chip_feed_from = \"{}\"); S_z = {} mm, v_r / (Z n) = {:.4} mm",
        spec.feed_per_tooth * 1e3,
        process.chip_feed_from.key(),
        round6(process.feed_per_tooth * 1e3),
        from_velocity * 1e3
    );
    let _ = writeln!(
        out,
        "  sampling {} revolution{} x {} samples (every {:.3}°, {:.3} µs)",
        args.revolutions,
        if args.revolutions == 1 { "" } else { "s" },
        per_rev,
        360.0 / per_rev as f64,
        spindle.revolution_period() / per_rev as f64 * 1e6
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Load on the tool in the feed frame (x feed, y normal, z axial toward the spindle), \
         about the tool tip; Mz about +z (positive: against the rotation)."
    );
    let _ = writeln!(
        out,
        "Per-revolution means; 'closed form' is the average of the model over a revolution \
         (Altintas, straight or helical flutes)."
    );
    let _ = writeln!(
        out,
        "{:>4}  {:<14}{:>12}{:>12}{:>12}{:>12}",
        "case", "", "Fx [N]", "Fy [N]", "Fz [N]", "Mz [N·m]"
    );
    let reference_inputs = AverageInputs {
        teeth: spec.teeth,
        diameter: spec.diameter,
        axial_depth: spec.axial_depth,
        feed_per_tooth: spec.feed_per_tooth,
        entry: cutter.entry_angle(),
        exit: cutter.exit_angle(),
    };
    for run in runs {
        let row = |out: &mut String, name: &str, v: [f64; 4]| {
            let _ = writeln!(
                out,
                "{:>4}  {:<14}{:>12.3}{:>12.3}{:>12.3}{:>12.5}",
                run.case.number, name, v[0], v[1], v[2], v[3]
            );
        };
        let mut worst = [0.0f64; 4];
        let reference = average_load(&reference_inputs, &run.case.coefficients).as_array();
        for (rev, chunk) in run.loads.chunks(per_rev).enumerate() {
            let m = mean(chunk);
            for i in 0..4 {
                worst[i] = worst[i].max(((m[i] - reference[i]) / reference[i]).abs());
            }
            row(&mut out, &format!("revolution {}", rev + 1), m);
        }
        row(&mut out, "closed form", reference);
        let _ = writeln!(
            out,
            "{:>4}  {:<14}{:>11.4}%{:>11.4}%{:>11.4}%{:>11.4}%",
            run.case.number,
            "worst rel diff",
            worst[0] * 100.0,
            worst[1] * 100.0,
            worst[2] * 100.0,
            worst[3] * 100.0
        );
        let peak = |f: fn(&CuttingLoad) -> f64| {
            run.loads
                .iter()
                .map(f)
                .fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a })
        };
        row(
            &mut out,
            "peak",
            [
                peak(|l| l.fx),
                peak(|l| l.fy),
                peak(|l| l.fz),
                peak(|l| l.mz),
            ],
        );
    }
    out
}

fn write_csv(path: &Path, runs: &[CaseRun]) -> Result<(), Error> {
    // Built in memory and written whole: a reader never meets half a table.
    let mut out = Vec::new();
    let mut write = || -> std::io::Result<()> {
        writeln!(out, "{CSV_HEADER}")?;
        for run in runs {
            for ((t, phi), l) in run.time.iter().zip(&run.angle).zip(&run.loads) {
                // `{}` prints the shortest text that reads back to the same f64.
                writeln!(
                    out,
                    "{},{},{},{},{},{},{}",
                    run.case.number, t, phi, l.fx, l.fy, l.fz, l.mz
                )?;
            }
        }
        Ok(())
    };
    // Writing into a Vec cannot fail.
    let _ = write();
    Ok(crate::output::write_file(path, &out)?)
}

fn report_error(error: ReportError) -> Error {
    match error {
        ReportError::UnsupportedFormat { .. } => Error::Usage(error.to_string()),
        ReportError::Draw { path, message } => {
            Error::io(format!("drawing {path}"), std::io::Error::other(message))
        }
        ReportError::Output(error) => Error::Output(error),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_choice_parses() {
        assert_eq!("both".parse::<CaseChoice>().unwrap(), CaseChoice::Both);
        assert_eq!("2".parse::<CaseChoice>().unwrap(), CaseChoice::One(2));
        assert!("0".parse::<CaseChoice>().is_err());
        assert!("x".parse::<CaseChoice>().is_err());
    }
}

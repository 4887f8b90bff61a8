//! `millsim lobes`: stability lobe diagrams of a modal tool, by the zeroth-order
//! approximation (ZOA) and by semi-discretization (SDM) (`crate::chatter`).

use crate::chatter::lobes::{lobe_diagram, sdm_point, LobeDiagram};
use crate::chatter::robot::{robot_cut, RobotCut};
use crate::chatter::sdm::ModalSystem;
use crate::chatter::Structure;
use crate::chatter::{
    ChatterKind, LobeMethod, LobeSearch, Milling, ModalTool, StabilityCut, ToolMode,
};
use crate::report::lobes_plot::{plot_lobes, LobeLine, LobesFigure};
use crate::report::plot_common::PlotFormat;
use crate::Error;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
#[command(long_about = "Stability lobe diagrams of a modal tool.\n\n\
        The tool is one or more modes at its tip (--mode, repeatable), in the feed (x) and \
        normal (y) directions; the cut has N straight teeth, linear cutting coefficients \
        Kt and Kn, a radial immersion and up or down milling. For each spindle speed the \
        command prints the critical axial depth (the lowest unstable one), the kind of \
        chatter there (flip: period doubling; hopf: a frequency unrelated to the teeth) \
        and the chatter frequency.\n\n\
        --method zoa: Altintas & Budak's zeroth-order approximation (the mean of the \
        directional matrix; finds Hopf lobes only). --method sdm: first-order \
        semi-discretization (Insperger & Stepan) with --intervals per tooth period; it \
        also computes every speed with half the intervals and reports the largest relative \
        change, the discretization's convergence. --method time: the tool as a MuJoCo plant \
        (one slide joint per mode) under the regenerative force, the depth bisected on the \
        growth of the vibration sampled once per tooth period (needs python/setup.sh; a few \
        seconds per speed). With --scenario FILE, zoa and sdm take the scenario's arm \
        linearised at the path's start (motors held), and time runs the scenario's own plant \
        (elastic joints, [plant] tool_modes) in the closed loop with each of --controllers, the \
        chip regenerative (about 5 s per speed and controller). Several: --method \
        zoa,sdm,time.\n\n\
        Example (the single-mode benchmark of Insperger & Stepan 2004, 5% immersion):\n  \
        millsim lobes --mode feed:922:0.011:1.340e6 --teeth 2 --kt 6e8 --kn 2e8 \
        --radial-immersion 0.05 --milling down --rpm-range 5000:25000:100 --method zoa,sdm \
        --json lobes.json --plot lobes.png")]
pub struct Args {
    /// Methods, comma-separated: zoa, sdm, time.
    #[arg(
        long,
        value_name = "zoa|sdm|time",
        value_delimiter = ',',
        default_value = "sdm"
    )]
    pub method: Vec<MethodName>,

    /// A tool mode DIRECTION:FN_HZ:ZETA:K_N_PER_M (DIRECTION feed or normal; natural
    /// frequency in Hz, damping ratio, stiffness at the tip in N/m). Repeatable.
    #[arg(long = "mode", value_name = "DIR:FN:ZETA:K", value_parser = parse_mode)]
    pub modes: Vec<ToolMode>,

    /// The robot of this scenario, linearised at the path's start with the motors held (its
    /// elastic joints' springs and dampers, the link-side mass matrix, the tool tip's
    /// Jacobian in the feed frame: docs/chatter.md), in series with the --mode modes if any.
    /// The cut's teeth, Kt = Ktc and Kn = Krc of the plant's cutting case, immersion B/D and
    /// milling come from the scenario unless given; the default speeds span half to twice
    /// the scenario's, and its depth of cut is marked. With --method time, the scenario's
    /// plant itself (its elastic joints and `[plant] tool_modes` in MuJoCo) in the closed loop
    /// with each of --controllers, the chip regenerative (docs/chatter.md).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,

    /// Number of teeth.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=64))]
    pub teeth: Option<u32>,

    /// Tangential cutting coefficient Kt, N/m^2.
    #[arg(long, value_name = "N_PER_M2")]
    pub kt: Option<f64>,

    /// Normal (radial) cutting coefficient Kn, N/m^2.
    #[arg(long, value_name = "N_PER_M2")]
    pub kn: Option<f64>,

    /// Radial immersion a_e / D, in (0, 1] (1 = slotting).
    #[arg(long, value_name = "FRACTION")]
    pub radial_immersion: Option<f64>,

    /// Up or down (climb) milling.
    /// Up or down (climb) milling [default: down, or the scenario's].
    #[arg(long, value_name = "up|down")]
    pub milling: Option<MillingName>,

    /// Spindle speeds, rpm, comma-separated.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        conflicts_with = "rpm_range"
    )]
    pub rpm: Vec<f64>,

    /// Spindle speeds A, A + STEP, ... up to B, rpm.
    #[arg(long, value_name = "A:B:STEP")]
    pub rpm_range: Option<String>,

    /// SDM: intervals per tooth period; every speed is also computed with half as many, and
    /// the largest relative change is printed (on the benchmark, at most 2.4% from 200 to
    /// 400, 0.25% from 400 to 800, largest on steep lobe flanks: docs/chatter.md).
    #[arg(long, value_name = "K", default_value_t = 200, value_parser = clap::value_parser!(u32).range(2..=5000))]
    pub intervals: u32,

    /// SDM: the top of the depth scan, mm (default 20 times ZOA's floor, the depth under
    /// which ZOA finds no lobe at any speed). A speed stable up to it prints "stable".
    #[arg(long, value_name = "MM")]
    pub max_depth_mm: Option<f64>,

    /// SDM: even steps of the depth scan from 0 to its top before bisection; an unstable
    /// band thinner than one step can be missed.
    #[arg(long, value_name = "N", default_value_t = 80, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    pub scan_steps: u32,

    /// time: the largest plant step, s (default: the smaller of 1/100 of the tooth period
    /// and 1/80 of the highest natural period); the step taken divides the tooth period.
    #[arg(long, value_name = "S")]
    pub plant_step: Option<f64>,

    /// time: the bisection's relative tolerance on the depth (with --scenario each step is a
    /// closed-loop run of about 0.5 s: 0.02 is a sensible start).
    #[arg(long, value_name = "FRACTION", default_value_t = 1e-3)]
    pub time_tolerance: f64,

    /// time: tooth periods observed after the perturbation [default: 120, or 10 per
    /// coefficient of the growth fit (order 2 per mode + 2) when that is more].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(10..=100_000))]
    pub observed_periods: Option<u32>,

    /// Write {"points": [{"rpm", "critical_depth_mm", "kind", ...}], ...} to this file (the
    /// first method's points; every method's under "methods").
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,

    /// time with --scenario: the controllers in the loop, comma-separated (each gives its own
    /// lobes): idpd, idpd-hc, idpd-hc-plus, idpd-dob, idpd-rls.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        default_value = "idpd"
    )]
    pub controllers: Vec<String>,

    /// Draw the lobes of every method to this file (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,

    /// Mark this depth (mm) on the plot.
    #[arg(long, value_name = "MM")]
    pub mark_depth_mm: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodName {
    Zoa,
    Sdm,
    Time,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MillingName {
    Up,
    Down,
}

fn parse_mode(text: &str) -> Result<ToolMode, String> {
    ToolMode::parse(text).map_err(|e| e.to_string())
}

/// `A:B:STEP` as the speeds A, A + STEP, ..., up to B (B included when it falls on a step).
pub fn parse_rpm_range(text: &str) -> Result<Vec<f64>, Error> {
    let bad = |detail: &str| {
        Error::Usage(format!(
            "--rpm-range '{text}': {detail} (expected A:B:STEP in rpm, e.g. 5000:25000:100)"
        ))
    };
    let fields: Vec<&str> = text.split(':').collect();
    let [a, b, step] = fields[..] else {
        return Err(bad("not three fields"));
    };
    let parse = |s: &str| {
        s.trim()
            .parse::<f64>()
            .map_err(|_| bad(&format!("'{s}' is not a number")))
    };
    let (a, b, step) = (parse(a)?, parse(b)?, parse(step)?);
    if !(a.is_finite() && a > 0.0 && b.is_finite() && b >= a) {
        return Err(bad("needs 0 < A <= B"));
    }
    if !(step.is_finite() && step > 0.0) {
        return Err(bad("STEP must be positive"));
    }
    let count = ((b - a) / step * (1.0 + 1e-12)).floor() as usize + 1;
    if count > 100_000 {
        return Err(bad(&format!("{count} speeds; at most 100000")));
    }
    Ok((0..count).map(|i| a + i as f64 * step).collect())
}

pub fn run(args: Args) -> Result<(), Error> {
    let usage = |e: crate::chatter::ChatterError| Error::Usage(e.to_string());
    let tool = if args.modes.is_empty() {
        None
    } else {
        Some(ModalTool::new(args.modes.clone()).map_err(usage)?)
    };
    let robot = match &args.scenario {
        Some(path) => Some(robot_cut(path)?),
        None => None,
    };
    let structure =
        match (robot.as_ref().and_then(|r| r.structure.as_ref()), &tool) {
            (Some(arm), Some(tool)) => arm.in_series(&tool.structure())?,
            (Some(arm), None) => arm.clone(),
            (None, Some(tool)) => tool.structure(),
            (None, None) if robot.is_some() => return Err(Error::Usage(
                "the scenario's robot is rigid (no [plant] joint_stiffness_nm_per_rad) and has \
                 no tool mode: nothing at the tool tip can vibrate; add one, e.g. \
                 --mode feed:900:0.02:2e7, or [plant] tool_modes = [\"feed:900:0.02:2e7\"] in \
                 the scenario"
                    .into(),
            )),
            (None, None) => return Err(usage(crate::chatter::ChatterError::NoModes)),
        };
    let from_scenario = robot.as_ref().map(|r| r.cut);
    let required = |name: &str| {
        Error::Usage(format!(
            "{name} is required (or --scenario FILE, whose process gives it)"
        ))
    };
    let cut = StabilityCut {
        teeth: args
            .teeth
            .or(from_scenario.map(|c| c.teeth))
            .ok_or_else(|| required("--teeth"))?,
        kt: args
            .kt
            .or(from_scenario.map(|c| c.kt))
            .ok_or_else(|| required("--kt"))?,
        kn: args
            .kn
            .or(from_scenario.map(|c| c.kn))
            .ok_or_else(|| required("--kn"))?,
        radial_immersion: args
            .radial_immersion
            .or(from_scenario.map(|c| c.radial_immersion))
            .ok_or_else(|| required("--radial-immersion"))?,
        milling: match args.milling {
            Some(MillingName::Up) => Milling::Up,
            Some(MillingName::Down) => Milling::Down,
            None => from_scenario.map_or(Milling::Down, |c| c.milling),
        },
    };
    cut.validate().map_err(usage)?;
    let speeds = match (&args.rpm_range, &robot) {
        (Some(range), _) => parse_rpm_range(range)?,
        (None, _) if !args.rpm.is_empty() => args.rpm.clone(),
        (None, Some(robot)) => {
            let (lo, hi) = (0.5 * robot.spindle_rpm, 2.0 * robot.spindle_rpm);
            (0..=200)
                .map(|i| lo + (hi - lo) * i as f64 / 200.0)
                .collect()
        }
        (None, None) => {
            return Err(Error::Usage(
                "no spindle speed: give --rpm LIST or --rpm-range A:B:STEP".into(),
            ))
        }
    };
    if robot.is_some() && args.method.contains(&MethodName::Time) && !args.modes.is_empty() {
        return Err(Error::Usage(
            "--method time with --scenario runs the scenario's own plant: put the tool modes \
             in its [plant] tool_modes (\"feed:900:0.03:2e7\", ...) instead of --mode"
                .into(),
        ));
    }
    if let Some(robot) = &robot {
        print_robot(robot, &structure, &cut);
    }
    if let Some(bad) = speeds.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
        return Err(Error::Usage(format!(
            "--rpm {bad}: a spindle speed must be a positive number of rpm"
        )));
    }
    for (flag, value) in [
        ("--max-depth-mm", args.max_depth_mm),
        ("--mark-depth-mm", args.mark_depth_mm),
    ] {
        if let Some(depth) = value.filter(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(Error::Usage(format!(
                "{flag} {depth}: must be a positive depth in mm"
            )));
        }
    }
    if let Some(path) = &args.plot {
        PlotFormat::from_path(path).map_err(super::path::report_error)?;
    }
    // Held until the files are written: no other millsim writes there meanwhile.
    let _outputs = crate::output::OutputDirs::for_files(&[
        (args.json.as_deref(), "--json"),
        (args.plot.as_deref(), "--plot"),
    ])?;
    let search = LobeSearch {
        max_depth_m: args.max_depth_mm.map(|d| d * 1e-3),
        scan_steps: args.scan_steps as usize,
        ..LobeSearch::default()
    };
    let mut methods: Vec<MethodName> = Vec::new();
    for m in &args.method {
        if !methods.contains(m) {
            methods.push(*m);
        }
    }
    if let Some(dt) = args.plant_step {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::Usage(format!(
                "--plant-step {dt}: must be a positive number of seconds"
            )));
        }
    }
    if !(args.time_tolerance.is_finite() && args.time_tolerance > 0.0 && args.time_tolerance < 0.5)
    {
        return Err(Error::Usage(format!(
            "--time-tolerance {}: must lie in (0, 0.5)",
            args.time_tolerance
        )));
    }
    let mut diagrams: Vec<Diagram> = Vec::new();
    for method in &methods {
        let (name, lobe_method) = match method {
            MethodName::Zoa => ("zoa", LobeMethod::Zoa),
            MethodName::Sdm => (
                "sdm",
                LobeMethod::Sdm {
                    intervals: args.intervals as usize,
                },
            ),
            MethodName::Time => {
                if let (Some(scenario), Some(_)) = (&args.scenario, &robot) {
                    diagrams.extend(closed_loop_diagrams(
                        scenario, &structure, &cut, &args, &search, &speeds,
                    )?);
                    continue;
                }
                let Some(tool) = &tool else {
                    return Err(Error::Usage("--method time needs --mode modes".into()));
                };
                let bar = progress_bar("time", speeds.len());
                let diagram = time_diagram(tool, &cut, &args, &search, &speeds, &bar)?;
                bar.finish_and_clear();
                diagrams.push(Diagram {
                    method: *method,
                    controller: None,
                    diagram,
                });
                continue;
            }
        };
        let bar = progress_bar(name, speeds.len());
        let diagram = lobe_diagram(&structure, &cut, lobe_method, &search, &speeds, &|| {
            bar.inc(1)
        });
        bar.finish_and_clear();
        diagrams.push(Diagram {
            method: *method,
            controller: None,
            diagram,
        });
    }
    print_table(&diagrams);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&json_document(
            tool.as_ref(),
            robot.as_ref(),
            &cut,
            &args,
            &diagrams,
        ))
        .map_err(|e| Error::Input(format!("cannot encode the lobes as JSON: {e}")))?;
        crate::output::write_file(path, format!("{text}\n").as_bytes())?;
        eprintln!("millsim: wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        let figure = figure(
            tool.as_ref(),
            robot.as_ref(),
            &structure,
            &cut,
            &args,
            &diagrams,
        );
        plot_lobes(path, &figure).map_err(super::path::report_error)?;
        eprintln!("millsim: wrote {}", path.display());
    }
    Ok(())
}

/// The scenario's robot as the analysis sees it, and its verdict at the scenario's own speed
/// and depth of cut (SDM, k = 200).
fn print_robot(robot: &RobotCut, structure: &Structure, cut: &StabilityCut) {
    println!(
        "robot: linearised at the path's start, motors held; elastic joints: {}",
        if robot.elastic_joints.is_empty() {
            "none (the arm is rigid: the tool modes alone)".to_string()
        } else {
            robot.elastic_joints.join(", ")
        }
    );
    let frequencies: Vec<String> = structure
        .natural_frequencies
        .iter()
        .map(|w| format!("{:.1}", w / std::f64::consts::TAU))
        .collect();
    if robot.tool_modes > 0 {
        println!(
            "  with the scenario's {} tool modes ([plant] tool_modes)",
            robot.tool_modes
        );
    }
    println!(
        "  natural frequencies at the tip's structure: {} Hz",
        frequencies.join(", ")
    );
    let system = ModalSystem::new(structure);
    let depth = robot.depth_m;
    let point = sdm_point(
        &system,
        structure,
        cut,
        robot.spindle_rpm,
        200,
        20.0 * depth,
        &LobeSearch::default(),
    );
    match point.critical_depth_mm {
        Some(critical) => println!(
            "  at the scenario's {:.1} rpm: critical depth {:.4} mm ({}) against its depth of cut {:.4} mm: {}",
            robot.spindle_rpm,
            critical,
            kind_name(point.kind),
            depth * 1e3,
            if critical > depth * 1e3 { "stable" } else { "CHATTERS" }
        ),
        None => println!(
            "  at the scenario's {:.1} rpm: stable up to {:.4} mm (20 times its depth of cut)",
            robot.spindle_rpm,
            20.0 * depth * 1e3
        ),
    }
}

fn method_label(method: MethodName, intervals: u32) -> String {
    match method {
        MethodName::Zoa => "zoa".into(),
        MethodName::Sdm => format!("sdm (k = {intervals})"),
        MethodName::Time => "time domain (MuJoCo)".into(),
    }
}

fn method_name(method: MethodName) -> &'static str {
    match method {
        MethodName::Zoa => "zoa",
        MethodName::Sdm => "sdm",
        MethodName::Time => "time",
    }
}

/// The time-domain boundary at every speed: the bisection starts around SDM's depth (its
/// ends are checked by the plant itself, and widened until one is stable and the other not).
fn time_diagram(
    tool: &ModalTool,
    cut: &StabilityCut,
    args: &Args,
    search: &LobeSearch,
    speeds: &[f64],
    bar: &indicatif::ProgressBar,
) -> Result<LobeDiagram, Error> {
    use crate::chatter::lobes::LobePoint;
    use crate::chatter::time_domain::{ModalPlant, TimeDomainOptions};
    // The fit of order 2n + 2 over the last nine tenths of the periods needs several
    // periods per coefficient to be determined, not merely solvable.
    let order = 2 * tool.modes.len() + 2;
    let needed = 10 * order;
    let observed_periods = args
        .observed_periods
        .map_or(needed.max(120), |n| n as usize);
    if observed_periods < needed {
        return Err(Error::Usage(format!(
            "--observed-periods {observed_periods}: too few for {} modes; the growth fit \
             (order {order}) needs at least {needed}",
            tool.modes.len()
        )));
    }
    let options = TimeDomainOptions {
        plant_step_s: args.plant_step,
        observed_periods,
        relative_tolerance: args.time_tolerance,
        ..TimeDomainOptions::default()
    };
    let structure = tool.structure();
    let curves = crate::chatter::zoa::lobe_curves(&structure, cut, 200, 20_000);
    let floor = crate::chatter::zoa::absolute_minimum(&curves);
    let top = search
        .max_depth_m
        .or(floor.map(|f| 20.0 * f))
        .unwrap_or(0.01);
    let system = ModalSystem::new(&structure);
    let mut plant = ModalPlant::new(tool)?;
    let mut points = Vec::new();
    for &rpm in speeds {
        let guess = sdm_point(
            &system,
            &structure,
            cut,
            rpm,
            args.intervals as usize,
            top,
            search,
        )
        .critical_depth_mm
        .map_or(top, |d| d * 1e-3);
        let found = plant.critical_depth(cut, rpm, guess, &options)?;
        points.push(match found {
            Some(b) => LobePoint::boundary(
                rpm,
                b.critical_depth_m,
                b.multiplier,
                &structure,
                cut.tooth_period(rpm),
            ),
            None => LobePoint::stable(rpm),
        });
        bar.inc(1);
    }
    Ok(LobeDiagram {
        points,
        convergence: None,
        scan_top_m: None,
        zoa_floor_m: floor,
    })
}

/// One line of the diagram: a method's lobes, or the closed loop's with one controller.
struct Diagram {
    method: MethodName,
    controller: Option<String>,
    diagram: LobeDiagram,
}

impl Diagram {
    fn name(&self) -> String {
        match &self.controller {
            Some(c) => format!("{} ({c})", method_name(self.method)),
            None => method_name(self.method).to_string(),
        }
    }
}

/// The closed loop's boundary per controller and speed ([`crate::chatter::closed_loop`]):
/// the bisection starts at SDM's depth for the linearised arm (motors held), to
/// `--time-tolerance`, up to `--max-depth-mm` or 20 times the scenario's depth.
fn closed_loop_diagrams(
    scenario: &std::path::Path,
    structure: &Structure,
    cut: &StabilityCut,
    args: &Args,
    search: &LobeSearch,
    speeds: &[f64],
) -> Result<Vec<Diagram>, Error> {
    use crate::chatter::closed_loop::ClosedLoop;
    use crate::chatter::lobes::LobePoint;
    for name in &args.controllers {
        crate::control::ControllerSpec::parse(name)?;
    }
    let mut closed_loop = ClosedLoop::new(scenario)?;
    let (_, depth) = closed_loop.scenario_cut();
    let top = search.max_depth_m.unwrap_or(20.0 * depth);
    let system = ModalSystem::new(structure);
    let guesses: Vec<f64> = speeds
        .iter()
        .map(|&rpm| {
            sdm_point(
                &system,
                structure,
                cut,
                rpm,
                args.intervals as usize,
                top,
                search,
            )
            .critical_depth_mm
            .map_or(depth, |d| (d * 1e-3).min(top))
        })
        .collect();
    let mut diagrams = Vec::new();
    for name in &args.controllers {
        let bar = progress_bar(name, speeds.len());
        let mut points = Vec::new();
        for (&rpm, &guess) in speeds.iter().zip(&guesses) {
            let found = closed_loop.critical_depth(name, rpm, guess, top, args.time_tolerance)?;
            points.push(match found {
                Some(b) => {
                    let tooth_hz = cut.teeth as f64 * rpm / 60.0;
                    let frequency = b.at_critical.chatter_frequency_hz;
                    // Flip: the chatter at an odd multiple of half the tooth frequency.
                    let flip = frequency.is_some_and(|f| {
                        let half = f / (0.5 * tooth_hz);
                        let odd = half.round();
                        odd % 2.0 == 1.0 && (half - odd).abs() < 0.02
                    });
                    LobePoint {
                        rpm,
                        critical_depth_mm: Some(b.critical_depth_m * 1e3),
                        kind: Some(if flip {
                            ChatterKind::Flip
                        } else {
                            ChatterKind::Hopf
                        }),
                        chatter_frequency_hz: frequency,
                        spectral_radius: b.at_critical.growth_per_tooth,
                    }
                }
                None => LobePoint::stable(rpm),
            });
            bar.inc(1);
        }
        bar.finish_and_clear();
        diagrams.push(Diagram {
            method: MethodName::Time,
            controller: Some(name.clone()),
            diagram: LobeDiagram {
                points,
                convergence: None,
                scan_top_m: Some(top),
                zoa_floor_m: None,
            },
        });
    }
    Ok(diagrams)
}

fn progress_bar(label: &str, speeds: usize) -> indicatif::ProgressBar {
    crate::sinks::progress_bar(speeds as u64, label, 4, "speeds")
}

fn kind_name(kind: Option<ChatterKind>) -> &'static str {
    match kind {
        Some(ChatterKind::Flip) => "flip",
        Some(ChatterKind::Hopf) => "hopf",
        Some(ChatterKind::Fold) => "fold",
        None => "stable",
    }
}

fn print_table(diagrams: &[Diagram]) {
    for d in diagrams {
        let diagram = &d.diagram;
        let name = d.name();
        println!("{name}: rpm, critical depth (mm), kind, chatter frequency (Hz)");
        for p in &diagram.points {
            match p.critical_depth_mm {
                Some(depth) => println!(
                    "  {:>10.1}  {:>10.5}  {:<6}  {:>9.1}",
                    p.rpm,
                    depth,
                    kind_name(p.kind),
                    p.chatter_frequency_hz.unwrap_or(f64::NAN)
                ),
                None => {
                    let top = diagram
                        .scan_top_m
                        .map(|t| format!(" up to {:.5} mm", t * 1e3))
                        .unwrap_or_default();
                    println!("  {:>10.1}  stable{top}", p.rpm)
                }
            }
        }
        if let Some(floor) = diagram.zoa_floor_m {
            println!(
                "  zoa floor (lowest lobe at any speed): {:.5} mm",
                floor * 1e3
            );
        }
        if let Some(c) = &diagram.convergence {
            println!(
                "  convergence: k = {} against k = {}: largest relative change {:.3e} (at {:.1} rpm); \
                 {} speeds where the lowest lobe switches",
                c.fine_intervals,
                c.coarse_intervals,
                c.max_relative_change,
                c.at_rpm,
                c.lobe_switches
            );
        }
    }
}

fn json_document(
    tool: Option<&ModalTool>,
    robot: Option<&RobotCut>,
    cut: &StabilityCut,
    args: &Args,
    diagrams: &[Diagram],
) -> serde_json::Value {
    let methods: Vec<serde_json::Value> = diagrams
        .iter()
        .map(|entry| {
            let d = &entry.diagram;
            serde_json::json!({
                "method": method_name(entry.method),
                "controller": entry.controller,
                "intervals": matches!(entry.method, MethodName::Sdm).then_some(args.intervals),
                "points": d.points,
                "convergence": d.convergence,
                "scan_top_mm": d.scan_top_m.map(|t| t * 1e3),
                "zoa_floor_mm": d.zoa_floor_m.map(|t| t * 1e3),
            })
        })
        .collect();
    serde_json::json!({
        "points": diagrams.first().map(|d| &d.diagram.points),
        "methods": methods,
        "tool": tool,
        "robot": robot.map(|r| serde_json::json!({
            "scenario": args.scenario,
            "elastic_joints": r.elastic_joints,
            "scenario_tool_modes": r.tool_modes,
            "start_pose_rad": r.start_pose,
            "natural_frequencies_hz": r.structure.as_ref().map(|s| s
                .natural_frequencies
                .iter()
                .map(|w| w / std::f64::consts::TAU)
                .collect::<Vec<f64>>()),
            "spindle_rpm": r.spindle_rpm,
            "depth_of_cut_mm": r.depth_m * 1e3,
        })),
        "cut": cut,
        "millsim_commit": crate::GIT_COMMIT,
    })
}

fn figure(
    tool: Option<&ModalTool>,
    robot: Option<&RobotCut>,
    structure: &Structure,
    cut: &StabilityCut,
    args: &Args,
    diagrams: &[Diagram],
) -> LobesFigure {
    let modes: Vec<String> = tool
        .map_or(&[][..], |t| &t.modes[..])
        .iter()
        .map(|m| {
            format!(
                "{}: {} Hz, zeta {}, k {:.4e} N/m",
                match m.direction {
                    crate::chatter::Direction::Feed => "feed",
                    crate::chatter::Direction::Normal => "normal",
                },
                m.natural_frequency_hz,
                m.damping_ratio,
                m.stiffness_n_per_m
            )
        })
        .collect();
    LobesFigure {
        title: "Stability lobes".into(),
        notes: vec![
            format!(
                "{} teeth, Kt {:.3e} N/m^2, Kn {:.3e} N/m^2, radial immersion {}, {} milling",
                cut.teeth,
                cut.kt,
                cut.kn,
                cut.radial_immersion,
                match cut.milling {
                    Milling::Up => "up",
                    Milling::Down => "down",
                }
            ),
            match robot {
                Some(r) => format!(
                    "robot at the path's start, motors held ({} elastic joints, {} tool modes); natural frequencies {} Hz",
                    r.elastic_joints.len(),
                    r.tool_modes,
                    structure
                        .natural_frequencies
                        .iter()
                        .map(|w| format!("{:.0}", w / std::f64::consts::TAU))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                None => format!("modes: {}", modes.join("; ")),
            },
            match robot {
                Some(_) if !modes.is_empty() => format!("--mode tool modes: {}", modes.join("; ")),
                Some(r) if r.tool_modes > 0 => {
                    format!("the scenario's {} [plant] tool_modes", r.tool_modes)
                }
                Some(_) => "no tool modes".into(),
                None => String::new(),
            },
            "dots: flip (period doubling) boundaries; the rest are Hopf".into(),
        ]
        .into_iter()
        .filter(|note| !note.is_empty())
        .collect(),
        lines: diagrams
            .iter()
            .map(|d| LobeLine {
                label: match &d.controller {
                    Some(c) => format!("closed loop with {c} (MuJoCo)"),
                    None => method_label(d.method, args.intervals),
                },
                points: d
                    .diagram
                    .points
                    .iter()
                    .map(|p| {
                        (
                            p.rpm,
                            p.critical_depth_mm.unwrap_or(f64::NAN),
                            p.kind == Some(ChatterKind::Flip),
                        )
                    })
                    .collect(),
            })
            .collect(),
        marked_depth_mm: args
            .mark_depth_mm
            .map(|d| (d, format!("depth {d} mm")))
            .or(robot.map(|r| {
                let d = r.depth_m * 1e3;
                (d, format!("the scenario's depth of cut, {d} mm"))
            })),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_rpm_range_includes_its_end_and_refuses_nonsense() {
        assert_eq!(
            parse_rpm_range("100:300:100").unwrap(),
            vec![100.0, 200.0, 300.0]
        );
        assert_eq!(parse_rpm_range("100:350:100").unwrap().len(), 3);
        for bad in [
            "100:300",
            "a:300:1",
            "300:100:10",
            "100:300:0",
            "0:10:1",
            "1:1e9:1e-3",
        ] {
            let error = parse_rpm_range(bad).unwrap_err().to_string();
            assert!(error.contains(bad), "{bad}: {error}");
        }
    }
}

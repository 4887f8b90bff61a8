//! `millsim run` and `millsim compare`: the closed loop on the MuJoCo plant.

use crate::control::{controller_by_name, CONTROLLER_NAMES};
use crate::cutting::CuttingModel;
use crate::emit::{self, EmitOptions};
use crate::lockstep::{self, Outcome, RunSetup, StepSink};
use crate::metrics::{RunHeader, RunMetrics};
use crate::model::process::{process_from_table, MillingProcess};
use crate::model::robot_file::{self, RobotFile};
use crate::path::{plan, PathSpec, PlannedPath};
use crate::plant::MujocoPlant;
use crate::report::joint_errors_plot::{plot_joint_errors, ErrorSeries, JointErrorsFigure};
use crate::scenario::{Scenario, DEFAULT_SCENARIO};
use crate::sinks::{ErrorSeriesSink, MetricsSink, ProgressSink};
use crate::Error;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// IK nodes per second of the joint reference table (quintic Hermite in between).
const PATH_NODES_PER_SECOND: f64 = 200.0;
/// Points kept per run for the Fig. 7 plot.
const PLOT_POINTS: usize = 5000;

/// Scenario options shared by `run` and `compare`; each flag overrides the scenario file.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Scenario file [default: the paper's, models/paper_scenario.toml]
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Simulated time, s (overrides timing.duration_s)
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Plant step, s (overrides timing.plant_dt_s)
    #[arg(long, value_name = "SECONDS")]
    plant_dt: Option<f64>,
    /// Controller period in plant steps (overrides timing.control_period_steps)
    #[arg(long, value_name = "N")]
    control_period_steps: Option<u32>,
    /// Start of the metrics "after the transient", s (overrides timing.transient_s)
    #[arg(long, value_name = "SECONDS")]
    transient: Option<f64>,
    /// Table 2 case the plant cuts with (overrides plant.cutting_case)
    #[arg(long, value_name = "CASE")]
    plant_case: Option<u32>,
    /// Table 2 case of the controllers' empirical estimate (overrides controller.cutting_case)
    #[arg(long, value_name = "CASE")]
    controller_case: Option<u32>,
    /// Output directory [default: logs/<scenario name>]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The controller: idpd or idpd-hc
    #[arg(long, default_value = "idpd-hc", value_parser = clap::builder::PossibleValuesParser::new(CONTROLLER_NAMES))]
    controller: String,
}

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The Fig. 7 plot (PNG or SVG) [default: DIR/fig7_joint_errors.png]
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
}

/// Everything a run needs, loaded once.
pub(super) struct Prepared {
    pub scenario: Scenario,
    file: RobotFile,
    process: MillingProcess,
    path: PlannedPath,
    mjcf: PathBuf,
    out: PathBuf,
}

pub(super) fn prepare(args: &ScenarioArgs) -> Result<Prepared, Error> {
    let scenario_path = args
        .scenario
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENARIO));
    let mut scenario = Scenario::load(&scenario_path)?;
    let t = &mut scenario.timing;
    if let Some(v) = args.duration {
        t.duration_s = v;
    }
    if let Some(v) = args.plant_dt {
        t.plant_dt_s = v;
    }
    if let Some(v) = args.control_period_steps {
        t.control_period_steps = v;
    }
    if let Some(v) = args.transient {
        t.transient_s = v;
    }
    if let Some(v) = args.plant_case {
        scenario.plant.cutting_case = v;
    }
    if let Some(v) = args.controller_case {
        scenario.controller.cutting_case = v;
    }
    scenario.validate(&format!(
        "{} with the command-line overrides",
        scenario_path.display()
    ))?;
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("logs")
            .join(&scenario.scenario.name)
    });
    prepare_scenario(scenario, out)
}

/// Loads the robot file of a validated scenario, plans the path and emits the plant's MJCF
/// into `out`.
pub(super) fn prepare_scenario(scenario: Scenario, out: PathBuf) -> Result<Prepared, Error> {
    let model_path = scenario.model_path();
    let model_text = model_path.display().to_string();
    let file = robot_file::load(&model_path)?;
    if scenario.start.initial_offset_rad.len() != file.robot.dof_count() {
        return Err(Error::Usage(format!(
            "start.initial_offset_rad has {} values, the robot {} joints",
            scenario.start.initial_offset_rad.len(),
            file.robot.dof_count()
        )));
    }
    let process = process_from_table(&file.table, &model_text)?;
    for case in [
        scenario.plant.cutting_case,
        scenario.controller.cutting_case,
    ] {
        CuttingModel::new(&process, case)?;
    }
    let spec = PathSpec::from_file(&file, &model_text)?;
    let path = plan(&file.robot, &spec, PATH_NODES_PER_SECOND)?;

    std::fs::create_dir_all(&out)
        .map_err(|e| Error::io(format!("cannot create {}", out.display()), e))?;
    // The plant loads the MJCF emitted from this very model file, kept beside the outputs.
    let scene = emit::scene_from_file(&file, &model_text)?;
    let emitted = emit::emit(&file.robot, &scene, &EmitOptions::default(), &model_text)?;
    let [mjcf, _urdf] = emit::write_files(&file.robot, &emitted, &out)?;
    Ok(Prepared {
        scenario,
        file,
        process,
        path,
        mjcf,
        out,
    })
}

/// One controller's run: its metrics and the series for the plot.
pub(super) struct Finished {
    pub metrics: RunMetrics,
    series: ErrorSeriesSink,
}

pub(super) fn run_controller(
    prepared: &Prepared,
    name: &str,
    interrupt: &AtomicBool,
) -> Result<Finished, Error> {
    let s = &prepared.scenario;
    let model = &prepared.file.robot;
    let plant_cutting = CuttingModel::new(&prepared.process, s.plant.cutting_case)?;
    let controller_cutting = CuttingModel::new(&prepared.process, s.controller.cutting_case)?;
    let mut controller = controller_by_name(name, model.clone(), s.gains(), controller_cutting)?;
    let mut plant = MujocoPlant::load_mjcf(&prepared.mjcf)?;
    plant.set_timestep(s.timing.plant_dt_s)?;
    let steps = s.steps();
    let setup = RunSetup {
        model,
        path: &prepared.path,
        plant_cutting: &plant_cutting,
        steps,
        control_period_steps: s.timing.control_period_steps,
        initial_offset: &s.start.initial_offset_rad,
    };
    let mut metrics = MetricsSink::new(model.dof_count(), s.timing.transient_s);
    let mut series = ErrorSeriesSink::new(steps, PLOT_POINTS);
    let mut progress = ProgressSink::new(name, steps);
    let outcome = {
        let mut sinks: [&mut dyn StepSink; 3] = [&mut metrics, &mut series, &mut progress];
        lockstep::run(
            &setup,
            &mut plant,
            controller.as_mut(),
            &mut sinks,
            interrupt,
        )?
    };
    progress.finish();
    if let Outcome::Diverged { step, time, detail } = &outcome {
        return Err(Error::CheckFailed(format!(
            "run '{name}' diverged at step {step} (t = {time:.6} s): {detail}; no metrics written. \
             Check the gains and the scenario's plant_dt_s"
        )));
    }
    Ok(Finished {
        metrics: metrics.accumulator.finish(RunHeader {
            controller: name.to_string(),
            plant_dt_s: s.timing.plant_dt_s,
            control_period_steps: s.timing.control_period_steps,
            duration_s: s.timing.duration_s,
            outcome: outcome.label().to_string(),
        }),
        series,
    })
}

/// `DIR/metrics.json`: the scenario as run (so `millsim check` can rerun it) and the
/// metrics of every run, keyed by controller name.
#[derive(Serialize, serde::Deserialize)]
pub(super) struct MetricsFile {
    pub scenario: Scenario,
    pub runs: BTreeMap<String, RunMetrics>,
}

fn write_metrics(prepared: &Prepared, runs: &[&Finished]) -> Result<PathBuf, Error> {
    let file = MetricsFile {
        scenario: prepared.scenario.clone(),
        runs: runs
            .iter()
            .map(|r| (r.metrics.controller.clone(), r.metrics.clone()))
            .collect(),
    };
    let path = prepared.out.join("metrics.json");
    let text = serde_json::to_string_pretty(&file)
        .map_err(|e| Error::Usage(format!("cannot encode the metrics: {e}")))?;
    std::fs::write(&path, text + "\n")
        .map_err(|e| Error::io(format!("cannot write {}", path.display()), e))?;
    Ok(path)
}

fn print_run(m: &RunMetrics) {
    println!(
        "{} ({} steps of {} s, {}):",
        m.controller, m.steps, m.plant_dt_s, m.outcome
    );
    println!("  joint   rms e after transient [rad]   max |e| [rad]");
    for (i, (rms, max)) in m.rms_error_rad.iter().zip(&m.max_error_rad).enumerate() {
        println!("  {:>5}   {rms:>27.4e}   {max:>13.4e}", i + 1);
    }
    print_common(&[m]);
}

fn print_common(runs: &[&RunMetrics]) {
    let line = |label: &str, value: &dyn Fn(&RunMetrics) -> String| {
        print!("  {label:<38}");
        for m in runs {
            print!(" {:>14}", value(m));
        }
        println!();
    };
    line("convergence time [s]", &|m| {
        m.convergence_time_s
            .map_or("never".into(), |t| format!("{t:.4}"))
    });
    line("tool position rms / max [mm]", &|m| {
        format!(
            "{:.2e}/{:.2e}",
            m.tool_position_rms_mm, m.tool_position_max_mm
        )
    });
    line("tool orientation rms / max [mrad]", &|m| {
        format!(
            "{:.2e}/{:.2e}",
            m.tool_orientation_rms_mrad, m.tool_orientation_max_mrad
        )
    });
    line("wrench estimate error rms F [N]", &|m| {
        format!("{:.3}", m.wrench_force_error_rms_n)
    });
    line("wrench estimate error rms M [N*m]", &|m| {
        format!("{:.4}", m.wrench_moment_error_rms_nm)
    });
    line("reconstruction rel error max", &|m| {
        m.reconstruction_rel_error_max
            .map_or("-".into(), |r| format!("{r:.2e}"))
    });
}

pub(super) fn interrupt_flag() -> &'static AtomicBool {
    static FLAG: AtomicBool = AtomicBool::new(false);
    &FLAG
}

pub fn run(args: RunArgs) -> Result<(), Error> {
    let prepared = prepare(&args.scenario)?;
    let finished = run_controller(&prepared, &args.controller, interrupt_flag())?;
    print_run(&finished.metrics);
    let path = write_metrics(&prepared, &[&finished])?;
    println!("wrote {}", path.display());
    Ok(())
}

pub fn compare(args: CompareArgs) -> Result<(), Error> {
    let prepared = prepare(&args.scenario)?;
    let runs: Vec<Finished> = CONTROLLER_NAMES
        .iter()
        .map(|name| run_controller(&prepared, name, interrupt_flag()))
        .collect::<Result<_, _>>()?;
    let (a, b) = (&runs[0].metrics, &runs[1].metrics);
    println!(
        "scenario '{}': plant cuts with Table 2 case {}, controllers estimate with case {}; {} s at {} s per step",
        prepared.scenario.scenario.name,
        prepared.scenario.plant.cutting_case,
        prepared.scenario.controller.cutting_case,
        prepared.scenario.timing.duration_s,
        prepared.scenario.timing.plant_dt_s
    );
    println!(
        "  joint   rms e {:<8} [rad]   rms e {:<8} [rad]   ratio {}/{}",
        a.controller, b.controller, a.controller, b.controller
    );
    for i in 0..a.rms_error_rad.len() {
        let (x, y) = (a.rms_error_rad[i], b.rms_error_rad[i]);
        println!("  {:>5}   {x:>20.4e}   {y:>20.4e}   {:>8.2}", i + 1, x / y);
    }
    print!("  {:<38}", "");
    for m in [a, b] {
        print!(" {:>14}", m.controller);
    }
    println!();
    print_common(&[a, b]);
    let metrics = write_metrics(&prepared, &[&runs[0], &runs[1]])?;
    println!("wrote {}", metrics.display());
    let plot = args
        .plot
        .unwrap_or_else(|| prepared.out.join("fig7_joint_errors.png"));
    let s = &prepared.scenario;
    let figure = JointErrorsFigure {
        title: "Joint errors e = q_d - q of IDPD and IDPD-HC on the MuJoCo plant".into(),
        subtitle: format!(
            "plant: Table 2 case {}, controllers' estimate: case {}; plant step {} s, control every {} step(s); K_P = diag{:?}, K_D = diag{:?}",
            s.plant.cutting_case,
            s.controller.cutting_case,
            s.timing.plant_dt_s,
            s.timing.control_period_steps,
            s.controller.kp_per_s2,
            s.controller.kd_per_s
        ),
        joint_names: prepared.file.robot.dof_joint_names().iter().map(|n| n.to_string()).collect(),
        series: runs
            .iter()
            .map(|r| ErrorSeries {
                label: r.metrics.controller.to_uppercase(),
                time_s: &r.series.time_s,
                errors: &r.series.errors,
            })
            .collect(),
        transient_s: s.timing.transient_s,
    };
    plot_joint_errors(&plot, &figure).map_err(|e| Error::Usage(e.to_string()))?;
    println!("wrote {}", plot.display());
    Ok(())
}

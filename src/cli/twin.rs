//! `millsim crosscheck --trajectory`: the trajectory twin ([`crate::crosscheck::twin`]) beside
//! MuJoCo, on the Table 1 robot under the paper's torques (an IDPD-HC run of the paper's
//! scenario on MuJoCo, its U and cutting wrench applied to the twin), or on any robot file or
//! URDF under the [`Excitation`].

use crate::crosscheck::excitation::{run_excitation, Excitation};
use crate::crosscheck::twin::{TwinComparison, TwinReport, TwinSink};
use crate::crosscheck::twin_batch::{self, TwinFileResult, TwinVerdict};
use crate::crosscheck::urdf::find_urdfs;
use crate::emit::{self, EmitOptions, Scene};
use crate::lockstep::{self, Outcome};
use crate::model::{one_line, robot_file, urdf_import, RobotModel};
use crate::plant::{Bridge, MujocoPlant, PlantError};
use crate::run::{interrupt_flag, prepare_scenario, RunParts};
use crate::scenario::Scenario;
use crate::Error;
use std::path::Path;

/// The controller whose torques drive the Table 1 twin: the paper's.
const PAPER_CONTROLLER: &str = "idpd-hc";
/// Plant step of the excitation drive, s (the paper scenario's).
const EXCITATION_DT_S: f64 = 1e-4;
/// Points of the report's series (JSON) and rows printed.
const SERIES_POINTS: u64 = 200;
const PRINTED_ROWS: usize = 10;

/// What the twin runs on.
pub(super) struct TwinArgs<'a> {
    pub model: Option<&'a Path>,
    pub urdf: Option<&'a Path>,
    pub urdf_dir: Option<&'a Path>,
    pub tool: Option<&'a str>,
    pub steps: u64,
    pub json: Option<&'a Path>,
    pub junit: Option<&'a Path>,
    pub plot: Option<&'a Path>,
    pub scratch: &'a Path,
}

pub(super) fn run(args: TwinArgs) -> Result<(), Error> {
    // Ctrl-C stops the loop between steps (without a handler the embedded interpreter's
    // own SIGINT handler swallowed it).
    crate::run::install_interrupt_handler();
    if let Some(dir) = args.urdf_dir {
        return run_batch(dir, &args);
    }
    let report = match args.urdf {
        Some(urdf) => {
            let model = urdf_import::load(urdf, args.tool)?.model;
            excitation_twin(&model, urdf, &args).map_err(|e| refused_or(urdf, e))?
        }
        None => match args.model {
            // A robot file of its own: no scenario drives it.
            Some(path) => {
                let model = robot_file::load(path)?.robot;
                excitation_twin(&model, path, &args).map_err(|e| refused_or(path, e))?
            }
            None => paper_twin(&args)?,
        },
    };
    print_report(&report);
    if let Some(out) = args.junit {
        // The batch's report of one file: the same cases, the same XML.
        let file = args.urdf.or(args.model).map_or_else(
            || "the paper's run".to_string(),
            |p| p.display().to_string(),
        );
        let result = twin_batch::TwinFileResult {
            file,
            robot: report.robot.clone(),
            degrees_of_freedom: None,
            verdict: if report.pass {
                twin_batch::TwinVerdict::Pass
            } else {
                twin_batch::TwinVerdict::Fail
            },
            message: None,
            warnings: Vec::new(),
            report: Some(report.clone()),
        };
        crate::output::write_file(out, twin_batch::junit_xml(&[result]).as_bytes())?;
    }
    if let Some(out) = args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| Error::Usage(format!("cannot encode the twin report as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if let Some(plot) = args.plot {
        crate::report::twin_plot::plot_twin(&report, plot).map_err(|e| match e {
            crate::report::ReportError::Output(e) => Error::Output(e),
            other => Error::Usage(other.to_string()),
        })?;
        println!("wrote {}", plot.display());
    }
    if report.pass {
        return Ok(());
    }
    Err(Error::CheckFailed(failure_message(&report)))
}

/// Why a report failed, one line.
fn failure_message(report: &TwinReport) -> String {
    match &report.first_failure {
        Some(p) => {
            let free = p.free.as_ref().map_or(String::new(), |f| {
                format!(
                    "|dq| = {:.3e} (bound {:.3e}), |dq'| = {:.3e} (bound {:.3e}), ",
                    f.q_diff, f.q_bound, f.qd_diff, f.qd_bound
                )
            });
            format!(
                "trajectory twin failed at step {} (t = {:.4} s): {free}one-step relative q'' \
                 disagreement {:.3e} (bound {:.3e}, cond(M) {:.3e})",
                p.step, p.time_s, p.one_step_rel, p.one_step_rel_bound, p.mass_matrix_condition
            )
        }
        None => "trajectory twin: no step was compared".to_string(),
    }
}

/// The reason, one line, when `error` says the twin has nothing it can compare on this robot
/// (see [`twin_batch`]); `None` for a failure.
fn refusal_reason(error: &Error) -> Option<String> {
    let reason = match error {
        Error::Model(e) => format!("millsim's URDF import refused it: {e}"),
        Error::Emit(e) => format!("the MJCF for MuJoCo cannot be emitted from our model: {e}"),
        Error::Plant(PlantError::MujocoRefused { message, .. }) => {
            format!("MuJoCo refused the MJCF emitted from our model of it: {message}")
        }
        Error::Twin(_) => error.to_string(),
        _ => return None,
    };
    Some(one_line(&reason))
}

/// A refusal as one line naming `file` (exit 1); other errors as they are.
fn refused_or(file: &Path, error: Error) -> Error {
    match refusal_reason(&error) {
        Some(reason) => Error::Input(format!("{}: {reason}", file.display())),
        None => error,
    }
}

/// Every `*.urdf` below `dir` under the excitation: one row each, the summary table, and
/// the JSON and JUnit reports. Fails when any file fails; refusals do not.
fn run_batch(dir: &Path, args: &TwinArgs) -> Result<(), Error> {
    let files = find_urdfs(dir)?;
    if files.is_empty() {
        return Err(Error::Usage(format!(
            "--urdf-dir {}: no *.urdf file below it",
            dir.display()
        )));
    }
    let mut results = Vec::with_capacity(files.len());
    for (i, file) in files.iter().enumerate() {
        let relative = file.strip_prefix(dir).unwrap_or(file).display().to_string();
        let result = twin_file(file, &relative, args)?;
        println!(
            "[{}/{}] {relative}: {}",
            i + 1,
            files.len(),
            match result.verdict {
                TwinVerdict::Pass => "pass",
                TwinVerdict::Fail => "FAIL",
                TwinVerdict::Refused => "refused",
            }
        );
        results.push(result);
    }
    print!("{}", twin_batch::format_summary(&results));
    if let Some(out) = args.json {
        let text = serde_json::to_string_pretty(&results)
            .map_err(|e| Error::Usage(format!("cannot encode the twin reports as JSON: {e}")))?;
        crate::output::write_file(out, (text + "\n").as_bytes())?;
    }
    if let Some(out) = args.junit {
        crate::output::write_file(out, twin_batch::junit_xml(&results).as_bytes())?;
    }
    let failed: Vec<&str> = results
        .iter()
        .filter(|r| r.verdict == TwinVerdict::Fail)
        .map(|r| r.file.as_str())
        .collect();
    if failed.is_empty() {
        return Ok(());
    }
    Err(Error::CheckFailed(format!(
        "trajectory twin failed on {} of {} files: {}",
        failed.len(),
        results.len(),
        failed.join(", ")
    )))
}

/// One file of a batch (its deepest link the tool). Only an interruption stops the batch.
fn twin_file(urdf: &Path, relative: &str, args: &TwinArgs) -> Result<TwinFileResult, Error> {
    let stem = urdf
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut row = TwinFileResult {
        file: relative.to_string(),
        robot: stem,
        degrees_of_freedom: None,
        verdict: TwinVerdict::Refused,
        message: None,
        warnings: Vec::new(),
        report: None,
    };
    let imported = match urdf_import::load(urdf, None) {
        Ok(imported) => imported,
        Err(e) => {
            row.message = refusal_reason(&e.into());
            return Ok(row);
        }
    };
    let model = imported.model;
    match excitation_twin(&model, urdf, args) {
        Ok(report) => Ok(TwinFileResult::of_report(
            relative,
            model.dof_count(),
            imported.warnings,
            report,
        )),
        Err(e @ Error::Interrupted(_)) => Err(e),
        Err(e) => {
            row.robot = model.name.clone();
            row.degrees_of_freedom = Some(model.dof_count());
            row.warnings = imported.warnings;
            row.message = Some(match refusal_reason(&e) {
                Some(reason) => reason,
                None => {
                    row.verdict = TwinVerdict::Fail;
                    one_line(&e.to_string())
                }
            });
            Ok(row)
        }
    }
}

/// The Table 1 robot in the paper's scenario: IDPD-HC on MuJoCo, the twin replaying its U
/// and the cutting wrench.
fn paper_twin(args: &TwinArgs) -> Result<TwinReport, Error> {
    let mut scenario = Scenario::load(&crate::resources::default_scenario())?;
    let dt = scenario.timing.plant_dt_s;
    // One step more than compared: the state after step k is read at the start of k + 1.
    let loop_steps = args.steps + 1;
    scenario.timing.duration_s = loop_steps as f64 * dt;
    let prepared = prepare_scenario(scenario, args.scratch.join("paper"))?;
    let RunParts {
        plant_cutting,
        mut controller,
        mut sensing,
    } = prepared.run_parts(PAPER_CONTROLLER, None)?;
    let mut plant = rigid_plant(&prepared.plant_mjcf, dt)?;
    let model = &prepared.file.robot;
    let setup = prepared.run_setup(&plant_cutting, loop_steps as usize);
    let drive = format!(
        "{PAPER_CONTROLLER} on MuJoCo in the paper's scenario; its U and cutting wrench replayed"
    );
    let version = plant.info().mujoco_version.clone();
    let mut sink = TwinSink {
        comparison: TwinComparison::new(model, dt, args.steps, SERIES_POINTS, &drive, &version),
    };
    let outcome = lockstep::run(
        &setup,
        &mut plant,
        &mut sensing,
        controller.as_mut(),
        &mut [&mut sink],
        interrupt_flag(),
    )?;
    match outcome {
        Outcome::Completed => Ok(sink.comparison.finish()),
        Outcome::Interrupted { step } => Err(Error::Interrupted(format!(
            "trajectory twin interrupted before step {step}"
        ))),
        Outcome::Diverged { step, time, detail } => Err(Error::CheckFailed(format!(
            "trajectory twin: the paper's run diverged at step {step} (t = {time} s): {detail}"
        ))),
    }
}

/// Any robot under the excitation: MuJoCo loads the MJCF emitted from our model of it (our
/// URDF import, for a URDF), which carries a torque motor per joint and the tool site.
fn excitation_twin(
    model: &RobotModel,
    source: &Path,
    args: &TwinArgs,
) -> Result<TwinReport, Error> {
    if model.dof_count() == 0 {
        return Err(crate::crosscheck::twin::TwinError::NoMovingJoint {
            robot: model.name.clone(),
        }
        .into());
    }
    let options = EmitOptions {
        timestep_s: EXCITATION_DT_S,
    };
    // MuJoCo's body names do not enter the comparison: a link named `world` or `base_link`
    // (usual in URDFs), and the frame the URDF import keeps of every link, are renamed.
    let emitted = emit::with_emittable_names(model);
    let label = source.file_name().map_or_else(
        || source.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let text = emit::mjcf::to_string(&emitted, &Scene::default(), &options, &label)?;
    std::fs::create_dir_all(args.scratch)
        .map_err(|e| Error::io(format!("cannot create {}", args.scratch.display()), e))?;
    let mjcf = args.scratch.join("twin.xml");
    crate::output::write_file(&mjcf, text.as_bytes())?;
    let mut plant = rigid_plant(&mjcf, EXCITATION_DT_S).map_err(|e| match e {
        Error::Plant(PlantError::MujocoRefused {
            path,
            format,
            message,
        }) => Error::Plant(PlantError::MujocoRefused {
            path,
            format,
            message: with_link_names(&message, model, &emitted),
        }),
        other => other,
    })?;
    let ours = model.dof_joint_names();
    if plant.info().joint_names != ours {
        return Err(Error::CheckFailed(format!(
            "trajectory twin: MuJoCo's joints ({}) are not the model's ({})",
            plant.info().joint_names.join(", "),
            ours.join(", ")
        )));
    }
    let drive = format!(
        "excitation: computed-torque PD about q_i = 0.3 sin(2 pi (0.5 + 0.25 i) t), a turning \
         tip wrench f = m g (sin 3t, cos 3t, 0.5 sin 2t), m g = {:.3e} N",
        Excitation::new(model, &vec![0.0; model.dof_count()]).force_n()
    );
    let version = plant.info().mujoco_version.clone();
    let mut comparison = TwinComparison::new(
        model,
        EXCITATION_DT_S,
        args.steps,
        SERIES_POINTS,
        &drive,
        &version,
    );
    let q0 = vec![0.0; model.dof_count()];
    run_excitation(
        model,
        &mut plant,
        &q0,
        args.steps,
        &mut comparison,
        crate::run::interrupt_flag(),
    )?;
    Ok(comparison.finish())
}

/// MuJoCo's message about the MJCF emitted from `emitted`, with each body or site that was
/// renamed for emission ([`emit::with_emittable_names`]) given the name it has in `model`
/// (the URDF's link), so that a refusal names what the user can find in the file.
fn with_link_names(message: &str, model: &RobotModel, emitted: &RobotModel) -> String {
    let bodies = model.bodies.iter().map(|b| &b.name);
    let frames = model.frames.iter().map(|f| &f.name);
    let emitted_bodies = emitted.bodies.iter().map(|b| &b.name);
    let emitted_frames = emitted.frames.iter().map(|f| &f.name);
    let mut out = message.to_string();
    for (ours, theirs) in bodies
        .chain(frames)
        .zip(emitted_bodies.chain(emitted_frames))
    {
        // A renamed name is one no element of `model` has, so replacements cannot chain.
        if ours != theirs {
            out = out.replace(
                &format!("'{theirs}'"),
                &format!("'{theirs}' (link '{ours}')"),
            );
        }
    }
    out
}

/// The plant reduced to rigid-body dynamics (what our forward dynamics computes), `dt` s per
/// step, stepped through MuJoCo's C entry points.
fn rigid_plant(mjcf: &Path, dt: f64) -> Result<MujocoPlant, Error> {
    let mut plant = MujocoPlant::load_mjcf(mjcf)?;
    plant.make_rigid_body()?;
    plant.set_timestep(dt)?;
    plant.set_bridge(Bridge::Direct)?;
    Ok(plant)
}

fn print_report(r: &TwinReport) {
    println!(
        "trajectory twin: robot {}, {} steps of {} s, MuJoCo {}",
        r.robot, r.steps, r.dt_s, r.mujoco_version
    );
    println!("drive: {}", r.drive);
    println!(
        "{:>8} {:>8} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11}",
        "step", "t (s)", "|dq|", "bound", "|dq'|", "bound", "1-step rel", "bound"
    );
    let every = r.series.len().div_ceil(PRINTED_ROWS).max(1);
    let last = r.series.len().saturating_sub(1);
    for (i, p) in r.series.iter().enumerate() {
        if i % every != 0 && i != last {
            continue;
        }
        let free = match &p.free {
            Some(f) => format!(
                "{:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}",
                f.q_diff, f.q_bound, f.qd_diff, f.qd_bound
            ),
            None => format!("{:>11} {:>11} {:>11} {:>11}", "-", "-", "-", "-"),
        };
        println!(
            "{:>8} {:>8.4} {free} {:>11.3e} {:>11.3e}",
            p.step, p.time_s, p.one_step_rel, p.one_step_rel_bound
        );
    }
    println!(
        "worst: |dq| {:.3e} (step {}), |dq'| {:.3e} (step {}), one-step relative q'' {:.3e} \
         (step {}); worst difference / bound {:.3e} (step {})",
        r.q_diff_max,
        r.q_diff_max_step,
        r.qd_diff_max,
        r.qd_diff_max_step,
        r.one_step_rel_max,
        r.one_step_rel_max_step,
        r.worst_bound_ratio,
        r.worst_bound_ratio_step
    );
    println!(
        "one-step bound max({:e}, {} eps cond(M)): up to {:.3e} (step {}, cond(M) up to {:.3e} \
         at step {}); worst one-step / bound {:.3e} (step {})",
        r.one_step_bound.floor,
        r.one_step_bound.condition_factor,
        r.one_step_rel_bound_max,
        r.one_step_rel_bound_max_step,
        r.mass_matrix_condition_max,
        r.mass_matrix_condition_max_step,
        r.one_step_ratio_max,
        r.one_step_ratio_max_step
    );
    println!(
        "open-loop growth rate: up to {:.3} 1/s (step {}), allowed {} x that in the bound",
        r.growth_rate_max_per_s, r.growth_rate_max_step, r.free_bound.growth_margin
    );
    if let Some(stop) = &r.free_running_stop {
        println!(
            "note: {stop}; the one-step check went on to step {}; compare shorter runs for the \
             free-running figures",
            r.steps
        );
    }
    println!("{}", if r.pass { "PASS" } else { "FAIL" });
}

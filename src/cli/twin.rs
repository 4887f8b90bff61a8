//! `millsim crosscheck --trajectory`: the trajectory twin ([`crate::crosscheck::twin`]) beside
//! MuJoCo, on the Table 1 robot under the paper's torques (an IDPD-HC run of the paper's
//! scenario on MuJoCo, its U and cutting wrench applied to the twin), or on any robot file or
//! URDF under the [`Excitation`].

use crate::crosscheck::twin::{
    run_excitation, Excitation, TwinComparison, TwinReport, TwinSink, INFORMATIVE_Q_BOUND,
    ONE_STEP_REL_BOUND,
};
use crate::emit::{self, EmitOptions, Scene};
use crate::lockstep::{self, Outcome};
use crate::model::{robot_file, urdf_import, RobotModel};
use crate::plant::{Bridge, MujocoPlant};
use crate::run::{interrupt_flag, prepare_scenario, RunParts};
use crate::scenario::{Scenario, DEFAULT_SCENARIO};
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
    pub tool: Option<&'a str>,
    pub steps: u64,
    pub json: Option<&'a Path>,
    pub plot: Option<&'a Path>,
    pub scratch: &'a Path,
}

pub(super) fn run(args: TwinArgs) -> Result<(), Error> {
    let report = match args.urdf {
        Some(urdf) => {
            let model = urdf_import::load(urdf, args.tool)?.model;
            excitation_twin(&model, &urdf.display().to_string(), &args)?
        }
        None => match args.model {
            // A robot file of its own: no scenario drives it.
            Some(path) => {
                let model = robot_file::load(path)?.robot;
                excitation_twin(&model, &path.display().to_string(), &args)?
            }
            None => paper_twin(&args)?,
        },
    };
    print_report(&report);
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
    Err(Error::CheckFailed(match &report.first_failure {
        Some(p) => format!(
            "trajectory twin failed at step {} (t = {:.4} s): |dq| = {:.3e} (bound {:.3e}), \
             |dq'| = {:.3e} (bound {:.3e}), one-step relative q'' disagreement {:.3e} (bound {:e})",
            p.step,
            p.time_s,
            p.q_diff,
            p.q_bound,
            p.qd_diff,
            p.qd_bound,
            p.one_step_rel,
            ONE_STEP_REL_BOUND
        ),
        None => "trajectory twin: no step was compared".to_string(),
    }))
}

/// The Table 1 robot in the paper's scenario: IDPD-HC on MuJoCo, the twin replaying its U
/// and the cutting wrench.
fn paper_twin(args: &TwinArgs) -> Result<TwinReport, Error> {
    let mut scenario = Scenario::load(Path::new(DEFAULT_SCENARIO))?;
    let dt = scenario.timing.plant_dt_s;
    // One step more than compared: the state after step k is read at the start of k + 1.
    let loop_steps = args.steps + 1;
    scenario.timing.duration_s = loop_steps as f64 * dt;
    let prepared = prepare_scenario(scenario, args.scratch.join("paper"))?;
    let RunParts {
        plant_cutting,
        mut controller,
        mut sensing,
    } = prepared.run_parts(PAPER_CONTROLLER)?;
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
fn excitation_twin(model: &RobotModel, source: &str, args: &TwinArgs) -> Result<TwinReport, Error> {
    let options = EmitOptions {
        timestep_s: EXCITATION_DT_S,
    };
    // The emitter keeps `base_link` for the root it adds to a URDF and refuses a body of that
    // name (usual in URDFs); MuJoCo's body names do not enter the comparison.
    let mut emitted = model.clone();
    for body in &mut emitted.bodies {
        if body.name == emit::URDF_ROOT_LINK {
            body.name = format!("{}_", emit::URDF_ROOT_LINK);
        }
    }
    // The URDF import keeps every link as a named frame, also the links that are bodies of
    // their own; the emitter wants one name per element, so such a frame's site is renamed
    // (the tool frame is emitted as the tool site whatever its name).
    let body_names: Vec<String> = emitted.bodies.iter().map(|b| b.name.clone()).collect();
    for frame in &mut emitted.frames {
        if body_names.contains(&frame.name) || frame.name == emit::URDF_ROOT_LINK {
            frame.name = format!("{}_frame", frame.name);
        }
    }
    let text = emit::mjcf::to_string(&emitted, &Scene::default(), &options, source)?;
    std::fs::create_dir_all(args.scratch)
        .map_err(|e| Error::io(format!("cannot create {}", args.scratch.display()), e))?;
    let mjcf = args.scratch.join("twin.xml");
    crate::output::write_file(&mjcf, text.as_bytes())?;
    let mut plant = rigid_plant(&mjcf, EXCITATION_DT_S)?;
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
    run_excitation(model, &mut plant, &q0, args.steps, &mut comparison)?;
    Ok(comparison.finish())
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
        "{:>8} {:>8} {:>11} {:>11} {:>11} {:>11} {:>11}",
        "step", "t (s)", "|dq|", "bound", "|dq'|", "bound", "1-step rel"
    );
    let every = r.series.len().div_ceil(PRINTED_ROWS).max(1);
    let last = r.series.len().saturating_sub(1);
    for (i, p) in r.series.iter().enumerate() {
        if i % every != 0 && i != last {
            continue;
        }
        println!(
            "{:>8} {:>8.4} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}",
            p.step, p.time_s, p.q_diff, p.q_bound, p.qd_diff, p.qd_bound, p.one_step_rel
        );
    }
    println!(
        "worst: |dq| {:.3e} (step {}), |dq'| {:.3e} (step {}), one-step relative q'' {:.3e} \
         (step {}, bound {:e}); worst difference / bound {:.3e} (step {})",
        r.q_diff_max,
        r.q_diff_max_step,
        r.qd_diff_max,
        r.qd_diff_max_step,
        r.one_step_rel_max,
        r.one_step_rel_max_step,
        r.one_step_rel_bound,
        r.worst_bound_ratio,
        r.worst_bound_ratio_step
    );
    println!(
        "open-loop growth rate: up to {:.3} 1/s (step {}), allowed {} x that in the bound",
        r.growth_rate_max_per_s, r.growth_rate_max_step, r.free_bound.growth_margin
    );
    if r.informative_until_step < r.steps {
        println!(
            "note: from step {} on the free-running bound on |dq| exceeds {:e}: the open loop \
             amplifies rounding past what a comparison of trajectories resolves there (the \
             one-step check still holds); compare shorter runs",
            r.informative_until_step + 1,
            INFORMATIVE_Q_BOUND
        );
    }
    println!("{}", if r.pass { "PASS" } else { "FAIL" });
}

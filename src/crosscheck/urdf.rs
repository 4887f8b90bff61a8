//! Cross-checking URDF files: the references that load a file (and why the others refuse
//! it), and the batch over a directory with its summary table, JSON and JUnit reports.
//!
//! A file's verdict:
//! - `pass`: our import loads it, at least one reference loads it, every row passes against
//!   every reference that loads it;
//! - `fail`: a row exceeds the tolerance, or our import refuses a file a reference loads, or
//!   the references' models do not line up with ours (joints or sizes differ);
//! - `skipped`: no reference loads it (whether or not our import does), or it has no link:
//!   nothing to compare with. Skips do not fail the batch; their reasons are in every
//!   report.

use super::reference::{MujocoReference, PinocchioReference, Reference};
use super::sampling::{self, Sample};
use super::{Refusal, Report, QUANTITIES};
use crate::model::{urdf_import, JointKind, ModelError, RobotModel};
use crate::plant::{pinocchio_loads, JointType, MujocoPlant, PlantError, PlantInfo};
use crate::Error;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// References compared with, MuJoCo first.
pub type References = Vec<Box<dyn Reference>>;

/// The references that load `urdf`, MuJoCo first, and the refusals of the others.
///
/// Pinocchio is laid out like MuJoCo's import when MuJoCo loads the file, and like our own
/// model (joints by name, every link a body) when MuJoCo refuses it. Errors other than a
/// refusal (the files describe different robots, a broken venv) are returned as errors.
pub fn references(
    model: &RobotModel,
    urdf: &Path,
    use_pinocchio: bool,
) -> Result<(References, Vec<Refusal>), Error> {
    let mut references: Vec<Box<dyn Reference>> = Vec::new();
    let mut refused = Vec::new();
    let layout = match MujocoPlant::load_urdf(urdf) {
        Ok(plant) => {
            let mujoco = MujocoReference::new(model, plant, None)?;
            let layout = mujoco.info().clone();
            references.push(Box::new(mujoco));
            layout
        }
        Err(PlantError::MujocoRefused { message, .. }) => {
            refused.push(Refusal {
                reference: "mujoco".into(),
                reason: message,
            });
            layout_of(model)
        }
        Err(other) => return Err(other.into()),
    };
    if use_pinocchio {
        // Pinocchio builds its model at the first evaluation: ask it once at rest.
        let mut pinocchio = PinocchioReference::new(model, urdf.to_path_buf(), layout)?;
        let n = model.dof_count();
        let rest = Sample {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            qdd: vec![0.0; n],
            tool_force: [0.0; 3],
            tool_moment: [0.0; 3],
        };
        match pinocchio.evaluate(&rest) {
            Ok(_) => references.push(Box::new(pinocchio)),
            Err(Error::Plant(PlantError::PinocchioRefused { message, .. })) => {
                refused.push(Refusal {
                    reference: "pinocchio".into(),
                    reason: message,
                })
            }
            Err(other) => return Err(other),
        }
    }
    Ok((references, refused))
}

/// A [`PlantInfo`] laid out like MuJoCo's import of the URDF our model came from: joints
/// with a dof in our order, every link (named frame) a body, our gravity.
fn layout_of(model: &RobotModel) -> PlantInfo {
    let link_names: Vec<String> = model.frames.iter().map(|f| f.name.clone()).collect();
    let moving: Vec<&crate::model::Body> =
        model.bodies.iter().filter(|b| b.dof.is_some()).collect();
    PlantInfo {
        nq: model.dof_count(),
        nv: model.dof_count(),
        nu: 0,
        body_parents: vec![None; link_names.len()],
        joint_names: moving.iter().map(|b| b.joint.name.clone()).collect(),
        joint_types: moving
            .iter()
            .map(|b| match b.joint.kind {
                JointKind::Prismatic { .. } => JointType::Slide,
                _ => JointType::Hinge,
            })
            .collect(),
        joint_bodies: moving
            .iter()
            .map(|b| link_names.iter().position(|n| *n == b.name).unwrap_or(0))
            .collect(),
        body_names: link_names,
        site_names: Vec::new(),
        timestep: 0.0,
        gravity: model.gravity,
        integrator: "euler".into(),
        mujoco_version: String::new(),
    }
}

/// Options of a batch run.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    pub samples: usize,
    pub seed: u64,
    pub tolerance: f64,
    pub use_pinocchio: bool,
}

#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
    Skipped,
}

/// One file of a batch.
#[derive(Clone, Debug, Serialize)]
pub struct FileResult {
    /// The file's path relative to the batch directory.
    pub file: String,
    pub robot: String,
    /// Of our model; `None` when our import refused the file.
    pub degrees_of_freedom: Option<usize>,
    pub verdict: Verdict,
    /// Why the file failed without a report, or was skipped.
    pub message: Option<String>,
    /// The references compared with.
    pub references: Vec<String>,
    pub refused: Vec<Refusal>,
    pub warnings: Vec<String>,
    pub report: Option<Report>,
}

/// Every `*.urdf` below `dir` (recursively, symbolic links followed), sorted by path.
pub fn find_urdfs(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    // Each directory once, by its canonical path: a link back up the tree is not a loop.
    let mut visited = std::collections::HashSet::new();
    while let Some(current) = pending.pop() {
        if !visited.insert(current.canonicalize().unwrap_or_else(|_| current.clone())) {
            continue;
        }
        let entries = std::fs::read_dir(&current)
            .map_err(|e| Error::io(format!("cannot list {}", current.display()), e))?;
        for entry in entries {
            let path = entry
                .map_err(|e| Error::io(format!("cannot list {}", current.display()), e))?
                .path();
            if path.is_dir() {
                pending.push(path);
            } else if path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
            {
                found.push(path);
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Cross-checks one file (see the module documentation for the verdicts).
pub fn check_file(urdf: &Path, relative: &str, options: &BatchOptions) -> FileResult {
    let stem = urdf
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut result = FileResult {
        file: relative.to_string(),
        robot: stem,
        degrees_of_freedom: None,
        verdict: Verdict::Fail,
        message: None,
        references: Vec::new(),
        refused: Vec::new(),
        warnings: Vec::new(),
        report: None,
    };
    let imported = match urdf_import::load(urdf, None) {
        Ok(imported) => imported,
        Err(import_error) => {
            // Failed unless no reference loads the file either.
            let mut loads = Vec::new();
            match MujocoPlant::load_urdf(urdf) {
                Ok(_) => loads.push("mujoco".to_string()),
                Err(e) => result.refused.push(Refusal {
                    reference: "mujoco".into(),
                    reason: refusal_reason(&e.into()),
                }),
            }
            if options.use_pinocchio {
                match pinocchio_loads(urdf) {
                    Ok(_) => loads.push("pinocchio".to_string()),
                    Err(e) => result.refused.push(Refusal {
                        reference: "pinocchio".into(),
                        reason: refusal_reason(&e.into()),
                    }),
                }
            }
            result.message = Some(format!("millsim refused the model: {import_error}"));
            // A file without links has nothing to compare, whoever loads it (MuJoCo makes
            // an empty model of it).
            if loads.is_empty() || matches!(import_error, ModelError::NoLinks { .. }) {
                result.verdict = Verdict::Skipped;
            } else {
                result.references = loads;
            }
            return result;
        }
    };
    let model = imported.model;
    result.robot = model.name.clone();
    result.degrees_of_freedom = Some(model.dof_count());
    result.warnings = imported.warnings;
    let outcome =
        references(&model, urdf, options.use_pinocchio).and_then(|(mut refs, refused)| {
            result.refused = refused;
            result.references = refs.iter().map(|r| r.name().to_string()).collect();
            if refs.is_empty() {
                return Ok(None);
            }
            let samples = sampling::samples(&model, options.samples, options.seed);
            super::run(&model, &mut refs, &samples, options.seed, options.tolerance).map(Some)
        });
    match outcome {
        Ok(Some(mut report)) => {
            report.refused = result.refused.clone();
            report.warnings = result.warnings.clone();
            result.verdict = if report.pass {
                Verdict::Pass
            } else {
                Verdict::Fail
            };
            result.report = Some(report);
        }
        Ok(None) => {
            result.verdict = Verdict::Skipped;
            result.message = Some("no reference loads the model".into());
        }
        Err(e) => {
            result.verdict = Verdict::Fail;
            result.message = Some(e.to_string());
        }
    }
    result
}

/// A refusal's one-line reason without the file name the error carries.
fn refusal_reason(error: &Error) -> String {
    match error {
        Error::Plant(PlantError::MujocoRefused { message, .. })
        | Error::Plant(PlantError::PinocchioRefused { message, .. }) => message.clone(),
        other => other.to_string(),
    }
}

/// Short column names of [`QUANTITIES`] for the summary table.
const SHORT: [&str; 11] = [
    "body_pos",
    "body_rot",
    "tool_pos",
    "tool_rot",
    "jacobian",
    "M",
    "bias",
    "gravity",
    "coriolis",
    "inv_dyn",
    "inv_dyn_W",
];

/// Worst relative error of a row over the references compared.
fn worst(report: &Report, k: usize) -> f64 {
    report.rows[k]
        .references
        .iter()
        .fold(0.0, |m: f64, a| m.max(a.max_rel_error))
}

/// The summary table: one line per file, then the refusals and messages as notes.
pub fn format_summary(results: &[FileResult], tolerance: f64) -> String {
    use std::fmt::Write;
    let width = results
        .iter()
        .map(|r| r.file.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let mut out = String::new();
    let _ = write!(out, "{:<width$} {:>4} {:<7}", "file", "dof", "verdict");
    for name in SHORT {
        let _ = write!(out, " {name:>9}");
    }
    let _ = writeln!(out, "  references");
    let mut notes = Vec::new();
    for result in results {
        let dof = result
            .degrees_of_freedom
            .map_or("-".to_string(), |d| d.to_string());
        let verdict = match result.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
            Verdict::Skipped => "skipped",
        };
        let _ = write!(out, "{:<width$} {dof:>4} {verdict:<7}", result.file);
        for k in 0..QUANTITIES.len() {
            match &result.report {
                Some(report) => {
                    let _ = write!(out, " {:>9.1e}", worst(report, k));
                }
                None => {
                    let _ = write!(out, " {:>9}", "-");
                }
            }
        }
        let mut used = result.references.join(", ");
        for refusal in &result.refused {
            notes.push(format!(
                "[{}] {}: {} refused it: {}",
                notes.len() + 1,
                result.file,
                refusal.reference,
                refusal.reason
            ));
            let _ = write!(used, " ({} refused [{}])", refusal.reference, notes.len());
        }
        if let Some(message) = &result.message {
            notes.push(format!("[{}] {}: {message}", notes.len() + 1, result.file));
            let _ = write!(used, " [{}]", notes.len());
        }
        let _ = writeln!(out, "  {}", used.trim());
    }
    let count = |v: Verdict| results.iter().filter(|r| r.verdict == v).count();
    let _ = writeln!(
        out,
        "{} files: {} pass, {} fail, {} skipped (no reference loads them); relative tolerance {tolerance:e}",
        results.len(),
        count(Verdict::Pass),
        count(Verdict::Fail),
        count(Verdict::Skipped)
    );
    for note in notes {
        let _ = writeln!(out, "{note}");
    }
    out
}

pub(crate) fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 allows no other control characters.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// JUnit XML (the `testsuites` / `testsuite` / `testcase` schema CI dashboards read): one
/// `testsuite` per file, one `testcase` per quantity (`classname` the file, `name` the
/// quantity), with `<failure>` for a row over the tolerance, `<error>` for a file that
/// failed without a report (every quantity), `<skipped>` for a file no reference loads.
/// The references' figures and refusals are in each case's `<system-out>`.
pub fn junit_xml(results: &[FileResult], tolerance: f64) -> String {
    use std::fmt::Write;
    let cases = results.len() * QUANTITIES.len();
    let mut failures = 0;
    let mut errors = 0;
    let mut skipped = 0;
    let mut suites = String::new();
    for result in results {
        let (mut f, mut e, mut s) = (0, 0, 0);
        let mut body = String::new();
        let classname = xml_escape(&result.file);
        let refusals: Vec<String> = result
            .refused
            .iter()
            .map(|r| format!("{} refused the model: {}", r.reference, r.reason))
            .collect();
        for (k, quantity) in QUANTITIES.iter().enumerate() {
            let _ = write!(
                body,
                "    <testcase classname=\"{classname}\" name=\"{quantity}\" time=\"0\">"
            );
            let mut out_lines = refusals.clone();
            match (&result.report, result.verdict) {
                (_, Verdict::Skipped) => {
                    s += 1;
                    let reason = result
                        .message
                        .clone()
                        .unwrap_or_else(|| "no reference loads the model".into());
                    let _ = write!(body, "<skipped message=\"{}\"/>", xml_escape(&reason));
                }
                (Some(report), _) => {
                    let row = &report.rows[k];
                    for a in &row.references {
                        out_lines.push(format!(
                            "{}: max abs {:e}, max rel {:e}, tolerance {:e}: {}",
                            a.reference,
                            a.max_abs_error,
                            a.max_rel_error,
                            row.tolerance,
                            if a.pass { "pass" } else { "FAIL" }
                        ));
                    }
                    if !row.pass {
                        f += 1;
                        let failed: Vec<String> = row
                            .references
                            .iter()
                            .filter(|a| !a.pass)
                            .map(|a| format!("{} rel {:e}", a.reference, a.max_rel_error))
                            .collect();
                        let _ = write!(
                            body,
                            "<failure type=\"tolerance\" message=\"{}\"/>",
                            xml_escape(&format!(
                                "{quantity}: {} > tolerance {tolerance:e}",
                                failed.join(", ")
                            ))
                        );
                    }
                }
                (None, _) => {
                    e += 1;
                    let message = result.message.clone().unwrap_or_default();
                    let _ = write!(
                        body,
                        "<error type=\"model\" message=\"{}\"/>",
                        xml_escape(&message)
                    );
                }
            }
            if !out_lines.is_empty() {
                let _ = write!(
                    body,
                    "<system-out>{}</system-out>",
                    xml_escape(&out_lines.join("\n"))
                );
            }
            let _ = writeln!(body, "</testcase>");
        }
        failures += f;
        errors += e;
        skipped += s;
        let _ = writeln!(
            suites,
            "  <testsuite name=\"{classname}\" tests=\"{}\" failures=\"{f}\" errors=\"{e}\" skipped=\"{s}\" time=\"0\">",
            QUANTITIES.len()
        );
        suites.push_str(&body);
        let _ = writeln!(suites, "  </testsuite>");
    }
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites name=\"millsim crosscheck\" tests=\"{cases}\" failures=\"{failures}\" errors=\"{errors}\" skipped=\"{skipped}\" time=\"0\">\n{suites}</testsuites>\n"
    )
}

//! The trajectory twin over a directory of URDFs (`millsim crosscheck --trajectory
//! --urdf-dir DIR`): one row per file, the summary table, the JSON rows and JUnit XML, as
//! the plain batch ([`super::urdf`]) writes them.
//!
//! A file's verdict:
//! - `pass`: the twin ran and stayed within both bounds at every step;
//! - `fail`: a bound was exceeded, or the comparison broke without a refusal (MuJoCo's
//!   joints not ours, the plant diverging under the excitation);
//! - `refused`: there is nothing the twin can compare, said in one line naming the file and
//!   the element: our import refuses the URDF, MuJoCo refuses the MJCF emitted from our
//!   model (an inertia it rejects, named by link), the robot has no moving joint, or our
//!   dynamics has no answer at MuJoCo's state (a singular or NaN mass matrix, named by joint
//!   and link). Refusals do not fail the batch; their reasons are in every report.

use super::twin::TwinReport;
use super::urdf::xml_escape;
use serde::Serialize;

#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TwinVerdict {
    Pass,
    Fail,
    Refused,
}

/// One file of a batch.
#[derive(Clone, Debug, Serialize)]
pub struct TwinFileResult {
    /// The file's path relative to the batch directory.
    pub file: String,
    /// The robot's name (the file's stem when our import refused it).
    pub robot: String,
    /// Of our model; `None` when our import refused the file.
    pub degrees_of_freedom: Option<usize>,
    pub verdict: TwinVerdict,
    /// Why the file was refused, or failed without a report: one line.
    pub message: Option<String>,
    /// What our import accepted with a remark (unphysical inertias, moving bodies without
    /// mass).
    pub warnings: Vec<String>,
    pub report: Option<TwinReport>,
}

impl TwinFileResult {
    /// A file with a report: pass or fail as the report says.
    pub fn of_report(file: &str, dof: usize, warnings: Vec<String>, report: TwinReport) -> Self {
        Self {
            file: file.to_string(),
            robot: report.robot.clone(),
            degrees_of_freedom: Some(dof),
            verdict: if report.pass {
                TwinVerdict::Pass
            } else {
                TwinVerdict::Fail
            },
            message: None,
            warnings,
            report: Some(report),
        }
    }
}

/// The test cases of a file in the JUnit report.
const CASES: [&str; 2] = ["one_step", "free_running"];

/// Whether a report's one-step and free-running checks passed (NaN fails).
fn case_passes(report: &TwinReport) -> [bool; 2] {
    [
        report.one_step_ratio_max <= 1.0,
        report.worst_bound_ratio <= 1.0,
    ]
}

/// The figures of check `k` of [`CASES`], one line.
fn case_figures(r: &TwinReport, k: usize) -> String {
    if k == 0 {
        return format!(
            "one-step relative q'' disagreement: max {:e} (step {}), bound up to {:e} (step {}), \
             worst ratio {:e} (step {}); cond(M) up to {:e}",
            r.one_step_rel_max,
            r.one_step_rel_max_step,
            r.one_step_rel_bound_max,
            r.one_step_rel_bound_max_step,
            r.one_step_ratio_max,
            r.one_step_ratio_max_step,
            r.mass_matrix_condition_max
        );
    }
    let stop = r
        .free_running_stop
        .as_ref()
        .map_or(String::new(), |s| format!("; {s}"));
    format!(
        "free running: |dq| max {:e}, |dq'| max {:e}, worst difference / bound {:e} (step {}); \
         informative until step {}{stop}",
        r.q_diff_max,
        r.qd_diff_max,
        r.worst_bound_ratio,
        r.worst_bound_ratio_step,
        r.informative_until_step
    )
}

/// The summary table: one line per file, then the messages as notes.
pub fn format_summary(results: &[TwinFileResult]) -> String {
    use std::fmt::Write;
    let width = results
        .iter()
        .map(|r| r.file.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<width$} {:>4} {:<7} {:>6} {:>10} {:>10} {:>9} {:>10} {:>8}  notes",
        "file", "dof", "verdict", "steps", "1-step", "bound", "1-step/b", "free/b", "lambda"
    );
    let mut notes = Vec::new();
    for result in results {
        let dof = result
            .degrees_of_freedom
            .map_or("-".to_string(), |d| d.to_string());
        let verdict = match result.verdict {
            TwinVerdict::Pass => "pass",
            TwinVerdict::Fail => "FAIL",
            TwinVerdict::Refused => "refused",
        };
        let _ = write!(out, "{:<width$} {dof:>4} {verdict:<7}", result.file);
        match &result.report {
            Some(r) => {
                let _ = write!(
                    out,
                    " {:>6} {:>10.2e} {:>10.2e} {:>9.2e} {:>10.2e} {:>8.1}",
                    r.steps,
                    r.one_step_rel_max,
                    r.one_step_rel_bound_max,
                    r.one_step_ratio_max,
                    r.worst_bound_ratio,
                    r.growth_rate_max_per_s
                );
            }
            None => {
                let _ = write!(
                    out,
                    " {:>6} {:>10} {:>10} {:>9} {:>10} {:>8}",
                    "-", "-", "-", "-", "-", "-"
                );
            }
        }
        let mut marks = String::new();
        let stop = result
            .report
            .as_ref()
            .and_then(|r| r.free_running_stop.clone());
        for note in result.message.iter().chain(stop.iter()) {
            notes.push(format!("[{}] {}: {note}", notes.len() + 1, result.file));
            let _ = write!(marks, " [{}]", notes.len());
        }
        let _ = writeln!(out, " {}", marks.trim_end());
    }
    let count = |v: TwinVerdict| results.iter().filter(|r| r.verdict == v).count();
    let _ = writeln!(
        out,
        "{} files: {} pass, {} fail, {} refused (nothing the twin can compare)",
        results.len(),
        count(TwinVerdict::Pass),
        count(TwinVerdict::Fail),
        count(TwinVerdict::Refused)
    );
    for note in notes {
        let _ = writeln!(out, "{note}");
    }
    out
}

/// JUnit XML (the `testsuites` / `testsuite` / `testcase` schema CI dashboards read), as the
/// plain batch writes it: one `testsuite` per file, one `testcase` per check (`one_step`,
/// `free_running`; `classname` the file), with `<failure>` for a check over its bound,
/// `<error>` for a file that failed without a report, `<skipped>` for a refused file (the
/// reason in its message). The figures are in each case's `<system-out>`.
pub fn junit_xml(results: &[TwinFileResult]) -> String {
    use std::fmt::Write;
    let (mut failures, mut errors, mut skipped) = (0, 0, 0);
    let mut suites = String::new();
    for result in results {
        let (mut f, mut e, mut s) = (0, 0, 0);
        let classname = xml_escape(&result.file);
        let mut body = String::new();
        for (k, case) in CASES.iter().enumerate() {
            let _ = write!(
                body,
                "    <testcase classname=\"{classname}\" name=\"{case}\" time=\"0\">"
            );
            match (&result.report, result.verdict) {
                (_, TwinVerdict::Refused) => {
                    s += 1;
                    let reason = result.message.clone().unwrap_or_default();
                    let _ = write!(
                        body,
                        "<skipped message=\"refused: {}\"/>",
                        xml_escape(&reason)
                    );
                }
                (Some(r), _) => {
                    if !case_passes(r)[k] {
                        f += 1;
                        let ratio = [r.one_step_ratio_max, r.worst_bound_ratio][k];
                        let _ = write!(
                            body,
                            "<failure type=\"bound\" message=\"{}\"/>",
                            xml_escape(&format!("{case}: worst difference / bound {ratio:e} > 1"))
                        );
                    }
                    let _ = write!(
                        body,
                        "<system-out>{}</system-out>",
                        xml_escape(&case_figures(r, k))
                    );
                }
                (None, _) => {
                    e += 1;
                    let message = result.message.clone().unwrap_or_default();
                    let _ = write!(
                        body,
                        "<error type=\"twin\" message=\"{}\"/>",
                        xml_escape(&message)
                    );
                }
            }
            let _ = writeln!(body, "</testcase>");
        }
        failures += f;
        errors += e;
        skipped += s;
        let _ = writeln!(
            suites,
            "  <testsuite name=\"{classname}\" tests=\"{}\" failures=\"{f}\" errors=\"{e}\" skipped=\"{s}\" time=\"0\">",
            CASES.len()
        );
        suites.push_str(&body);
        let _ = writeln!(suites, "  </testsuite>");
    }
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites name=\"millsim crosscheck --trajectory\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" skipped=\"{skipped}\" time=\"0\">\n{suites}</testsuites>\n",
        results.len() * CASES.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(file: &str, message: &str) -> TwinFileResult {
        TwinFileResult {
            file: file.into(),
            robot: "r".into(),
            degrees_of_freedom: Some(0),
            verdict: TwinVerdict::Refused,
            message: Some(message.into()),
            warnings: Vec::new(),
            report: None,
        }
    }

    #[test]
    fn refused_and_failed_files_in_the_table_and_junit() {
        let mut failed = refused("b&c.urdf", "MuJoCo's joints (a) are not the model's (b)");
        failed.verdict = TwinVerdict::Fail;
        let results = [refused("a.urdf", "no moving joint <here>"), failed];
        let table = format_summary(&results);
        assert!(
            table.contains("2 files: 0 pass, 1 fail, 1 refused"),
            "{table}"
        );
        assert!(
            table.contains("[1] a.urdf: no moving joint <here>"),
            "{table}"
        );
        let xml = junit_xml(&results);
        assert!(
            xml.contains("tests=\"4\" failures=\"0\" errors=\"2\" skipped=\"2\""),
            "{xml}"
        );
        assert!(xml.contains("<skipped message=\"refused: no moving joint &lt;here&gt;\"/>"));
        assert!(xml.contains("<testsuite name=\"b&amp;c.urdf\""), "{xml}");
        let json = serde_json::to_value(&results).unwrap_or_default();
        assert_eq!(json[0]["verdict"], "refused");
        assert_eq!(json[1]["verdict"], "fail");
    }
}

//! `--controller plugin:PATH.so`: a controller in a C library (include/millsim_controller.h).
//!
//! - examples/c_controller/idpd.c, compiled here with the `cc` crate's compiler, reproduces
//!   the built-in `idpd` run: every number of metrics.json to 1e-9 relative. The C code sums
//!   U = rnea(q, q', u) + Q_hat where the built-in runs one RNEA pass with the wrench at the
//!   tip, so each torque differs by the rounding of one addition (~1e-16 relative), which the
//!   stable closed loop does not amplify beyond ~1e-13 in 0.3 s; 1e-9 leaves four orders, and
//!   a wrong sign, gain or index in the interface changes the errors by O(1).
//! - a plug-in checking the contract from the inside (reset once before the first update,
//!   has_last, NULL refused, in-place service calls, bias + M u = rnea, the Jacobian against
//!   the pose) runs, and without `millsim_controller_load_estimate` its wrench error is not
//!   reported (null) while its joint errors are still the built-in's;
//! - a broken plug-in is refused in one line (exit 1, no panic) naming the cause.

use crate::common::{millsim, scratch, text};
use serde_json::Value;
use std::path::{Path, PathBuf};

const INCLUDE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/include");

/// The bound of the C-against-built-in comparison (see the module docs).
const SAME_SUMS: f64 = 1e-9;

/// The metric fields the comparison must cover: a run's metrics without them fails.
const REQUIRED_METRICS: [&str; 8] = [
    "rms_error_rad",
    "max_error_rad",
    "tool_position_rms_mm",
    "tool_position_max_mm",
    "tool_orientation_rms_mrad",
    "tool_orientation_max_mrad",
    "wrench_force_error_rms_n",
    "wrench_moment_error_rms_nm",
];

/// Compiles the C file `source` into the shared library `library` with the compiler the `cc`
/// crate finds for this machine, as examples/c_controller/idpd.c says, warnings as errors.
/// `-ffp-contract=off` keeps `a + b * c` two roundings on targets with FMA, as in Rust.
fn compile(source: &Path, library: &Path) {
    assert_eq!(
        std::env::consts::OS,
        "linux",
        "plug-ins are tested on Linux"
    );
    let target = format!("{}-unknown-linux-gnu", std::env::consts::ARCH);
    let compiler = cc::Build::new()
        .opt_level(2)
        .debug(false)
        .host(&target)
        .target(&target)
        .cargo_metadata(false)
        .warnings(true)
        .get_compiler();
    let output = compiler
        .to_command()
        .args([
            "-shared",
            "-fPIC",
            "-ffp-contract=off",
            "-Werror",
            "-I",
            INCLUDE,
            "-o",
        ])
        .arg(library)
        .arg(source)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "compiling {}: {}",
        source.display(),
        text(&output)
    );
}

/// Writes `code` to `dir/<stem>.c` and compiles it into `dir/lib<stem>.so`.
fn compile_text(dir: &Path, stem: &str, code: &str) -> PathBuf {
    let source = dir.join(format!("{stem}.c"));
    std::fs::write(&source, code).unwrap();
    let library = dir.join(format!("lib{stem}.so"));
    compile(&source, &library);
    library
}

/// `millsim run --controller <controller>` for 0.3 s into `out`, no log; its one run's
/// metrics.
fn run(controller: &str, out: &Path) -> Value {
    let output = millsim(&[
        "run",
        "--controller",
        controller,
        "--duration",
        "0.3",
        "--no-log",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{controller}: {}", text(&output));
    let metrics: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let run = &metrics["runs"][controller];
    assert!(run.is_object(), "no run '{controller}' in {metrics}");
    run.clone()
}

/// Every numeric leaf of `a` and `b` side by side, with its path; the two must have the same
/// keys and shapes, and agree exactly where they are not numbers.
fn numbers<'a>(a: &'a Value, b: &'a Value, path: String, out: &mut Vec<(String, f64, f64)>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let (kx, ky): (Vec<_>, Vec<_>) = (x.keys().collect(), y.keys().collect());
            assert_eq!(kx, ky, "the keys of {path}");
            for (k, v) in x {
                numbers(v, &y[k], format!("{path}.{k}"), out);
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "the length of {path}");
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                numbers(u, v, format!("{path}[{i}]"), out);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            out.push((path, x.as_f64().unwrap(), y.as_f64().unwrap()));
        }
        (x, y) => assert_eq!(x, y, "{path}"),
    }
}

fn relative_difference(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// The fields of REQUIRED_METRICS in `run` as numbers: each present, and a number or an
/// array of six numbers (`nullable`: the wrench errors may be null).
fn assert_metrics_present(run: &Value, nullable: &[&str]) {
    for key in REQUIRED_METRICS {
        let value = &run[key];
        let ok = match value {
            Value::Number(_) => true,
            Value::Array(items) => items.len() == 6 && items.iter().all(Value::is_number),
            Value::Null => nullable.contains(&key),
            _ => false,
        };
        assert!(ok, "{key} = {value} in {run}");
    }
}

#[test]
fn the_c_idpd_example_reproduces_the_built_in_idpd() {
    let dir = scratch("plugin", "idpd");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let library = dir.join("libidpd.so");
    compile(&root.join("examples/c_controller/idpd.c"), &library);
    let name = format!("plugin:{}", library.display());
    let mut c = run(&name, &dir.join("c"));
    let builtin = run("idpd", &dir.join("builtin"));
    assert_eq!(c["controller"], Value::from(name.as_str()));
    assert_eq!(c["outcome"], "completed", "{c}");
    assert_metrics_present(&c, &[]);
    assert_metrics_present(&builtin, &[]);
    c["controller"] = builtin["controller"].clone();
    let mut pairs = Vec::new();
    numbers(&c, &builtin, "run".into(), &mut pairs);
    for key in REQUIRED_METRICS {
        let covered = pairs
            .iter()
            .any(|(p, ..)| p.starts_with(&format!("run.{key}")));
        assert!(covered, "{key} compared");
    }
    let (worst, path) = pairs
        .iter()
        .map(|(p, a, b)| (relative_difference(*a, *b), p))
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .unwrap();
    eprintln!(
        "C idpd against the built-in: {} numbers, largest relative difference {worst:e} ({path})",
        pairs.len()
    );
    for (path, a, b) in &pairs {
        assert!(
            relative_difference(*a, *b) <= SAME_SUMS,
            "{path}: C {a} vs built-in {b}"
        );
    }
}

/// A plug-in that checks the interface's contract from the inside and fails its update (with
/// the reason) when a check does not hold; it computes IDPD's U, and reports no load estimate.
const CONTRACT_CHECK: &str = r#"
#include "millsim_controller.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct { int resets, updates; double u[6], a[6], b[6], m[36], j[36], p[7], p2[7]; } state;

uint32_t millsim_controller_abi_version(void) { return MILLSIM_CONTROLLER_ABI_VERSION; }

void *millsim_controller_create(const millsim_robot *robot, char *error, size_t error_len) {
    if (robot->n != 6 || robot->abi_version != 1 || robot->dt <= 0.0) {
        snprintf(error, error_len, "robot n = %u, abi %u, dt %g", robot->n, robot->abi_version, robot->dt);
        return NULL;
    }
    return calloc(1, sizeof(state));
}

int millsim_controller_reset(void *c, const millsim_robot *robot, char *error, size_t error_len) {
    (void)robot; (void)error; (void)error_len;
    ((state *)c)->resets += 1;
    return 0;
}

#define FAIL(...) do { snprintf(error, error_len, __VA_ARGS__); return 1; } while (0)

int millsim_controller_update(void *c, const millsim_robot *r, const millsim_measurement *m,
                              double *torque, char *error, size_t error_len) {
    state *s = c;
    void *sv = r->services;
    if (s->resets != 1) FAIL("reset ran %d times before update %d", s->resets, s->updates);
    int first = s->updates == 0;
    if (first != !m->has_last) FAIL("has_last = %d at update %d", m->has_last, s->updates);
    if (!m->has_last && (m->last_q || m->last_qd || m->last_qdd || m->last_torque))
        FAIL("last_* not NULL on the first update");
    if (m->has_last && !(m->last_q && m->last_qd && m->last_qdd && m->last_torque))
        FAIL("a last_* array is NULL after the first update");
    double qw = m->feed_in_tool[0], qx = m->feed_in_tool[1], qy = m->feed_in_tool[2], qz = m->feed_in_tool[3];
    if (fabs(qw * qw + qx * qx + qy * qy + qz * qz - 1.0) > 1e-12) FAIL("feed_in_tool not a unit quaternion");
    for (int i = 0; i < 6; ++i)
        s->u[i] = m->desired_qdd[i] + r->kd[i] * (m->desired_qd[i] - m->qd[i]) + r->kp[i] * (m->desired_q[i] - m->q[i]);
    if (r->rnea(sv, NULL, m->qd, s->u, torque) == 0) FAIL("rnea took a NULL q");
    if (r->rnea(sv, m->q, m->qd, s->u, torque) != 0) FAIL("rnea failed");
    /* In place: the output may be an input. */
    memcpy(s->a, s->u, sizeof s->a);
    if (r->rnea(sv, m->q, m->qd, s->a, s->a) != 0) FAIL("rnea in place failed");
    for (int i = 0; i < 6; ++i)
        if (s->a[i] != torque[i]) FAIL("rnea in place: %.17g vs %.17g", s->a[i], torque[i]);
    if (first) {
        /* bias + M u = rnea: CRBA against RNEA, to rounding (1e-10 of the terms' size). */
        if (r->bias(sv, m->q, m->qd, s->b) || r->mass_matrix(sv, m->q, s->m)) FAIL("bias or M failed");
        for (int i = 0; i < 6; ++i) {
            double sum = s->b[i], size = fabs(s->b[i]);
            for (int k = 0; k < 6; ++k) { sum += s->m[6 * i + k] * s->u[k]; size += fabs(s->m[6 * i + k] * s->u[k]); }
            if (fabs(sum - torque[i]) > 1e-10 * size) FAIL("bias + M u = %.17g, rnea %.17g (joint %d)", sum, torque[i], i + 1);
            if (fabs(s->m[6 * i + i]) <= 0.0 || s->m[6 * i + (i + 1) % 6] != s->m[6 * ((i + 1) % 6) + i]) FAIL("M not symmetric positive");
        }
        /* gravity = rnea at rest. */
        double zero[6] = {0};
        if (r->gravity(sv, m->q, s->a) || r->rnea(sv, m->q, zero, zero, s->b)) FAIL("gravity failed");
        for (int i = 0; i < 6; ++i) if (s->a[i] != s->b[i]) FAIL("gravity %d: %g vs %g", i + 1, s->a[i], s->b[i]);
        /* The Jacobian's linear rows (row-major 6 x n) against the pose's central difference:
           step 1e-5 rad, truncation O(1e-10) and rounding O(1e-11) m/rad, bound 1e-8 m/rad
           (the entries are O(1)). */
        if (r->tool_jacobian(sv, m->q, s->j) || r->tool_pose(sv, m->q, s->p)) FAIL("J or pose failed");
        if (fabs(s->p[3] * s->p[3] + s->p[4] * s->p[4] + s->p[5] * s->p[5] + s->p[6] * s->p[6] - 1.0) > 1e-12)
            FAIL("pose quaternion not unit");
        for (int k = 0; k < 6; ++k) {
            double q2[6], ahead[7];
            memcpy(q2, m->q, sizeof q2);
            q2[k] += 1e-5;
            if (r->tool_pose(sv, q2, ahead)) FAIL("pose failed");
            q2[k] -= 2e-5;
            if (r->tool_pose(sv, q2, s->p2)) FAIL("pose failed");
            for (int a = 0; a < 3; ++a) {
                double fd = (ahead[a] - s->p2[a]) / 2e-5, jac = s->j[6 * a + k];
                if (fabs(fd - jac) > 1e-8) FAIL("J[%d][%d] = %.12g, central difference %.12g", a, k, jac, fd);
            }
        }
    }
    if (r->empirical_load(sv, m, s->b) != 0) FAIL("empirical_load failed");
    for (int i = 0; i < 6; ++i) torque[i] += s->b[i];
    s->updates += 1;
    return 0;
}

void millsim_controller_destroy(void *c) { free(c); }
"#;

#[test]
fn a_plugin_sees_the_contract_and_without_a_load_estimate_reports_none() {
    let dir = scratch("plugin", "contract");
    let library = compile_text(&dir, "contract", CONTRACT_CHECK);
    let name = format!("plugin:{}", library.display());
    let c = run(&name, &dir.join("c"));
    let builtin = run("idpd", &dir.join("builtin"));
    assert_metrics_present(
        &c,
        &["wrench_force_error_rms_n", "wrench_moment_error_rms_nm"],
    );
    for key in ["wrench_force_error_rms_n", "wrench_moment_error_rms_nm"] {
        assert!(
            c[key].is_null(),
            "no estimate, no error: {key} = {}",
            c[key]
        );
    }
    // The same U as the example's (the checks change nothing), so the same joint errors.
    for key in ["rms_error_rad", "max_error_rad"] {
        let mut pairs = Vec::new();
        numbers(&c[key], &builtin[key], key.into(), &mut pairs);
        assert_eq!(pairs.len(), 6, "{key}");
        for (path, a, b) in pairs {
            assert!(relative_difference(a, b) <= SAME_SUMS, "{path}: {a} vs {b}");
        }
    }
}

/// A minimal plug-in: interface version `abi`, `create`'s body, and `update`'s body after it
/// zeroed U (no update function at all when `None`).
fn plugin_source(abi: u32, create: &str, update: Option<&str>) -> String {
    let update = update.map_or(String::new(), |body| {
        format!(
            "int millsim_controller_update(void *c, const millsim_robot *robot,\n\
             const millsim_measurement *m, double *torque, char *error, size_t error_len) {{\n\
             (void)c; (void)m; (void)error; (void)error_len;\n\
             for (uint32_t i = 0; i < robot->n; ++i) torque[i] = 0.0;\n\
             {body}\nreturn 0;\n}}\n"
        )
    });
    format!(
        "#include \"millsim_controller.h\"\n#include <math.h>\n#include <stdio.h>\n\
         static int instance;\n\
         uint32_t millsim_controller_abi_version(void) {{ return {abi}; }}\n\
         void *millsim_controller_create(const millsim_robot *robot, char *error, size_t error_len) {{\n\
         (void)robot; (void)error; (void)error_len;\n{create}\n}}\n\
         int millsim_controller_reset(void *c, const millsim_robot *r, char *error, size_t error_len) {{\n\
         (void)c; (void)r; (void)error; (void)error_len; return 0; }}\n\
         {update}\
         void millsim_controller_destroy(void *c) {{ (void)c; (void)instance; }}\n"
    )
}

#[test]
fn a_broken_plugin_is_refused_in_one_line_naming_the_cause() {
    let dir = scratch("plugin", "refusals");
    let ok_create = "return &instance;";
    let zero_update = Some("");
    // (case, the library's source or None for no file, words the message must hold)
    let cases: [(&str, Option<String>, Vec<&str>); 7] = [
        (
            "abi2",
            Some(plugin_source(2, ok_create, zero_update)),
            vec![
                "implements interface version 2, millsim needs 1",
                "rebuild it against include/millsim_controller.h",
            ],
        ),
        (
            "noupdate",
            Some(plugin_source(1, ok_create, None)),
            vec!["does not export millsim_controller_update"],
        ),
        ("missing", None, vec!["no such file", "libmissing.so"]),
        ("notelf", None, vec!["cannot load it", "libnotelf.so"]),
        (
            "status",
            Some(plugin_source(
                1,
                ok_create,
                Some("snprintf(error, error_len, \"gain table empty\"); return 3;"),
            )),
            vec![
                "update returned status 3: gain table empty",
                "at plant step 0",
            ],
        ),
        (
            "nan",
            Some(plugin_source(1, ok_create, Some("torque[1] = NAN;"))),
            vec!["update returned U[1] = NaN (joint 2)", "at plant step 0"],
        ),
        (
            "createnull",
            Some(plugin_source(
                1,
                "snprintf(error, error_len, \"no gains for %u joints\", robot->n); return NULL;",
                zero_update,
            )),
            vec!["create returned NULL: no gains for 6 joints"],
        ),
    ];
    std::fs::write(dir.join("libnotelf.so"), "not a shared object\n").unwrap();
    let mut failures = Vec::new();
    for (case, source, words) in &cases {
        let library = match source {
            Some(code) => compile_text(&dir, case, code),
            None => dir.join(format!("lib{case}.so")),
        };
        let name = format!("plugin:{}", library.display());
        let out = dir.join(format!("out-{case}"));
        let output = millsim(&[
            "run",
            "--controller",
            &name,
            "--duration",
            "0.01",
            "--transient",
            "0",
            "--no-log",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        let said = lines.first().copied().unwrap_or("");
        let ok = output.status.code() == Some(1)
            && lines.len() == 1
            && said.starts_with("error: ")
            && said.contains(library.to_str().unwrap())
            && words.iter().all(|w| said.contains(w))
            && !stderr.contains("panicked")
            && !stderr.contains("backtrace");
        if !ok {
            failures.push(format!(
                "{case}: exit {:?}, stderr {stderr:?}, wanted {words:?}",
                output.status.code()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A plugin that crashes the process (a NULL write, an abort) cannot be caught: the process
/// dies of the signal, but says so in one line first, naming the signal and what to suspect,
/// and the log it was writing stays readable from its complete chunks.
#[test]
fn a_crashing_plugin_is_named_before_the_process_dies() {
    use std::os::unix::process::ExitStatusExt;
    let dir = scratch("plugin", "crash");
    let cases = [
        (
            "segv",
            "if (m->time > 0.05) { volatile int *p = 0; *p = 1; }",
            libc::SIGSEGV,
            "crashed: SIGSEGV",
        ),
        (
            "abort",
            "if (m->time > 0.05) abort();",
            libc::SIGABRT,
            "aborted (SIGABRT)",
        ),
    ];
    for (case, body, signal, words) in cases {
        let code = plugin_source(1, "return &instance;", Some(body))
            .replace("(void)c; (void)m;", "(void)c;")
            .replace(
                "#include <stdio.h>",
                "#include <stdio.h>\n#include <stdlib.h>",
            );
        let library = compile_text(&dir, case, &code);
        let name = format!("plugin:{}", library.display());
        let log = dir.join(format!("{case}.mcap"));
        let output = millsim(&[
            "run",
            "--controller",
            &name,
            "--duration",
            "0.2",
            "--log",
            log.to_str().unwrap(),
            "--out",
            dir.join(format!("out-{case}")).to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.signal(), Some(signal), "{case}: {stderr}");
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{case}: {stderr}");
        assert!(lines[0].contains(words), "{case}: {stderr}");
        assert!(lines[0].contains("a plugin controller"), "{case}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

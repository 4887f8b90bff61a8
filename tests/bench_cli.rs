//! `millsim bench` on a short run: every row of the report is there, each lockstep row with
//! its ratio to the adjacent bare run (median within [min, max], positive and finite), and
//! the targets section names each estimate. No figure is compared with a time: these
//! machines are shared and noisy (the bench prints figures; it asserts none).
//!
//! Needs the project venv (`python/setup.sh`).

use crate::common::{millsim, scratch, text};

/// The three numbers of `median [min, max]` at the end of a row, when it has them.
fn paired_ratio(line: &str) -> Option<(f64, f64, f64)> {
    let (head, bracket) = line.trim_end().strip_suffix(']')?.rsplit_once('[')?;
    let median: f64 = head.split_whitespace().last()?.parse().ok()?;
    let (min, max) = bracket.split_once(',')?;
    Some((median, min.trim().parse().ok()?, max.trim().parse().ok()?))
}

#[test]
fn the_report_has_every_row_and_each_lockstep_row_its_paired_ratio() {
    let dir = scratch("bench-cli", "short");
    let out = dir.to_str().unwrap();
    let output = millsim(&[
        "bench",
        "--steps",
        "2000",
        "--repeats",
        "3",
        "--calls",
        "200",
        "--memory-steps",
        "0",
        "--out",
        out,
    ]);
    let report = text(&output);
    assert!(output.status.success(), "{report}");
    let row = |prefix: &str, what: &str| -> String {
        report
            .lines()
            .find(|l| l.starts_with(prefix) && l.contains(what))
            .unwrap_or_else(|| panic!("no row '{prefix} ... {what}' in:\n{report}"))
            .to_owned()
    };
    for (prefix, what) in [
        ("(a )", "timer off"),
        ("(a')", "timer on"),
        ("(d)", "plain-Python"),
    ] {
        let line = row(prefix, what);
        assert!(
            paired_ratio(&line).is_none(),
            "a bare or Python row has no pair: {line}"
        );
    }
    for (prefix, what) in [
        ("(b) ", "direct bridge"),
        ("(b) ", "python bridge"),
        ("(b')", "direct bridge"),
        ("(c) ", "direct bridge"),
        ("(c) ", "python bridge"),
        ("(e) ", "IDPD-DOB"),
    ] {
        let line = row(prefix, what);
        let (median, min, max) =
            paired_ratio(&line).unwrap_or_else(|| panic!("no paired ratio in: {line}"));
        assert!(
            min.is_finite() && min > 0.0 && min <= median && median <= max,
            "{line}"
        );
    }
    for target in [
        "everything on / mj_step alone (timer off)",
        "median of the ratios to the adjacent bare run",
        "fastest run over fastest run",
        "plain-Python IDPD / direct lockstep",
        "RNEA per call",
        "(e) realistic (encoder, low-pass, IDPD-DOB, log) / (b)",
    ] {
        assert!(report.contains(target), "no '{target}' in:\n{report}");
    }
    // The controller rows, each with its ratio to the built-in, and the two targets.
    for (prefix, what) in [
        ("(g) ", "built-in idpd"),
        ("(g1)", "idpd in Python"),
        ("(g2)", "C plug-in"),
        ("(h0)", "Rust controller"),
        ("(h1)", "in Python"),
    ] {
        let line = row(prefix, what);
        let ratio: f64 = line
            .split_whitespace()
            .last()
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("no ratio to (g) in: {line}"));
        assert!(ratio.is_finite() && ratio > 0.0, "{line}");
    }
    for target in [
        "the Python call's own cost, (h1) - (h0)",
        "the C plug-in over the built-in, (g2) / (g)",
        "figures only: `millsim bench --check` exits 1 when a target is missed",
    ] {
        assert!(report.contains(target), "no '{target}' in:\n{report}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

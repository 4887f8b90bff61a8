//! Relative errors on the scale of each quantity's terms: an exactly zero reference (the
//! bias of rotors spinning about their own symmetry axes, iris.urdf's case, which used to
//! give a relative error of 1.0 from an absolute 1e-37) passes, and a perturbation of 1e-6
//! on one inertia of our model still fails, on the rows it changes.
//!
//! The references load the unperturbed file; our side the same file with one number
//! changed. Two double-precision dynamics codes agree to ~1e-13 relative (the tolerance is
//! the default 1e-10), so a 1e-6 relative change of a term is four orders above it.

use millsim::crosscheck::{self, sampling, urdf::references, Report, DEFAULT_TOLERANCE};
use millsim::model::urdf_import;
use millsim::plant::pinocchio_available;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// Our model from `text` (the file `urdf` with a change), checked against the references
/// that load `urdf` itself.
fn check(urdf: &Path, text: &str) -> Report {
    let robot = urdf_import::parse(text, "perturbed.urdf").unwrap();
    let model = urdf_import::from_urdf(&robot, "perturbed.urdf", None).unwrap();
    let (mut refs, refused) = references(&model, urdf, pinocchio_available()).unwrap();
    assert!(refused.is_empty(), "{refused:?}");
    let samples = sampling::samples(&model, 20, 1);
    crosscheck::run(&model, &mut refs, &samples, 1, DEFAULT_TOLERANCE).unwrap()
}

fn row<'a>(report: &'a Report, quantity: &str) -> &'a crosscheck::Row {
    report.rows.iter().find(|r| r.quantity == quantity).unwrap()
}

fn worst_rel(report: &Report, quantity: &str) -> f64 {
    row(report, quantity)
        .references
        .iter()
        .fold(0.0, |m: f64, a| m.max(a.max_rel_error))
}

#[test]
fn zero_bias_reference_passes_on_its_terms_and_a_perturbed_inertia_fails() {
    let urdf = fixture("rotors.urdf");
    let text = std::fs::read_to_string(&urdf).unwrap();
    let report = check(&urdf, &text);
    assert!(report.pass, "{}", crosscheck::format_table(&report));
    for quantity in ["bias", "coriolis", "gravity"] {
        // Zero on both sides up to rounding of the cross products (1e-37 N*m seen), judged
        // against |M| |q'|^2 ~ 1e-4 N*m: far below the tolerance.
        assert!(
            worst_rel(&report, quantity) < 1e-20,
            "{quantity}: {}",
            crosscheck::format_table(&report)
        );
    }

    // izz of rotor_1 (its whole mass matrix entry) 1e-6 larger, relatively.
    let perturbed = text.replacen("izz=\"1.67604e-04\"", "izz=\"1.676041676e-04\"", 2);
    let perturbed = perturbed.replacen("izz=\"1.676041676e-04\"", "izz=\"1.67604e-04\"", 1);
    assert_ne!(perturbed, text);
    let report = check(&urdf, &perturbed);
    assert!(!report.pass);
    // (With the tip wrench the inverse dynamics are dominated by J^T W, up to 100 N*m
    // against M q'' ~ 2e-3 N*m: the change is below the tolerance there, rightly.)
    for quantity in ["mass_matrix", "inverse_dynamics"] {
        let rel = worst_rel(&report, quantity);
        // The change is 1e-6 of M's largest entry; the q'' term dominates the ID scale.
        assert!(
            rel > 1e-8 && !row(&report, quantity).pass,
            "{quantity}: {rel:e}"
        );
    }
    // Bias and gravity do not depend on izz here: still zero, still passing.
    assert!(row(&report, "bias").pass && row(&report, "coriolis").pass);
}

#[test]
fn perturbed_mass_of_an_arm_fails_bias_and_gravity() {
    let urdf = fixture("three_joint_arm.urdf");
    let text = std::fs::read_to_string(&urdf).unwrap();
    assert!(check(&urdf, &text).pass);
    // link2 (after j2, about a horizontal axis): its weight loads j2's gravity torque.
    let perturbed = text.replacen("<mass value=\"2.1\"/>", "<mass value=\"2.1000021\"/>", 1);
    assert_ne!(perturbed, text);
    let report = check(&urdf, &perturbed);
    for quantity in ["gravity", "bias", "mass_matrix", "inverse_dynamics"] {
        let rel = worst_rel(&report, quantity);
        assert!(
            !row(&report, quantity).pass && rel > 1e-8,
            "{quantity}: {rel:e}"
        );
    }
}

//! Every validation error of the robot file on a bad input: the message names the file, the
//! key and the value, and the binary exits non-zero without a panic.

use millsim::model::robot_file;
use std::process::Command;

const MODEL: &str = include_str!("../models/table1_robot.toml");

/// The shipped file with one exact piece of text replaced (which must occur exactly once).
fn with(from: &str, to: &str) -> String {
    assert_eq!(
        MODEL.matches(from).count(),
        1,
        "'{from}' must occur once in the model file"
    );
    MODEL.replacen(from, to, 1)
}

fn error_of(text: &str) -> String {
    match robot_file::parse(text, "bad.toml") {
        Ok(_) => panic!("the bad file was accepted"),
        Err(e) => e.to_string(),
    }
}

fn assert_mentions(message: &str, needles: &[&str]) {
    for needle in needles {
        assert!(
            message.contains(needle),
            "message lacks '{needle}': {message}"
        );
    }
}

#[test]
fn shipped_model_is_valid() {
    robot_file::parse(MODEL, "table1_robot.toml").expect("the shipped model file loads");
}

#[test]
fn misspelt_key_is_named() {
    let message = error_of(&with("mass_kg = 255.520", "mass_kgg = 255.520"));
    assert_mentions(&message, &["bad.toml", "mass_kgg"]);
}

#[test]
fn unknown_section_is_named() {
    let message = error_of(&format!("{MODEL}\n[robott]\nname = \"x\"\n"));
    assert_mentions(&message, &["bad.toml", "robott"]);
}

#[test]
fn malformed_toml_is_reported_with_its_place() {
    let message = error_of(&with("[tool_frame]", "[tool_frame"));
    assert_mentions(&message, &["bad.toml", "line"]);
}

#[test]
fn missing_section_is_named() {
    let text = with(
        "[tool_frame]\nposition_mm = [0.0, 0.0, 0.0]\ncardan_xyz_deg = [-90.0, 90.0, 0.0]\n",
        "",
    );
    assert_mentions(&error_of(&text), &["bad.toml", "tool_frame"]);
}

#[test]
fn nan_and_negative_masses_are_refused() {
    let message = error_of(&with("mass_kg = 356.302", "mass_kg = nan"));
    assert_mentions(&message, &["bad.toml", "link3", "mass_kg", "finite"]);
    let message = error_of(&with("mass_kg = 356.302", "mass_kg = -356.302"));
    assert_mentions(&message, &["link3", "mass_kg", "-356.302", "positive"]);
}

#[test]
fn nan_in_centre_of_mass_is_refused() {
    let message = error_of(&with(
        "com_mm = [0.0, -344.49, -14.39]",
        "com_mm = [0.0, nan, -14.39]",
    ));
    assert_mentions(&message, &["link4", "com_mm", "finite"]);
}

#[test]
fn inertia_that_is_not_positive_definite_is_refused() {
    let message = error_of(&with(
        "inertia_kg_mm2 = [465398.004,",
        "inertia_kg_mm2 = [-465398.004,",
    ));
    assert_mentions(&message, &["link5", "inertia_kg_mm2", "positive definite"]);
}

#[test]
fn inertia_violating_the_triangle_inequality_is_refused() {
    // Principal moments 3e7, 1e6, 1e6 kg mm^2: positive definite, but no body has them.
    let message = error_of(&with(
        "inertia_kg_mm2 = [305737.658, 512275.019, 383507.486, -92.536, -36.246, -41461.026]",
        "inertia_kg_mm2 = [30000000.0, 1000000.0, 1000000.0, 0.0, 0.0, 0.0]",
    ));
    assert_mentions(
        &message,
        &["link6", "inertia_kg_mm2", "triangle inequality"],
    );
}

#[test]
fn negative_joint_damping_is_refused() {
    let message = error_of(&with(
        "theta_offset_deg = 0.0\nmass_kg = 55.235",
        "theta_offset_deg = 0.0\ndamping_nms_per_rad = -1.0\nmass_kg = 55.235",
    ));
    assert_mentions(&message, &["link5", "damping_nms_per_rad", "-1"]);
}

#[test]
fn unknown_inertia_convention_is_refused() {
    let message = error_of(&with(
        "inertia_products = \"tensor_element\"",
        "inertia_products = \"tensor\"",
    ));
    assert_mentions(&message, &["bad.toml", "tensor"]);
}

#[test]
fn product_integral_reading_negates_the_products() {
    let tensor = robot_file::parse(MODEL, "a").unwrap().robot;
    let integral = robot_file::parse(
        &with(
            "inertia_products = \"tensor_element\"",
            "inertia_products = \"product_integral\"",
        ),
        "b",
    )
    .unwrap()
    .robot;
    // Link 1's inertia in its joint frame differs only through the products' sign: the
    // diagonal of the DH-frame tensor is unchanged, so the traces agree.
    let (a, b) = (
        &tensor.bodies[0].inertia.inertia_about_com,
        &integral.bodies[0].inertia.inertia_about_com,
    );
    assert!((a.trace() - b.trace()).abs() < 1e-12 * a.trace());
    assert!((a - b).abs().max() > 1.0, "the products must change");
}

#[test]
fn binary_reports_a_bad_file_without_panicking() {
    let dir = std::env::temp_dir().join(format!("millsim-validation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, with("mass_kg = 268.237", "mass_kg = -1.0")).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(["emit", "--model"])
        .arg(&bad)
        .arg("--out-dir")
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "a bad model must fail");
    assert!(!stderr.contains("panicked"), "no panic trace: {stderr}");
    assert_mentions(&stderr, &["bad.toml", "link4", "mass_kg", "-1"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

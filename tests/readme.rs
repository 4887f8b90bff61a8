//! The README's table of readings stays in step with the model file: every `[[reading]]`
//! cell of `models/table1_robot.toml` has a row.

use millsim::model::robot_file;
use std::path::Path;

#[test]
fn readme_lists_every_reading_of_the_model_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let file = robot_file::load(&root.join("models/table1_robot.toml")).unwrap();
    assert!(
        file.readings.len() >= 5,
        "the model file records its readings"
    );
    for reading in &file.readings {
        assert!(
            readme.contains(&format!("| {} |", reading.cell)),
            "README.md has no row for the reading '{}'",
            reading.cell
        );
    }
}

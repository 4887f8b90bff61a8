//! The README is the front door and stays in step with what it points at: its test command is
//! the one `.ci/run` runs, it stays short (at most 200 lines), every page it links exists, and
//! the readings table in `docs/conventions.md` has a row for every `[[reading]]` of the model
//! file.

use millsim::model::robot_file;
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(relative: &str) -> String {
    std::fs::read_to_string(root().join(relative)).unwrap()
}

/// The `sh` code blocks of a Markdown text, in order.
fn shell_blocks(text: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        match (&mut current, line.trim()) {
            (None, "```sh") => current = Some(String::new()),
            (Some(block), "```") => {
                blocks.push(block.trim().to_string());
                current = None;
            }
            (Some(block), _) => {
                block.push_str(line);
                block.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

#[test]
fn the_readmes_two_commands_are_the_main_job_and_the_ci_test_command() {
    let readme = read("README.md");
    let blocks = shell_blocks(&readme);
    assert_eq!(blocks.len(), 2, "two commands: {blocks:?}");
    assert_eq!(
        blocks[0],
        "python/setup.sh && cargo run --release -- compare"
    );
    let ci = read(".ci/run");
    assert!(
        ci.lines().any(|l| l.trim() == blocks[1]),
        ".ci/run does not run the README's test command `{}`",
        blocks[1]
    );
    assert!(blocks[1].starts_with("python/setup.sh --test && cargo test --release"));
}

#[test]
fn the_readme_is_short_and_its_links_exist() {
    let readme = read("README.md");
    let lines = readme.lines().count();
    assert!(lines <= 200, "README.md has {lines} lines (at most 200)");
    let mut links = 0;
    for part in readme.split("](").skip(1) {
        let target = part.split(')').next().unwrap_or_default();
        if target.starts_with("http") {
            continue;
        }
        assert!(
            root().join(target).exists(),
            "README links {target}, which is missing"
        );
        links += 1;
    }
    assert!(links >= 5, "the README points to the docs ({links} links)");
}

#[test]
fn the_conventions_page_lists_every_reading_of_the_model_file() {
    let conventions = read("docs/conventions.md");
    let file = robot_file::load(&root().join("models/table1_robot.toml")).unwrap();
    assert!(
        file.readings.len() >= 5,
        "the model file records its readings"
    );
    for reading in &file.readings {
        assert!(
            conventions.contains(&format!("| {} |", reading.cell)),
            "docs/conventions.md has no row for the reading '{}'",
            reading.cell
        );
    }
}

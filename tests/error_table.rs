//! The error table of docs/errors.md ("The command line") as it stands: every command run
//! from an empty directory gives exactly the documented first line of stderr and exit code,
//! and no raw MuJoCo `WARNING:` line (millsim reports what MuJoCo raised itself).

use crate::common::scratch;
use std::path::Path;
use std::process::Command;

/// (command, first line, exit code) of every row of the section `heading`.
fn rows(heading: &str) -> Vec<(String, String, i32)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("docs/errors.md")).unwrap();
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with(heading))
        .unwrap_or_else(|| panic!("docs/errors.md has no section '{heading}'"));
    let code = |cell: &str| cell.trim().trim_matches('`').trim().to_string();
    section
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| what you did"))
        .map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").collect();
            assert_eq!(cells.len(), 4, "a row of four cells: {line}");
            let exit = cells[3].trim().parse().expect("an exit code");
            (code(cells[1]), code(cells[2]), exit)
        })
        .collect()
}

#[test]
fn every_documented_refusal_is_the_first_line_the_command_gives() {
    let table = rows("The command line");
    assert!(table.len() >= 12, "{} rows", table.len());
    let checkout = env!("CARGO_MANIFEST_DIR");
    let mut wrong = Vec::new();
    for (k, (command, first_line, exit)) in table.iter().enumerate() {
        let dir = scratch("error-table", &k.to_string());
        let args: Vec<&str> = command.split_whitespace().collect();
        assert_eq!(args[0], "millsim", "{command}");
        let done = Command::new(env!("CARGO_BIN_EXE_millsim"))
            .args(&args[1..])
            .current_dir(&dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&done.stderr);
        let expected = first_line.replace("{checkout}", checkout);
        let got = stderr.lines().next().unwrap_or_default();
        if got != expected || done.status.code() != Some(*exit) {
            wrong.push(format!(
                "`{command}`: exit {:?} (documented {exit})\n  got      {got}\n  expected {expected}",
                done.status.code()
            ));
        }
        if let Some(raw) = stderr.lines().find(|l| l.starts_with("WARNING:")) {
            wrong.push(format!("`{command}`: MuJoCo's raw warning: {raw}"));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

//! Peak memory does not grow with the length of a run: the lockstep loop (direct bridge,
//! IDPD-HC, metrics and the MCAP log) run for N and for 10 N steps, each in its own process
//! (`millsim bench --rss-probe`), and their peak resident sets (`VmHWM`) compared.
//!
//! Needs the project venv (`python/setup.sh`).
//!
//! Bound: 10 %. Both processes hold the same fixed part (CPython, numpy, MuJoCo, the model,
//! the log writer's bounded pool, ~60 MiB); what a longer run may add is the planned path
//! (200 table nodes per simulated second, a few kB per second) and nothing per step. A per-step
//! leak of even 100 bytes would add 18 MB over the 180000 extra steps, well over the bound.

use std::path::PathBuf;
use std::process::Command;

fn peak_rss_kib(steps: usize) -> u64 {
    let dir: PathBuf = std::env::temp_dir().join(format!(
        "millsim-bench-memory-{}-{steps}",
        std::process::id()
    ));
    let output = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args([
            "bench",
            "--rss-probe",
            "--steps",
            &steps.to_string(),
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
        .lines()
        .find_map(|line| line.strip_prefix("vmhwm_kib")?.trim().parse().ok())
        .unwrap_or_else(|| panic!("no vmhwm_kib line in: {stdout}"))
}

#[test]
fn a_ten_times_longer_run_needs_no_more_memory() {
    let short = peak_rss_kib(20_000);
    let long = peak_rss_kib(200_000);
    assert!(
        long as f64 <= 1.10 * short as f64,
        "peak RSS {short} KiB for 20000 steps, {long} KiB for 200000"
    );
}

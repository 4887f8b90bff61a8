//! Runs that share an output directory, and files that are never left half written: a second
//! run on a directory in use is refused naming the first (whose log stays whole), a finished
//! command leaves no temporary file, and a write that fails (the file size limit here; a full
//! disk when a small file system is given) names the log and keeps its complete part readable.

use crate::common::{millsim, scratch, text};

use millsim::log::{read_log, schema};
use millsim::output::LOCK_FILE;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A `millsim` child that is resumed and killed if the test ends without waiting for it, so
/// that a failing test leaves no stopped process behind.
struct Running(Option<Child>);

impl Running {
    fn signal(&self, signal: libc::c_int) {
        if let Some(child) = &self.0 {
            // SAFETY: kill(2) on our own child's PID; no memory is involved.
            assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
        }
    }

    fn wait(mut self) -> Output {
        let child = self.0.take().expect("waited once");
        child.wait_with_output().unwrap()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            // SAFETY: as in `signal`; the child is not reaped yet, so the PID is still its.
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGCONT) };
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The names in `dir`, sorted (hidden ones included).
fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Names that say a file was left half done (or a lock left held).
fn leftovers(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.contains(".tmp-") || n.contains(".incomplete-") || n == LOCK_FILE)
        .collect()
}

/// Waits until `dir`'s lock file names `child` (it holds the directory), 120 s at most.
fn wait_for_lock(child: &mut Child, dir: &Path) {
    let record = format!("pid = {}", child.id());
    let deadline = Instant::now() + Duration::from_secs(120);
    while !std::fs::read_to_string(dir.join(LOCK_FILE)).is_ok_and(|t| t.contains(&record)) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the first run ended before it was seen holding {}",
            dir.display()
        );
        assert!(
            Instant::now() < deadline,
            "the first run never took the lock"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A 2 s `millsim run` into `out`, seen holding it, then stopped (SIGSTOP) so that it keeps
/// holding it however fast the machine is; its PID.
fn stopped_holder(out: &Path) -> (Running, u32) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(run_args(out))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_lock(&mut child, out);
    let pid = child.id();
    let holder = Running(Some(child));
    holder.signal(libc::SIGSTOP);
    (holder, pid)
}

fn run_args(out: &Path) -> Vec<String> {
    ["run", "--controller", "idpd", "--duration", "2", "--out"]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
}

#[test]
fn a_second_run_on_a_directory_in_use_is_refused_naming_the_first() {
    let dir = scratch("output", "busy");
    let out = dir.join("out");
    // Stopped while it holds the directory, so that the second run meets it there however
    // fast the machine is (a 2 s run takes a fraction of a second of wall time).
    let (first, first_pid) = stopped_holder(&out);
    let args = run_args(&out);
    let second = millsim(&args.iter().map(String::as_str).collect::<Vec<_>>());
    first.signal(libc::SIGCONT);

    let message = text(&second);
    assert_eq!(second.status.code(), Some(1), "{message}");
    for part in [
        &format!("PID {first_pid}"),
        &out.display().to_string(),
        "--controller idpd --duration 2",
        "Wait for it to end",
        "another directory (--out)",
    ] {
        assert!(message.contains(part), "no '{part}' in: {message}");
    }
    assert!(!message.contains("wrote"), "{message}");

    let first = first.wait();
    assert!(first.status.success(), "{}", text(&first));
    let log = read_log(&out.join("idpd.mcap")).unwrap();
    assert_eq!(log.steps(), 20_000);
    assert_eq!(log.outcome().unwrap().outcome, "completed");
    assert_eq!(
        names(&out),
        [
            ".millsim-outputs",
            "idpd.mcap",
            "metrics.json",
            "table1_milling_robot.urdf",
            "table1_milling_robot.xml"
        ],
        "the lock file is removed, no temporary is left"
    );
    // Free again: a third run goes through.
    let third = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(third.status.success(), "{}", text(&third));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_and_report_leave_no_temporary_file() {
    let dir = scratch("output", "clean");
    let out = dir.to_str().unwrap();
    let compare = millsim(&[
        "compare",
        "--duration",
        "0.05",
        "--transient",
        "0.02",
        "--out",
        out,
    ]);
    assert!(compare.status.success(), "{}", text(&compare));
    let report = millsim(&[
        "report",
        dir.join("idpd.mcap").to_str().unwrap(),
        "--json",
        dir.join("report.json").to_str().unwrap(),
    ]);
    assert!(report.status.success(), "{}", text(&report));
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    for name in [
        "idpd.mcap",
        "idpd-hc.mcap",
        "metrics.json",
        "fig7_joint_errors.png",
        "report.json",
    ] {
        assert!(dir.join(name).is_file(), "no {name}: {:?}", names(&dir));
    }
    // The plot is a whole PNG (drawn in memory, written through a temporary name).
    let png = std::fs::read(dir.join("fig7_joint_errors.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The `/step` log times of an MCAP file read linearly; fails on any unreadable record.
fn step_times(path: &Path) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == schema::STEP)
        .map(|m| m.log_time)
        .collect()
}

/// What a run whose log cannot be written whole must leave: exit 1 naming the cut file and
/// `cause`, the file ending after its complete chunks (all of it readable, steps 0 to the
/// number the message gives, without a gap), no final log, no metrics, no temporary file.
fn check_cut_run(run: &Output, out: &Path, cause: &[&str]) {
    let message = text(run);
    assert_eq!(run.status.code(), Some(1), "{message}");
    let cut: Vec<PathBuf> = names(out)
        .iter()
        .filter(|n| n.starts_with("idpd.mcap.incomplete-"))
        .map(|n| out.join(n))
        .collect();
    assert_eq!(cut.len(), 1, "{:?}", names(out));
    for part in cause.iter().copied().chain([
        cut[0].to_str().unwrap(),
        "cut after its last complete chunk",
    ]) {
        assert!(message.contains(part), "no '{part}' in: {message}");
    }
    let last: u64 = message
        .split("holds steps 0 to ")
        .nth(1)
        .and_then(|rest| rest.split(';').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step count in: {message}"));
    let times = step_times(&cut[0]);
    assert_eq!(times.len() as u64, last + 1);
    assert!(times.len() > 1000, "{} steps", times.len());
    // Simulated time in ns: steps of 0.1 ms (MuJoCo's summed time rounds to the ns).
    assert!(times
        .iter()
        .enumerate()
        .all(|(k, t)| t.abs_diff(k as u64 * 100_000) <= 1));
    let message = read_log(&cut[0]).unwrap_err().to_string();
    assert!(message.contains("no summary"), "{message}");
    assert!(!out.join("idpd.mcap").exists());
    assert!(!out.join("metrics.json").exists());
    assert!(
        !names(out).iter().any(|n| n.contains(".tmp-")),
        "{:?}",
        names(out)
    );
}

#[test]
fn a_file_size_limit_stops_the_run_naming_the_log_and_keeps_its_complete_chunks() {
    // RLIMIT_FSIZE makes a write past it fail with EFBIG, as a full disk fails one with ENOSPC;
    // millsim ignores SIGXFSZ, which would kill it otherwise (the test checks the exit code).
    const LIMIT: libc::rlim_t = 3 << 20;
    let dir = scratch("output", "limit");
    let out = dir.join("out");
    let mut command = Command::new(env!("CARGO_BIN_EXE_millsim"));
    command.args([
        "run",
        "--controller",
        "idpd",
        "--duration",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    // SAFETY: setrlimit is async-signal-safe, as a pre_exec closure must be.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: LIMIT,
                rlim_max: LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let run = command.output().unwrap();
    check_cut_run(&run, &out, &["File too large", "ulimit -f"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
#[ignore = "needs MILLSIM_TEST_SMALL_FS: a directory on a file system of 2-4 MiB (a tmpfs)"]
fn a_full_disk_stops_the_run_naming_the_log_and_keeps_its_complete_chunks() {
    // For example, as root: mount -t tmpfs -o size=2m tmpfs /mnt/small.
    let small = std::env::var_os("MILLSIM_TEST_SMALL_FS")
        .map(PathBuf::from)
        .expect("MILLSIM_TEST_SMALL_FS names a directory on a small file system");
    let out = small.join(format!("millsim-full-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    check_cut_run(&run, &out, &["No space left on device", "the disk is full"]);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_log_path_that_cannot_be_a_file_is_refused_before_the_run_and_nothing_lands_beside_it() {
    let dir = scratch("output", "log-path");
    let out = dir.join("out");
    let existing = dir.join("logs");
    std::fs::create_dir_all(&existing).unwrap();
    let slash = format!("{}/", existing.display());
    let missing = dir.join("no/such/dir/run.mcap");
    let cases: [(&str, String, &str); 3] = [
        (
            "a directory",
            existing.display().to_string(),
            "it is a directory; give a file name in it",
        ),
        ("a trailing slash", slash, "it is a directory"),
        (
            "a missing parent",
            missing.display().to_string(),
            "does not exist; create it first",
        ),
    ];
    for (what, log, expected) in cases {
        let run = millsim(&[
            "run",
            "--duration",
            "0.2",
            "--log",
            &log,
            "--out",
            out.to_str().unwrap(),
        ]);
        let said = text(&run);
        assert_eq!(run.status.code(), Some(1), "{what}: {said}");
        assert!(said.contains(expected), "{what}: {said}");
        assert!(said.contains("--log"), "{what}: {said}");
        // Nothing written beside the path given, nor a metrics file of a run that never ran.
        let beside: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".incomplete-") || n.contains(".tmp-"))
            .collect();
        assert!(beside.is_empty(), "{what}: {beside:?}");
        // Refused before the run: no run wrote its metrics or started a log in `out`.
        assert!(!out.join("metrics.json").exists(), "{what}");
        let in_out: Vec<String> = std::fs::read_dir(&out)
            .map(|d| {
                d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(".mcap"))
                    .collect()
            })
            .unwrap_or_default();
        assert!(in_out.is_empty(), "{what}: {in_out:?}");
        assert!(
            !dir.join("no").exists(),
            "{what}: the missing parent was created"
        );
    }
}

/// An output directory holds the files of one job: `run` after `compare` into the same
/// directory replaces compare's logs, plot and metrics, says so, and leaves the user's own
/// files alone; `compare --no-log` writes no log and no plot.
#[test]
fn a_job_replaces_the_previous_jobs_files_and_keeps_the_users() {
    let dir = scratch("outputs", "one-job");
    let out = dir.to_str().unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let compare = millsim(&[
        "compare",
        "--duration",
        "0.05",
        "--transient",
        "0.01",
        "--out",
        out,
    ]);
    assert!(compare.status.success(), "{}", text(&compare));
    for file in [
        "idpd.mcap",
        "idpd-hc.mcap",
        "fig7_joint_errors.png",
        "metrics.json",
    ] {
        assert!(dir.join(file).exists(), "compare wrote no {file}");
    }
    let run = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        "0.05",
        "--transient",
        "0.01",
        "--no-log",
        "--out",
        out,
    ]);
    assert!(run.status.success(), "{}", text(&run));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("replaced the previous job's") && stderr.contains("idpd-hc.mcap"),
        "{stderr}"
    );
    let left = names(&dir);
    for gone in ["idpd.mcap", "idpd-hc.mcap", "fig7_joint_errors.png"] {
        assert!(
            !left.contains(&gone.to_string()),
            "{gone} is still there: {left:?}"
        );
    }
    assert!(left.contains(&"notes.txt".to_string()), "{left:?}");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    let runs: Vec<&String> = metrics["runs"].as_object().unwrap().keys().collect();
    assert_eq!(runs, ["idpd"], "metrics.json is the run's");

    let quiet = millsim(&[
        "compare",
        "--no-log",
        "--duration",
        "0.05",
        "--transient",
        "0.01",
        "--out",
        out,
    ]);
    assert!(quiet.status.success(), "{}", text(&quiet));
    let left = names(&dir);
    assert!(
        !left
            .iter()
            .any(|n| n.ends_with(".mcap") || n.ends_with(".png")),
        "{left:?}"
    );
    assert!(left.contains(&"metrics.json".to_string()));
}

/// A path that is not a regular file (a FIFO, a symbolic link, a device) is never replaced
/// by an output: every write ends in a rename over the name, which would turn `/dev/null`
/// into a plain file. Refused before anything runs, for the log and for single-file outputs.
#[test]
fn outputs_never_replace_a_fifo_a_link_or_a_device() {
    use std::os::unix::fs::FileTypeExt;
    let dir = scratch("output", "special");
    let fifo = dir.join("pipe.mcap");
    let c_path = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo has no other precondition.
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o644) }, 0);
    let target = dir.join("real.csv");
    std::fs::write(&target, "the user's").unwrap();
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    // A character device of our own (as /dev/null, 1:3) where the test may make one (root).
    let device = dir.join("null");
    let c_device = std::ffi::CString::new(device.to_str().unwrap()).unwrap();
    // SAFETY: as above; mknod fails harmlessly without the privilege.
    let have_device = unsafe {
        libc::mknod(
            c_device.as_ptr(),
            libc::S_IFCHR | 0o666,
            libc::makedev(1, 3),
        )
    } == 0;
    let out = dir.join("out");
    let mut cases: Vec<(Vec<String>, &Path, &str)> = vec![
        (
            [
                "run",
                "--duration",
                "0.2",
                "--out",
                out.to_str().unwrap(),
                "--log",
            ]
            .iter()
            .map(|s| s.to_string())
            .chain([fifo.display().to_string()])
            .collect(),
            &fifo,
            "it is a FIFO",
        ),
        (
            vec!["forces".into(), "--csv".into(), link.display().to_string()],
            &link,
            "it is a symbolic link to",
        ),
    ];
    if have_device {
        cases.push((
            vec!["path".into(), "--csv".into(), device.display().to_string()],
            &device,
            "it is a character device",
        ));
    }
    for (args, path, expected) in &cases {
        let run = millsim(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let said = text(&run);
        assert_eq!(run.status.code(), Some(1), "{args:?}: {said}");
        assert!(said.contains(expected), "{args:?}: {said}");
        assert!(
            said.contains("regular file") || said.contains("points to"),
            "{said}"
        );
        assert!(!said.contains("wrote"), "{args:?}: {said}");
        let kind = path.symlink_metadata().unwrap().file_type();
        assert!(
            !kind.is_file(),
            "{}: replaced by a plain file",
            path.display()
        );
    }
    assert!(fifo.symlink_metadata().unwrap().file_type().is_fifo());
    assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "the user's");
    if have_device {
        assert!(device
            .symlink_metadata()
            .unwrap()
            .file_type()
            .is_char_device());
    }
    assert!(!out.join("metrics.json").exists(), "the run ran");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--log` or `--plot` naming a file the job writes for something else is refused before
/// the run: the later write would replace the earlier (a log renamed over by metrics.json).
#[test]
fn a_log_or_plot_on_another_output_of_the_job_is_refused() {
    let dir = scratch("output", "collide");
    let out = dir.join("out");
    std::fs::create_dir(&out).unwrap();
    let o = out.to_str().unwrap();
    let in_out = |name: &str| out.join(name).display().to_string();
    let cases: [(Vec<String>, &str); 4] = [
        (
            vec!["run".into(), "--log".into(), in_out("metrics.json")],
            "--log",
        ),
        // The same file spelled through `..`.
        (
            vec![
                "run".into(),
                "--log".into(),
                format!("{o}/../out/metrics.json"),
            ],
            "--log",
        ),
        (
            vec!["compare".into(), "--plot".into(), in_out("idpd.mcap")],
            "--plot",
        ),
        (
            vec![
                "run".into(),
                "--log".into(),
                in_out("table1_milling_robot.xml"),
            ],
            "--log",
        ),
    ];
    for (head, flag) in cases {
        let args: Vec<String> = head
            .into_iter()
            .chain(["--duration", "0.2", "--out", o].map(String::from))
            .collect();
        let run = millsim(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let said = text(&run);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {said}");
        assert!(
            said.contains(&format!("give {flag} another file name")),
            "{args:?}: {said}"
        );
        assert!(said.contains("this job"), "{said}");
        assert!(!said.contains("wrote"), "{args:?}: {said}");
        assert!(!out.join("metrics.json").exists(), "{args:?}: the run ran");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A scenario's or a sweep's name is the default output directory `logs/<name>`: a name
/// that would leave `logs/` (absolute, `..`, a path) or be `logs/` itself is refused.
#[test]
fn a_name_that_leaves_the_logs_directory_is_refused() {
    let dir = scratch("output", "names");
    let escape = dir.join("escaped");
    for name in [escape.display().to_string(), "../../x".into(), "".into()] {
        let setting = format!("scenario.name={}", toml_string(&name));
        let run = millsim(&["run", "--duration", "0.2", "--set", &setting]);
        let said = text(&run);
        assert_eq!(run.status.code(), Some(1), "{name:?}: {said}");
        assert!(said.contains("`scenario.name`"), "{said}");
        assert!(said.contains("logs/<name>"), "{said}");
    }
    let spec = dir.join("sweep.toml");
    std::fs::write(
        &spec,
        format!(
            "[sweep]\nname = {}\n[grid]\n\"timing.duration_s\" = [0.2]\n",
            toml_string(&format!("../../../../{}", escape.display()))
        ),
    )
    .unwrap();
    let run = millsim(&["sweep", spec.to_str().unwrap()]);
    let said = text(&run);
    assert_eq!(run.status.code(), Some(1), "{said}");
    assert!(said.contains("`sweep.name`"), "{said}");
    assert!(!escape.exists(), "written outside logs/");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn toml_string(text: &str) -> String {
    toml::Value::String(text.into()).to_string()
}

/// Commands whose outputs are single files (`forces --csv`, `path --csv`, `diff --json`,
/// `lobes --json`, `crosscheck --json`) take their directory's lock as `run` does: a
/// directory another millsim holds is refused naming it, and nothing is written there.
#[test]
fn single_file_outputs_respect_a_directory_in_use() {
    let dir = scratch("output", "single-files");
    let held = millsim::output::DirLock::acquire(&dir, "--out").unwrap();
    let file = |name: &str| dir.join(name).display().to_string();
    let commands: [Vec<String>; 4] = [
        vec!["forces".into(), "--csv".into(), file("forces.csv")],
        vec!["path".into(), "--csv".into(), file("path.csv")],
        vec![
            "lobes".into(),
            "--mode".into(),
            "feed:922:0.011:1.340e6".into(),
            "--teeth".into(),
            "2".into(),
            "--kt".into(),
            "6e8".into(),
            "--kn".into(),
            "2e8".into(),
            "--radial-immersion".into(),
            "0.05".into(),
            "--rpm-range".into(),
            "5000:6000:500".into(),
            "--method".into(),
            "zoa".into(),
            "--json".into(),
            file("lobes.json"),
        ],
        vec![
            "crosscheck".into(),
            "--json".into(),
            file("crosscheck.json"),
        ],
    ];
    for args in &commands {
        let run = millsim(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let said = text(&run);
        assert_eq!(run.status.code(), Some(1), "{args:?}: {said}");
        assert!(
            said.contains("is in use by millsim PID"),
            "{args:?}: {said}"
        );
        assert!(!said.contains("wrote"), "{args:?}: {said}");
    }
    drop(held);
    assert_eq!(
        names(&dir),
        Vec::<String>::new(),
        "written into a held directory"
    );
    let run = millsim(&["forces", "--csv", &file("forces.csv")]);
    assert!(run.status.success(), "{}", text(&run));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A run refused before it starts leaves the previous job's files in `--out` alone: the
/// checks that can refuse it (a busy log directory, a missing Python environment) come
/// before the directory is claimed, which replaces those files.
#[test]
fn a_run_refused_before_it_starts_keeps_the_previous_jobs_files() {
    let dir = scratch("output", "refused-keeps");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let first = millsim(&["run", "--duration", "0.2", "--no-log", "--out", o]);
    assert!(first.status.success(), "{}", text(&first));
    let before = std::fs::read(out.join("metrics.json")).unwrap();
    // No Python environment.
    let no_venv = Command::new(env!("CARGO_BIN_EXE_millsim"))
        .args(["run", "--duration", "0.2", "--no-log", "--out", o])
        .env("MILLSIM_VENV", dir.join("no-venv"))
        .output()
        .unwrap();
    assert_eq!(no_venv.status.code(), Some(1), "{}", text(&no_venv));
    assert!(
        text(&no_venv).contains("no Python venv"),
        "{}",
        text(&no_venv)
    );
    // A log directory another millsim holds.
    let busy = dir.join("busy");
    std::fs::create_dir(&busy).unwrap();
    let held = millsim::output::DirLock::acquire(&busy, "--out").unwrap();
    let log = busy.join("run.mcap");
    let busy_log = millsim(&[
        "run",
        "--duration",
        "0.2",
        "--out",
        o,
        "--log",
        log.to_str().unwrap(),
    ]);
    assert_eq!(busy_log.status.code(), Some(1), "{}", text(&busy_log));
    assert!(
        text(&busy_log).contains("is in use by"),
        "{}",
        text(&busy_log)
    );
    drop(held);
    assert_eq!(std::fs::read(out.join("metrics.json")).unwrap(), before);
    assert!(out.join("table1_milling_robot.xml").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A job's or a sweep's output directory holds its subdirectories too (a sweep's points):
/// another command writing below it is refused naming the holder. A directory held only for
/// the files written in it (a `--csv` in /tmp) does not hold what is below it.
#[test]
fn a_directory_inside_a_running_job_is_refused() {
    let dir = scratch("output", "inside-job");
    let job = dir.join("job");
    let (holder, holder_pid) = stopped_holder(&job);
    let inside = job.join("points/p1");
    std::fs::create_dir_all(&inside).unwrap();
    let csv = inside.join("forces.csv");
    let mut said_all = Vec::new();
    for args in [
        vec![
            "run",
            "--duration",
            "0.2",
            "--no-log",
            "--out",
            inside.to_str().unwrap(),
        ],
        vec!["forces", "--csv", csv.to_str().unwrap()],
    ] {
        let run = millsim(&args);
        said_all.push((args.clone(), run.status.code(), text(&run)));
    }
    holder.signal(libc::SIGCONT);
    for (args, code, said) in &said_all {
        assert_eq!(*code, Some(1), "{args:?}: {said}");
        assert!(
            said.contains(&format!(
                "{} is in use by millsim PID {holder_pid}",
                job.display()
            )),
            "{args:?}: {said}"
        );
    }
    assert_eq!(
        names(&inside),
        Vec::<String>::new(),
        "written inside the job"
    );
    let finished = holder.wait();
    assert!(finished.status.success(), "{}", text(&finished));
    // Held for its own files only: what is below it is free.
    let files_only = millsim::output::DirLock::acquire(&dir, "--csv").unwrap();
    let run = millsim(&[
        "run",
        "--duration",
        "0.2",
        "--no-log",
        "--out",
        inside.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    drop(files_only);
    std::fs::remove_dir_all(&dir).unwrap();
}

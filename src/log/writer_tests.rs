//! Tests of the MCAP writer (`super`): files finished and cut, chunks, decimation, the
//! crash-safe end.

use super::*;
use crate::emit::Scene;
use crate::log::options::WriterTuning;
use crate::model::robot_file;
use nalgebra::{Isometry3, Vector3};

thread_local! {
    /// The "disk" the logs this thread creates are written to takes this many bytes
    /// (see [`LogFile`]).
    pub(in crate::log) static DISK_CAPACITY: std::cell::Cell<u64> =
        const { std::cell::Cell::new(u64::MAX) };
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("millsim-writer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_finished_log_is_renamed_into_place() {
    let dir = scratch("finished");
    let mut encoder = Encoder::create(settings(dir.join("run.mcap"))).unwrap();
    let incomplete = encoder.path.clone();
    assert!(incomplete.exists() && !dir.join("run.mcap").exists());
    for k in 0..100 {
        encoder.write_step(&sample(k)).unwrap();
    }
    // As `write_all` ends a log: a finished log holds /run/status (readers check).
    encoder
        .write_end(&RunEnd {
            outcome: "completed".into(),
            ..RunEnd::default()
        })
        .unwrap();
    encoder.writer.finish().unwrap();
    let written = encoder.publish(0.0).unwrap();
    assert_eq!(written.path, dir.join("run.mcap"));
    assert!(!incomplete.exists());
    let log = crate::log::read_log(&written.path).unwrap();
    assert_eq!(log.steps(), 100);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_full_disk_cuts_the_log_back_to_its_complete_chunks_and_ends_it() {
    let dir = scratch("full");
    // About three 1 MiB chunks (lz4 keeps ~90% of these bytes) and a torn fourth.
    let capacity = 3 << 20;
    DISK_CAPACITY.with(|c| c.set(capacity));
    let created = Encoder::create(settings(dir.join("full.mcap")));
    DISK_CAPACITY.with(|c| c.set(u64::MAX));
    let mut encoder = created.unwrap();
    let path = encoder.path.clone();
    let error = (0..20_000)
        .find_map(|k| encoder.write_step(&sample(k)).err())
        .expect("the disk fills up");
    let error = encoder.cut(error);
    let message = error.to_string();
    for part in [
        &path.display().to_string(),
        "No space left on device",
        "the disk is full",
        "steps 0 to",
    ] {
        assert!(message.contains(part), "no '{part}' in: {message}");
    }
    let LogError::Cut {
        steps_kept,
        not_ended: None,
        ..
    } = error
    else {
        panic!("not a cut log that was ended: {error:?}");
    };
    assert!(steps_kept > 1000, "{steps_kept} steps kept");

    // The file is a whole MCAP file without a summary: a linear read goes through every
    // record to the footer without an error, and holds exactly the steps said.
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() as u64 <= capacity);
    assert!(mcap::Summary::read(&bytes).unwrap().is_none());
    let mut step_times = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        if message.channel.topic == schema::STEP {
            step_times.push(message.log_time);
        }
    }
    assert_eq!(step_times.len() as u64, steps_kept);
    for (k, t) in step_times.iter().enumerate() {
        assert_eq!(*t, log_time_ns(k as f64 * 1e-4), "step {k}");
    }
    assert!(!dir.join("full.mcap").exists(), "never at the final name");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn settings(path: PathBuf) -> LogSettings {
    let root = Path::new(env!("MILLSIM_SOURCE_DIR"));
    let file = robot_file::load(&root.join("models/table1_robot.toml")).unwrap();
    LogSettings {
        path,
        model: file.robot,
        scene: Scene::default(),
        tool_path: Vec::new(),
        plant_dt_s: 1e-4,
        planned_steps: 20_000,
        metadata: BTreeMap::new(),
        attachments: Vec::new(),
        compression: std::env::var("MILLSIM_BENCH_COMPRESSION")
            .ok()
            .and_then(|name| LogCompression::from_name(&name))
            .unwrap_or_default(),
        every: 1,
        fields: LogFields::Full,
        tuning: WriterTuning::default(),
    }
}

fn sample(k: usize) -> StepSample {
    let mut s = StepSample::new(6);
    let t = k as f64 * 1e-4;
    s.step = k as u64;
    s.time = t;
    for (i, x) in s.joints.iter_mut().enumerate() {
        *x = (t * 815.0 + i as f64).sin() * 123.456;
    }
    s.wrench_estimate = [Vector3::new(t, 2.0 * t, 3.0), Vector3::new(0.1, t, 0.3)];
    s.true_wrench = s.wrench_estimate;
    s.spindle_angle = 203.8 * t;
    s
}

/// Steps back from a log (`MILLSIM_BENCH_LOG`), to time the writer on real numbers.
fn samples_from_log(path: &Path) -> Vec<StepSample> {
    let log = crate::log::read_log(path).unwrap();
    let v = |p: &Option<proto::Vector3>| {
        let p = p.unwrap();
        Vector3::new(p.x, p.y, p.z)
    };
    let iso = |p: &Option<proto::Pose>| {
        let p = p.unwrap();
        let q = p.orientation.unwrap();
        Isometry3::from_parts(
            v(&p.position).into(),
            nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
        )
    };
    (0..log.steps())
        .map(|k| {
            let (j, r, c, u, t) = (
                &log.joints[k],
                &log.reference[k],
                &log.control[k],
                &log.cutting[k],
                &log.tool[k],
            );
            let mut s = StepSample::new(j.position.len());
            s.step = k as u64;
            s.time = log.time[k];
            s.joints = [
                &j.position,
                &j.velocity,
                &j.acceleration,
                &r.position,
                &r.velocity,
                &r.acceleration,
                &c.torque,
                &c.load_estimate,
                &u.load,
            ]
            .into_iter()
            .flatten()
            .copied()
            .collect();
            let w = c.wrench_estimate_base.unwrap();
            s.wrench_estimate = [v(&w.force), v(&w.moment)];
            let w = u.wrench_base.unwrap();
            s.true_wrench = [v(&w.force), v(&w.moment)];
            s.reconstructed = c.reconstructed;
            s.reconstruction_rel_error = c.reconstruction_rel_error;
            s.spindle_angle = u.spindle_angle;
            s.tool_actual = iso(&t.actual);
            s.tool_desired = iso(&t.desired);
            s
        })
        .collect()
}

/// Writer-thread cost per step (run with `--ignored --nocapture`), on the steps of the
/// log `MILLSIM_BENCH_LOG` when set, else on synthetic ones, for each writer option:
/// compression (and zstd level), chunk size, fields. The CPU time of this thread (which
/// does all of the writer thread's work here) from the first step to the finished file,
/// per step, the median of `MILLSIM_BENCH_REPEATS` (default 5) passes; bytes per step
/// of the file (the attachments of a real log are not in these files).
#[test]
#[ignore]
fn writer_options() {
    // Figures of an unoptimised build would be wrong by a factor, not noisy.
    assert_eq!(
        env!("MILLSIM_OPT_LEVEL"),
        "3",
        "writer_options measures the writer's CPU, and tests/unit compiles the unit tests \
         at opt-level 0; run it where they are compiled at 3: cargo test --release --lib \
         writer_options -- --ignored --nocapture"
    );
    let dir = std::env::temp_dir().join(format!("millsim-writer-{}", std::process::id()));
    let samples: Vec<StepSample> = match std::env::var_os("MILLSIM_BENCH_LOG") {
        Some(path) => samples_from_log(Path::new(&path)),
        None => (0..20_000).map(sample).collect(),
    };
    let repeats: usize = std::env::var("MILLSIM_BENCH_REPEATS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    let mib = 1u64 << 20;
    let options: Vec<(&str, LogCompression, u32, u64, LogFields)> = vec![
        (
            "lz4, 1 MiB chunks",
            LogCompression::Lz4,
            1,
            mib,
            LogFields::Full,
        ),
        (
            "lz4, 4 MiB chunks",
            LogCompression::Lz4,
            1,
            4 * mib,
            LogFields::Full,
        ),
        (
            "zstd 1, 1 MiB chunks",
            LogCompression::Zstd,
            1,
            mib,
            LogFields::Full,
        ),
        (
            "zstd 1, 4 MiB chunks",
            LogCompression::Zstd,
            1,
            4 * mib,
            LogFields::Full,
        ),
        (
            "zstd 3, 1 MiB chunks",
            LogCompression::Zstd,
            3,
            mib,
            LogFields::Full,
        ),
        (
            "zstd 9, 1 MiB chunks",
            LogCompression::Zstd,
            9,
            mib,
            LogFields::Full,
        ),
        (
            "none, 1 MiB chunks",
            LogCompression::None,
            1,
            mib,
            LogFields::Full,
        ),
        (
            "none, 4 MiB chunks",
            LogCompression::None,
            1,
            4 * mib,
            LogFields::Full,
        ),
        (
            "none, 16 MiB chunks",
            LogCompression::None,
            1,
            16 * mib,
            LogFields::Full,
        ),
        (
            "lean, lz4, 1 MiB chunks",
            LogCompression::Lz4,
            1,
            mib,
            LogFields::Lean,
        ),
        (
            "lean, zstd 1, 1 MiB chunks",
            LogCompression::Zstd,
            1,
            mib,
            LogFields::Lean,
        ),
        (
            "lean, none, 1 MiB chunks",
            LogCompression::None,
            1,
            mib,
            LogFields::Lean,
        ),
        (
            "lean, none, 4 MiB chunks",
            LogCompression::None,
            1,
            4 * mib,
            LogFields::Lean,
        ),
    ];
    println!("{} steps, median of {repeats}", samples.len());
    // A warm-up pass: the first file written otherwise pays for the page cache's and
    // the allocator's first touches.
    {
        let mut encoder = Encoder::create(settings(dir.join("bench.mcap"))).unwrap();
        for s in &samples {
            encoder.write_step(s).unwrap();
        }
        encoder.writer.finish().unwrap();
        encoder.publish(0.0).unwrap();
    }
    println!(
        "{:<28} {:>12} {:>12}",
        "option", "µs CPU/step", "bytes/step"
    );
    for (name, compression, zstd_level, chunk_max_bytes, fields) in options {
        let mut cpu = Vec::new();
        let mut bytes = 0;
        for _ in 0..repeats {
            let mut settings = settings(dir.join("bench.mcap"));
            settings.compression = compression;
            settings.fields = fields;
            settings.tuning = WriterTuning {
                chunk_max_bytes,
                zstd_level,
            };
            let mut encoder = Encoder::create(settings).unwrap();
            let start = crate::bench::thread_cpu_seconds();
            for s in &samples {
                encoder.write_step(s).unwrap();
            }
            encoder.writer.finish().unwrap();
            cpu.push(crate::bench::thread_cpu_seconds() - start);
            bytes = encoder.publish(0.0).unwrap().bytes;
        }
        cpu.sort_by(f64::total_cmp);
        println!(
            "{name:<28} {:>12.3} {:>12.0}",
            1e6 * cpu[cpu.len() / 2] / samples.len() as f64,
            bytes as f64 / samples.len() as f64
        );
    }
    // What encoding alone costs (prost, into one reused buffer): the floor under every
    // option above.
    let mut encoder = Encoder::create(settings(dir.join("bench.mcap"))).unwrap();
    let start = crate::bench::thread_cpu_seconds();
    for s in &samples {
        fill_step(&mut encoder.step_message, s, LogFields::Full);
        Encoder::encode(&mut encoder.buf, &encoder.step_message);
    }
    let encode = crate::bench::thread_cpu_seconds() - start;
    println!(
        "{:<28} {:>12.3}",
        "protobuf encoding only",
        1e6 * encode / samples.len() as f64
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

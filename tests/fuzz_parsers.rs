//! Seeded mutation fuzzing of the parsers a user's files reach: robot files (with the
//! process, tool and path sections read from them), scenarios, `--set` values applied to
//! the paper's scenario, URDFs, G-code part programs (parsed and timed), and MCAP logs as
//! `report` reads them. Each input is a valid
//! seed mutated a few times (a value swapped for a hostile one, lines deleted, duplicated
//! or swapped, a truncation, stray characters; for MCAP, bytes flipped, lengths
//! overwritten, slices cut or repeated). Every parse must return (no panic) and every
//! error must be one non-empty line.
//!
//! The default run tries 2 000 inputs (a smoke test of the generator); the ignored test
//! `fuzz_parsers_at_scale` tries `MILLSIM_FUZZ_INPUTS` (default 110 000) and prints the
//! count per parser and what it found.

use millsim::log::digest::digest_reader;
use millsim::model::{process, robot_file, urdf_import};
use millsim::scenario::overrides::{self, Setting};
use millsim::scenario::Scenario;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

const HOSTILE: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "1e400",
    "18446744073709551616",
    "-9223372036854775809",
    "\"\"",
    "\"x\"",
    "[]",
    "[1.0]",
    "[nan, nan, nan]",
    "[1, 2, 3, 4, 5, 6, 7]",
    "[[1]]",
    "{}",
    "{ a = 1 }",
    "true",
    "1979-05-27",
    "\"\\u0000\"",
    "0x10",
    "[\"a\", 1]",
    "1_000",
    "+1",
    ".5",
    "5.",
    // Strings with line breaks: a message that echoes one must stay one line.
    "\"a\\nb\"",
    "\"\"\"\nx\ny\n\"\"\"",
];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// One mutation of a text, keeping it UTF-8.
fn mutate_text(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    let n = lines.len();
    match rng.random_range(0..8) {
        // A value swapped for a hostile one.
        0..=2 => {
            let k = rng.random_range(0..n);
            if let Some((key, _)) = lines[k].split_once('=') {
                let value = HOSTILE[rng.random_range(0..HOSTILE.len())];
                lines[k] = format!("{key}= {value}");
            }
        }
        3 => {
            lines.remove(rng.random_range(0..n));
        }
        4 => {
            let k = rng.random_range(0..n);
            let line = lines[k].clone();
            lines.insert(k, line);
        }
        5 => {
            let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
            lines.swap(a, b);
        }
        6 => {
            let joined = lines.join("\n");
            let mut cut = rng.random_range(0..=joined.len());
            while !joined.is_char_boundary(cut) {
                cut -= 1;
            }
            return joined[..cut].to_string();
        }
        _ => {
            let k = rng.random_range(0..n);
            let stray = [
                "[", "]", "\"", "=", "<", ">", "/", "\u{e9}", "\t", "#", "'''",
            ];
            let mut at = rng.random_range(0..=lines[k].len());
            while !lines[k].is_char_boundary(at) {
                at -= 1;
            }
            lines[k].insert_str(at, stray[rng.random_range(0..stray.len())]);
        }
    }
    lines.join("\n")
}

fn mutate_bytes(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let n = b.len().max(1);
    match rng.random_range(0..5) {
        0 => {
            for _ in 0..rng.random_range(1..8) {
                let k = rng.random_range(0..n.min(b.len()).max(1));
                if let Some(x) = b.get_mut(k) {
                    *x ^= 1 << rng.random_range(0..8);
                }
            }
        }
        // A little-endian u64 (most MCAP lengths) overwritten.
        1 => {
            let k = rng.random_range(0..n);
            let value: u64 = match rng.random_range(0..4) {
                0 => 0,
                1 => u64::MAX,
                2 => rng.random_range(0..1 << 20),
                _ => rng.random(),
            };
            for (i, byte) in value.to_le_bytes().iter().enumerate() {
                if let Some(x) = b.get_mut(k + i) {
                    *x = *byte;
                }
            }
        }
        2 => b.truncate(rng.random_range(0..n)),
        3 => {
            let (a, c) = (rng.random_range(0..n), rng.random_range(0..n));
            let (lo, hi) = (a.min(c), a.max(c).min(b.len()));
            b.drain(lo.min(hi)..hi);
        }
        _ => {
            let (a, c) = (rng.random_range(0..n), rng.random_range(0..n));
            let (lo, hi) = (a.min(c).min(b.len()), a.max(c).min(b.len()));
            let slice = b[lo..hi].to_vec();
            let at = rng.random_range(0..=b.len());
            b.splice(at..at, slice);
        }
    }
    b
}

/// A small millsim-like log in memory: the run metadata and `steps` `/step` messages.
fn small_log(steps: u64) -> Vec<u8> {
    use millsim::log::schema::{self, proto};
    use prost::Message;
    let mut bytes = Vec::new();
    {
        let mut writer = mcap::WriteOptions::new()
            .chunk_size(Some(2048))
            .compression(None)
            .create(Cursor::new(&mut bytes))
            .unwrap();
        let metadata: BTreeMap<String, String> = [
            ("controller", "idpd"),
            ("dof", "6"),
            ("transient_s", "0.001"),
            ("plant_dt_s", "0.0001"),
            ("control_period_steps", "1"),
            ("duration_s", "0.004"),
            ("planned_steps", "40"),
            ("joint_names", "j1,j2,j3,j4,j5,j6"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        writer
            .write_metadata(&mcap::records::Metadata {
                name: schema::METADATA_RUN.into(),
                metadata,
            })
            .unwrap();
        let id = writer
            .add_schema(schema::STEP_SCHEMA, schema::ENCODING, schema::DESCRIPTORS)
            .unwrap();
        let channel = writer
            .add_channel(id, schema::STEP, schema::ENCODING, &BTreeMap::new())
            .unwrap();
        for k in 0..steps {
            let step = proto::Step {
                time: k as f64 * 1e-4,
                step: k,
                joints: Some(proto::Joints {
                    position: vec![0.1; 6],
                    error: vec![1e-3 * k as f64; 6],
                    ..Default::default()
                }),
                reference: Some(Default::default()),
                control: Some(proto::Control {
                    torque: vec![1.0; 6],
                    ..Default::default()
                }),
                cutting: Some(Default::default()),
                tool: Some(proto::Tool {
                    position_error_norm: 1e-6,
                    ..Default::default()
                }),
                program_line: None,
            };
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: k as u32,
                log_time: k * 100_000,
                publish_time: k * 100_000,
            };
            writer
                .write_to_known_channel(&header, &step.encode_to_vec())
                .unwrap();
        }
        writer.finish().unwrap();
    }
    bytes
}

#[derive(Default)]
struct Tally {
    inputs: BTreeMap<&'static str, u64>,
    accepted: BTreeMap<&'static str, u64>,
    findings: Vec<String>,
}

impl Tally {
    /// Runs one parse; records a panic or a message that is not one non-empty line.
    fn check(
        &mut self,
        parser: &'static str,
        input: &[u8],
        parse: impl FnOnce() -> Result<(), String>,
    ) {
        *self.inputs.entry(parser).or_default() += 1;
        let outcome = catch_unwind(AssertUnwindSafe(parse));
        let problem = match outcome {
            Ok(Ok(())) => {
                *self.accepted.entry(parser).or_default() += 1;
                None
            }
            Ok(Err(message)) if message.trim().is_empty() => Some("an empty error".to_string()),
            Ok(Err(message)) if message.trim_end().contains('\n') => {
                Some(format!("a multi-line error: {message:?}"))
            }
            Ok(Err(_)) => None,
            Err(panic) => Some(format!(
                "a panic: {}",
                panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            )),
        };
        if let Some(problem) = problem {
            if self.findings.len() < 20 {
                let shown = String::from_utf8_lossy(&input[..input.len().min(300)]).into_owned();
                self.findings
                    .push(format!("{parser}: {problem}\n    input starts: {shown:?}"));
            } else if self.findings.len() == 20 {
                self.findings.push("(more left out)".into());
            }
        }
    }
}

fn fuzz(total: u64, seed: u64) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let robot = std::fs::read_to_string(root().join("models/table1_robot.toml")).unwrap();
    // Seeds: the paper's scenario and the robustness study's (sensing, mismatch, control
    // period sections), each parsed relative to its own directory.
    let mut scenario_seeds = vec![(
        std::fs::read_to_string(root().join("models/paper_scenario.toml")).unwrap(),
        root().join("models"),
    )];
    let study = root().join("models/studies/robustness");
    let mut study_files: Vec<_> = std::fs::read_dir(&study)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    study_files.sort();
    for file in study_files {
        scenario_seeds.push((std::fs::read_to_string(file).unwrap(), study.clone()));
    }
    let urdf = std::fs::read_to_string(root().join("tests/fixtures/three_joint_arm.urdf")).unwrap();
    let program = std::fs::read_to_string(root().join("tests/fixtures/gcode/pocket.nc")).unwrap();
    let limits = millsim::path::gcode::MotionLimits::default();
    let models = root().join("models");
    let paper = Scenario::load(&models.join("paper_scenario.toml")).unwrap();
    let log = small_log(40);
    let keys = [
        "timing.duration_s",
        "timing.plant_dt_s",
        "timing.control_period_steps",
        "timing.transient_s",
        "start.initial_offset_rad",
        "plant.cutting_case",
        "controller.kp_per_s2",
        "controller.kd_per_s",
        "sensing.mode",
        "sensing.gear_ratio",
        "sensing.counts_per_rev",
        "plant.armature_kg_m2",
        "controller.rls_forgetting",
        "scenario.name",
        "timing",
        "nosuch.key",
        "sensing.delay_steps",
        "robot.file",
        "robot.tool_tip_mm",
        "plant.torque_limits",
        "workpiece.top_face_center_mm",
        "path.max_jerk_m_per_s3",
    ];
    let mut tally = Tally::default();
    for i in 0..total {
        // Mutations stack: 1 to 4 per input.
        let depth = rng.random_range(1..=4);
        match i % 13 {
            0..=2 => {
                let mut text = robot.clone();
                for _ in 0..depth {
                    text = mutate_text(&text, &mut rng);
                }
                tally.check("robot file", text.as_bytes(), || {
                    let file = robot_file::parse(&text, "fuzz.toml").map_err(|e| e.to_string())?;
                    process::process_from_table(&file.table, "fuzz.toml")
                        .map_err(|e| e.to_string())?;
                    process::tool_from_table(&file.table, "fuzz.toml")
                        .map_err(|e| e.to_string())?;
                    millsim::path::PathSpec::from_file(&file, "fuzz.toml")
                        .map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
            3..=5 => {
                let (seed_text, base) = &scenario_seeds[rng.random_range(0..scenario_seeds.len())];
                let mut text = seed_text.clone();
                for _ in 0..depth {
                    text = mutate_text(&text, &mut rng);
                }
                tally.check("scenario", text.as_bytes(), || {
                    Scenario::parse(&text, "fuzz.toml", base).map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
            6 | 7 => {
                let key = keys[rng.random_range(0..keys.len())];
                let value = if rng.random_bool(0.5) {
                    HOSTILE[rng.random_range(0..HOSTILE.len())].to_string()
                } else {
                    mutate_text(&format!("{}", rng.random_range(-1e6..1e6_f64)), &mut rng)
                };
                let text = match rng.random_range(0..4) {
                    0 => format!("{key}{value}"),
                    1 => format!("{key}=={value}"),
                    _ => format!("{key}={value}"),
                };
                tally.check("--set", text.as_bytes(), || {
                    let setting: Setting = text.parse()?;
                    overrides::apply(&paper, &[setting], "paper.toml")
                        .map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
            8 => {
                let mut text = urdf.clone();
                for _ in 0..depth {
                    text = mutate_text(&text, &mut rng);
                }
                tally.check("URDF", text.as_bytes(), || {
                    let robot =
                        urdf_import::parse(&text, "fuzz.urdf").map_err(|e| e.to_string())?;
                    urdf_import::import(&robot, "fuzz.urdf", None, urdf_import::FixedLinks::Merge)
                        .map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
            11 | 12 => {
                let mut text = program.clone();
                for _ in 0..depth {
                    text = mutate_text(&text, &mut rng);
                }
                tally.check("G-code", text.as_bytes(), || {
                    let parsed = millsim::path::gcode::parse_program(&text, "fuzz.nc")
                        .map_err(|e| e.to_string())?;
                    millsim::path::gcode::plan_program(&parsed, &limits)
                        .map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
            _ => {
                let mut bytes = log.clone();
                for _ in 0..depth {
                    bytes = mutate_bytes(&bytes, &mut rng);
                }
                tally.check("MCAP log", &bytes, || {
                    digest_reader(Path::new("fuzz.mcap"), Cursor::new(&bytes), 100)
                        .map_err(|e| e.to_string())?;
                    Ok(())
                });
            }
        }
    }
    tally
}

fn report(tally: &Tally) {
    let total: u64 = tally.inputs.values().sum();
    println!("{total} generated inputs:");
    for (parser, n) in &tally.inputs {
        println!(
            "  {parser:<11} {n:>7} inputs, {:>6} accepted",
            tally.accepted.get(parser).copied().unwrap_or(0)
        );
    }
    println!("findings: {}", tally.findings.len());
    for f in &tally.findings {
        println!("  {f}");
    }
}

#[test]
fn fuzz_parsers_smoke() {
    // Quiet panics: they are counted, not printed.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let tally = fuzz(2_000, 7);
    std::panic::set_hook(hook);
    report(&tally);
    assert!(tally.findings.is_empty(), "{:#?}", tally.findings);
}

#[test]
#[ignore]
fn fuzz_parsers_at_scale() {
    let total = std::env::var("MILLSIM_FUZZ_INPUTS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(110_000);
    let seed = std::env::var("MILLSIM_FUZZ_SEED")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(1);
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let tally = fuzz(total, seed);
    std::panic::set_hook(hook);
    report(&tally);
    assert!(tally.findings.is_empty(), "{:#?}", tally.findings);
}

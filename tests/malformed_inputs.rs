//! Malformed inputs, table-driven: robot files, scenarios, `--set` values, URDFs, MCAP files
//! for `report`, and command-line flags. Every case must end with exit code 1 (2 for a
//! usage error: a flag that does not parse or a request the command line cannot make), an
//! error whose first line starts with `error:` and names the file, key or value, exactly
//! one line of stderr for exit 1 (clap adds its usage lines to a code-2 error), no panic,
//! no Python traceback, and no output file left at a final name.

use crate::common::{millsim, model_with_line, scenario_with, scratch, text};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One malformed input: the command line (`{d}` is replaced by the fixtures' directory),
/// the expected exit code, and what the error line must contain (`{d}` replaced too).
struct Case {
    name: &'static str,
    args: Vec<String>,
    code: i32,
    needles: Vec<String>,
}

fn case(name: &'static str, args: &[&str], code: i32, needles: &[&str]) -> Case {
    Case {
        name,
        args: args.iter().map(|a| a.to_string()).collect(),
        code,
        needles: needles.iter().map(|n| n.to_string()).collect(),
    }
}

/// Files that must not exist after a refused command: any final output name.
fn final_outputs(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(final_outputs(&path));
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let output = [".mcap", "metrics.json", ".png", ".svg", ".csv", "out.json"]
            .iter()
            .any(|suffix| name.ends_with(suffix))
            || name.contains(".tmp-")
            || name.contains(".incomplete-");
        if output && !name.starts_with("input-") {
            found.push(path);
        }
    }
    found
}

fn write(dir: &Path, name: &str, data: impl AsRef<[u8]>) -> String {
    let path = dir.join(name);
    std::fs::write(&path, data).unwrap();
    path.to_str().unwrap().to_string()
}

/// The paper's scenario pointing at `model` (absolute), with `from` replaced by `to`.
fn scenario_text(from: &str, to: &str) -> String {
    let dir = scratch("malformed", "scenario-text");
    let text = std::fs::read_to_string(scenario_with(&dir, from, to)).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    text
}

fn urdf_with(from: &str, to: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("tests/fixtures/three_joint_arm.urdf")).unwrap();
    assert_eq!(text.matches(from).count(), 1, "'{from}' occurs once");
    text.replace(from, to)
}

/// An MCAP file of our own making: `metadata` as the `millsim` record (when given), one
/// channel on `topic` with schema `schema_name`, and `payloads` as its messages.
fn mcap_with(
    path: &Path,
    metadata: Option<BTreeMap<String, String>>,
    topic: &str,
    schema_name: &str,
    payloads: &[&[u8]],
) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::Writer::new(file).unwrap();
    if let Some(metadata) = metadata {
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "millsim".into(),
                metadata,
            })
            .unwrap();
    }
    let schema = writer
        .add_schema(schema_name, "protobuf", millsim::log::schema::DESCRIPTORS)
        .unwrap();
    let channel = writer
        .add_channel(schema, topic, "protobuf", &BTreeMap::new())
        .unwrap();
    for (k, payload) in payloads.iter().enumerate() {
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: k as u32,
                    log_time: k as u64 * 100_000,
                    publish_time: k as u64 * 100_000,
                },
                payload,
            )
            .unwrap();
    }
    writer.finish().unwrap();
}

fn run_metadata() -> BTreeMap<String, String> {
    [
        ("controller", "idpd"),
        ("dof", "6"),
        ("transient_s", "0.1"),
        ("plant_dt_s", "0.0001"),
        ("control_period_steps", "1"),
        ("duration_s", "1"),
        ("planned_steps", "10000"),
        ("joint_names", "j1,j2,j3,j4,j5,j6"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

#[test]
fn malformed_inputs_are_refused_by_name_in_one_line() {
    let d = scratch("malformed", "inputs");
    let ds = d.to_str().unwrap().to_string();
    let out = format!("{ds}/out");

    // Robot files (read by `emit --check`, which writes nothing).
    let model = |name: &str, section: &str, key: &str, line: &str| {
        write(&d, name, model_with_line(section, key, line))
    };
    model("input-mass.toml", "[link]", "mass_kg", "mass_kg = -979.776");
    model("input-mass-nan.toml", "[link]", "mass_kg", "mass_kg = nan");
    model(
        "input-mass-str.toml",
        "[link]",
        "mass_kg",
        "mass_kg = \"heavy\"",
    );
    model(
        "input-inertia5.toml",
        "[link]",
        "inertia_kg_mm2",
        "inertia_kg_mm2 = [1.0, 2.0, 3.0, 4.0, 5.0]",
    );
    model(
        "input-inertia-tri.toml",
        "[link]",
        "inertia_kg_mm2",
        "inertia_kg_mm2 = [1.0, 1.0, 100.0, 0.0, 0.0, 0.0]",
    );
    model(
        "input-gravity.toml",
        "robot",
        "gravity_m_per_s2",
        "gravity_m_per_s2 = [0.0, -9.81]",
    );
    model(
        "input-products.toml",
        "robot",
        "inertia_products",
        "inertia_products = \"sideways\"",
    );
    model("input-unknown.toml", "robot", "name", "nmae = \"x\"");
    model(
        "input-alpha.toml",
        "[link]",
        "alpha_deg",
        "alpha_deg = \"ninety\"",
    );
    write(&d, "input-syntax.toml", "[robot\nname = \"x\"\n");
    write(&d, "input-empty.toml", "");
    write(&d, "input-binary.toml", [0xff, 0xfe, 0x00, 0x81, 0x92]);
    std::fs::create_dir_all(d.join("input-dir.toml")).unwrap();

    // Scenarios (read by `run`, refused before the plant is loaded).
    let scenario = |name: &str, from: &str, to: &str| write(&d, name, scenario_text(from, to));
    scenario(
        "input-duration.toml",
        "duration_s = 5.0",
        "duration_s = -1.0",
    );
    scenario(
        "input-duration-str.toml",
        "duration_s = 5.0",
        "duration_s = \"five\"",
    );
    scenario("input-dt.toml", "plant_dt_s = 1e-4", "plant_dt_s = 0.0");
    scenario(
        "input-period.toml",
        "control_period_steps = 1",
        "control_period_steps = 0",
    );
    scenario(
        "input-transient.toml",
        "transient_s = 0.1",
        "transient_s = nan",
    );
    scenario(
        "input-offset.toml",
        "initial_offset_rad = [0.002, -0.002, 0.002, -0.002, 0.002, -0.002]",
        "initial_offset_rad = [0.002, -0.002, 0.002, -0.002, 0.002]",
    );
    scenario(
        "input-case.toml",
        "[plant]\n# Table 2 case the process follows.\ncutting_case = 1",
        "[plant]\ncutting_case = 9",
    );
    scenario("input-section.toml", "[timing]", "[timingg]");
    scenario(
        "input-gains.toml",
        "kp_per_s2 = [22500.0, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0]",
        "kp_per_s2 = [-22500.0, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0]",
    );
    let paper = scenario_text("[timing]", "[timing]");
    let model_line = paper
        .lines()
        .find(|l| l.starts_with("model = "))
        .unwrap()
        .to_string();
    write(
        &d,
        "input-model-missing.toml",
        paper.replace(&model_line, "model = \"/nonexistent/robot.toml\""),
    );
    write(
        &d,
        "input-scenario-syntax.toml",
        "[timing\nduration_s = 1\n",
    );

    // URDFs (read by `crosscheck --urdf`).
    write(&d, "input-notxml.urdf", "this is not XML <robot");
    write(
        &d,
        "input-badparent.urdf",
        urdf_with("<parent link=\"base_link\"/>", "<parent link=\"nowhere\"/>"),
    );
    write(
        &d,
        "input-badtype.urdf",
        urdf_with(
            "<joint name=\"j1\" type=\"revolute\">",
            "<joint name=\"j1\" type=\"wobbly\">",
        ),
    );
    write(
        &d,
        "input-badmass.urdf",
        urdf_with("<mass value=\"3.2\"/>", "<mass value=\"-3.2\"/>"),
    );
    write(
        &d,
        "input-badnumber.urdf",
        urdf_with("<mass value=\"3.2\"/>", "<mass value=\"three\"/>"),
    );
    write(&d, "input-empty.urdf", "<robot name=\"empty\"></robot>");

    // MCAP files for `report`.
    let log_dir = d.join("log");
    let good = millsim(&[
        "run",
        "--controller",
        "idpd",
        "--duration",
        "0.05",
        "--transient",
        "0.01",
        "--out",
        log_dir.to_str().unwrap(),
    ]);
    assert!(good.status.success(), "{}", text(&good));
    let good_bytes = std::fs::read(log_dir.join("idpd.mcap")).unwrap();
    std::fs::remove_dir_all(&log_dir).unwrap();
    let good_log = write(&d, "input-good.mcap", &good_bytes);
    write(&d, "input-empty.mcap", "");
    write(&d, "input-text.mcap", "{\"runs\": {}}\n");
    write(&d, "input-header.mcap", &good_bytes[..40]);
    // Half of a one-chunk log: the file breaks off inside its only chunk.
    let metadata_end = good_bytes.len() / 2;
    write(&d, "input-cut.mcap", &good_bytes[..metadata_end]);
    let mut damaged = good_bytes.clone();
    let at = damaged.len() * 3 / 4;
    damaged[at] ^= 0x55;
    write(&d, "input-damaged.mcap", &damaged);
    mcap_with(
        &d.join("input-foreign.mcap"),
        None,
        "/camera",
        "foo.Image",
        &[b"abc"],
    );
    mcap_with(
        &d.join("input-schema.mcap"),
        Some(run_metadata()),
        "/step",
        "foo.Step",
        &[b""],
    );
    mcap_with(
        &d.join("input-payload.mcap"),
        Some(run_metadata()),
        "/step",
        "millsim.Step",
        &[&[0x0a, 0xff, 0xff, 0xff]],
    );
    // A Step for step 5 where step 0 is due, and one without its groups.
    mcap_with(
        &d.join("input-order.mcap"),
        Some(run_metadata()),
        "/step",
        "millsim.Step",
        &[&[0x10, 0x05]],
    );
    let mut bad_meta = run_metadata();
    bad_meta.insert("dof".into(), "six".into());
    mcap_with(
        &d.join("input-meta.mcap"),
        Some(bad_meta),
        "/step",
        "millsim.Step",
        &[&[0x1a, 0x00, 0x22, 0x00, 0x2a, 0x00, 0x32, 0x00, 0x3a, 0x00]],
    );
    let mut bad_every = run_metadata();
    bad_every.insert("log_every".into(), "0".into());
    mcap_with(
        &d.join("input-every.mcap"),
        Some(bad_every),
        "/step",
        "millsim.Step",
        &[&[0x1a, 0x00, 0x22, 0x00, 0x2a, 0x00, 0x32, 0x00, 0x3a, 0x00]],
    );
    std::fs::create_dir_all(d.join("input-dir.mcap")).unwrap();

    let f = |name: &str| format!("{ds}/{name}");
    let cases = vec![
        // A scenario file is a scenario file, whatever the robot file's errors say.
        case(
            "scenario: missing",
            &["run", "--scenario", &f("no-scenario.toml"), "--out", &out],
            1,
            &[
                "cannot read scenario file",
                &f("no-scenario.toml"),
                "--scenario",
            ],
        ),
        // Robot files.
        case(
            "model: missing",
            &["emit", "--check", "--model", &f("nope.toml")],
            1,
            &[&f("nope.toml")],
        ),
        case(
            "model: negative mass",
            &["emit", "--check", "--model", &f("input-mass.toml")],
            1,
            &[&f("input-mass.toml"), "mass_kg", "-979.776"],
        ),
        case(
            "model: NaN mass",
            &["emit", "--check", "--model", &f("input-mass-nan.toml")],
            1,
            &[&f("input-mass-nan.toml"), "mass_kg"],
        ),
        case(
            "model: mass a string",
            &["emit", "--check", "--model", &f("input-mass-str.toml")],
            1,
            &[&f("input-mass-str.toml"), "mass_kg"],
        ),
        case(
            "model: 5 inertia values",
            &["emit", "--check", "--model", &f("input-inertia5.toml")],
            1,
            &[&f("input-inertia5.toml"), "inertia_kg_mm2"],
        ),
        case(
            "model: inertia breaks the triangle inequality",
            &["emit", "--check", "--model", &f("input-inertia-tri.toml")],
            1,
            &[&f("input-inertia-tri.toml"), "inerti"],
        ),
        case(
            "model: 2-vector gravity",
            &["emit", "--check", "--model", &f("input-gravity.toml")],
            1,
            &[&f("input-gravity.toml"), "gravity_m_per_s2"],
        ),
        case(
            "model: unknown inertia_products",
            &["emit", "--check", "--model", &f("input-products.toml")],
            1,
            &[&f("input-products.toml"), "sideways"],
        ),
        case(
            "model: unknown key",
            &["emit", "--check", "--model", &f("input-unknown.toml")],
            1,
            &[&f("input-unknown.toml"), "nmae"],
        ),
        case(
            "model: alpha a string",
            &["emit", "--check", "--model", &f("input-alpha.toml")],
            1,
            &[&f("input-alpha.toml"), "alpha_deg"],
        ),
        case(
            "model: TOML syntax",
            &["emit", "--check", "--model", &f("input-syntax.toml")],
            1,
            &[&f("input-syntax.toml")],
        ),
        case(
            "model: empty",
            &["emit", "--check", "--model", &f("input-empty.toml")],
            1,
            &[&f("input-empty.toml")],
        ),
        case(
            "model: not UTF-8",
            &["emit", "--check", "--model", &f("input-binary.toml")],
            1,
            &[&f("input-binary.toml")],
        ),
        case(
            "model: a directory",
            &["emit", "--check", "--model", &f("input-dir.toml")],
            1,
            &[&f("input-dir.toml")],
        ),
        // Scenarios.
        case(
            "scenario: missing",
            &["run", "--scenario", &f("nope-scenario.toml"), "--out", &out],
            1,
            &[&f("nope-scenario.toml")],
        ),
        case(
            "scenario: negative duration",
            &[
                "run",
                "--scenario",
                &f("input-duration.toml"),
                "--out",
                &out,
            ],
            1,
            &[&f("input-duration.toml"), "timing.duration_s", "-1"],
        ),
        case(
            "scenario: duration a string",
            &[
                "run",
                "--scenario",
                &f("input-duration-str.toml"),
                "--out",
                &out,
            ],
            1,
            &[&f("input-duration-str.toml"), "duration_s"],
        ),
        case(
            "scenario: zero plant step",
            &["run", "--scenario", &f("input-dt.toml"), "--out", &out],
            1,
            &[&f("input-dt.toml"), "plant_dt_s"],
        ),
        case(
            "scenario: zero control period",
            &["run", "--scenario", &f("input-period.toml"), "--out", &out],
            1,
            &[&f("input-period.toml"), "control_period_steps"],
        ),
        case(
            "scenario: NaN transient",
            &[
                "run",
                "--scenario",
                &f("input-transient.toml"),
                "--out",
                &out,
            ],
            1,
            &[&f("input-transient.toml"), "transient_s"],
        ),
        case(
            "scenario: 5 initial offsets",
            &["run", "--scenario", &f("input-offset.toml"), "--out", &out],
            1,
            &["initial_offset_rad"],
        ),
        case(
            "scenario: no such cutting case",
            &["run", "--scenario", &f("input-case.toml"), "--out", &out],
            1,
            &["cutting_case", "9"],
        ),
        case(
            "scenario: misspelt section",
            &["run", "--scenario", &f("input-section.toml"), "--out", &out],
            1,
            &[&f("input-section.toml"), "timingg"],
        ),
        case(
            "scenario: negative gain",
            &["run", "--scenario", &f("input-gains.toml"), "--out", &out],
            1,
            &[&f("input-gains.toml"), "kp_per_s2"],
        ),
        case(
            "scenario: its robot file missing",
            &[
                "run",
                "--scenario",
                &f("input-model-missing.toml"),
                "--out",
                &out,
            ],
            1,
            &["/nonexistent/robot.toml"],
        ),
        case(
            "scenario: TOML syntax",
            &[
                "run",
                "--scenario",
                &f("input-scenario-syntax.toml"),
                "--out",
                &out,
            ],
            1,
            &[&f("input-scenario-syntax.toml")],
        ),
        // --set values.
        case(
            "--set: no =",
            &["run", "--set", "timing.duration_s", "--out", &out],
            2,
            &["timing.duration_s", "KEY=VALUE"],
        ),
        case(
            "--set: empty key",
            &["run", "--set", "=5", "--out", &out],
            2,
            &["=5"],
        ),
        case(
            "--set: empty key part",
            &["run", "--set", "timing..duration_s=1", "--out", &out],
            2,
            &["timing..duration_s=1"],
        ),
        case(
            "--set: unknown key",
            &["run", "--set", "timing.nope=1", "--out", &out],
            1,
            &["timing.nope"],
        ),
        case(
            "--set: a word for a number",
            &["run", "--set", "timing.duration_s=abc", "--out", &out],
            1,
            &["timing.duration_s", "abc"],
        ),
        case(
            "--set: negative duration",
            &["run", "--set", "timing.duration_s=-1", "--out", &out],
            1,
            &["timing.duration_s", "-1"],
        ),
        case(
            "--set: unknown sensing mode",
            &["run", "--set", "sensing.mode=telepathy", "--out", &out],
            1,
            &["sensing.mode", "telepathy"],
        ),
        case(
            "--set: a table where a number goes",
            &["run", "--set", "timing.plant_dt_s={a = 1}", "--out", &out],
            1,
            &["timing.plant_dt_s"],
        ),
        // URDFs.
        case(
            "urdf: missing",
            &["crosscheck", "--no-pinocchio", "--urdf", &f("nope.urdf")],
            1,
            &[&f("nope.urdf")],
        ),
        case(
            "urdf: not XML",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-notxml.urdf"),
            ],
            1,
            &[&f("input-notxml.urdf")],
        ),
        case(
            "urdf: joint with an unknown parent",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-badparent.urdf"),
            ],
            1,
            &[&f("input-badparent.urdf"), "nowhere"],
        ),
        case(
            "urdf: unknown joint type",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-badtype.urdf"),
            ],
            1,
            &[&f("input-badtype.urdf"), "wobbly"],
        ),
        case(
            "urdf: negative mass",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-badmass.urdf"),
            ],
            1,
            &[&f("input-badmass.urdf"), "-3.2"],
        ),
        case(
            "urdf: a word for a mass",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-badnumber.urdf"),
            ],
            1,
            &[&f("input-badnumber.urdf")],
        ),
        case(
            "urdf: no link",
            &[
                "crosscheck",
                "--no-pinocchio",
                "--urdf",
                &f("input-empty.urdf"),
            ],
            1,
            &[&f("input-empty.urdf")],
        ),
        // MCAP files for `report`.
        case(
            "mcap: missing",
            &["report", "--no-plot", &f("nope.mcap")],
            1,
            &[&f("nope.mcap")],
        ),
        case(
            "mcap: empty",
            &["report", "--no-plot", &f("input-empty.mcap")],
            1,
            &[&f("input-empty.mcap"), "not an MCAP file"],
        ),
        case(
            "mcap: JSON text",
            &["report", "--no-plot", &f("input-text.mcap")],
            1,
            &[&f("input-text.mcap"), "not an MCAP file"],
        ),
        case(
            "mcap: header only",
            &["report", "--no-plot", &f("input-header.mcap")],
            1,
            &[&f("input-header.mcap")],
        ),
        case(
            "mcap: cut inside the first chunk",
            &["report", "--no-plot", &f("input-cut.mcap")],
            1,
            &[&f("input-cut.mcap"), "nothing to report"],
        ),
        case(
            "mcap: a damaged chunk",
            &["report", "--no-plot", &f("input-damaged.mcap")],
            1,
            &[&f("input-damaged.mcap"), "damaged"],
        ),
        case(
            "mcap: not a millsim log",
            &["report", "--no-plot", &f("input-foreign.mcap")],
            1,
            &[&f("input-foreign.mcap"), "'millsim' metadata"],
        ),
        case(
            "mcap: /step with another schema",
            &["report", "--no-plot", &f("input-schema.mcap")],
            1,
            &[&f("input-schema.mcap"), "foo.Step"],
        ),
        case(
            "mcap: /step payload not protobuf",
            &["report", "--no-plot", &f("input-payload.mcap")],
            1,
            &[&f("input-payload.mcap"), "millsim.Step"],
        ),
        case(
            "mcap: steps out of order",
            &["report", "--no-plot", &f("input-order.mcap")],
            1,
            &[&f("input-order.mcap"), "is step 5, expected step 0"],
        ),
        case(
            "mcap: dof not a number",
            &["report", "--no-plot", &f("input-meta.mcap")],
            1,
            &[&f("input-meta.mcap"), "dof", "six"],
        ),
        case(
            "mcap: log_every 0",
            &["report", "--no-plot", &f("input-every.mcap")],
            1,
            &[&f("input-every.mcap"), "log_every"],
        ),
        case(
            "mcap: a directory",
            &["report", "--no-plot", &f("input-dir.mcap")],
            1,
            &[&f("input-dir.mcap")],
        ),
        case(
            "mcap: plot format",
            &["report", "--plot", &f("fig.pdf"), &good_log],
            2,
            &[&f("fig.pdf"), ".png or .svg"],
        ),
        // Command-line flags.
        case(
            "flag: duration not a number",
            &["run", "--duration", "abc", "--out", &out],
            2,
            &["--duration", "abc"],
        ),
        case(
            "flag: --log-every 0",
            &["run", "--log-every", "0", "--out", &out],
            2,
            &["--log-every", "0"],
        ),
        case(
            "flag: unknown --log-fields",
            &["run", "--log-fields", "medium", "--out", &out],
            2,
            &["--log-fields", "medium"],
        ),
        case(
            "flag: unknown --log-compression",
            &["run", "--log-compression", "brotli", "--out", &out],
            2,
            &["brotli"],
        ),
        case(
            "flag: unknown controller",
            &["run", "--controller", "nope", "--out", &out],
            2,
            &["--controller", "nope"],
        ),
        case(
            "flag: report without a log",
            &["report"],
            2,
            &["required arguments"],
        ),
        case(
            "flag: --plot with --no-plot",
            &["report", "--plot", &f("x.png"), "--no-plot", &good_log],
            2,
            &["--plot", "--no-plot"],
        ),
        case(
            "flag: --steps 0",
            &["bench", "--steps", "0", "--memory-steps", "0"],
            2,
            &["--steps"],
        ),
        case(
            "flag: a controller twice",
            &["compare", "--controllers", "idpd,idpd", "--out", &out],
            2,
            &["idpd", "twice"],
        ),
        case(
            "flag: negative tolerance",
            &["crosscheck", "--tolerance", "-1"],
            2,
            &["--tolerance", "-1"],
        ),
        case(
            "flag: unknown subcommand",
            &["frobnicate"],
            2,
            &["frobnicate"],
        ),
        case(
            "flag: negative --duration",
            &["run", "--duration", "-1", "--out", &out],
            1,
            &["timing.duration_s", "-1"],
        ),
        case(
            "flag: zero --plant-dt",
            &["run", "--plant-dt", "0", "--out", &out],
            1,
            &["timing.plant_dt_s"],
        ),
    ];
    assert!(cases.len() >= 40, "{} cases", cases.len());

    let mut failures = Vec::new();
    for c in &cases {
        let output = millsim(&c.args.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&output.stderr).to_string();
        let first = stderr.lines().next().unwrap_or("");
        let mut wrong = Vec::new();
        if output.status.code() != Some(c.code) {
            wrong.push(format!(
                "exit {:?}, expected {}",
                output.status.code(),
                c.code
            ));
        }
        if !first.starts_with("error:") {
            wrong.push("the first line of stderr is not `error: ...`".into());
        }
        if c.code == 1 && stderr.trim_end().lines().count() != 1 {
            wrong.push("stderr is not one line".into());
        }
        for marker in ["panicked", "Traceback", "RUST_BACKTRACE"] {
            if stderr.contains(marker) {
                wrong.push(format!("stderr contains {marker}"));
            }
        }
        for needle in &c.needles {
            if !first.contains(needle.as_str()) {
                wrong.push(format!("the error line does not name '{needle}'"));
            }
        }
        let left = final_outputs(&d);
        if !left.is_empty() {
            wrong.push(format!("left {left:?}"));
            for path in left {
                let _ = std::fs::remove_file(path);
            }
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{}: {}\n    {}",
                c.name,
                wrong.join("; "),
                text(&output).trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    std::fs::remove_dir_all(&d).unwrap();
}

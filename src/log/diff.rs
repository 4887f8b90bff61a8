//! Two run logs compared step by step (`millsim diff`), for CI: the same scenario run across
//! MuJoCo versions, bridges or code changes.
//!
//! Every numeric leaf of a `/step` message is a field (`joints.position`,
//! `cutting.wrench_base.force`, `tool.actual.orientation`, `time`, ...: [`FIELD_NAMES`]). At
//! step k a field's deviation is
//!
//! `rel_k = max_i |a_i - b_i| / s_k`,  `s_k = max |x|` over every component of the field in
//! either log at steps 0..=k,
//!
//! the difference relative to the largest magnitude the field has reached so far (a field
//! that has been exactly zero in both logs has deviation 0 while it stays equal). A field
//! present in one log and absent in the other (`reconstruction_rel_error`), or of another
//! length, deviates infinitely at that step. The logs match when no field's deviation
//! exceeds the tolerance at any step.
//!
//! Logs of different scenarios (the attached `scenario.toml`, compared as TOML values),
//! robots, plant steps or step counts are refused before any step is read. Both files are
//! streamed (one chunk of each in memory at a time), not read whole.

use super::read::SCENARIO_ATTACHMENT;
use super::schema::{self, proto};
use super::LogError;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Message;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Default relative tolerance: a rerun of the same code is bit for bit (deviation 0); two
/// double-precision dynamics codes agree to ~1e-12 relative per step, and the closed loop's
/// feedback keeps such differences from growing (unlike the open-loop twin of `crosscheck
/// --trajectory`), so 1e-9 leaves three orders of magnitude while a change of controller,
/// gains or model moves the trajectory by 1e-6 relative or more.
pub const DEFAULT_TOLERANCE: f64 = 1e-9;

/// A field's values at one step: pushed into `out`; `false` when the field is absent.
type Extract = fn(&proto::Step, &mut Vec<f64>) -> bool;

fn vec3(v: &Option<proto::Vector3>, out: &mut Vec<f64>) -> bool {
    v.as_ref().is_some_and(|v| {
        out.extend([v.x, v.y, v.z]);
        true
    })
}

fn quat(q: &Option<proto::Quaternion>, out: &mut Vec<f64>) -> bool {
    q.as_ref().is_some_and(|q| {
        out.extend([q.x, q.y, q.z, q.w]);
        true
    })
}

fn joints(s: &proto::Step) -> Option<&proto::Joints> {
    s.joints.as_ref()
}
fn reference(s: &proto::Step) -> Option<&proto::Reference> {
    s.reference.as_ref()
}
fn control(s: &proto::Step) -> Option<&proto::Control> {
    s.control.as_ref()
}
fn cutting(s: &proto::Step) -> Option<&proto::Cutting> {
    s.cutting.as_ref()
}
fn tool(s: &proto::Step) -> Option<&proto::Tool> {
    s.tool.as_ref()
}

/// Pushes a repeated field (a missing group counts as absent).
fn list(values: Option<&Vec<f64>>, out: &mut Vec<f64>) -> bool {
    values.is_some_and(|v| {
        out.extend_from_slice(v);
        true
    })
}

fn one(value: Option<f64>, out: &mut Vec<f64>) -> bool {
    value.is_some_and(|v| {
        out.push(v);
        true
    })
}

/// Every field, in the schema's order (proto/millsim/log.proto).
const FIELDS: &[(&str, Extract)] = &[
    ("time", |s, o| one(Some(s.time), o)),
    ("joints.position", |s, o| {
        list(joints(s).map(|j| &j.position), o)
    }),
    ("joints.velocity", |s, o| {
        list(joints(s).map(|j| &j.velocity), o)
    }),
    ("joints.acceleration", |s, o| {
        list(joints(s).map(|j| &j.acceleration), o)
    }),
    ("joints.error", |s, o| list(joints(s).map(|j| &j.error), o)),
    ("joints.error_rate", |s, o| {
        list(joints(s).map(|j| &j.error_rate), o)
    }),
    ("joints.measured_position", |s, o| {
        list(joints(s).map(|j| &j.measured_position), o)
    }),
    ("joints.measured_velocity", |s, o| {
        list(joints(s).map(|j| &j.measured_velocity), o)
    }),
    ("joints.measured_acceleration", |s, o| {
        list(joints(s).map(|j| &j.measured_acceleration), o)
    }),
    ("reference.position", |s, o| {
        list(reference(s).map(|r| &r.position), o)
    }),
    ("reference.velocity", |s, o| {
        list(reference(s).map(|r| &r.velocity), o)
    }),
    ("reference.acceleration", |s, o| {
        list(reference(s).map(|r| &r.acceleration), o)
    }),
    ("control.torque", |s, o| {
        list(control(s).map(|c| &c.torque), o)
    }),
    ("control.load_estimate", |s, o| {
        list(control(s).map(|c| &c.load_estimate), o)
    }),
    ("control.wrench_estimate_base.force", |s, o| {
        control(s)
            .and_then(|c| c.wrench_estimate_base.as_ref())
            .is_some_and(|w| vec3(&w.force, o))
    }),
    ("control.wrench_estimate_base.moment", |s, o| {
        control(s)
            .and_then(|c| c.wrench_estimate_base.as_ref())
            .is_some_and(|w| vec3(&w.moment, o))
    }),
    ("control.reconstructed", |s, o| {
        one(control(s).map(|c| f64::from(u8::from(c.reconstructed))), o)
    }),
    ("control.reconstruction_rel_error", |s, o| {
        one(control(s).and_then(|c| c.reconstruction_rel_error), o)
    }),
    ("control.identified_coefficients", |s, o| {
        list(control(s).map(|c| &c.identified_coefficients), o)
    }),
    ("cutting.spindle_angle", |s, o| {
        one(cutting(s).map(|c| c.spindle_angle), o)
    }),
    ("cutting.wrench_base.force", |s, o| {
        cutting(s)
            .and_then(|c| c.wrench_base.as_ref())
            .is_some_and(|w| vec3(&w.force, o))
    }),
    ("cutting.wrench_base.moment", |s, o| {
        cutting(s)
            .and_then(|c| c.wrench_base.as_ref())
            .is_some_and(|w| vec3(&w.moment, o))
    }),
    ("cutting.wrench_tool.force", |s, o| {
        cutting(s)
            .and_then(|c| c.wrench_tool.as_ref())
            .is_some_and(|w| vec3(&w.force, o))
    }),
    ("cutting.wrench_tool.moment", |s, o| {
        cutting(s)
            .and_then(|c| c.wrench_tool.as_ref())
            .is_some_and(|w| vec3(&w.moment, o))
    }),
    ("cutting.load", |s, o| list(cutting(s).map(|c| &c.load), o)),
    ("tool.actual.position", |s, o| {
        tool(s)
            .and_then(|t| t.actual.as_ref())
            .is_some_and(|p| vec3(&p.position, o))
    }),
    ("tool.actual.orientation", |s, o| {
        tool(s)
            .and_then(|t| t.actual.as_ref())
            .is_some_and(|p| quat(&p.orientation, o))
    }),
    ("tool.desired.position", |s, o| {
        tool(s)
            .and_then(|t| t.desired.as_ref())
            .is_some_and(|p| vec3(&p.position, o))
    }),
    ("tool.desired.orientation", |s, o| {
        tool(s)
            .and_then(|t| t.desired.as_ref())
            .is_some_and(|p| quat(&p.orientation, o))
    }),
    ("tool.position_error", |s, o| {
        tool(s).is_some_and(|t| vec3(&t.position_error, o))
    }),
    ("tool.position_error_norm", |s, o| {
        one(tool(s).map(|t| t.position_error_norm), o)
    }),
    ("tool.orientation_error", |s, o| {
        tool(s).is_some_and(|t| vec3(&t.orientation_error, o))
    }),
    ("tool.orientation_error_angle", |s, o| {
        one(tool(s).map(|t| t.orientation_error_angle), o)
    }),
];

/// The names of every field, in order.
pub const FIELD_NAMES: [&str; 33] = {
    let mut names = [""; 33];
    let mut i = 0;
    while i < FIELDS.len() {
        names[i] = FIELDS[i].0;
        i += 1;
    }
    names
};

/// How one field compared over the run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FieldDiff {
    pub field: String,
    /// Largest `|a_i - b_i|` (the field's unit; infinite where presence or length differs).
    pub max_abs: f64,
    /// Largest relative deviation (see the module docs) and the step where it occurred.
    pub max_rel: f64,
    pub max_rel_step: u64,
    /// The first step whose deviation exceeds the tolerance.
    pub first_exceeding_step: Option<u64>,
    /// The largest magnitude the field reached in either log (the scale at the end).
    pub scale: f64,
    /// The first step where the field is present in one log only or has another length.
    pub shape_mismatch: Option<String>,
}

/// The comparison of two logs.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LogDiff {
    pub a: PathBuf,
    pub b: PathBuf,
    pub controllers: [String; 2],
    pub scenario: String,
    pub steps: u64,
    pub tolerance: f64,
    /// The fields compared, in schema order.
    pub fields: Vec<FieldDiff>,
    pub pass: bool,
}

impl LogDiff {
    /// The fields that exceed the tolerance.
    pub fn exceeding(&self) -> impl Iterator<Item = &FieldDiff> {
        self.fields
            .iter()
            .filter(|f| f.first_exceeding_step.is_some())
    }
}

/// Which fields `patterns` select: each pattern is a field name with `*` matching any run of
/// characters (`joints.*`, `*.force`); no patterns select every field.
pub fn select_fields(patterns: &[String]) -> Result<Vec<usize>, String> {
    if patterns.is_empty() {
        return Ok((0..FIELDS.len()).collect());
    }
    let mut selected = Vec::new();
    for pattern in patterns {
        let matched: Vec<usize> = (0..FIELDS.len())
            .filter(|&i| glob_match(pattern, FIELDS[i].0))
            .collect();
        if matched.is_empty() {
            return Err(format!(
                "--fields '{pattern}' matches no field; the fields: {}",
                FIELD_NAMES.join(", ")
            ));
        }
        selected.extend(matched);
    }
    selected.sort_unstable();
    selected.dedup();
    Ok(selected)
}

/// `*` matches any run of characters, everything else itself.
fn glob_match(pattern: &str, text: &str) -> bool {
    let (p, t) = (pattern.as_bytes(), text.as_bytes());
    let (mut pi, mut ti) = (0, 0);
    let (mut star, mut mark) = (None, 0);
    while ti < t.len() {
        if pi < p.len() && p[pi] != b'*' && p[pi] == t[ti] {
            pi += 1;
            ti += 1;
        } else if pi < p.len() && p[pi] == b'*' {
            star = Some(pi);
            mark = ti;
            pi += 1;
        } else if let Some(s) = star {
            pi = s + 1;
            mark += 1;
            ti = mark;
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == b'*')
}

/// An MCAP file read record by record (its chunks decompressed one at a time).
struct Records {
    path: PathBuf,
    file: std::fs::File,
    reader: LinearReader,
}

impl Records {
    /// `chunks`: whether chunk contents are wanted (false skips them undecompressed).
    fn open(path: &Path, chunks: bool) -> Result<Self, LogError> {
        let file = std::fs::File::open(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            context: "cannot open the log",
            source,
        })?;
        let options = LinearReaderOptions::default().with_emit_chunks(!chunks);
        Ok(Self {
            path: path.to_path_buf(),
            file,
            reader: LinearReader::new_with_options(options),
        })
    }

    fn next(&mut self) -> Result<Option<Record<'static>>, LogError> {
        loop {
            let request = match self.reader.next_event() {
                None => return Ok(None),
                Some(Err(source)) => {
                    return Err(LogError::Mcap {
                        path: self.path.clone(),
                        context: "cannot read a record",
                        source,
                    })
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    return mcap::parse_record(opcode, data)
                        .map(Record::into_owned)
                        .map(Some)
                        .map_err(|source| LogError::Mcap {
                            path: self.path.clone(),
                            context: "cannot parse a record",
                            source,
                        })
                }
                Some(Ok(LinearReadEvent::ReadRequest(n))) => n,
            };
            let buffer = self.reader.insert(request);
            let read = self.file.read(buffer).map_err(|source| LogError::Io {
                path: self.path.clone(),
                context: "cannot read the log",
                source,
            })?;
            self.reader.notify_read(read);
        }
    }
}

/// What a log says about itself: its metadata records and the scenario it ran.
struct Header {
    run: BTreeMap<String, String>,
    outcome: BTreeMap<String, String>,
    scenario: Option<Vec<u8>>,
}

fn read_header(path: &Path) -> Result<Header, LogError> {
    let mut records = Records::open(path, false)?;
    let mut header = Header {
        run: BTreeMap::new(),
        outcome: BTreeMap::new(),
        scenario: None,
    };
    while let Some(record) = records.next()? {
        match record {
            Record::Metadata(m) if m.name == schema::METADATA_RUN => header.run = m.metadata,
            Record::Metadata(m) if m.name == schema::METADATA_OUTCOME => {
                header.outcome = m.metadata
            }
            Record::Attachment {
                header: a, data, ..
            } if a.name == SCENARIO_ATTACHMENT => header.scenario = Some(data.into_owned()),
            _ => {}
        }
    }
    Ok(header)
}

/// The `/step` messages of a log, in order.
struct Steps {
    records: Records,
    channel: Option<u16>,
    index: u64,
}

impl Steps {
    fn next(&mut self) -> Result<Option<proto::Step>, LogError> {
        while let Some(record) = self.records.next()? {
            match record {
                Record::Channel(c) if c.topic == schema::STEP => {
                    if c.message_encoding != schema::ENCODING {
                        return Err(LogError::Content {
                            path: self.records.path.clone(),
                            what: format!(
                                "topic {} is encoded as '{}', millsim writes {}",
                                schema::STEP,
                                c.message_encoding,
                                schema::ENCODING
                            ),
                        });
                    }
                    self.channel = Some(c.id)
                }
                Record::Message { header, data } if Some(header.channel_id) == self.channel => {
                    let step = proto::Step::decode(&data[..]).map_err(|e| LogError::Decode {
                        path: self.records.path.clone(),
                        topic: schema::STEP.to_string(),
                        schema: schema::STEP_SCHEMA.to_string(),
                        index: self.index as usize,
                        message: e.to_string(),
                    })?;
                    if step.step != self.index {
                        return Err(LogError::Content {
                            path: self.records.path.clone(),
                            what: format!(
                                "message {} on {} is step {}, expected step {}",
                                self.index,
                                schema::STEP,
                                step.step,
                                self.index
                            ),
                        });
                    }
                    self.index += 1;
                    return Ok(Some(step));
                }
                _ => {}
            }
        }
        Ok(None)
    }
}

fn refuse(a: &Path, b: &Path, what: String) -> LogError {
    LogError::NotComparable {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        what,
    }
}

fn meta<'h>(header: &'h Header, path: &Path, key: &str) -> Result<&'h str, LogError> {
    header
        .run
        .get(key)
        .map(String::as_str)
        .ok_or_else(|| LogError::Content {
            path: path.to_path_buf(),
            what: format!(
                "the '{}' metadata has no key '{key}': not a millsim run log",
                schema::METADATA_RUN
            ),
        })
}

/// The first key where two TOML values differ, with both values (`None` when equal).
fn first_difference(a: &toml::Value, b: &toml::Value, at: &str) -> Option<String> {
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let key = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => first_difference(u, v, &key),
                    (u, v) => Some(format!(
                        "{key} = {} in A, {} in B",
                        u.map_or("(absent)".into(), |u| u.to_string()),
                        v.map_or("(absent)".into(), |v| v.to_string())
                    )),
                }
            })
        }
        _ if a == b => None,
        _ => Some(format!("{at} = {a} in A, {b} in B")),
    }
}

/// Checks that the logs ran the same scenario for as many steps, and returns its name and
/// the steps logged.
fn check_comparable(
    a: &Path,
    ha: &Header,
    b: &Path,
    hb: &Header,
) -> Result<(String, u64), LogError> {
    let scenario = |h: &Header, path: &Path| -> Result<toml::Value, LogError> {
        let content = |what: String| LogError::Content {
            path: path.to_path_buf(),
            what,
        };
        let bytes = h
            .scenario
            .as_ref()
            .ok_or_else(|| content(format!("no attachment '{SCENARIO_ATTACHMENT}'")))?;
        let text = std::str::from_utf8(bytes)
            .map_err(|e| content(format!("{SCENARIO_ATTACHMENT} is not UTF-8: {e}")))?;
        text.parse::<toml::Table>()
            .map(toml::Value::Table)
            .map_err(|e| content(format!("{SCENARIO_ATTACHMENT} does not parse: {e}")))
    };
    let (sa, sb) = (scenario(ha, a)?, scenario(hb, b)?);
    if let Some(difference) = first_difference(&sa, &sb, "") {
        return Err(refuse(
            a,
            b,
            format!("they ran different scenarios ({SCENARIO_ATTACHMENT}: {difference})"),
        ));
    }
    for key in ["robot", "dof", "joint_names", "plant_dt_s", "planned_steps"] {
        let (va, vb) = (meta(ha, a, key)?, meta(hb, b, key)?);
        if va != vb {
            return Err(refuse(
                a,
                b,
                format!("metadata {key} = '{va}' in A, '{vb}' in B"),
            ));
        }
    }
    // A lean log lacks fields a full one has: compared, they would read as their defaults
    // (zero) and show as deviations. Logs older than the choice are full.
    let fields = |h: &Header| {
        h.run
            .get(schema::META_LOG_FIELDS)
            .cloned()
            .unwrap_or_else(|| "full".into())
    };
    let (fa, fb) = (fields(ha), fields(hb));
    if fa != fb {
        return Err(refuse(
            a,
            b,
            format!(
                "they log different fields (--log-fields {fa} in A, {fb} in B): fields one \
                 lacks would read as zero; compare logs written with the same --log-fields"
            ),
        ));
    }
    let logged = |h: &Header, path: &Path| -> Result<u64, LogError> {
        let text = h
            .outcome
            .get("steps_logged")
            .ok_or_else(|| LogError::Content {
                path: path.to_path_buf(),
                what: format!(
                    "no '{}' metadata with steps_logged: the log was not finished",
                    schema::METADATA_OUTCOME
                ),
            })?;
        text.parse().map_err(|_| LogError::Content {
            path: path.to_path_buf(),
            what: format!("metadata steps_logged = '{text}' is not a number"),
        })
    };
    let (na, nb) = (logged(ha, a)?, logged(hb, b)?);
    if na != nb {
        let how = |h: &Header| h.outcome.get("outcome").cloned().unwrap_or_default();
        return Err(refuse(
            a,
            b,
            format!(
                "they logged different step counts: {na} in A ({}), {nb} in B ({})",
                how(ha),
                how(hb)
            ),
        ));
    }
    Ok((meta(ha, a, "scenario")?.to_string(), na))
}

/// Compares the logs `a` and `b` step by step on the fields `selected` (indices into
/// [`FIELD_NAMES`], from [`select_fields`]) with relative tolerance `tolerance`.
pub fn diff_logs(
    a: &Path,
    b: &Path,
    selected: &[usize],
    tolerance: f64,
) -> Result<LogDiff, LogError> {
    let (ha, hb) = (read_header(a)?, read_header(b)?);
    let (scenario, steps) = check_comparable(a, &ha, b, &hb)?;
    let controller = |h: &Header| h.run.get("controller").cloned().unwrap_or_default();
    let mut fields: Vec<FieldDiff> = selected
        .iter()
        .map(|&i| FieldDiff {
            field: FIELDS[i].0.to_string(),
            max_abs: 0.0,
            max_rel: 0.0,
            max_rel_step: 0,
            first_exceeding_step: None,
            scale: 0.0,
            shape_mismatch: None,
        })
        .collect();
    let open = |path: &Path| -> Result<Steps, LogError> {
        Ok(Steps {
            records: Records::open(path, true)?,
            channel: None,
            index: 0,
        })
    };
    let (mut sa, mut sb) = (open(a)?, open(b)?);
    let (mut va, mut vb) = (Vec::new(), Vec::new());
    loop {
        let (step_a, step_b) = match (sa.next()?, sb.next()?) {
            (Some(x), Some(y)) => (x, y),
            (None, None) => break,
            (x, _) => {
                let (short, long) = if x.is_none() { (a, b) } else { (b, a) };
                return Err(refuse(
                    a,
                    b,
                    format!(
                        "{} ends after {} steps on {}, {} goes on",
                        short.display(),
                        sa.index.min(sb.index),
                        schema::STEP,
                        long.display()
                    ),
                ));
            }
        };
        let k = step_a.step;
        for (field, &i) in fields.iter_mut().zip(selected) {
            va.clear();
            vb.clear();
            let extract = FIELDS[i].1;
            let (present_a, present_b) = (extract(&step_a, &mut va), extract(&step_b, &mut vb));
            let (abs, rel) = if present_a != present_b || va.len() != vb.len() {
                if field.shape_mismatch.is_none() {
                    let shape = |present: bool, n: usize| {
                        if present {
                            format!("{n} value{}", if n == 1 { "" } else { "s" })
                        } else {
                            "absent".to_string()
                        }
                    };
                    field.shape_mismatch = Some(format!(
                        "step {k}: {} in A, {} in B",
                        shape(present_a, va.len()),
                        shape(present_b, vb.len())
                    ));
                }
                (f64::INFINITY, f64::INFINITY)
            } else {
                field.scale = va
                    .iter()
                    .chain(&vb)
                    .fold(field.scale, |m, x| m.max(x.abs()));
                let abs = va.iter().zip(&vb).fold(0.0f64, |m, (x, y)| {
                    let d = (x - y).abs();
                    if d.is_nan() {
                        f64::INFINITY
                    } else {
                        m.max(d)
                    }
                });
                let rel = if abs == 0.0 { 0.0 } else { abs / field.scale };
                (abs, rel)
            };
            field.max_abs = field.max_abs.max(abs);
            if rel > field.max_rel {
                field.max_rel = rel;
                field.max_rel_step = k;
            }
            if rel > tolerance && field.first_exceeding_step.is_none() {
                field.first_exceeding_step = Some(k);
            }
        }
    }
    if sa.index != steps {
        return Err(LogError::Content {
            path: a.to_path_buf(),
            what: format!(
                "{} messages on {}, its outcome metadata says {steps} steps",
                sa.index,
                schema::STEP
            ),
        });
    }
    let pass = fields.iter().all(|f| f.first_exceeding_step.is_none());
    Ok(LogDiff {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        controllers: [controller(&ha), controller(&hb)],
        scenario,
        steps,
        tolerance,
        fields,
        pass,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_has_a_name() {
        assert_eq!(FIELDS.len(), FIELD_NAMES.len());
        assert!(FIELD_NAMES.iter().all(|n| !n.is_empty()));
    }

    #[test]
    fn patterns_select_fields() {
        assert!(glob_match("joints.*", "joints.position"));
        assert!(glob_match("*.force", "cutting.wrench_base.force"));
        assert!(glob_match("*", "time"));
        assert!(!glob_match("joints.*", "reference.position"));
        assert!(!glob_match("time", "times"));
        let torque = select_fields(&["control.torque".into()]).unwrap_or_default();
        assert_eq!(torque.len(), 1);
        assert_eq!(FIELD_NAMES[torque[0]], "control.torque");
        assert_eq!(select_fields(&["joints.*".into()]).map(|v| v.len()), Ok(8));
        let err = select_fields(&["nothing".into()]).unwrap_err();
        assert!(
            err.contains("'nothing'") && err.contains("joints.position"),
            "{err}"
        );
    }

    fn header(steps_logged: &str, outcome: &str) -> Header {
        let run = [
            ("robot", "r"),
            ("dof", "6"),
            ("joint_names", "a,b"),
            ("plant_dt_s", "0.0001"),
            ("planned_steps", "2000"),
            ("scenario", "paper"),
        ];
        Header {
            run: run
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            outcome: [
                ("steps_logged".to_string(), steps_logged.to_string()),
                ("outcome".to_string(), outcome.to_string()),
            ]
            .into(),
            scenario: Some(b"[timing]\nduration_s = 0.2\n".to_vec()),
        }
    }

    #[test]
    fn logs_of_different_step_counts_are_refused() {
        let (a, b) = (Path::new("a.mcap"), Path::new("b.mcap"));
        let same = check_comparable(
            a,
            &header("2000", "completed"),
            b,
            &header("2000", "completed"),
        );
        assert_eq!(same.ok(), Some(("paper".to_string(), 2000)));
        let err = check_comparable(
            a,
            &header("2000", "completed"),
            b,
            &header("13", "diverged"),
        )
        .map(|_| ())
        .unwrap_err()
        .to_string();
        assert_eq!(
            err,
            "cannot compare a.mcap (A) with b.mcap (B): they logged different step counts: \
             2000 in A (completed), 13 in B (diverged)"
        );
    }

    #[test]
    fn scenario_differences_name_the_key() {
        let a: toml::Value = toml::from_str("[timing]\nduration_s = 0.2\n[x]\ny = 1")
            .unwrap_or_else(|e| panic!("{e}"));
        let b: toml::Value = toml::from_str("[timing]\nduration_s = 0.3\n[x]\ny = 1")
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(first_difference(&a, &a, ""), None);
        assert_eq!(
            first_difference(&a, &b, "").as_deref(),
            Some("timing.duration_s = 0.2 in A, 0.3 in B")
        );
    }
}

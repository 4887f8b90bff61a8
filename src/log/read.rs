//! A log file back into messages, and from the messages alone the run's metrics (the same
//! [`RunMetrics`] through the same [`MetricsAccumulator`], fed the same numbers in the same
//! order, so equal bit for bit) and the Fig. 7 series.

use super::schema::{self, proto};
use super::LogError;
use crate::metrics::{MetricsAccumulator, RunHeader, RunMetrics, StepErrors};
use crate::report::joint_errors_plot::JOINTS;
use crate::scenario::Scenario;
use crate::sinks::tool_pose_errors;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use prost::Message;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Name of the attached scenario (the scenario as run, command-line overrides applied).
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";

/// Everything a log file holds, decoded.
#[derive(Debug, Default)]
pub struct LoggedRun {
    pub path: PathBuf,
    /// The `millsim` metadata record.
    pub run: BTreeMap<String, String>,
    /// The `outcome` metadata record.
    pub outcome: BTreeMap<String, String>,
    /// Attachments by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub joints: Vec<proto::Joints>,
    pub reference: Vec<proto::Reference>,
    pub control: Vec<proto::Control>,
    pub cutting: Vec<proto::Cutting>,
    pub tool: Vec<proto::Tool>,
    pub status: Option<proto::RunStatus>,
    /// Messages on `/tf` and `/scene`.
    pub transforms: usize,
    pub scenes: usize,
}

fn decode<M: Message + Default>(
    path: &Path,
    topic: &str,
    schema: &str,
    index: usize,
    data: &[u8],
) -> Result<M, LogError> {
    M::decode(data).map_err(|e| LogError::Decode {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        schema: schema.to_string(),
        index,
        message: e.to_string(),
    })
}

/// Reads a finished log (one with a summary section) whole.
pub fn read_log(path: &Path) -> Result<LoggedRun, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        context: "cannot read the log",
        source,
    })?;
    let mcap_error = |context| {
        move |source| LogError::Mcap {
            path: path.to_path_buf(),
            context,
            source,
        }
    };
    let content = |what: String| LogError::Content {
        path: path.to_path_buf(),
        what,
    };
    let summary = mcap::Summary::read(&bytes)
        .map_err(mcap_error("cannot read the summary"))?
        .ok_or_else(|| {
            content("no summary section: the log was not finished (the process was killed?)".into())
        })?;
    let mut run = LoggedRun {
        path: path.to_path_buf(),
        ..Default::default()
    };
    for index in &summary.metadata_indexes {
        let record =
            mcap::read::metadata(&bytes, index).map_err(mcap_error("cannot read metadata"))?;
        match record.name.as_str() {
            schema::METADATA_RUN => run.run = record.metadata,
            schema::METADATA_OUTCOME => run.outcome = record.metadata,
            _ => {}
        }
    }
    for index in &summary.attachment_indexes {
        let a = mcap::read::attachment(&bytes, index)
            .map_err(mcap_error("cannot read an attachment"))?;
        run.attachments.insert(a.name, a.data.into_owned());
    }
    let stream = mcap::MessageStream::new(&bytes).map_err(mcap_error("cannot read messages"))?;
    for message in stream {
        let message = message.map_err(mcap_error("cannot read a message"))?;
        let topic = message.channel.topic.as_str();
        let schema_name = message
            .channel
            .schema
            .as_ref()
            .map_or("", |s| s.name.as_str());
        let expected = schema::NUMERIC_TOPICS
            .iter()
            .chain([&(schema::STATUS, schema::STATUS_SCHEMA)])
            .find(|(t, _)| *t == topic)
            .map(|(_, s)| *s);
        if let Some(expected) = expected {
            if schema_name != expected || message.channel.message_encoding != schema::ENCODING {
                return Err(content(format!(
                    "topic {topic} has schema '{schema_name}' ({}), millsim writes {expected} (protobuf)",
                    message.channel.message_encoding
                )));
            }
        }
        let data = &message.data[..];
        let s = schema_name;
        match topic {
            schema::JOINTS => run
                .joints
                .push(decode(path, topic, s, run.joints.len(), data)?),
            schema::REFERENCE => {
                run.reference
                    .push(decode(path, topic, s, run.reference.len(), data)?)
            }
            schema::CONTROL => run
                .control
                .push(decode(path, topic, s, run.control.len(), data)?),
            schema::CUTTING => run
                .cutting
                .push(decode(path, topic, s, run.cutting.len(), data)?),
            schema::TOOL => run.tool.push(decode(path, topic, s, run.tool.len(), data)?),
            schema::STATUS => run.status = Some(decode(path, topic, s, 0, data)?),
            schema::TRANSFORMS => run.transforms += 1,
            schema::SCENE => run.scenes += 1,
            _ => {}
        }
    }
    run.check_steps()?;
    Ok(run)
}

fn vector(v: &Option<proto::Vector3>) -> Vector3<f64> {
    v.as_ref()
        .map_or_else(Vector3::zeros, |v| Vector3::new(v.x, v.y, v.z))
}

fn isometry(p: &Option<proto::Pose>) -> Isometry3<f64> {
    let Some(p) = p else {
        return Isometry3::identity();
    };
    let q = p.orientation.unwrap_or_default();
    // The logged components as they were: no renormalisation, so the angle computed from
    // them is the run's to the bit.
    Isometry3::from_parts(
        Translation3::from(vector(&p.position)),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

fn wrench_parts(w: &Option<proto::Wrench>) -> (Vector3<f64>, Vector3<f64>) {
    w.as_ref()
        .map_or((Vector3::zeros(), Vector3::zeros()), |w| {
            (vector(&w.force), vector(&w.moment))
        })
}

impl LoggedRun {
    /// Steps on every numeric topic.
    pub fn steps(&self) -> usize {
        self.joints.len()
    }

    fn content(&self, what: String) -> LogError {
        LogError::Content {
            path: self.path.clone(),
            what,
        }
    }

    /// Every numeric topic has one message per step, steps 0, 1, 2, ... in order.
    fn check_steps(&self) -> Result<(), LogError> {
        let n = self.joints.len();
        let topics: [(&str, Vec<u64>); 5] = [
            (schema::JOINTS, self.joints.iter().map(|m| m.step).collect()),
            (
                schema::REFERENCE,
                self.reference.iter().map(|m| m.step).collect(),
            ),
            (
                schema::CONTROL,
                self.control.iter().map(|m| m.step).collect(),
            ),
            (
                schema::CUTTING,
                self.cutting.iter().map(|m| m.step).collect(),
            ),
            (schema::TOOL, self.tool.iter().map(|m| m.step).collect()),
        ];
        for (topic, steps) in topics {
            if steps.len() != n {
                return Err(self.content(format!(
                    "{topic} has {} messages, {} has {n}",
                    steps.len(),
                    schema::JOINTS
                )));
            }
            if let Some((k, step)) = steps
                .iter()
                .enumerate()
                .find(|(k, step)| **step != *k as u64)
            {
                return Err(self.content(format!(
                    "message {k} on {topic} is step {step}, expected step {k}"
                )));
            }
        }
        Ok(())
    }

    /// A value of the `millsim` metadata record.
    pub fn meta(&self, key: &str) -> Result<&str, LogError> {
        self.run.get(key).map(String::as_str).ok_or_else(|| {
            self.content(format!(
                "the '{}' metadata has no key '{key}'",
                schema::METADATA_RUN
            ))
        })
    }

    fn meta_parse<T: std::str::FromStr>(&self, key: &str) -> Result<T, LogError> {
        let text = self.meta(key)?;
        text.parse()
            .map_err(|_| self.content(format!("metadata {key} = '{text}' is not a number")))
    }

    pub fn controller(&self) -> Result<&str, LogError> {
        self.meta("controller")
    }

    /// How the run ended: the `/run/status` message.
    pub fn outcome(&self) -> Result<&proto::RunStatus, LogError> {
        self.status.as_ref().ok_or_else(|| {
            self.content(format!(
                "no {} message: the log was not finished",
                schema::STATUS
            ))
        })
    }

    pub fn planned_steps(&self) -> Result<usize, LogError> {
        self.meta_parse("planned_steps")
    }

    pub fn joint_names(&self) -> Result<Vec<String>, LogError> {
        Ok(self
            .meta("joint_names")?
            .split(',')
            .map(str::to_string)
            .collect())
    }

    /// The scenario as run, from its attachment.
    pub fn scenario(&self) -> Result<Scenario, LogError> {
        let bytes = self
            .attachments
            .get(SCENARIO_ATTACHMENT)
            .ok_or_else(|| self.content(format!("no attachment '{SCENARIO_ATTACHMENT}'")))?;
        let text = std::str::from_utf8(bytes)
            .map_err(|e| self.content(format!("{SCENARIO_ATTACHMENT} is not UTF-8: {e}")))?;
        toml::from_str(text)
            .map_err(|e| self.content(format!("{SCENARIO_ATTACHMENT} does not parse: {e}")))
    }

    /// The run's metrics recomputed from the logged messages alone.
    pub fn metrics(&self) -> Result<RunMetrics, LogError> {
        let dof: usize = self.meta_parse("dof")?;
        let transient_s: f64 = self.meta_parse("transient_s")?;
        let mut accumulator = MetricsAccumulator::new(dof, transient_s);
        for k in 0..self.steps() {
            let joints = &self.joints[k];
            let control = &self.control[k];
            let (estimate_force, estimate_moment) = wrench_parts(&control.wrench_estimate_base);
            let (true_force, true_moment) = wrench_parts(&self.cutting[k].wrench_base);
            let tool = &self.tool[k];
            let (position, orientation) =
                tool_pose_errors(&isometry(&tool.actual), &isometry(&tool.desired));
            if joints.error.len() != dof {
                return Err(self.content(format!(
                    "step {k}: {} has {} joint errors, the robot {dof} joints",
                    schema::JOINTS,
                    joints.error.len()
                )));
            }
            accumulator.add(&StepErrors {
                time: joints.time,
                joint_error: &joints.error,
                tool_position_error_m: position,
                tool_orientation_error_rad: orientation,
                wrench_force_error_n: (estimate_force - true_force).norm(),
                wrench_moment_error_nm: (estimate_moment - true_moment).norm(),
                reconstruction_rel_error: control.reconstruction_rel_error,
            });
        }
        Ok(accumulator.finish(RunHeader {
            controller: self.controller()?.to_string(),
            plant_dt_s: self.meta_parse("plant_dt_s")?,
            control_period_steps: self.meta_parse("control_period_steps")?,
            duration_s: self.meta_parse("duration_s")?,
            outcome: self.outcome()?.outcome.clone(),
        }))
    }

    /// The joint errors of every `ceil(planned steps / points)`-th step, for the Fig. 7
    /// plot (the first [`JOINTS`] joints).
    pub fn error_series(&self, points: usize) -> Result<(Vec<f64>, Vec<[f64; JOINTS]>), LogError> {
        let every = self.planned_steps()?.div_ceil(points.max(1)).max(1) as u64;
        let (mut time, mut errors) = (Vec::new(), Vec::new());
        for j in self.joints.iter().filter(|j| j.step % every == 0) {
            let mut e = [0.0; JOINTS];
            for (value, logged) in e.iter_mut().zip(&j.error) {
                *value = *logged;
            }
            time.push(j.time);
            errors.push(e);
        }
        Ok((time, errors))
    }
}

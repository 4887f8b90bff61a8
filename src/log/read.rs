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
    /// The parts of every `/step` message, one entry per step in each: simulated time (s),
    /// and the five groups.
    pub time: Vec<f64>,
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
            content(
                "no summary section: the log was not finished (its run was killed, or its disk \
                 filled up: a streaming reader or `mcap recover` reads its complete chunks)"
                    .into(),
            )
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
        let expected = [
            (schema::STEP, schema::STEP_SCHEMA),
            (schema::STATUS, schema::STATUS_SCHEMA),
        ]
        .into_iter()
        .find(|(t, _)| *t == topic)
        .map(|(_, s)| s);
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
            schema::STEP => {
                let index = run.time.len();
                let step: proto::Step = decode(path, topic, s, index, data)?;
                run.add_step(step, index)?;
            }
            schema::STATUS => run.status = Some(decode(path, topic, s, 0, data)?),
            schema::TRANSFORMS => run.transforms += 1,
            schema::SCENE => run.scenes += 1,
            _ => {}
        }
    }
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
    /// Steps logged on `/step`.
    pub fn steps(&self) -> usize {
        self.time.len()
    }

    fn content(&self, what: String) -> LogError {
        LogError::Content {
            path: self.path.clone(),
            what,
        }
    }

    /// Appends the `index`-th `/step` message: it must be step `index` and hold all five
    /// groups.
    fn add_step(&mut self, step: proto::Step, index: usize) -> Result<(), LogError> {
        if step.step != index as u64 {
            return Err(self.content(format!(
                "message {index} on {} is step {}, expected step {index}",
                schema::STEP,
                step.step
            )));
        }
        let missing = |group: &str| {
            self.content(format!(
                "message {index} on {} has no {group} group",
                schema::STEP
            ))
        };
        let joints = step.joints.ok_or_else(|| missing("joints"))?;
        let reference = step.reference.ok_or_else(|| missing("reference"))?;
        let control = step.control.ok_or_else(|| missing("control"))?;
        let cutting = step.cutting.ok_or_else(|| missing("cutting"))?;
        let tool = step.tool.ok_or_else(|| missing("tool"))?;
        self.time.push(step.time);
        self.joints.push(joints);
        self.reference.push(reference);
        self.control.push(control);
        self.cutting.push(cutting);
        self.tool.push(tool);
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
                    "step {k}: {}.joints has {} joint errors, the robot {dof} joints",
                    schema::STEP,
                    joints.error.len()
                )));
            }
            accumulator.add(&StepErrors {
                time: self.time[k],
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
        for (k, j) in self.joints.iter().enumerate() {
            if k as u64 % every != 0 {
                continue;
            }
            let mut e = [0.0; JOINTS];
            for (value, logged) in e.iter_mut().zip(&j.error) {
                *value = *logged;
            }
            time.push(self.time[k]);
            errors.push(e);
        }
        Ok((time, errors))
    }
}

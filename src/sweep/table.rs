//! The sweep's table: one row per point and controller, built by the parent from the files
//! of the finished points (`points/<id>/result.json` and `metrics.json`), so that every
//! engine gives the same rows and a resumed sweep the same table as an uninterrupted one.

use crate::metrics::RunMetrics;
use crate::run::MetricsFile;
use crate::Error;
use std::path::Path;

/// One cell: a number, a text, or nothing (a metric a failed run does not have).
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Int(i64),
    Float(f64),
    Text(String),
    Empty,
}

impl Cell {
    fn from_toml(value: &toml::Value) -> Cell {
        match value {
            toml::Value::Integer(n) => Cell::Int(*n),
            toml::Value::Float(x) => Cell::Float(*x),
            toml::Value::String(s) => Cell::Text(s.clone()),
            other => Cell::Text(other.to_string()),
        }
    }

    /// As CSV text: floats in Rust's shortest round-trip form, so a reader gets the bits.
    fn csv(&self) -> String {
        match self {
            Cell::Int(n) => n.to_string(),
            Cell::Float(x) => format!("{x:?}"),
            Cell::Text(s) if s.contains([',', '"', '\n', '\r']) => {
                format!("\"{}\"", s.replace('"', "\"\""))
            }
            Cell::Text(s) => s.clone(),
            Cell::Empty => String::new(),
        }
    }
}

/// The scalar metrics of a row, in column order.
pub const SCALAR_METRICS: [&str; 13] = [
    "steps",
    "plant_dt_s",
    "control_period_steps",
    "duration_s",
    "transient_s",
    "convergence_time_s",
    "tool_position_rms_mm",
    "tool_position_max_mm",
    "tool_orientation_rms_mrad",
    "tool_orientation_max_mrad",
    "wrench_force_error_rms_n",
    "wrench_moment_error_rms_nm",
    "reconstruction_rel_error_max",
];

/// The per-joint metrics, each one column per joint (`rms_error_rad_1`, ...).
pub const JOINT_METRICS: [&str; 4] = [
    "rms_error_rad",
    "max_error_rad",
    "rms_error_overall_rad",
    "max_error_overall_rad",
];

fn scalar(m: &RunMetrics, name: &str) -> Cell {
    let opt = |v: Option<f64>| v.map_or(Cell::Empty, Cell::Float);
    match name {
        "steps" => Cell::Int(m.steps as i64),
        "plant_dt_s" => Cell::Float(m.plant_dt_s),
        "control_period_steps" => Cell::Int(i64::from(m.control_period_steps)),
        "duration_s" => Cell::Float(m.duration_s),
        "transient_s" => Cell::Float(m.transient_s),
        "convergence_time_s" => opt(m.convergence_time_s),
        "tool_position_rms_mm" => Cell::Float(m.tool_position_rms_mm),
        "tool_position_max_mm" => Cell::Float(m.tool_position_max_mm),
        "tool_orientation_rms_mrad" => Cell::Float(m.tool_orientation_rms_mrad),
        "tool_orientation_max_mrad" => Cell::Float(m.tool_orientation_max_mrad),
        "wrench_force_error_rms_n" => Cell::Float(m.wrench_force_error_rms_n),
        "wrench_moment_error_rms_nm" => Cell::Float(m.wrench_moment_error_rms_nm),
        "reconstruction_rel_error_max" => opt(m.reconstruction_rel_error_max),
        _ => Cell::Empty,
    }
}

fn joint<'a>(m: &'a RunMetrics, name: &str) -> &'a [f64] {
    match name {
        "rms_error_rad" => &m.rms_error_rad,
        "max_error_rad" => &m.max_error_rad,
        "rms_error_overall_rad" => &m.rms_error_overall_rad,
        "max_error_overall_rad" => &m.max_error_overall_rad,
        _ => &[],
    }
}

/// The table: a header and rows of cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Cell>>,
}

/// What one finished point contributes.
pub struct RowSource<'a> {
    pub id: &'a str,
    pub controller: &'a str,
    pub repeat: u32,
    pub values: &'a [toml::Value],
    pub outcome: &'a str,
    pub message: &'a str,
    /// The run's metrics (completed points).
    pub metrics: Option<&'a RunMetrics>,
}

impl Table {
    pub fn new(keys: &[String], dof: usize) -> Self {
        let mut columns: Vec<String> = ["id", "controller", "repeat"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        columns.extend(keys.iter().cloned());
        columns.push("outcome".into());
        columns.push("message".into());
        columns.extend(SCALAR_METRICS.iter().map(|s| s.to_string()));
        for name in JOINT_METRICS {
            columns.extend((1..=dof).map(|j| format!("{name}_{j}")));
        }
        Self {
            columns,
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, source: &RowSource, dof: usize) {
        let mut row = vec![
            Cell::Text(source.id.to_string()),
            Cell::Text(source.controller.to_string()),
            Cell::Int(i64::from(source.repeat)),
        ];
        row.extend(source.values.iter().map(Cell::from_toml));
        row.push(Cell::Text(source.outcome.to_string()));
        row.push(Cell::Text(source.message.to_string()));
        for name in SCALAR_METRICS {
            row.push(source.metrics.map_or(Cell::Empty, |m| scalar(m, name)));
        }
        for name in JOINT_METRICS {
            for j in 0..dof {
                row.push(
                    source
                        .metrics
                        .and_then(|m| joint(m, name).get(j).copied())
                        .map_or(Cell::Empty, Cell::Float),
                );
            }
        }
        self.rows.push(row);
    }

    pub fn csv(&self) -> String {
        let mut text = self.columns.join(",") + "\n";
        for row in &self.rows {
            text += &row.iter().map(Cell::csv).collect::<Vec<_>>().join(",");
            text += "\n";
        }
        text
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
}

/// The metrics of `controller` in a point's `metrics.json`.
pub fn read_metrics(path: &Path, controller: &str) -> Result<Option<RunMetrics>, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::io(format!("cannot read {}", path.display()), e))?;
    let file: MetricsFile = serde_json::from_str(&text).map_err(|e| {
        Error::Usage(format!(
            "{} is not a millsim metrics file: {e}",
            path.display()
        ))
    })?;
    Ok(file.runs.get(controller).cloned())
}

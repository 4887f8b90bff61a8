//! The sweep file (`SPEC.toml`) and the points it expands to.
//!
//! ```toml
//! [sweep]
//! name = "control_period"
//! scenario = "../paper_scenario.toml"      # relative to this file
//! controllers = ["idpd", "idpd-hc"]
//! repeats = 1                              # optional, default 1
//! plot = { metric = "tool_position_rms_mm", key = "timing.control_period_steps" }  # optional
//!
//! [set]                                    # optional: every point
//! timing.duration_s = 1.0
//!
//! [grid]                                   # dotted scenario keys to lists of values
//! timing.control_period_steps = [1, 2, 5, 10, 20, 40]
//! ```
//!
//! or, instead of `[grid]`, `[random]` with `samples`, `seed` and keys to distributions:
//! `{ uniform = [lo, hi] }`, `{ log_uniform = [lo, hi] }`, `{ integers = [lo, hi] }` (both
//! ends included), `{ choice = [a, b, ...] }`. Every key and value is checked against the base
//! scenario when the file is read (each value alone, through the `--set` machinery), so an
//! unknown key, an empty list or a wrong type is refused naming `grid.KEY` or `random.KEY`.

use crate::control::{ControlError, ControllerSpec};
use crate::model::ModelError;
use crate::scenario::overrides::{self, Setting};
use crate::scenario::Scenario;
use crate::Error;
use rand::{RngExt, SeedableRng};
use std::path::{Path, PathBuf};

/// What to plot after the sweep: a metric (a column of the table) against a swept key.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotSpec {
    pub metric: String,
    pub key: String,
}

/// A parsed and checked sweep file.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    pub path: PathBuf,
    pub name: String,
    /// The base scenario file (resolved against the spec's directory).
    pub scenario_file: PathBuf,
    /// The base scenario, with `[set]` applied.
    pub base: Scenario,
    pub controllers: Vec<String>,
    pub repeats: u32,
    /// The swept keys, in column order.
    pub keys: Vec<String>,
    /// One value per key for each point, in order.
    pub values: Vec<Vec<toml::Value>>,
    pub plot: Option<PlotSpec>,
}

/// A distribution of `[random]`.
#[derive(Clone, Debug, PartialEq)]
enum Distribution {
    Uniform(f64, f64),
    LogUniform(f64, f64),
    Integers(i64, i64),
    Choice(Vec<toml::Value>),
}

fn refuse(path: &Path, key: &str, value: impl std::fmt::Display, reason: &str) -> Error {
    Error::Model(ModelError::BadValue {
        path: path.display().to_string(),
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    })
}

/// Flattens nested tables into dotted keys (`timing.x = [..]` and `"timing.x" = [..]` are
/// one key); `leaf` says when a table is a value rather than a section.
fn flatten(
    prefix: &str,
    table: &toml::Table,
    leaf: &dyn Fn(&toml::Table) -> bool,
    out: &mut Vec<(String, toml::Value)>,
) {
    for (key, value) in table {
        let dotted = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(inner) if !leaf(inner) => flatten(&dotted, inner, leaf, out),
            other => out.push((dotted, other.clone())),
        }
    }
}

const DISTRIBUTIONS: [&str; 4] = ["uniform", "log_uniform", "integers", "choice"];

impl SweepSpec {
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|source| {
            Error::Model(ModelError::Io {
                what: "sweep spec",
                path: path.display().to_string(),
                source,
            })
        })?;
        Self::parse(path, &text)
    }

    /// Parses the text of the sweep file `path` (named in every message).
    pub fn parse(path: &Path, text: &str) -> Result<Self, Error> {
        let root: toml::Table = toml::from_str(text).map_err(|e| {
            Error::Model(ModelError::Syntax {
                path: path.display().to_string(),
                message: e.to_string(),
            })
        })?;
        for key in root.keys() {
            if !["sweep", "set", "grid", "random"].contains(&key.as_str()) {
                return Err(refuse(
                    path,
                    key,
                    "a section",
                    "unknown section (known: sweep, set, grid, random)",
                ));
            }
        }
        let table = |name: &str| -> Result<Option<&toml::Table>, Error> {
            match root.get(name) {
                None => Ok(None),
                Some(toml::Value::Table(t)) => Ok(Some(t)),
                Some(other) => Err(refuse(path, name, other, "must be a section ([name])")),
            }
        };
        let sweep = table("sweep")?
            .ok_or_else(|| refuse(path, "sweep", "missing", "the file needs a [sweep] section"))?;
        for key in sweep.keys() {
            if !["name", "scenario", "controllers", "repeats", "plot"].contains(&key.as_str()) {
                return Err(refuse(
                    path,
                    &format!("sweep.{key}"),
                    &sweep[key],
                    "unknown key (known: name, scenario, controllers, repeats, plot)",
                ));
            }
        }
        let string = |key: &str| -> Result<Option<String>, Error> {
            match sweep.get(key) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(other) => Err(refuse(
                    path,
                    &format!("sweep.{key}"),
                    other,
                    "must be a string",
                )),
            }
        };
        let dir = path.parent().unwrap_or(Path::new("."));
        let name = string("name")?.unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(|| "sweep".into(), |s| s.to_string_lossy().into_owned())
        });
        if let Some(reason) = crate::output::directory_name_refusal(&name) {
            return Err(refuse(path, "sweep.name", format!("{name:?}"), reason));
        }
        let scenario_file = match string("scenario")? {
            Some(file) => dir.join(file),
            None => crate::resources::default_scenario(),
        };
        let controllers = match sweep.get("controllers") {
            None => crate::control::factory::DEFAULT_COMPARISON
                .iter()
                .map(|s| s.to_string())
                .collect(),
            Some(toml::Value::Array(items)) => {
                let mut names = Vec::new();
                for item in items {
                    let Some(name) = item.as_str() else {
                        return Err(refuse(
                            path,
                            "sweep.controllers",
                            item,
                            "must be controller names (strings)",
                        ));
                    };
                    // A built-in, python:MODULE:CLASS or plugin:PATH (a relative PATH from
                    // the directory millsim runs in, as on the command line).
                    if let Err(error) = ControllerSpec::parse(name) {
                        let reason = match error {
                            ControlError::UnknownController { known, .. } => {
                                format!("unknown controller (known: {known})")
                            }
                            other => other.to_string(),
                        };
                        return Err(refuse(path, "sweep.controllers", name, &reason));
                    }
                    if names.iter().any(|n: &String| n == name) {
                        return Err(refuse(path, "sweep.controllers", name, "named twice"));
                    }
                    names.push(name.to_string());
                }
                if names.is_empty() {
                    return Err(refuse(
                        path,
                        "sweep.controllers",
                        "[]",
                        "names no controller",
                    ));
                }
                names
            }
            Some(other) => {
                return Err(refuse(
                    path,
                    "sweep.controllers",
                    other,
                    "must be a list of controller names",
                ))
            }
        };
        let repeats = match sweep.get("repeats") {
            None => 1,
            Some(toml::Value::Integer(n)) if (1..=10_000).contains(n) => *n as u32,
            Some(other) => {
                return Err(refuse(
                    path,
                    "sweep.repeats",
                    other,
                    "must be an integer from 1 to 10000",
                ))
            }
        };
        let plot = match sweep.get("plot") {
            None => None,
            Some(toml::Value::Table(t)) => {
                let get = |k: &str| t.get(k).and_then(|v| v.as_str()).map(str::to_string);
                match (get("metric"), get("key"), t.len()) {
                    (Some(metric), Some(key), 2) => Some(PlotSpec { metric, key }),
                    _ => {
                        return Err(refuse(
                            path,
                            "sweep.plot",
                            toml::Value::Table(t.clone()),
                            "must be { metric = \"COLUMN\", key = \"SWEPT.KEY\" }",
                        ))
                    }
                }
            }
            Some(other) => {
                return Err(refuse(
                    path,
                    "sweep.plot",
                    other,
                    "must be { metric = \"COLUMN\", key = \"SWEPT.KEY\" }",
                ))
            }
        };

        let base = Scenario::load(&scenario_file)?;
        let origin = path.display().to_string();
        let mut fixed = Vec::new();
        if let Some(set) = table("set")? {
            flatten("", set, &|_| false, &mut fixed);
        }
        let mut settings: Vec<Setting> = fixed
            .iter()
            .map(|(key, value)| setting(key, value))
            .collect();
        // A grid of arms: `[set]` may give the other `robot.*` keys, and the base is
        // validated with the grid's first file (every point sets its own).
        if !fixed.iter().any(|(key, _)| key == "robot.file") {
            let first_file = table("grid")?
                .and_then(|grid| grid.get("robot"))
                .and_then(|robot| robot.get("file"))
                .and_then(|files| files.as_array())
                .and_then(|files| files.first());
            if let Some(file) = first_file {
                settings.insert(0, setting("robot.file", file));
            }
        }
        let base = overrides::apply(&base, &settings, &format!("{origin} [set]"))?;

        let (keys, values) = match (table("grid")?, table("random")?) {
            (Some(_), Some(_)) => {
                return Err(refuse(
                    path,
                    "random",
                    "a section",
                    "a sweep has [grid] or [random], not both",
                ))
            }
            (None, None) => {
                return Err(refuse(
                    path,
                    "grid",
                    "missing",
                    "a sweep needs [grid] or [random]",
                ))
            }
            (Some(grid), None) => grid_points(path, grid, &base)?,
            (None, Some(random)) => random_points(path, random, &base)?,
        };
        if let Some(plot) = &plot {
            if !keys.contains(&plot.key) {
                return Err(refuse(
                    path,
                    "sweep.plot.key",
                    &plot.key,
                    &format!("is not a swept key (swept: {})", keys.join(", ")),
                ));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            name,
            scenario_file,
            base,
            controllers,
            repeats,
            keys,
            values,
            plot,
        })
    }

    /// The scenario of point `index` (`[set]` and the point's values applied, validated).
    pub fn scenario(&self, index: usize) -> Result<Scenario, Error> {
        let settings: Vec<Setting> = self
            .keys
            .iter()
            .zip(&self.values[index])
            .map(|(key, value)| setting(key, value))
            .collect();
        Ok(overrides::apply(
            &self.base,
            &settings,
            &format!("{} point {}", self.path.display(), index + 1),
        )?)
    }
}

fn setting(key: &str, value: &toml::Value) -> Setting {
    Setting {
        key: key.to_string(),
        value: value.clone(),
        text: format!("{key}={value}"),
    }
}

/// Each value alone on the base scenario: an unknown key or a wrong type is the file's fault
/// (a value refused only by the scenario's checks is its point's: a row).
fn check_value(
    path: &Path,
    section: &str,
    key: &str,
    value: &toml::Value,
    base: &Scenario,
) -> Result<(), Error> {
    overrides::apply_keys(base, &[setting(key, value)], &path.display().to_string())
        .map_err(|e| refuse(path, &format!("{section}.{key}"), value, &e.to_string()))?;
    Ok(())
}

/// The cartesian product of the keys' lists, the last key varying fastest.
fn grid_points(
    path: &Path,
    grid: &toml::Table,
    base: &Scenario,
) -> Result<(Vec<String>, Vec<Vec<toml::Value>>), Error> {
    let mut entries = Vec::new();
    flatten("", grid, &|_| false, &mut entries);
    if entries.is_empty() {
        return Err(refuse(path, "grid", "{}", "names no key"));
    }
    let mut keys = Vec::new();
    let mut lists = Vec::new();
    for (key, value) in entries {
        let toml::Value::Array(list) = value else {
            return Err(refuse(
                path,
                &format!("grid.{key}"),
                value,
                "must be a list of values",
            ));
        };
        if list.is_empty() {
            return Err(refuse(
                path,
                &format!("grid.{key}"),
                "[]",
                "is an empty list: a grid key needs at least one value",
            ));
        }
        for (i, v) in list.iter().enumerate() {
            check_value(path, "grid", &key, v, base)?;
            // One point per value: a repeated value was counted as runs of one point
            // directory, computed again (and at once) into it.
            if list[..i].contains(v) {
                return Err(refuse(
                    path,
                    &format!("grid.{key}"),
                    v,
                    "is listed twice: each value is one point (sweep.repeats runs a point \
                     again)",
                ));
            }
        }
        keys.push(key);
        lists.push(list);
    }
    let mut points: Vec<Vec<toml::Value>> = vec![Vec::new()];
    for list in &lists {
        points = points
            .into_iter()
            .flat_map(|prefix| {
                list.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push(v.clone());
                    p
                })
            })
            .collect();
    }
    Ok((keys, points))
}

fn number(path: &Path, key: &str, value: &toml::Value) -> Result<f64, Error> {
    match value {
        toml::Value::Float(x) if x.is_finite() => Ok(*x),
        toml::Value::Integer(n) => Ok(*n as f64),
        other => Err(refuse(path, key, other, "must be a finite number")),
    }
}

fn distribution(path: &Path, key: &str, table: &toml::Table) -> Result<Distribution, Error> {
    let shape = "must be one of { uniform = [lo, hi] }, { log_uniform = [lo, hi] }, { integers = [lo, hi] }, { choice = [a, b, ...] }";
    let (kind, value) = match table.iter().next() {
        Some((k, v)) if table.len() == 1 => (k.as_str(), v),
        _ => return Err(refuse(path, key, toml::Value::Table(table.clone()), shape)),
    };
    let Some(items) = value.as_array() else {
        return Err(refuse(path, key, value, shape));
    };
    let pair = || -> Result<(f64, f64), Error> {
        match items.as_slice() {
            [lo, hi] => {
                let (lo, hi) = (number(path, key, lo)?, number(path, key, hi)?);
                if lo <= hi {
                    Ok((lo, hi))
                } else {
                    Err(refuse(path, key, value, "needs lo <= hi"))
                }
            }
            _ => Err(refuse(path, key, value, "needs two numbers [lo, hi]")),
        }
    };
    Ok(match kind {
        "uniform" => {
            let (lo, hi) = pair()?;
            Distribution::Uniform(lo, hi)
        }
        "log_uniform" => {
            let (lo, hi) = pair()?;
            if lo <= 0.0 {
                return Err(refuse(path, key, value, "log_uniform needs 0 < lo"));
            }
            Distribution::LogUniform(lo, hi)
        }
        "integers" => match items.as_slice() {
            [toml::Value::Integer(lo), toml::Value::Integer(hi)] if lo <= hi => {
                Distribution::Integers(*lo, *hi)
            }
            _ => {
                return Err(refuse(
                    path,
                    key,
                    value,
                    "integers needs two integers [lo, hi], lo <= hi",
                ))
            }
        },
        "choice" if !items.is_empty() => Distribution::Choice(items.clone()),
        "choice" => return Err(refuse(path, key, "[]", "is an empty choice")),
        _ => return Err(refuse(path, key, toml::Value::Table(table.clone()), shape)),
    })
}

/// `samples` draws of every key from ChaCha8 seeded with `seed`, keys drawn in order.
fn random_points(
    path: &Path,
    random: &toml::Table,
    base: &Scenario,
) -> Result<(Vec<String>, Vec<Vec<toml::Value>>), Error> {
    let samples = match random.get("samples") {
        Some(toml::Value::Integer(n)) if (1..=1_000_000).contains(n) => *n as usize,
        Some(other) => {
            return Err(refuse(
                path,
                "random.samples",
                other,
                "must be an integer from 1 to 1000000",
            ))
        }
        None => {
            return Err(refuse(
                path,
                "random.samples",
                "missing",
                "[random] needs samples = N",
            ))
        }
    };
    let seed = match random.get("seed") {
        Some(toml::Value::Integer(n)) if *n >= 0 => *n as u64,
        Some(other) => {
            return Err(refuse(
                path,
                "random.seed",
                other,
                "must be a non-negative integer",
            ))
        }
        None => {
            return Err(refuse(
                path,
                "random.seed",
                "missing",
                "[random] needs seed = S (a rerun draws the same points)",
            ))
        }
    };
    let mut rest = random.clone();
    rest.remove("samples");
    rest.remove("seed");
    let mut entries = Vec::new();
    let is_distribution = |t: &toml::Table| t.keys().any(|k| DISTRIBUTIONS.contains(&k.as_str()));
    flatten("", &rest, &is_distribution, &mut entries);
    if entries.is_empty() {
        return Err(refuse(path, "random", "{}", "names no key to draw"));
    }
    let mut keys = Vec::new();
    let mut distributions = Vec::new();
    for (key, value) in entries {
        let dotted = format!("random.{key}");
        let toml::Value::Table(table) = &value else {
            return Err(refuse(
                path,
                &dotted,
                &value,
                "must be a distribution such as { uniform = [0.5, 1.5] }",
            ));
        };
        let d = distribution(path, &dotted, table)?;
        // The ends (or every choice) alone on the base scenario: the key and type are right.
        let probes: Vec<toml::Value> = match &d {
            Distribution::Uniform(lo, hi) | Distribution::LogUniform(lo, hi) => {
                vec![toml::Value::Float(*lo), toml::Value::Float(*hi)]
            }
            Distribution::Integers(lo, hi) => {
                vec![toml::Value::Integer(*lo), toml::Value::Integer(*hi)]
            }
            Distribution::Choice(items) => items.clone(),
        };
        for probe in &probes {
            check_value(path, "random", &key, probe, base)?;
        }
        keys.push(key);
        distributions.push(d);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let points = (0..samples)
        .map(|_| {
            distributions
                .iter()
                .map(|d| match d {
                    Distribution::Uniform(lo, hi) => {
                        toml::Value::Float(lo + (hi - lo) * rng.random::<f64>())
                    }
                    Distribution::LogUniform(lo, hi) => toml::Value::Float(
                        (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp(),
                    ),
                    Distribution::Integers(lo, hi) => {
                        toml::Value::Integer(rng.random_range(*lo..=*hi))
                    }
                    Distribution::Choice(items) => items[rng.random_range(0..items.len())].clone(),
                })
                .collect()
        })
        .collect();
    Ok((keys, points))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(body: &str) -> Result<SweepSpec, String> {
        let text = format!(
            "[sweep]\nscenario = \"{}\"\n{body}",
            crate::resources::default_scenario().display()
        );
        SweepSpec::parse(Path::new("spec.toml"), &text).map_err(|e| e.to_string())
    }

    #[test]
    fn a_grid_is_the_product_of_its_lists_last_key_fastest() {
        let s = parse("[grid]\ntiming.control_period_steps = [1, 2]\n\"controller.coefficient_scale\" = [0.5, 1.0, 1.5]\n").unwrap();
        assert_eq!(
            s.keys,
            [
                "controller.coefficient_scale",
                "timing.control_period_steps"
            ]
        );
        assert_eq!(s.values.len(), 6);
        assert_eq!(
            s.values[1],
            [toml::Value::Float(0.5), toml::Value::Integer(2)]
        );
        let third = s.scenario(2).unwrap();
        assert_eq!(third.controller.coefficient_scale, Some(1.0));
        assert_eq!(third.timing.control_period_steps, 1);
        assert_eq!(s.controllers, ["idpd", "idpd-hc"]);
    }

    #[test]
    fn controllers_may_be_python_classes_and_plugins() {
        let s = parse("controllers = [\"idpd\", \"plugin:./libidpd.so\", \"python:my.mod:Pd\"]\n[grid]\ntiming.control_period_steps = [1]\n").unwrap();
        assert_eq!(
            s.controllers,
            ["idpd", "plugin:./libidpd.so", "python:my.mod:Pd"]
        );
    }

    #[test]
    fn random_draws_are_seeded_and_within_their_ranges() {
        let body = "[random]\nsamples = 50\nseed = 3\ntiming.control_period_steps = { integers = [1, 40] }\ncontroller.coefficient_scale = { uniform = [0.5, 1.5] }\n";
        let a = parse(body).unwrap();
        assert_eq!(
            a.values,
            parse(body).unwrap().values,
            "same seed, same points"
        );
        for point in &a.values {
            let scale = point[0].as_float().unwrap();
            let period = point[1].as_integer().unwrap();
            assert!(
                (0.5..=1.5).contains(&scale) && (1..=40).contains(&period),
                "{point:?}"
            );
        }
    }

    #[test]
    fn bad_specs_are_refused_by_key() {
        for (body, needle) in [
            ("[grid]\ntiming.nosuch = [1]\n", "grid.timing.nosuch"),
            ("[grid]\ntiming.control_period_steps = []\n", "grid.timing.control_period_steps"),
            ("[grid]\ntiming.control_period_steps = [\"fast\"]\n", "grid.timing.control_period_steps"),
            ("[grid]\ntiming.control_period_steps = 5\n", "grid.timing.control_period_steps"),
            ("[grid]\n", "grid"),
            ("[grid]\ncontroller.coefficient_scale = [1.0, 1.0]\n", "is listed twice"),
            ("repeats = \"two\"\n[grid]\ntiming.control_period_steps = [1]\n", "sweep.repeats"),
            ("controllers = [\"pid\"]\n[grid]\ntiming.control_period_steps = [1]\n", "sweep.controllers"),
            ("controllers = [\"plugin:\"]\n[grid]\ntiming.control_period_steps = [1]\n", "plugin:PATH.so"),
            ("colour = 1\n[grid]\ntiming.control_period_steps = [1]\n", "sweep.colour"),
            ("[grids]\nx = [1]\n", "grids"),
            ("[random]\nsamples = 3\nseed = 1\ncontroller.coefficient_scale = { gauss = [1, 2] }\n", "random.controller.coefficient_scale"),
            ("[random]\nseed = 1\ncontroller.coefficient_scale = { uniform = [1, 2] }\n", "random.samples"),
            ("[random]\nsamples = 2\nseed = 1\ntiming.control_period_steps = { uniform = [\"a\", 2] }\n", "random.timing.control_period_steps"),
            ("plot = { metric = \"x\", key = \"timing.duration_s\" }\n[grid]\ntiming.control_period_steps = [1]\n", "sweep.plot.key"),
            ("[set]\ntiming.duration = 1\n[grid]\ntiming.control_period_steps = [1]\n", "timing.duration"),
        ] {
            let error = parse(body).unwrap_err();
            assert!(error.contains(needle), "{body}: {error}");
            assert!(error.contains("spec.toml"), "names the file: {error}");
        }
    }
}

//! `--set KEY=VALUE`: a dotted scenario key and a TOML value (`timing.duration_s=1`,
//! `sensing.mode=encoder`, `plant.armature_kg_m2=[1, 1, 1, 0.1, 0.1, 0.1]`). A value that is
//! not TOML (a bare word) is taken as a string. The scenario is edited as TOML and read back
//! with the same checks as the file, so an unknown key or a wrong type is refused by name.

use super::Scenario;
use crate::model::ModelError;

/// One parsed `--set`.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    pub key: String,
    pub value: toml::Value,
    /// As written, for messages.
    pub text: String,
}

impl std::str::FromStr for Setting {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        // One line, as it came from one shell word: a line break or another control
        // character would otherwise be echoed into the (one-line) error messages.
        if let Some(c) = text.chars().find(|c| c.is_control()) {
            return Err(format!(
                "{text:?} holds the control character {c:?}: a --set is one KEY=VALUE on one \
                 line"
            ));
        }
        let Some((key, value)) = text.split_once('=') else {
            return Err(format!(
                "'{text}' is not KEY=VALUE (for example --set sensing.mode=encoder)"
            ));
        };
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|part| part.trim().is_empty()) {
            return Err(format!(
                "'{text}': the key must be a dotted scenario key such as timing.duration_s"
            ));
        }
        let value_text = value.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {value_text}")) {
            Ok(mut table) => table
                .remove("v")
                .unwrap_or(toml::Value::String(value_text.into())),
            Err(_) => toml::Value::String(value_text.into()),
        };
        let value = relative_to_current_dir(key, value);
        Ok(Setting {
            key: key.to_string(),
            value,
            text: text.to_string(),
        })
    }
}

/// Scenario keys that hold paths. In a file they are relative to the file; given on the
/// command line (or from Python), to the current directory, so they are made absolute here.
pub const PATH_KEYS: [&str; 3] = ["robot.file", "robot.package_path", "path.file"];

/// `value` of `key` with a relative path (or each of a list) joined to the current directory.
fn relative_to_current_dir(key: &str, value: toml::Value) -> toml::Value {
    if !PATH_KEYS.contains(&key) {
        return value;
    }
    let Ok(cwd) = std::env::current_dir() else {
        return value;
    };
    let absolute = |v: toml::Value| match v {
        toml::Value::String(text) if std::path::Path::new(&text).is_relative() => {
            toml::Value::String(cwd.join(text).to_string_lossy().into_owned())
        }
        other => other,
    };
    match value {
        toml::Value::Array(items) => toml::Value::Array(items.into_iter().map(absolute).collect()),
        other => absolute(other),
    }
}

/// `scenario` with every setting applied in order, read back and validated; `origin` names
/// the scenario file for messages.
pub fn apply(
    scenario: &Scenario,
    settings: &[Setting],
    origin: &str,
) -> Result<Scenario, ModelError> {
    if settings.is_empty() {
        return Ok(scenario.clone());
    }
    let result = apply_keys(scenario, settings, origin)?;
    result.validate(&format!("{origin} with --set"))?;
    Ok(result)
}

/// As [`apply`] without the final validation: only unknown keys and wrong types are refused.
/// A sweep checks its keys with it, leaving values that are wrong only in combination (a
/// transient longer than the run) to the point that has them.
pub fn apply_keys(
    scenario: &Scenario,
    settings: &[Setting],
    origin: &str,
) -> Result<Scenario, ModelError> {
    let bad = |setting: &Setting, reason: String| ModelError::BadValue {
        path: format!("{origin} with --set"),
        key: setting.key.clone(),
        // As written (one line): TOML would print a string holding "\n" as a multi-line
        // literal.
        value: setting
            .text
            .split_once('=')
            .map_or(String::new(), |(_, v)| v.trim().to_string()),
        // serde echoes a refused string as it is ("unknown variant `a<LF>b`").
        reason: crate::model::one_line(&reason),
    };
    let text = toml::to_string(scenario).map_err(|e| ModelError::Syntax {
        path: origin.to_string(),
        message: format!("cannot write the scenario as TOML: {e}"),
    })?;
    let mut root: toml::Table = toml::from_str(&text).map_err(|e| ModelError::Syntax {
        path: origin.to_string(),
        message: format!("cannot read the scenario back: {}", e.message()),
    })?;
    for setting in settings {
        let parts: Vec<&str> = setting.key.split('.').map(str::trim).collect();
        let (last, sections) = parts.split_last().unwrap_or((&"", &[]));
        let mut table = &mut root;
        for (depth, part) in sections.iter().enumerate() {
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(inner) => inner,
                _ => {
                    return Err(bad(
                        setting,
                        format!("`{}` is a value, not a section", parts[..=depth].join(".")),
                    ))
                }
            };
        }
        table.insert(last.to_string(), setting.value.clone());
        // Read back after each setting so the message names the setting at fault.
        let text = toml::to_string(&root).map_err(|e| bad(setting, e.to_string()))?;
        if let Err(e) = toml::from_str::<Scenario>(&text) {
            return Err(bad(setting, e.message().to_string()));
        }
    }
    let text = toml::to_string(&root).map_err(|e| ModelError::Syntax {
        path: origin.to_string(),
        message: e.to_string(),
    })?;
    let mut result: Scenario = toml::from_str(&text).map_err(|e| ModelError::Syntax {
        path: format!("{origin} with --set"),
        message: e.message().to_string(),
    })?;
    result.base_dir = scenario.base_dir.clone();
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scenario {
        Scenario::load(&crate::resources::default_scenario()).unwrap()
    }

    fn set(texts: &[&str]) -> Result<Scenario, String> {
        let settings: Vec<Setting> = texts.iter().map(|t| t.parse().unwrap()).collect();
        apply(&paper(), &settings, "paper.toml").map_err(|e| e.to_string())
    }

    #[test]
    fn settings_reach_their_keys() {
        let s = set(&[
            "timing.duration_s=1.5",
            "sensing.mode=encoder",
            "sensing.gear_ratio=100",
            "plant.armature_kg_m2=[1, 1, 1, 0.1, 0.1, 0.1]",
        ])
        .unwrap();
        assert_eq!(s.timing.duration_s, 1.5);
        let sensing = s.sensing.unwrap();
        assert_eq!(sensing.mode, crate::sensing::SensingMode::Encoder);
        assert_eq!(
            sensing.gear_ratio,
            Some(crate::scenario::PerJoint::One(100.0))
        );
        assert!(matches!(
            s.plant.armature_kg_m2,
            Some(crate::scenario::PerJoint::Each(ref v)) if v.len() == 6
        ));
        assert_eq!(set(&[]).unwrap(), paper());
    }

    #[test]
    fn unknown_keys_wrong_types_and_bad_values_are_refused_by_key() {
        for (texts, needle) in [
            (vec!["sensing.moed=encoder"], "sensing.moed"),
            (vec!["timing.duration=1"], "timing.duration"),
            (vec!["nosuch.key=1"], "nosuch.key"),
            (vec!["timing.duration_s=fast"], "timing.duration_s"),
            (vec!["timing.duration_s.x=1"], "timing.duration_s"),
            (
                vec!["sensing.mode=encoder", "sensing.noise_rad=nan"],
                "sensing.noise_rad",
            ),
            (
                vec!["sensing.mode=encoder", "sensing.counts_per_rev=0"],
                "sensing.counts_per_rev",
            ),
            (vec!["sensing.gear_ratio=100"], "sensing.gear_ratio"),
        ] {
            let error = set(&texts).unwrap_err();
            assert!(error.contains(needle), "{texts:?}: {error}");
        }
        assert!("no-equals".parse::<Setting>().is_err());
        assert!("=1".parse::<Setting>().is_err());
    }
}

//! The work cell of the model file: the workpiece (`[workpiece]`) and the clamping
//! platform under it (`[platform]`), converted to SI once and validated.
//!
//! Each is a box with its edges along the base axes (l along x, w along y, c along z),
//! placed by the centre of its top face in the base frame 0. The path lies on the
//! workpiece's top face ([`crate::path`]); the emitted files draw both boxes
//! ([`crate::emit`]).
//!
//! Guarantees: every size is positive and finite, every centre coordinate finite; a bad
//! value is a [`ModelError::BadValue`] naming the key as written in the file
//! (`workpiece.size_mm[1]`) and the value; an unknown key is refused. A section that gives
//! neither `size_mm` nor `top_face_center_mm` places no box; one that gives only one of
//! them is refused.

use super::robot_file::section;
use super::ModelError;
use nalgebra::Vector3;
use serde::Deserialize;

/// mm -> m. A multiplication (not the division of [`super::robot_file`]): the emitted
/// files and the path have always been computed this way, and the committed files are
/// checked byte for byte.
const MM: f64 = 1e-3;

/// `[workpiece]` as written in the file.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorkpieceSection {
    /// Accepted, not used (the force model takes `process.workpiece_material`).
    #[serde(default)]
    pub material: Option<String>,
    /// Brinell hardness. Accepted, not used.
    #[serde(default)]
    pub hardness_hb: Option<f64>,
    /// l, w, c.
    #[serde(default)]
    pub size_mm: Option<[f64; 3]>,
    /// Base frame.
    #[serde(default)]
    pub top_face_center_mm: Option<[f64; 3]>,
}

/// `[platform]` as written in the file.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlatformSection {
    /// Accepted, not used.
    #[serde(default)]
    pub material: Option<String>,
    /// l, w, c.
    #[serde(default)]
    pub size_mm: Option<[f64; 3]>,
    /// Base frame.
    #[serde(default)]
    pub top_face_center_mm: Option<[f64; 3]>,
}

/// A box with its edges along the base axes, SI, base frame, validated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkBox {
    /// l, w, c (edge lengths along x, y, z), m; each positive.
    pub size: Vector3<f64>,
    /// Centre of the top face (the face at the largest z), m.
    pub top_face_center: Vector3<f64>,
}

impl WorkBox {
    /// Centre of the box: the top face centre lowered by half the height c.
    pub fn center(&self) -> Vector3<f64> {
        self.top_face_center - Vector3::new(0.0, 0.0, self.size.z / 2.0)
    }
}

/// What stands in front of the robot. `None`: the file has no such section, or the
/// section places no box.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Workcell {
    pub workpiece: Option<WorkBox>,
    pub platform: Option<WorkBox>,
}

/// Reads `[workpiece]` and `[platform]` out of a parsed model file, ignoring every other
/// section; both are optional. `path` labels the messages.
pub fn workcell_from_table(table: &toml::Table, path: &str) -> Result<Workcell, ModelError> {
    let workpiece: Option<WorkpieceSection> = if table.contains_key("workpiece") {
        Some(section(table, "workpiece", path)?)
    } else {
        None
    };
    let platform: Option<PlatformSection> = if table.contains_key("platform") {
        Some(section(table, "platform", path)?)
    } else {
        None
    };
    workcell_from_sections(path, workpiece.as_ref(), platform.as_ref())
}

/// Converts the two sections to SI and validates them; `path` labels the messages.
pub fn workcell_from_sections(
    path: &str,
    workpiece: Option<&WorkpieceSection>,
    platform: Option<&PlatformSection>,
) -> Result<Workcell, ModelError> {
    let workpiece = match workpiece {
        Some(w) => top_face_box(path, "workpiece", w.size_mm, w.top_face_center_mm)?,
        None => None,
    };
    let platform = match platform {
        Some(p) => top_face_box(path, "platform", p.size_mm, p.top_face_center_mm)?,
        None => None,
    };
    Ok(Workcell {
        workpiece,
        platform,
    })
}

/// The box of section `name`, if it gives both keys.
fn top_face_box(
    path: &str,
    name: &str,
    size_mm: Option<[f64; 3]>,
    top_face_center_mm: Option<[f64; 3]>,
) -> Result<Option<WorkBox>, ModelError> {
    let bad = |key: String, value: String, reason: String| ModelError::BadValue {
        path: path.to_string(),
        key,
        value,
        reason,
    };
    let (size_mm, top_mm) = match (size_mm, top_face_center_mm) {
        (Some(size), Some(top)) => (size, top),
        (None, None) => return Ok(None),
        (Some(_), None) | (None, Some(_)) => {
            let (missing, given) = match size_mm {
                Some(_) => ("top_face_center_mm", "size_mm"),
                None => ("size_mm", "top_face_center_mm"),
            };
            return Err(bad(
                format!("{name}.{missing}"),
                "(missing)".into(),
                format!("is needed with {name}.{given}: give both or neither"),
            ));
        }
    };
    for (i, v) in size_mm.iter().enumerate() {
        if !v.is_finite() {
            return Err(bad(
                format!("{name}.size_mm[{i}]"),
                v.to_string(),
                "must be a finite number".into(),
            ));
        }
        if *v <= 0.0 {
            return Err(bad(
                format!("{name}.size_mm[{i}]"),
                v.to_string(),
                "must be positive".into(),
            ));
        }
    }
    for (i, v) in top_mm.iter().enumerate() {
        if !v.is_finite() {
            return Err(bad(
                format!("{name}.top_face_center_mm[{i}]"),
                v.to_string(),
                "must be a finite number".into(),
            ));
        }
    }
    Ok(Some(WorkBox {
        size: Vector3::from(size_mm) * MM,
        top_face_center: Vector3::from(top_mm) * MM,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE1: &str = include_str!("../../models/table1_robot.toml");

    /// The shipped file's table without `drop`, with the sections of `extra` added.
    fn table(drop: &[&str], extra: &str) -> toml::Table {
        let mut table: toml::Table = toml::from_str(TABLE1).unwrap();
        for key in drop {
            table.remove(*key);
        }
        let extra: toml::Table = toml::from_str(extra).unwrap();
        table.extend(extra);
        table
    }

    fn bad_value(drop: &[&str], extra: &str) -> (String, String) {
        match workcell_from_table(&table(drop, extra), "t.toml") {
            Err(ModelError::BadValue { key, value, .. }) => (key, value),
            other => panic!("expected BadValue, got {other:?}"),
        }
    }

    #[test]
    fn shipped_file_converts_to_si() {
        let cell = workcell_from_table(&table(&[], ""), "t.toml").unwrap();
        let workpiece = cell.workpiece.expect("[workpiece] places a box");
        // One product by 1e-3 each: 1e-15 covers its rounding.
        assert!((workpiece.size - Vector3::new(0.2, 0.2, 0.05)).norm() < 1e-15);
        assert!((workpiece.top_face_center - Vector3::new(1.2966, -0.136, 0.765)).norm() < 1e-15);
        assert!((workpiece.center() - Vector3::new(1.2966, -0.136, 0.74)).norm() < 1e-15);
        let platform = cell.platform.expect("[platform] places a box");
        assert!((platform.size - Vector3::new(1.14, 0.6, 0.715)).norm() < 1e-15);
        // The platform stands on the floor z = 0.
        assert!(platform.center().z - platform.size.z / 2.0 == 0.0);
    }

    #[test]
    fn absent_sections_and_sections_without_a_box_place_nothing() {
        let cell = workcell_from_table(&table(&["workpiece", "platform"], ""), "t.toml").unwrap();
        assert_eq!(cell, Workcell::default());
        let cell = workcell_from_table(
            &table(
                &["workpiece"],
                "[workpiece]\nmaterial = \"Ti6Al4V\"\nhardness_hb = 334.0\n",
            ),
            "t.toml",
        )
        .unwrap();
        assert_eq!(cell.workpiece, None);
        assert!(cell.platform.is_some());
    }

    #[test]
    fn half_a_box_is_refused() {
        let (key, value) = bad_value(&["platform"], "[platform]\nsize_mm = [1.0, 2.0, 3.0]\n");
        assert_eq!(
            (key.as_str(), value.as_str()),
            ("platform.top_face_center_mm", "(missing)")
        );
        let (key, _) = bad_value(
            &["workpiece"],
            "[workpiece]\ntop_face_center_mm = [1.0, 2.0, 3.0]\n",
        );
        assert_eq!(key, "workpiece.size_mm");
    }

    #[test]
    fn bad_sizes_and_centres_name_the_key_and_value() {
        let cases = [
            (
                "workpiece",
                "size_mm = [200.0, -2.0, 50.0]",
                "workpiece.size_mm[1]",
                "-2",
            ),
            (
                "workpiece",
                "size_mm = [200.0, 200.0, 0.0]",
                "workpiece.size_mm[2]",
                "0",
            ),
            (
                "platform",
                "size_mm = [inf, 600.0, 715.0]",
                "platform.size_mm[0]",
                "inf",
            ),
        ];
        for (name, line, want_key, want_value) in cases {
            let extra = format!("[{name}]\n{line}\ntop_face_center_mm = [0.0, 0.0, 0.0]\n");
            let (key, value) = bad_value(&[name], &extra);
            assert_eq!(
                (key.as_str(), value.as_str()),
                (want_key, want_value),
                "{line}"
            );
        }
        let (key, value) = bad_value(
            &["workpiece"],
            "[workpiece]\nsize_mm = [1.0, 2.0, 3.0]\ntop_face_center_mm = [0.0, nan, 0.0]\n",
        );
        assert_eq!(
            (key.as_str(), value.as_str()),
            ("workpiece.top_face_center_mm[1]", "NaN")
        );
        let message = workcell_from_table(
            &table(
                &["workpiece"],
                "[workpiece]\nsize_mm = [1.0, -2.0, 3.0]\ntop_face_center_mm = [0.0, 0.0, 0.0]\n",
            ),
            "t.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            message.contains("t.toml") && message.contains("`workpiece.size_mm[1]` = -2"),
            "{message}"
        );
    }

    #[test]
    fn unknown_keys_are_refused() {
        for name in ["workpiece", "platform"] {
            let extra = format!("[{name}]\nsize_mm = [1.0, 2.0, 3.0]\ncolour = 1\n");
            let message = workcell_from_table(&table(&[name], &extra), "t.toml")
                .unwrap_err()
                .to_string();
            assert!(
                message.contains(name) && message.contains("colour"),
                "{message}"
            );
        }
        // The platform has no hardness.
        let message = workcell_from_table(
            &table(&["platform"], "[platform]\nhardness_hb = 200.0\n"),
            "t.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(message.contains("hardness_hb"), "{message}");
    }
}

//! The tool, the cutting process and the cutting-force coefficients of the model file
//! (`[tool]`, `[process]`, `[[cutting_case]]`), converted to SI once and validated.
//!
//! The file keeps the seed paper's units in the key names (`_mm`, `_m_per_min`,
//! `_n_per_mm2`, ...); the types here hold SI only (m, s, rad, N/m^2, N/m). Every value is
//! checked on the way in, and a bad one is a [`ModelError::BadValue`] that names the key as
//! written in the file (`process.radial_width_mm`, `cutting_case[1] (case 2).ktc_n_per_mm2`)
//! and the value. What the numbers mean in the force model is documented in
//! [`crate::cutting`].

use super::robot_file::{parse_table, read_model_text, section};
use super::ModelError;
use serde::Deserialize;
use std::path::Path;

const MM: f64 = 1e-3;
/// N/mm^2 -> N/m^2.
const N_PER_MM2: f64 = 1e6;
/// N/mm -> N/m.
const N_PER_MM: f64 = 1e3;
/// m/min -> m/s.
const M_PER_MIN: f64 = 1.0 / 60.0;

/// Upper bound on `process.axial_slices`: more buys nothing and costs time per step.
const MAX_AXIAL_SLICES: i64 = 10_000;
/// Upper bound on `tool.teeth`, only to catch typing errors.
const MAX_TEETH: i64 = 64;

/// `[tool]` as written in the file.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ToolSection {
    pub material: String,
    /// D_1 of Table 1.
    pub cutting_diameter_mm: f64,
    /// D_2 of Table 1.
    pub shank_diameter_mm: f64,
    /// L_1 of Table 1.
    pub overall_length_mm: f64,
    /// L_2 of Table 1.
    pub flute_length_mm: f64,
    /// Z of Table 1. Signed so that a zero or negative count gets a message naming the key.
    pub teeth: i64,
}

/// `[process]` as written in the file.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProcessSection {
    #[serde(default)]
    pub source: Option<String>,
    pub workpiece_material: String,
    #[serde(default)]
    pub coolant: Option<String>,
    /// v_c.
    pub cutting_speed_m_per_min: f64,
    /// v_r.
    pub feed_velocity_mm_per_s: f64,
    /// S_z.
    pub feed_per_tooth_mm: f64,
    /// Which key gives the chip feed c: `"feed_per_tooth_mm"` or `"feed_velocity_mm_per_s"`.
    pub chip_feed_from: String,
    /// B.
    pub radial_width_mm: f64,
    /// h of Table 1 (called a in the force model, to keep h for the chip thickness).
    pub axial_depth_mm: f64,
    /// `"down"` (climb) or `"up"` (conventional).
    pub milling_mode: String,
    pub helix_angle_deg: f64,
    pub axial_slices: i64,
    #[serde(default)]
    pub spindle_angle_at_start_deg: f64,
}

/// One `[[cutting_case]]` as written in the file (a row of Table 2).
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CuttingCaseSection {
    pub case: i64,
    #[serde(default)]
    pub source: Option<String>,
    pub ktc_n_per_mm2: f64,
    pub krc_n_per_mm2: f64,
    pub kac_n_per_mm2: f64,
    pub kte_n_per_mm: f64,
    pub kre_n_per_mm: f64,
    pub kae_n_per_mm: f64,
}

/// A flat end mill, SI: `[tool]` and nothing else (its helix angle is a key of
/// `[process]`, so it is [`MillingProcess::helix_angle`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Tool {
    pub material: String,
    /// D (D_1 of Table 1), m.
    pub diameter: f64,
    /// D_2 of Table 1, m.
    pub shank_diameter: f64,
    /// L_1 of Table 1, from the tip, m.
    pub overall_length: f64,
    /// L_2 of Table 1, from the tip, m; at most `overall_length`.
    pub flute_length: f64,
    /// Z.
    pub teeth: usize,
}

/// Direction of the cut relative to the feed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MillingMode {
    /// Climb milling: the tooth enters the cut with the thickest chip and leaves with zero
    /// (immersion phi_st = pi - arccos(1 - 2B/D), phi_ex = pi).
    Down,
    /// Conventional milling: the chip grows from zero (phi_st = 0, phi_ex = arccos(1 - 2B/D)).
    Up,
}

impl MillingMode {
    pub fn as_str(self) -> &'static str {
        match self {
            MillingMode::Down => "down",
            MillingMode::Up => "up",
        }
    }
}

/// Which number of Table 1 gives the feed per tooth c of the chip thickness h = c sin(phi).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChipFeedSource {
    /// c = S_z (`process.feed_per_tooth_mm`).
    FeedPerTooth,
    /// c = v_r / (Z n) (`process.feed_velocity_mm_per_s`).
    FeedVelocity,
}

impl ChipFeedSource {
    /// The key of the file this choice names.
    pub fn key(self) -> &'static str {
        match self {
            ChipFeedSource::FeedPerTooth => "feed_per_tooth_mm",
            ChipFeedSource::FeedVelocity => "feed_velocity_mm_per_s",
        }
    }
}

/// The six coefficients of the mechanistic model (a row of Table 2), SI:
/// `dFt = (Ktc h + Kte) dz`, `dFr = (Krc h + Kre) dz`, `dFa = (Kac h + Kae) dz`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CuttingCoefficients {
    /// Ktc, N/m^2.
    pub ktc: f64,
    /// Krc, N/m^2.
    pub krc: f64,
    /// Kac, N/m^2.
    pub kac: f64,
    /// Kte, N/m.
    pub kte: f64,
    /// Kre, N/m.
    pub kre: f64,
    /// Kae, N/m.
    pub kae: f64,
}

impl CuttingCoefficients {
    /// Ktc, Krc, Kac, Kte, Kre, Kae: the order of the struct (and of the logs).
    pub fn as_array(&self) -> [f64; 6] {
        [self.ktc, self.krc, self.kac, self.kte, self.kre, self.kae]
    }

    pub fn from_array(k: [f64; 6]) -> Self {
        let [ktc, krc, kac, kte, kre, kae] = k;
        Self {
            ktc,
            krc,
            kac,
            kte,
            kre,
            kae,
        }
    }
}

/// A numbered set of coefficients.
#[derive(Clone, Debug, PartialEq)]
pub struct CuttingCase {
    pub number: u32,
    pub source: String,
    pub coefficients: CuttingCoefficients,
}

/// The milling process, SI, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct MillingProcess {
    pub tool: Tool,
    /// Helix angle beta of the tool's flutes, rad (0: straight flutes). From
    /// `process.helix_angle_deg`.
    pub helix_angle: f64,
    pub workpiece_material: String,
    pub coolant: Option<String>,
    /// v_c, m/s.
    pub cutting_speed: f64,
    /// v_r, m/s.
    pub feed_velocity: f64,
    /// S_z as given in the file, m (whether the chip uses it says `chip_feed_from`).
    pub feed_per_tooth: f64,
    pub chip_feed_from: ChipFeedSource,
    /// B, m.
    pub radial_width: f64,
    /// a (h of Table 1), m.
    pub axial_depth: f64,
    pub mode: MillingMode,
    /// Axial slices for a helical tool (>= 1).
    pub axial_slices: usize,
    /// Angle of tooth 0 at the tip at t = 0, rad.
    pub spindle_angle_at_start: f64,
    /// At least one, numbers unique, in file order.
    pub cases: Vec<CuttingCase>,
}

impl MillingProcess {
    pub fn case(&self, number: u32) -> Option<&CuttingCase> {
        self.cases.iter().find(|c| c.number == number)
    }
}

/// `ModelError::BadValue` of `key` in file `path`.
fn bad_value(path: &str, key: &str, value: String, reason: &str) -> ModelError {
    ModelError::BadValue {
        path: path.to_string(),
        key: key.to_string(),
        value,
        reason: reason.to_string(),
    }
}

/// `value` if it is finite and positive, else the error naming `key`.
fn positive(path: &str, key: &str, value: f64) -> Result<f64, ModelError> {
    if !value.is_finite() {
        Err(bad_value(
            path,
            key,
            value.to_string(),
            "must be a finite number",
        ))
    } else if value <= 0.0 {
        Err(bad_value(path, key, value.to_string(), "must be positive"))
    } else {
        Ok(value)
    }
}

/// Converts `[tool]` to SI and validates it; `path` labels the messages.
pub fn tool_from_section(path: &str, tool: &ToolSection) -> Result<Tool, ModelError> {
    let bad = |key: &str, value: String, reason: &str| bad_value(path, key, value, reason);
    let positive = |key: &str, value: f64| positive(path, key, value);
    let diameter = positive("tool.cutting_diameter_mm", tool.cutting_diameter_mm)? * MM;
    let shank_diameter = positive("tool.shank_diameter_mm", tool.shank_diameter_mm)? * MM;
    let overall_length = positive("tool.overall_length_mm", tool.overall_length_mm)? * MM;
    let flute_length = positive("tool.flute_length_mm", tool.flute_length_mm)? * MM;
    if flute_length > overall_length {
        return Err(bad(
            "tool.flute_length_mm",
            tool.flute_length_mm.to_string(),
            &format!(
                "longer than the tool (tool.overall_length_mm = {})",
                tool.overall_length_mm
            ),
        ));
    }
    if !(1..=MAX_TEETH).contains(&tool.teeth) {
        return Err(bad(
            "tool.teeth",
            tool.teeth.to_string(),
            &format!("must be a whole number from 1 to {MAX_TEETH}"),
        ));
    }
    Ok(Tool {
        material: tool.material.clone(),
        diameter,
        shank_diameter,
        overall_length,
        flute_length,
        teeth: tool.teeth as usize,
    })
}

/// Reads `[tool]` out of a parsed model file, if it has one, ignoring every other section;
/// `path` labels the messages.
pub fn tool_from_table(table: &toml::Table, path: &str) -> Result<Option<Tool>, ModelError> {
    if !table.contains_key("tool") {
        return Ok(None);
    }
    let tool: ToolSection = section(table, "tool", path)?;
    tool_from_section(path, &tool).map(Some)
}

/// Converts the three sections to SI and validates them; `path` labels the messages.
pub fn process_from_sections(
    path: &str,
    tool: ToolSection,
    process: ProcessSection,
    cases: Vec<CuttingCaseSection>,
) -> Result<MillingProcess, ModelError> {
    let bad = |key: &str, value: String, reason: &str| bad_value(path, key, value, reason);
    let positive = |key: &str, value: f64| positive(path, key, value);

    // [tool]
    let converted_tool = tool_from_section(path, &tool)?;
    let (diameter, flute_length) = (converted_tool.diameter, converted_tool.flute_length);

    // [process]
    let helix_deg = process.helix_angle_deg;
    if !helix_deg.is_finite() || !(0.0..75.0).contains(&helix_deg) {
        return Err(bad(
            "process.helix_angle_deg",
            helix_deg.to_string(),
            "must be from 0 (straight flutes) up to, not including, 75 degrees (right-hand helix)",
        ));
    }
    let cutting_speed = positive(
        "process.cutting_speed_m_per_min",
        process.cutting_speed_m_per_min,
    )? * M_PER_MIN;
    let feed_velocity = positive(
        "process.feed_velocity_mm_per_s",
        process.feed_velocity_mm_per_s,
    )? * MM;
    let feed_per_tooth = positive("process.feed_per_tooth_mm", process.feed_per_tooth_mm)? * MM;
    let chip_feed_from = match process.chip_feed_from.as_str() {
        "feed_per_tooth_mm" => ChipFeedSource::FeedPerTooth,
        "feed_velocity_mm_per_s" => ChipFeedSource::FeedVelocity,
        other => {
            return Err(bad(
                "process.chip_feed_from",
                format!("{other:?}"),
                "must be \"feed_per_tooth_mm\" or \"feed_velocity_mm_per_s\"",
            ))
        }
    };
    let radial_width = positive("process.radial_width_mm", process.radial_width_mm)? * MM;
    if radial_width > diameter {
        return Err(bad(
            "process.radial_width_mm",
            process.radial_width_mm.to_string(),
            &format!(
                "wider than the tool (tool.cutting_diameter_mm = {}); a full slot is B = D",
                tool.cutting_diameter_mm
            ),
        ));
    }
    let axial_depth = positive("process.axial_depth_mm", process.axial_depth_mm)? * MM;
    if axial_depth > flute_length {
        return Err(bad(
            "process.axial_depth_mm",
            process.axial_depth_mm.to_string(),
            &format!(
                "deeper than the flutes (tool.flute_length_mm = {})",
                tool.flute_length_mm
            ),
        ));
    }
    let mode = match process.milling_mode.as_str() {
        "down" => MillingMode::Down,
        "up" => MillingMode::Up,
        other => {
            return Err(bad(
                "process.milling_mode",
                format!("{other:?}"),
                "must be \"down\" (climb) or \"up\" (conventional)",
            ))
        }
    };
    if !(1..=MAX_AXIAL_SLICES).contains(&process.axial_slices) {
        return Err(bad(
            "process.axial_slices",
            process.axial_slices.to_string(),
            &format!("must be a whole number from 1 to {MAX_AXIAL_SLICES}"),
        ));
    }
    if !process.spindle_angle_at_start_deg.is_finite() {
        return Err(bad(
            "process.spindle_angle_at_start_deg",
            process.spindle_angle_at_start_deg.to_string(),
            "must be a finite number",
        ));
    }

    // [[cutting_case]]
    if cases.is_empty() {
        return Err(ModelError::Syntax {
            path: path.to_string(),
            message: "no `[[cutting_case]]`: at least one set of cutting coefficients is needed"
                .to_string(),
        });
    }
    let mut converted: Vec<CuttingCase> = Vec::with_capacity(cases.len());
    for (index, case) in cases.into_iter().enumerate() {
        let key = |field: &str| format!("cutting_case[{index}] (case {}).{field}", case.case);
        let number = u32::try_from(case.case)
            .ok()
            .filter(|&n| n >= 1)
            .ok_or_else(|| {
                bad(
                    &format!("cutting_case[{index}].case"),
                    case.case.to_string(),
                    "must be a positive whole number",
                )
            })?;
        if converted.iter().any(|c| c.number == number) {
            return Err(bad(
                &format!("cutting_case[{index}].case"),
                case.case.to_string(),
                "the same case number appears twice",
            ));
        }
        let finite = |field: &str, value: f64| -> Result<f64, ModelError> {
            if value.is_finite() {
                Ok(value)
            } else {
                Err(bad(
                    &key(field),
                    value.to_string(),
                    "must be a finite number",
                ))
            }
        };
        let ktc = finite("ktc_n_per_mm2", case.ktc_n_per_mm2)?;
        if ktc <= 0.0 {
            return Err(bad(
                &key("ktc_n_per_mm2"),
                ktc.to_string(),
                "must be positive: the tangential force opposes the cutting speed",
            ));
        }
        let coefficients = CuttingCoefficients {
            ktc: ktc * N_PER_MM2,
            krc: finite("krc_n_per_mm2", case.krc_n_per_mm2)? * N_PER_MM2,
            kac: finite("kac_n_per_mm2", case.kac_n_per_mm2)? * N_PER_MM2,
            kte: finite("kte_n_per_mm", case.kte_n_per_mm)? * N_PER_MM,
            kre: finite("kre_n_per_mm", case.kre_n_per_mm)? * N_PER_MM,
            kae: finite("kae_n_per_mm", case.kae_n_per_mm)? * N_PER_MM,
        };
        converted.push(CuttingCase {
            number,
            source: case.source.unwrap_or_default(),
            coefficients,
        });
    }

    Ok(MillingProcess {
        tool: converted_tool,
        helix_angle: helix_deg.to_radians(),
        workpiece_material: process.workpiece_material,
        coolant: process.coolant,
        cutting_speed,
        feed_velocity,
        feed_per_tooth,
        chip_feed_from,
        radial_width,
        axial_depth,
        mode,
        axial_slices: process.axial_slices as usize,
        spindle_angle_at_start: process.spindle_angle_at_start_deg.to_radians(),
        cases: converted,
    })
}

/// Reads `[tool]`, `[process]` and `[[cutting_case]]` out of a parsed model file, ignoring
/// every other section; `path` labels the messages.
pub fn process_from_table(table: &toml::Table, path: &str) -> Result<MillingProcess, ModelError> {
    let tool: ToolSection = section(table, "tool", path)?;
    let process: ProcessSection = section(table, "process", path)?;
    let cases: Vec<CuttingCaseSection> = section(table, "cutting_case", path)?;
    process_from_sections(path, tool, process, cases)
}

/// Loads only the process part of a model file (the robot sections are not looked at).
pub fn load_process(path: &Path) -> Result<MillingProcess, ModelError> {
    let (text, path_text) = read_model_text(path)?;
    parse_process(&text, &path_text)
}

/// Parses the process part of a model file's text; `path` only labels the messages.
pub fn parse_process(text: &str, path: &str) -> Result<MillingProcess, ModelError> {
    process_from_table(&parse_table(text, path)?, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODEL: &str = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");

    fn model_text() -> String {
        std::fs::read_to_string(MODEL).expect("model file")
    }

    /// The model text with the first line starting with `key =` replaced.
    fn with_line(key: &str, line: &str) -> String {
        let text = model_text();
        let mut done = false;
        let out: Vec<String> = text
            .lines()
            .map(|l| {
                if !done && l.trim_start().starts_with(&format!("{key} =")) {
                    done = true;
                    line.to_string()
                } else {
                    l.to_string()
                }
            })
            .collect();
        assert!(done, "no line for {key}");
        out.join("\n")
    }

    fn bad_key(text: &str) -> (String, String) {
        match parse_process(text, "test.toml") {
            Err(ModelError::BadValue { key, value, .. }) => (key, value),
            other => panic!("expected BadValue, got {other:?}"),
        }
    }

    #[test]
    fn table1_converts_to_si() {
        let p = load_process(Path::new(MODEL)).unwrap();
        assert_eq!(p.tool.teeth, 4);
        assert_eq!(p.tool.diameter, 10.0e-3);
        // Conversions are single multiplications by exact-ish constants: 1e-15 relative
        // covers the rounding of one product.
        assert!((p.cutting_speed - 61.14 / 60.0).abs() < 1e-15);
        assert!((p.feed_velocity - 6.7e-3).abs() < 1e-15);
        assert!((p.radial_width - 2.2e-3).abs() < 1e-15);
        assert!((p.axial_depth - 3.0e-3).abs() < 1e-15);
        assert_eq!(p.mode, MillingMode::Down);
        assert_eq!(p.chip_feed_from, ChipFeedSource::FeedPerTooth);
        assert_eq!(p.cases.len(), 2);
        let k1 = p.case(1).unwrap().coefficients;
        assert!((k1.ktc - 1844.4e6).abs() < 1e-6);
        assert!((k1.kae + 3.0e3).abs() < 1e-12);
        let k2 = p.case(2).unwrap().coefficients;
        assert!((k2.kac - 112.0e6).abs() < 1e-6);
    }

    #[test]
    fn bad_values_name_the_key_and_value() {
        let cases = [
            ("teeth", "teeth = 0", "tool.teeth", "0"),
            ("teeth", "teeth = -2", "tool.teeth", "-2"),
            (
                "radial_width_mm",
                "radial_width_mm = 12.0",
                "process.radial_width_mm",
                "12",
            ),
            (
                "axial_depth_mm",
                "axial_depth_mm = -3.0",
                "process.axial_depth_mm",
                "-3",
            ),
            (
                "axial_depth_mm",
                "axial_depth_mm = nan",
                "process.axial_depth_mm",
                "NaN",
            ),
            (
                "cutting_speed_m_per_min",
                "cutting_speed_m_per_min = 0.0",
                "process.cutting_speed_m_per_min",
                "0",
            ),
            (
                "feed_velocity_mm_per_s",
                "feed_velocity_mm_per_s = -6.7",
                "process.feed_velocity_mm_per_s",
                "-6.7",
            ),
            (
                "feed_per_tooth_mm",
                "feed_per_tooth_mm = inf",
                "process.feed_per_tooth_mm",
                "inf",
            ),
            (
                "milling_mode",
                "milling_mode = \"forward\"",
                "process.milling_mode",
                "\"forward\"",
            ),
            (
                "chip_feed_from",
                "chip_feed_from = \"both\"",
                "process.chip_feed_from",
                "\"both\"",
            ),
            (
                "helix_angle_deg",
                "helix_angle_deg = -30.0",
                "process.helix_angle_deg",
                "-30",
            ),
            (
                "axial_slices",
                "axial_slices = 0",
                "process.axial_slices",
                "0",
            ),
            (
                "ktc_n_per_mm2",
                "ktc_n_per_mm2 = nan",
                "cutting_case[0] (case 1).ktc_n_per_mm2",
                "NaN",
            ),
            (
                "cutting_diameter_mm",
                "cutting_diameter_mm = 0.0",
                "tool.cutting_diameter_mm",
                "0",
            ),
        ];
        for (key, line, want_key, want_value) in cases {
            let (got_key, got_value) = bad_key(&with_line(key, line));
            assert_eq!(got_key, want_key, "for {line}");
            assert_eq!(got_value, want_value, "for {line}");
        }
    }

    #[test]
    fn message_names_file_key_and_value() {
        let err = parse_process(&with_line("teeth", "teeth = 0"), "x.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("x.toml") && text.contains("tool.teeth") && text.contains('0'));
    }

    #[test]
    fn unknown_key_in_process_is_refused() {
        let text = with_line("axial_slices", "axial_slices = 20\nspindle_rpm = 2000");
        let err = parse_process(&text, "x.toml").unwrap_err();
        assert!(err.to_string().contains("spindle_rpm"), "{err}");
    }

    #[test]
    fn tool_is_read_without_process() {
        let mut table: toml::Table = toml::from_str(&model_text()).unwrap();
        let full = process_from_table(&table, "x.toml").unwrap();
        table.remove("process");
        table.remove("cutting_case");
        let tool = tool_from_table(&table, "x.toml").unwrap();
        assert_eq!(tool, Some(full.tool));
        table.remove("tool");
        assert_eq!(tool_from_table(&table, "x.toml").unwrap(), None);
        let mut table: toml::Table = toml::from_str(&with_line("teeth", "teeth = 0")).unwrap();
        table.remove("process");
        match tool_from_table(&table, "x.toml") {
            Err(ModelError::BadValue { key, .. }) => assert_eq!(key, "tool.teeth"),
            other => panic!("expected BadValue, got {other:?}"),
        }
    }

    #[test]
    fn duplicate_case_number_is_refused() {
        let text = model_text().replacen("case = 2", "case = 1", 1);
        let (key, value) = bad_key(&text);
        assert_eq!(
            (key.as_str(), value.as_str()),
            ("cutting_case[1].case", "1")
        );
    }
}

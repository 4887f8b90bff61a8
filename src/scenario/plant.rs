//! The scenario's `[plant]` section: the cutting case the plant mills with and how the
//! plant differs from the nominal model the controllers keep (link scale factors, a payload,
//! joint friction and rotor inertia, elastic joints, the tool's modes). Resolved into a
//! [`PlantSpec`] of checked numbers; `crate::mismatch` builds the plant's robot from it.

use crate::model::tool_mode::ToolMode;
use crate::model::{ElasticJoint, ModelError, PerJoint, RigidInertia};
use serde::{Deserialize, Serialize};

#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    pub cutting_case: u32,
    /// How the plant differs from the nominal model the controllers use (all absent: it is
    /// the nominal model). Link scale factors are one value or one per moving link.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<PerJoint>,
    /// Scales each link's centre of mass (its position in the link frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com_scale: Option<PerJoint>,
    /// Scales each link's rotational inertia about its centre of mass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_scale: Option<PerJoint>,
    /// A rigid payload fixed to the tool (spindle, holder): mass, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_mass_kg: Option<f64>,
    /// Its centre of mass in the tool frame E, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_com_m: Option<Vec<f64>>,
    /// Its inertia about its centre of mass in tool axes, kg*m^2: xx, yy, zz, xy, xz, yz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_inertia_kg_m2: Option<Vec<f64>>,
    /// Viscous joint friction, N*m*s/rad (MuJoCo joint damping).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscous_friction_nms_per_rad: Option<PerJoint>,
    /// Coulomb joint friction, N*m (MuJoCo frictionloss).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coulomb_friction_nm: Option<PerJoint>,
    /// Rotor inertia reflected to the joint, kg*m^2 (MuJoCo armature; on the motor side of
    /// an elastic joint).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub armature_kg_m2: Option<PerJoint>,
    /// Elastic joints: the torsional stiffness between motor and link, N*m/rad (`inf`: that
    /// joint stays rigid). An elastic joint needs a rotor inertia (`armature_kg_m2` > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_stiffness_nm_per_rad: Option<PerJoint>,
    /// The damping of that spring, N*m*s/rad (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_spring_damping_nms_per_rad: Option<PerJoint>,
    /// The tool's modes at its tip, `"DIRECTION:FN_HZ:ZETA:K_N_PER_M"` each (DIRECTION `feed`
    /// = the tool frame's x_E, `normal` = y_E; several per direction allowed): slide joints
    /// with springs between the tool's link and the tip (`crate::emit::mjcf::write_tool_modes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_modes: Option<Vec<String>>,
    /// `"urdf"`: the plant's motors saturate at the joints' URDF effort limits; `"none"`
    /// (absent): they do not (torques over a limit are counted in the metrics either way).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_limits: Option<String>,
}

impl PlantSection {
    /// The nominal plant (no mismatch key) cutting with Table 2 case `cutting_case`.
    pub fn nominal(cutting_case: u32) -> Self {
        Self {
            cutting_case,
            mass_scale: None,
            com_scale: None,
            inertia_scale: None,
            payload_mass_kg: None,
            payload_com_m: None,
            payload_inertia_kg_m2: None,
            viscous_friction_nms_per_rad: None,
            coulomb_friction_nm: None,
            armature_kg_m2: None,
            joint_stiffness_nm_per_rad: None,
            joint_spring_damping_nms_per_rad: None,
            torque_limits: None,
            tool_modes: None,
        }
    }

    /// True when `[plant]` changes nothing: the plant is the nominal model.
    pub fn is_nominal(&self) -> bool {
        let PlantSection {
            cutting_case: _,
            mass_scale,
            com_scale,
            inertia_scale,
            payload_mass_kg,
            payload_com_m,
            payload_inertia_kg_m2,
            viscous_friction_nms_per_rad,
            coulomb_friction_nm,
            armature_kg_m2,
            joint_stiffness_nm_per_rad,
            joint_spring_damping_nms_per_rad,
            // Not a mismatch: how the plant's motors saturate.
            torque_limits: _,
            tool_modes,
        } = self;
        mass_scale.is_none()
            && com_scale.is_none()
            && inertia_scale.is_none()
            && payload_mass_kg.is_none()
            && payload_com_m.is_none()
            && payload_inertia_kg_m2.is_none()
            && viscous_friction_nms_per_rad.is_none()
            && coulomb_friction_nm.is_none()
            && armature_kg_m2.is_none()
            && joint_stiffness_nm_per_rad.is_none()
            && joint_spring_damping_nms_per_rad.is_none()
            && tool_modes.is_none()
    }

    /// `[plant]` for a robot of `n` joints stepped at `plant_dt_s` (s), resolved; `origin`
    /// names where the values came from. Every refusal names its key.
    pub fn resolve(
        &self,
        n: usize,
        plant_dt_s: f64,
        origin: &str,
    ) -> Result<PlantSpec, ModelError> {
        let mismatch = read(self, n, origin)?;
        let tool_modes = tool_modes(self, origin)?;
        let elastic = elasticity(self, n, origin)?;
        check_tool_modes_step(&tool_modes, plant_dt_s, origin)?;
        Ok(PlantSpec {
            nominal: self.is_nominal(),
            mismatch,
            elastic,
            tool_modes,
        })
    }
}

/// `[plant]` resolved: what the plant's model and MJCF are built from.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSpec {
    /// No mismatch key: the plant is the nominal model (its MJCF is the emitted one).
    pub nominal: bool,
    pub mismatch: Mismatch,
    /// The elastic joints by dof (`None`: rigid); empty when no joint is elastic.
    pub elastic: Vec<Option<ElasticJoint>>,
    /// The tool's modes at its tip (empty: a rigid tool).
    pub tool_modes: Vec<ToolMode>,
}

impl PlantSpec {
    /// The joint stiffness per dof (`inf`: rigid) when a joint is elastic, else empty.
    pub fn joint_stiffness(&self) -> Vec<f64> {
        if self.elastic.iter().any(Option::is_some) {
            self.elastic
                .iter()
                .map(|e| e.map_or(f64::INFINITY, |e| e.stiffness_nm_per_rad))
                .collect()
        } else {
            Vec::new()
        }
    }
}

/// The per-joint values of `key`, or `default` for every joint, checked with `ok` (`rule`
/// names what it requires).
fn per_joint(
    value: &Option<PerJoint>,
    key: &str,
    n: usize,
    origin: &str,
    default: f64,
    ok: fn(f64) -> bool,
    rule: &str,
) -> Result<Vec<f64>, ModelError> {
    let values = match value {
        Some(v) => v.values(key, n, origin)?,
        None => vec![default; n],
    };
    if let Some(v) = values.iter().find(|v| !ok(**v)) {
        return Err(ModelError::BadValue {
            path: origin.to_string(),
            key: key.to_string(),
            value: v.to_string(),
            reason: rule.to_string(),
        });
    }
    Ok(values)
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn non_negative(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

fn finite(v: f64) -> bool {
    v.is_finite()
}

/// How the plant's links and joints differ from the nominal model, as checked numbers
/// (`crate::mismatch::plant_model` applies them).
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// Per link (the body of joint i): factors of its mass, of its centre of mass and of
    /// its rotational inertia about the centre of mass (1: unchanged).
    pub mass_scale: Vec<f64>,
    pub com_scale: Vec<f64>,
    pub inertia_scale: Vec<f64>,
    /// A rigid payload in the tool frame E.
    pub payload: Option<RigidInertia>,
    /// Per joint, replacing the nominal model's own where set: viscous friction
    /// (N*m*s/rad), Coulomb friction (N*m), rotor inertia (kg*m^2).
    pub damping: Option<Vec<f64>>,
    pub friction: Option<Vec<f64>>,
    pub armature: Option<Vec<f64>>,
}

fn read(plant: &PlantSection, n: usize, origin: &str) -> Result<Mismatch, ModelError> {
    let scale = "must be a positive finite scale factor";
    let passive = "must be zero or a positive finite number";
    let bad = |key: &str, value: String, reason: &str| ModelError::BadValue {
        path: origin.to_string(),
        key: format!("plant.{key}"),
        value,
        reason: reason.to_string(),
    };
    let payload = match plant.payload_mass_kg {
        None => {
            // Named by the key that was set without a mass.
            let set = if plant.payload_com_m.is_some() {
                Some("payload_com_m")
            } else if plant.payload_inertia_kg_m2.is_some() {
                Some("payload_inertia_kg_m2")
            } else {
                None
            };
            if let Some(key) = set {
                return Err(bad(
                    key,
                    "set".into(),
                    "a payload needs plant.payload_mass_kg",
                ));
            }
            None
        }
        Some(mass) => {
            if !positive(mass) {
                return Err(bad(
                    "payload_mass_kg",
                    mass.to_string(),
                    "must be a positive finite mass, kg",
                ));
            }
            let com = plant.payload_com_m.clone().unwrap_or(vec![0.0; 3]);
            // Beyond 1e3 m the parallel-axis terms (m |c|^2) leave what the MJCF carries.
            if com.len() != 3 || !com.iter().all(|v| finite(*v) && v.abs() <= 1e3) {
                return Err(bad(
                    "payload_com_m",
                    format!("{com:?}"),
                    "must be three finite coordinates in the tool frame, m, each within \
                     1000 m (a payload is held at the tool)",
                ));
            }
            let elements = plant.payload_inertia_kg_m2.clone().unwrap_or(vec![0.0; 6]);
            if elements.len() != 6 || !elements.iter().all(|v| finite(*v)) {
                return Err(bad(
                    "payload_inertia_kg_m2",
                    format!("{elements:?}"),
                    "must be six finite numbers xx, yy, zz, xy, xz, yz, kg*m^2",
                ));
            }
            let [xx, yy, zz, xy, xz, yz] = [
                elements[0],
                elements[1],
                elements[2],
                elements[3],
                elements[4],
                elements[5],
            ];
            let inertia = RigidInertia {
                mass,
                com: nalgebra::Vector3::new(com[0], com[1], com[2]),
                inertia_about_com: RigidInertia::tensor_from_elements([xx, yy, zz, xy, yz, xz]),
            };
            // A point mass (zero tensor) is allowed; anything else must be physical.
            if elements.iter().any(|v| *v != 0.0) {
                if let Err(defect) = inertia.check(false) {
                    return Err(bad(
                        "payload_inertia_kg_m2",
                        format!("{elements:?}"),
                        &defect.to_string(),
                    ));
                }
            }
            Some(inertia)
        }
    };
    Ok(Mismatch {
        mass_scale: per_joint(
            &plant.mass_scale,
            "plant.mass_scale",
            n,
            origin,
            1.0,
            positive,
            scale,
        )?,
        com_scale: per_joint(
            &plant.com_scale,
            "plant.com_scale",
            n,
            origin,
            1.0,
            finite,
            "must be a finite scale factor",
        )?,
        inertia_scale: per_joint(
            &plant.inertia_scale,
            "plant.inertia_scale",
            n,
            origin,
            1.0,
            positive,
            scale,
        )?,
        payload,
        damping: plant
            .viscous_friction_nms_per_rad
            .as_ref()
            .map(|_| {
                per_joint(
                    &plant.viscous_friction_nms_per_rad,
                    "plant.viscous_friction_nms_per_rad",
                    n,
                    origin,
                    0.0,
                    non_negative,
                    passive,
                )
            })
            .transpose()?,
        friction: plant
            .coulomb_friction_nm
            .as_ref()
            .map(|_| {
                per_joint(
                    &plant.coulomb_friction_nm,
                    "plant.coulomb_friction_nm",
                    n,
                    origin,
                    0.0,
                    non_negative,
                    passive,
                )
            })
            .transpose()?,
        armature: plant
            .armature_kg_m2
            .as_ref()
            .map(|_| {
                per_joint(
                    &plant.armature_kg_m2,
                    "plant.armature_kg_m2",
                    n,
                    origin,
                    0.0,
                    non_negative,
                    passive,
                )
            })
            .transpose()?,
    })
}

/// The tool's modes of `[plant] tool_modes` (empty when absent).
fn tool_modes(plant: &PlantSection, origin: &str) -> Result<Vec<ToolMode>, ModelError> {
    let Some(texts) = &plant.tool_modes else {
        return Ok(Vec::new());
    };
    let bad = |value: String, reason: String| ModelError::BadValue {
        path: origin.to_string(),
        key: "plant.tool_modes".into(),
        value,
        reason,
    };
    if texts.is_empty() {
        return Err(bad(
            "[]".into(),
            "needs at least one mode \"DIRECTION:FN_HZ:ZETA:K_N_PER_M\" (e.g. \"feed:900:0.03:2e7\"), or no key for a rigid tool".into(),
        ));
    }
    texts
        .iter()
        .map(|text| ToolMode::parse(text).map_err(|e| bad(text.clone(), e.detail)))
        .collect()
}

/// The largest omega_n dt of a tool mode the plant steps: MuJoCo's Euler step (semi-implicit)
/// shifts an oscillator's frequency by about (omega_n dt)^2 / 24, 0.4% at 0.3.
pub const MAX_TOOL_MODE_STEP_RAD: f64 = 0.3;

/// Refuses a tool mode too fast for the plant's step `dt` (s), naming the step it needs.
pub fn check_tool_modes_step(modes: &[ToolMode], dt: f64, origin: &str) -> Result<(), ModelError> {
    for mode in modes {
        let phase = mode.natural_frequency() * dt;
        if phase > MAX_TOOL_MODE_STEP_RAD {
            return Err(ModelError::BadValue {
                path: origin.to_string(),
                key: "timing.plant_dt_s".into(),
                value: dt.to_string(),
                reason: format!(
                    "is too long for the tool mode at {} Hz (omega_n dt = {phase:.3} > {MAX_TOOL_MODE_STEP_RAD}): set timing.plant_dt_s to at most {:.3e} s",
                    mode.natural_frequency_hz,
                    MAX_TOOL_MODE_STEP_RAD / mode.natural_frequency()
                ),
            });
        }
    }
    Ok(())
}

/// The elastic joints of the plant, by dof (`None`: rigid). Empty when the scenario makes no
/// joint elastic.
fn elasticity(
    plant: &PlantSection,
    n: usize,
    origin: &str,
) -> Result<Vec<Option<ElasticJoint>>, ModelError> {
    let Some(stiffness) = &plant.joint_stiffness_nm_per_rad else {
        if plant.joint_spring_damping_nms_per_rad.is_some() {
            return Err(ModelError::BadValue {
                path: origin.to_string(),
                key: "plant.joint_spring_damping_nms_per_rad".into(),
                value: "set".into(),
                reason:
                    "the spring damping needs plant.joint_stiffness_nm_per_rad (elastic joints)"
                        .into(),
            });
        }
        return Ok(Vec::new());
    };
    let stiffness = per_joint(
        &Some(stiffness.clone()),
        "plant.joint_stiffness_nm_per_rad",
        n,
        origin,
        f64::INFINITY,
        |v| v > 0.0,
        "must be a positive stiffness, N*m/rad (inf keeps the joint rigid)",
    )?;
    let damping = per_joint(
        &plant.joint_spring_damping_nms_per_rad,
        "plant.joint_spring_damping_nms_per_rad",
        n,
        origin,
        0.0,
        non_negative,
        "must be zero or a positive finite damping, N*m*s/rad",
    )?;
    let armature = per_joint(
        &plant.armature_kg_m2,
        "plant.armature_kg_m2",
        n,
        origin,
        0.0,
        non_negative,
        "must be zero or a positive finite number",
    )?;
    let mut elastic = Vec::with_capacity(n);
    for i in 0..n {
        if stiffness[i].is_infinite() {
            elastic.push(None);
            continue;
        }
        if armature[i] <= 0.0 {
            return Err(ModelError::BadValue {
                path: origin.to_string(),
                key: "plant.armature_kg_m2".into(),
                value: armature[i].to_string(),
                reason: format!(
                    "joint {} is elastic: its motor side needs a rotor inertia > 0 (without one the spring would drive a massless rotor)",
                    i + 1
                ),
            });
        }
        elastic.push(Some(ElasticJoint {
            stiffness_nm_per_rad: stiffness[i],
            damping_nms_per_rad: damping[i],
        }));
    }
    Ok(elastic)
}

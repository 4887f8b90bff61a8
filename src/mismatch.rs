//! Plant mismatch: the robot the plant simulates, built from the nominal model (which the
//! controllers keep) and the mismatch keys of the scenario's `[plant]` section.
//!
//! - link `i` (the body of joint i): mass times `mass_scale[i]`, centre of mass times
//!   `com_scale[i]` (its position in the link frame), rotational inertia about the centre of
//!   mass times `inertia_scale[i]`;
//! - a payload (mass, centre of mass and inertia in the tool frame E) welded to the tool's
//!   body: combined with that body's inertia ([`RigidInertia::combined_with`]);
//! - per joint: viscous friction (MuJoCo `damping`), Coulomb friction (`frictionloss`, a
//!   constraint force of the solver) and rotor inertia (`armature`), written into the
//!   plant's MJCF;
//! - elastic joints ([`plant_elasticity`]): motor and link coupled by a torsional spring and
//!   damper, the rotor inertia and the friction on the motor side, the actuator on the motor
//!   (`crate::emit::mjcf::to_string_of_plant`).
//!
//! With the Euler integrator MuJoCo integrates joint damping implicitly, so `qacc` after a
//! step is no longer the acceleration that moved the state: the plant then reports
//! `(q'_{k+1} - q'_k) / h` instead (`crate::plant`), and ideal sensing stays exact.

use crate::emit::mjcf::ElasticJoint;
use crate::model::tool_mode::ToolMode;
use crate::model::{ModelError, RigidInertia, RobotModel};
use crate::scenario::{PerJoint, PlantSection};

/// True when `[plant]` changes nothing: the plant is the nominal model.
pub fn is_nominal(plant: &PlantSection) -> bool {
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
    } = plant;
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

/// The mismatch as numbers, checked.
struct Mismatch {
    mass_scale: Vec<f64>,
    com_scale: Vec<f64>,
    inertia_scale: Vec<f64>,
    payload: Option<RigidInertia>,
    damping: Vec<f64>,
    friction: Vec<f64>,
    armature: Vec<f64>,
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
            if plant.payload_com_m.is_some() || plant.payload_inertia_kg_m2.is_some() {
                return Err(bad(
                    "payload_com_m",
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
            if com.len() != 3 || !com.iter().all(|v| finite(*v)) {
                return Err(bad(
                    "payload_com_m",
                    format!("{com:?}"),
                    "must be three finite coordinates in the tool frame, m",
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
        damping: per_joint(
            &plant.viscous_friction_nms_per_rad,
            "plant.viscous_friction_nms_per_rad",
            n,
            origin,
            0.0,
            non_negative,
            passive,
        )?,
        friction: per_joint(
            &plant.coulomb_friction_nm,
            "plant.coulomb_friction_nm",
            n,
            origin,
            0.0,
            non_negative,
            passive,
        )?,
        armature: per_joint(
            &plant.armature_kg_m2,
            "plant.armature_kg_m2",
            n,
            origin,
            0.0,
            non_negative,
            passive,
        )?,
    })
}

/// Checks the mismatch keys for a robot of `n` joints.
pub fn validate(plant: &PlantSection, n: usize, origin: &str) -> Result<(), ModelError> {
    read(plant, n, origin)?;
    plant_tool_modes(plant, origin)?;
    plant_elasticity(plant, n, origin).map(drop)
}

/// The tool's modes of `[plant] tool_modes` (empty when absent).
pub fn plant_tool_modes(plant: &PlantSection, origin: &str) -> Result<Vec<ToolMode>, ModelError> {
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
pub fn plant_elasticity(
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

/// The plant's robot: `nominal` with the mismatch of `plant` applied. The nominal model's
/// own passive terms are replaced where the scenario sets them and kept otherwise.
pub fn plant_model(
    nominal: &RobotModel,
    plant: &PlantSection,
    origin: &str,
) -> Result<RobotModel, ModelError> {
    let n = nominal.dof_count();
    let m = read(plant, n, origin)?;
    let mut model = nominal.clone();
    for body in model.bodies.iter_mut() {
        let Some(i) = body.dof else { continue };
        let inertia = &mut body.inertia;
        inertia.mass *= m.mass_scale[i];
        inertia.com *= m.com_scale[i];
        inertia.inertia_about_com *= m.inertia_scale[i];
        let passive = &mut body.joint.passive;
        if plant.viscous_friction_nms_per_rad.is_some() {
            passive.damping = m.damping[i];
        }
        if plant.coulomb_friction_nm.is_some() {
            passive.friction = m.friction[i];
        }
        if plant.armature_kg_m2.is_some() {
            passive.armature = m.armature[i];
        }
    }
    if let Some(payload) = &m.payload {
        let tool = nominal.tool().clone();
        let in_body = payload.transformed(&tool.body_from_frame);
        let body = &mut model.bodies[tool.body];
        body.inertia = body.inertia.combined_with(&in_body);
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{crba::mass_matrix, Dynamics};

    fn nominal() -> RobotModel {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
        crate::model::robot_file::load(std::path::Path::new(path))
            .unwrap()
            .robot
    }

    fn section() -> PlantSection {
        PlantSection::nominal(1)
    }

    #[test]
    fn no_keys_is_the_nominal_model() {
        let model = nominal();
        assert!(is_nominal(&section()));
        assert_eq!(plant_model(&model, &section(), "t").unwrap(), model);
    }

    /// A point payload at the tool tip adds `m J_v^T J_v` to the mass matrix (J_v the tool
    /// tip's linear Jacobian): an independent route to the same number.
    #[test]
    fn a_point_payload_adds_its_jacobian_term_to_the_mass_matrix() {
        let model = nominal();
        let mut plant = section();
        plant.payload_mass_kg = Some(5.0);
        let heavy = plant_model(&model, &plant, "t").unwrap();
        let q = [0.3, -0.4, 0.5, 0.2, -0.6, 0.1];
        let m0 = mass_matrix(&model, &mut Dynamics::new(&model), &q).clone();
        let m1 = mass_matrix(&heavy, &mut Dynamics::new(&heavy), &q).clone();
        let mut fk = crate::kinematics::Kinematics::new(&model);
        crate::kinematics::forward_kinematics(&model, &q, &mut fk);
        let jacobian = crate::kinematics::frame_jacobian(&model, &fk, model.tool());
        let linear = jacobian.rows(0, 3);
        let expected = linear.transpose() * linear * 5.0;
        let difference = &m1 - &m0;
        // Entries up to ~1e3 kg*m^2: rounding of the two CRBA sums ~1e-12 relative.
        let scale = m0.amax();
        assert!(
            (&difference - &expected).amax() < 1e-12 * scale,
            "{difference} vs {expected}"
        );
        assert!(expected.amax() > 1.0);
    }

    #[test]
    fn bad_values_are_refused_by_key() {
        let model = nominal();
        type Change = fn(&mut PlantSection);
        let cases: [(Change, &str); 5] = [
            (
                |p| p.mass_scale = Some(PerJoint::One(0.0)),
                "plant.mass_scale",
            ),
            (
                |p| p.viscous_friction_nms_per_rad = Some(PerJoint::One(-1.0)),
                "plant.viscous_friction_nms_per_rad",
            ),
            (
                |p| p.armature_kg_m2 = Some(PerJoint::Each(vec![1.0; 5])),
                "plant.armature_kg_m2",
            ),
            (
                |p| p.payload_mass_kg = Some(f64::NAN),
                "plant.payload_mass_kg",
            ),
            (
                |p| p.payload_com_m = Some(vec![0.0; 3]),
                "plant.payload_com_m",
            ),
        ];
        for (change, key) in cases {
            let mut plant = section();
            change(&mut plant);
            let error = plant_model(&model, &plant, "s.toml")
                .unwrap_err()
                .to_string();
            assert!(error.contains(key), "{key}: {error}");
        }
    }
}

//! Plant mismatch: the robot the plant simulates, built from the nominal model (which the
//! controllers keep) and the mismatch of the scenario's `[plant]` section, resolved and
//! checked by `crate::scenario::plant`.
//!
//! - link `i` (the body of joint i): mass times `mass_scale[i]`, centre of mass times
//!   `com_scale[i]` (its position in the link frame), rotational inertia about the centre of
//!   mass times `inertia_scale[i]`;
//! - a payload (mass, centre of mass and inertia in the tool frame E) welded to the tool's
//!   body: combined with that body's inertia ([`RigidInertia::combined_with`]);
//! - per joint: viscous friction (MuJoCo `damping`), Coulomb friction (`frictionloss`, a
//!   constraint force of the solver) and rotor inertia (`armature`), written into the
//!   plant's MJCF;
//! - elastic joints (`crate::scenario::plant::PlantSpec::elastic`): motor and link coupled by a torsional spring and
//!   damper, the rotor inertia and the friction on the motor side, the actuator on the motor
//!   (`crate::emit::mjcf::to_string_of_plant`).
//!
//! With the Euler integrator MuJoCo integrates joint damping implicitly, so `qacc` after a
//! step is no longer the acceleration that moved the state: the plant then reports
//! `(q'_{k+1} - q'_k) / h` instead (`crate::plant`), and ideal sensing stays exact.

use crate::model::RobotModel;
pub use crate::scenario::plant::Mismatch;

/// The plant's robot: `nominal` with `mismatch` applied. The nominal model's own passive
/// terms are replaced where the scenario sets them and kept otherwise.
pub fn plant_model(nominal: &RobotModel, mismatch: &Mismatch) -> RobotModel {
    let m = mismatch;
    let mut model = nominal.clone();
    for body in model.bodies.iter_mut() {
        let Some(i) = body.dof else { continue };
        let inertia = &mut body.inertia;
        inertia.mass *= m.mass_scale[i];
        inertia.com *= m.com_scale[i];
        inertia.inertia_about_com *= m.inertia_scale[i];
        let passive = &mut body.joint.passive;
        if let Some(damping) = &m.damping {
            passive.damping = damping[i];
        }
        if let Some(friction) = &m.friction {
            passive.friction = friction[i];
        }
        if let Some(armature) = &m.armature {
            passive.armature = armature[i];
        }
    }
    if let Some(payload) = &m.payload {
        let tool = nominal.tool().clone();
        let in_body = payload.transformed(&tool.body_from_frame);
        let body = &mut model.bodies[tool.body];
        body.inertia = body.inertia.combined_with(&in_body);
    }
    model
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{crba::mass_matrix, Dynamics};
    use crate::model::PerJoint;
    use crate::scenario::PlantSection;

    /// `plant` resolved for the 6-joint robot and applied to `model`.
    fn applied(
        model: &RobotModel,
        plant: &PlantSection,
        origin: &str,
    ) -> Result<RobotModel, crate::model::ModelError> {
        let spec = plant.resolve(model.dof_count(), 1e-4, origin)?;
        Ok(plant_model(model, &spec.mismatch))
    }

    fn nominal() -> RobotModel {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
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
        assert!(section().is_nominal());
        assert_eq!(applied(&model, &section(), "t").unwrap(), model);
    }

    /// A point payload at the tool tip adds `m J_v^T J_v` to the mass matrix (J_v the tool
    /// tip's linear Jacobian): an independent route to the same number.
    #[test]
    fn a_point_payload_adds_its_jacobian_term_to_the_mass_matrix() {
        let model = nominal();
        let mut plant = section();
        plant.payload_mass_kg = Some(5.0);
        let heavy = applied(&model, &plant, "t").unwrap();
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
            let error = applied(&model, &plant, "s.toml").unwrap_err().to_string();
            assert!(error.contains(key), "{key}: {error}");
        }
    }
}

//! The plant's coordinates against the model's joints.
//!
//! A rigid plant has the model's joints, in the model's order: its q is the joints' q. A
//! plant with elastic joints (`crate::emit::mjcf::to_string_of_plant`) has, for
//! such a joint, a motor coordinate `theta` (`<joint>_motor`, driven by the actuator) and a
//! deflection `delta` (`<joint>`, the spring): the link's angle is `q = theta + delta`, and
//! the encoder, on the motor side, reads `theta`. A generalized force of a wrench on the
//! tool acts on both coordinates alike (the link moves with either), so the joint's load is
//! the deflection coordinate's.
//!
//! A plant with tool modes (`[plant] tool_modes`) has one slide joint per mode between the
//! tool's link and the tip (`tool_mode_1`, ...): no joint of the model, moved by the cutting
//! wrench only; the tool pose the plant reports is the tip's, on the modes.

use crate::model::RobotModel;
use crate::plant::{MujocoPlant, PlantSensors, ToolPoint};

pub struct PlantCoordinates {
    /// Per model joint: the plant dof of its link angle (the deflection when elastic).
    link: Vec<usize>,
    /// Per model joint: the plant dof of its motor, for an elastic joint.
    motor: Vec<Option<usize>>,
    /// The plant's dof count.
    plant_dofs: usize,
    /// True when the plant's dofs are the model's joints, in order (every map the identity).
    identity: bool,
    // Scratch in plant coordinates.
    plant_load: Vec<f64>,
}

impl PlantCoordinates {
    /// Matches the plant's joints to the model's by name.
    pub fn of(model: &RobotModel, plant: &MujocoPlant) -> Result<Self, crate::Error> {
        let ours = model.dof_joint_names();
        let theirs = &plant.info().joint_names;
        let layout_error = || {
            crate::Error::CheckFailed(format!(
                "the plant's joints ({}) are not the model's ({}) in the same order: load the MJCF emitted from this model",
                theirs.join(", "),
                ours.join(", ")
            ))
        };
        let position = |name: &str| theirs.iter().position(|t| t == name);
        let mut link = Vec::with_capacity(ours.len());
        let mut motor = Vec::with_capacity(ours.len());
        for name in &ours {
            link.push(position(name).ok_or_else(layout_error)?);
            motor.push(position(&format!(
                "{name}{}",
                crate::emit::mjcf::MOTOR_SUFFIX
            )));
        }
        let plant_dofs = theirs.len();
        let tool_modes = theirs
            .iter()
            .filter(|t| t.starts_with(crate::emit::mjcf::TOOL_MODE_PREFIX))
            .count();
        let accounted = link.len() + motor.iter().flatten().count() + tool_modes;
        let ordered = link.windows(2).all(|w| w[0] < w[1]);
        if accounted != plant_dofs || !ordered {
            return Err(layout_error());
        }
        let identity = plant_dofs == ours.len() && link.iter().enumerate().all(|(i, d)| *d == i);
        Ok(Self {
            link,
            motor,
            plant_dofs,
            identity,
            plant_load: vec![0.0; plant_dofs],
        })
    }

    /// True when the plant's dofs are the model's joints (no elastic joint, no tool mode).
    pub fn is_rigid(&self) -> bool {
        self.identity
    }

    /// The plant's state for the joints' state `(q, q')`: motors at the link angles, tool
    /// modes and springs at rest, or, with `static_deflection`, each spring deflected by its value.
    pub fn plant_state(
        &self,
        q: &[f64],
        qd: &[f64],
        static_deflection: Option<&[f64]>,
    ) -> (Vec<f64>, Vec<f64>) {
        if self.identity {
            return (q.to_vec(), qd.to_vec());
        }
        let (mut plant_q, mut plant_qd) = (vec![0.0; self.plant_dofs], vec![0.0; self.plant_dofs]);
        for i in 0..q.len() {
            match self.motor[i] {
                Some(m) => {
                    let delta = static_deflection.map_or(0.0, |d| d[i]);
                    plant_q[m] = q[i] - delta;
                    plant_q[self.link[i]] = delta;
                    plant_qd[m] = qd[i];
                }
                None => {
                    plant_q[self.link[i]] = q[i];
                    plant_qd[self.link[i]] = qd[i];
                }
            }
        }
        (plant_q, plant_qd)
    }

    /// The spring deflections that hold the link at rest at `q` against gravity:
    /// `delta = -G_delta(q) / k`, `G_delta` MuJoCo's gravity force on the deflection
    /// coordinate (from the plant's own model, evaluated at `q` with the springs at rest;
    /// the deflection moves the link by `delta` itself, ~1e-4 rad, whose effect on G is
    /// second order). Moves the plant's state: reset it afterwards.
    pub fn static_deflection(
        &self,
        plant: &mut MujocoPlant,
        q: &[f64],
        stiffness: &[f64],
    ) -> Result<Vec<f64>, crate::Error> {
        let n = q.len();
        if self.identity {
            return Ok(vec![0.0; n]);
        }
        let (plant_q, _) = self.plant_state(q, &vec![0.0; n], None);
        let zeros = vec![0.0; self.plant_dofs];
        let tool = ToolPoint {
            body_name: plant.info().body_names.last().cloned().unwrap_or_default(),
            point_in_body: [0.0; 3],
        };
        let evaluation = plant.evaluate(&plant_q, &zeros, &zeros, &tool, [0.0; 3], [0.0; 3])?;
        Ok((0..n)
            .map(|i| match self.motor[i] {
                Some(_) if stiffness[i].is_finite() => {
                    -evaluation.gravity[self.link[i]] / stiffness[i]
                }
                _ => 0.0,
            })
            .collect())
    }

    /// The joints' q, q', q'' of the previous step and, for elastic joints, the motor angles,
    /// from the plant's sensors.
    pub fn joints_from_plant(
        &self,
        sensors: &PlantSensors,
        q: &mut [f64],
        qd: &mut [f64],
        qdd_last: &mut [f64],
        motor_angle: &mut [f64],
    ) {
        if self.identity {
            q.copy_from_slice(&sensors.q);
            qd.copy_from_slice(&sensors.qd);
            qdd_last.copy_from_slice(&sensors.qdd_last);
            motor_angle.copy_from_slice(&sensors.q);
            return;
        }
        for i in 0..q.len() {
            let l = self.link[i];
            match self.motor[i] {
                Some(m) => {
                    q[i] = sensors.q[m] + sensors.q[l];
                    qd[i] = sensors.qd[m] + sensors.qd[l];
                    qdd_last[i] = sensors.qdd_last[m] + sensors.qdd_last[l];
                    motor_angle[i] = sensors.q[m];
                }
                None => {
                    q[i] = sensors.q[l];
                    qd[i] = sensors.qd[l];
                    qdd_last[i] = sensors.qdd_last[l];
                    motor_angle[i] = sensors.q[l];
                }
            }
        }
    }

    /// `J_E^T W` on the joints, for a wrench on the tool (see the module docs).
    pub fn tool_wrench_generalized_force(
        &mut self,
        plant: &MujocoPlant,
        wrench: &crate::spatial::Wrench,
        out: &mut [f64],
    ) -> Result<(), crate::Error> {
        if self.identity {
            plant.tool_wrench_generalized_force(wrench, out)?;
            return Ok(());
        }
        plant.tool_wrench_generalized_force(wrench, &mut self.plant_load)?;
        for (value, dof) in out.iter_mut().zip(&self.link) {
            *value = self.plant_load[*dof];
        }
        Ok(())
    }
}

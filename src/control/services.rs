//! The controller-side model services a controller of one's own calls (from Python, from a
//! C plug-in): our dynamics of the controller's model, and its empirical cutting load. The
//! same code the built-in controllers use, so a controller written against these reproduces
//! them.
//!
//! Arrays are flat: a matrix is row-major (`mass_matrix`: n x n, `tool_jacobian`: 6 x n with
//! rows v_x, v_y, v_z, w_x, w_y, w_z, world axes, at the tool tip).

use super::reconstruct;
use super::split_law::{generalized_load, SplitLaw};
use super::{ControlError, ControllerContext, Desired};
use crate::dynamics::rnea::{rnea_at_transforms, RneaTerms};
use crate::dynamics::{mass_matrix, Dynamics};
use crate::spatial::Wrench;
use nalgebra::{UnitQuaternion, Vector3};

/// The services of one controller (a workspace of its own: not shared between runs).
pub struct ModelServices {
    law: SplitLaw,
    /// CRBA's workspace (world poses), apart from the law's joint transforms.
    crba: Dynamics,
    zeros: Vec<f64>,
}

/// An argument of the wrong length: its name, what it has and what it needs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LengthError {
    pub argument: &'static str,
    pub got: usize,
    pub expected: usize,
}

impl std::fmt::Display for LengthError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} has {} values, the robot needs {}",
            self.argument, self.got, self.expected
        )
    }
}

fn check(argument: &'static str, values: &[f64], expected: usize) -> Result<(), LengthError> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(LengthError {
            argument,
            got: values.len(),
            expected,
        })
    }
}

impl ModelServices {
    pub fn new(context: &ControllerContext) -> Result<Self, ControlError> {
        let n = context.model.dof_count();
        Ok(Self {
            crba: Dynamics::new(&context.model),
            law: SplitLaw::new(
                context.model.clone(),
                context.gains.clone(),
                context.cutting.clone(),
            )?,
            zeros: vec![0.0; n],
        })
    }

    pub fn dof(&self) -> usize {
        self.law.model.dof_count()
    }

    /// `M(q) q'' + psi(q, q') + G(q)`, N*m (no load).
    pub fn rnea(
        &mut self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        out: &mut [f64],
    ) -> Result<(), LengthError> {
        let n = self.dof();
        check("q", q, n)?;
        check("qd", qd, n)?;
        check("qdd", qdd, n)?;
        check("the output", out, n)?;
        self.law.set_configuration(q);
        let terms = RneaTerms {
            gravity: self.law.model.gravity,
            tool_wrench: None,
        };
        rnea_at_transforms(&self.law.model, &mut self.law.dynamics, qd, qdd, &terms);
        out.copy_from_slice(self.law.dynamics.tau.as_slice());
        Ok(())
    }

    /// `psi(q, q') + G(q)`: [`ModelServices::rnea`] at q'' = 0.
    pub fn bias(&mut self, q: &[f64], qd: &[f64], out: &mut [f64]) -> Result<(), LengthError> {
        let zeros = std::mem::take(&mut self.zeros);
        let result = self.rnea(q, qd, &zeros, out);
        self.zeros = zeros;
        result
    }

    /// `G(q)`: [`ModelServices::rnea`] at q' = q'' = 0.
    pub fn gravity(&mut self, q: &[f64], out: &mut [f64]) -> Result<(), LengthError> {
        let zeros = std::mem::take(&mut self.zeros);
        let result = self.rnea(q, &zeros, &zeros, out);
        self.zeros = zeros;
        result
    }

    /// `M(q)`, kg*m^2, row-major n x n (symmetric).
    pub fn mass_matrix(&mut self, q: &[f64], out: &mut [f64]) -> Result<(), LengthError> {
        let n = self.dof();
        check("q", q, n)?;
        check("the output", out, n * n)?;
        let m = mass_matrix(&self.law.model, &mut self.crba, q);
        for r in 0..n {
            for c in 0..n {
                out[r * n + c] = m[(r, c)];
            }
        }
        Ok(())
    }

    /// `J_E(q)`: 6 x n, row-major, rows linear then angular velocity, world axes, at the tip.
    pub fn tool_jacobian(&mut self, q: &[f64], out: &mut [f64]) -> Result<(), LengthError> {
        let n = self.dof();
        check("q", q, n)?;
        check("the output", out, 6 * n)?;
        self.law.set_configuration(q);
        for r in 0..6 {
            for c in 0..n {
                out[r * n + c] = self.law.jacobian[(r, c)];
            }
        }
        Ok(())
    }

    /// The tool frame E in the world at q: the tip's position (m) and R_WE.
    pub fn tool_pose(
        &mut self,
        q: &[f64],
    ) -> Result<(Vector3<f64>, UnitQuaternion<f64>), LengthError> {
        check("q", q, self.dof())?;
        self.law.set_configuration(q);
        let tool = self.law.model.tool();
        let transforms = &self.law.dynamics.joint_transforms;
        let position = transforms.world_origin[tool.body]
            + transforms.world_rotation[tool.body] * tool.body_from_frame.translation.vector;
        Ok((position, self.law.world_from_tool()))
    }

    /// The paper's `Q_hat = -J_E(q)^T W_hat` (eq. 1's sign: U = M u + psi + G + Q_hat) of
    /// the controller's empirical cutting model at `time`, the tool at q, its feed frame
    /// turned from the tool frame by `feed_in_tool`; zero when not `cutting`. What the
    /// built-in IDPD compensates.
    pub fn empirical_load(
        &mut self,
        time: f64,
        q: &[f64],
        feed_in_tool: UnitQuaternion<f64>,
        cutting: bool,
        out: &mut [f64],
    ) -> Result<(), LengthError> {
        let n = self.dof();
        check("q", q, n)?;
        check("the output", out, n)?;
        self.law.set_configuration(q);
        let desired = Desired {
            q: &[],
            qd: &[],
            qdd: &[],
            feed_in_tool,
            cutting,
        };
        let wrench = self.law.empirical_wrench(time, &desired);
        generalized_load(&self.law.jacobian, &wrench, out);
        Ok(())
    }

    /// The wrench on the tool (at the tip, world axes) that a generalized load `load` (the
    /// paper's Q) stands for at q, `W = -J_E(q)^{-T} Q` (eq. 11's inversion): what the log
    /// records for a load compensated in joint space. Needs a 6-DOF arm (a square J_E).
    /// `time` and `controller` name the instant and the caller in an error.
    pub fn wrench_of_load(
        &mut self,
        q: &[f64],
        load: &[f64],
        time: f64,
        controller: &str,
    ) -> Result<Wrench, ControlError> {
        let n = self.dof();
        if n != 6 {
            return Err(ControlError::Dimension {
                controller: controller.into(),
                expected: 6,
                got: n,
            });
        }
        check("q", q, n)
            .and_then(|()| check("the load", load, n))
            .map_err(|e| ControlError::Failed {
                controller: controller.into(),
                message: e.to_string(),
            })?;
        self.law.set_configuration(q);
        reconstruct::wrench_of_load(&self.law, load, time, controller)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Controller, Idpd, LastStep, Measurement};
    use crate::cutting::CuttingModel;
    use crate::model::process::process_from_table;
    use crate::model::robot_file;
    use crate::scenario::Scenario;

    fn context() -> ControllerContext {
        let scenario =
            Scenario::load(&crate::resources::default_scenario()).expect("the paper's scenario");
        let file = robot_file::load(&scenario.model_path()).expect("Table 1");
        let process = process_from_table(&file.table, "Table 1").expect("Table 2");
        ControllerContext {
            model: file.robot.clone(),
            gains: scenario.gains(),
            plant_dt_s: scenario.timing.plant_dt_s,
            control_period_steps: scenario.timing.control_period_steps,
            cutting: CuttingModel::new(&process, scenario.controller.cutting_case).unwrap(),
            tuning: scenario.controller.clone(),
        }
    }

    /// IDPD assembled from the services, `U = rnea(q, q', u) + Q_hat`, equals the built-in
    /// IDPD, which computes the same sum in one RNEA pass with the wrench at the tip: the
    /// two differ only by the rounding of one sum, so 1e-12 relative to |U|.
    #[test]
    fn idpd_from_the_services_equals_the_built_in_idpd() {
        let context = context();
        let n = context.model.dof_count();
        let mut services = ModelServices::new(&context).unwrap();
        let mut idpd = Idpd::new(
            context.model.clone(),
            context.gains.clone(),
            context.cutting.clone(),
        )
        .unwrap();
        let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.05 * i as f64 - 0.1).collect();
        let (qdes, qddes, qdddes) = (vec![0.35; n], vec![0.02; n], vec![0.4; n]);
        let feed = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7);
        let last = LastStep {
            time: 0.0,
            feed_in_tool: feed,
            cutting: true,
            q: q.clone(),
            qd: qd.clone(),
            qdd: vec![0.0; n],
            torque: vec![0.0; n],
        };
        let measurement = Measurement {
            time: 0.0123,
            q: &q,
            qd: &qd,
            last_step: Some(&last),
        };
        let desired = Desired {
            q: &qdes,
            qd: &qddes,
            qdd: &qdddes,
            feed_in_tool: feed,
            cutting: true,
        };
        let mut builtin = vec![0.0; n];
        idpd.update(&measurement, &desired, &mut builtin).unwrap();

        let u: Vec<f64> = (0..n)
            .map(|i| {
                qdddes[i]
                    + context.gains.kd[i] * (qddes[i] - qd[i])
                    + context.gains.kp[i] * (qdes[i] - q[i])
            })
            .collect();
        let (mut tau, mut load) = (vec![0.0; n], vec![0.0; n]);
        services.rnea(&q, &qd, &u, &mut tau).unwrap();
        services
            .empirical_load(measurement.time, &q, feed, true, &mut load)
            .unwrap();
        let scale = builtin.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(load.iter().any(|v| v.abs() > 1.0), "a real load: {load:?}");
        for i in 0..n {
            let ours = tau[i] + load[i];
            assert!(
                (ours - builtin[i]).abs() <= 1e-12 * scale,
                "joint {i}: {ours} vs {}",
                builtin[i]
            );
        }
        // bias + M u = rnea (CRBA against RNEA), to the rounding of the sum's terms.
        let (mut bias, mut m) = (vec![0.0; n], vec![0.0; n * n]);
        services.bias(&q, &qd, &mut bias).unwrap();
        services.mass_matrix(&q, &mut m).unwrap();
        for i in 0..n {
            let terms = (0..n).map(|j| m[i * n + j] * u[j]);
            let sum = bias[i] + terms.clone().sum::<f64>();
            let magnitude = bias[i].abs() + terms.map(f64::abs).sum::<f64>();
            assert!((sum - tau[i]).abs() <= 1e-12 * magnitude, "joint {i}");
        }
        let short = services.rnea(&q[..5], &qd, &u, &mut tau).unwrap_err();
        assert_eq!(short.to_string(), "q has 5 values, the robot needs 6");
    }

    /// Q = -J^T W and back, W = -J^{-T} Q, at a regular configuration: the empirical wrench
    /// returns to the rounding of a 6 x 6 solve (the Jacobian's condition number here is
    /// O(10^2), so 1e-12 relative to |W| leaves an order of magnitude).
    #[test]
    fn the_wrench_of_the_empirical_load_is_the_empirical_wrench() {
        let context = context();
        let n = context.model.dof_count();
        let mut services = ModelServices::new(&context).unwrap();
        let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
        let feed = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7);
        let time = 0.0123;
        let mut load = vec![0.0; n];
        services
            .empirical_load(time, &q, feed, true, &mut load)
            .unwrap();
        let wrench = services.wrench_of_load(&q, &load, time, "test").unwrap();
        services.law.set_configuration(&q);
        let desired = Desired {
            q: &[],
            qd: &[],
            qdd: &[],
            feed_in_tool: feed,
            cutting: true,
        };
        let expected = services.law.empirical_wrench(time, &desired);
        let scale = expected.force.amax().max(expected.moment.amax());
        assert!(scale > 1.0, "a real wrench: {expected:?}");
        assert!(
            (wrench.force - expected.force).amax() <= 1e-12 * scale,
            "{wrench:?}"
        );
        assert!(
            (wrench.moment - expected.moment).amax() <= 1e-12 * scale,
            "{wrench:?}"
        );
        let short = services.wrench_of_load(&q, &load[..5], time, "test");
        assert_eq!(
            short.unwrap_err().to_string(),
            "controller 'test': the load has 5 values, the robot needs 6"
        );
    }
}

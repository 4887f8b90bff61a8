//! IDPD-HC: IDPD whose load estimate is reconstructed from the previous step's joint
//! sensors (eqs. 10-11), the empirical estimate serving only the first step.
//!
//! `Q_{k-1} = U_{k-1} - (M(q_{k-1}) q''_{k-1} + psi(q_{k-1}, q'_{k-1}) + G(q_{k-1}))` (eq. 10)
//! `R_c = J_E(q_{k-1})^{-T} Q_{k-1}` (eq. 11), the load as a wrench; the controller then
//! compensates it at the current configuration, `Q_hat_k = J_E(q_k)^T R_c`. In our sign
//! convention the wrench on the tool is `W = -R_c`, and `Q = -J^T W`.

use super::idpd::generalized_load;
use super::{
    check_gains, pd_acceleration, ControlError, Controller, Desired, Gains, LoadEstimate,
    Measurement,
};
use crate::cutting::CuttingModel;
use crate::dynamics::rnea::{rnea_at_kinematics, RneaTerms};
use crate::dynamics::Dynamics;
use crate::kinematics::{forward_kinematics, frame_jacobian_into, frame_pose};
use crate::model::RobotModel;
use crate::spatial::Wrench;
use nalgebra::{DMatrix, Matrix6, Vector3, Vector6};

pub struct IdpdHc {
    model: RobotModel,
    gains: Gains,
    cutting: CuttingModel,
    dynamics: Dynamics,
    u: Vec<f64>,
    jacobian: DMatrix<f64>,
    /// Q_{k-1} of eq. (10), the paper's sign.
    reconstructed_load: Vec<f64>,
    estimate: LoadEstimate,
}

impl IdpdHc {
    /// `cutting`: the empirical model used on the first step only. The robot must have six
    /// degrees of freedom (eq. 11 inverts the 6 x 6 J_E).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        if n != 6 {
            return Err(ControlError::Dimension {
                controller: "idpd-hc",
                expected: 6,
                got: n,
            });
        }
        check_gains(&gains, n)?;
        Ok(Self {
            dynamics: Dynamics::new(&model),
            u: vec![0.0; n],
            jacobian: DMatrix::zeros(6, n),
            reconstructed_load: vec![0.0; n],
            estimate: LoadEstimate {
                generalized: vec![0.0; n],
                ..Default::default()
            },
            model,
            gains,
            cutting,
        })
    }

    /// eqs. (10)-(11): the wrench on the tool that explains the previous step.
    fn reconstruct(&mut self, measurement: &Measurement) -> Result<Option<Wrench>, ControlError> {
        let Some(last) = measurement.last_step else {
            return Ok(None);
        };
        forward_kinematics(&self.model, &last.q, &mut self.dynamics.kinematics);
        let free = RneaTerms {
            gravity: self.model.gravity,
            tool_wrench: None,
        };
        rnea_at_kinematics(&self.model, &mut self.dynamics, &last.qd, &last.qdd, &free);
        for (i, q_load) in self.reconstructed_load.iter_mut().enumerate() {
            *q_load = last.torque[i] - self.dynamics.tau[i]; // eq. (10)
        }
        frame_jacobian_into(
            &self.model,
            &self.dynamics.kinematics,
            self.model.tool(),
            &mut self.jacobian,
        );
        let jacobian = Matrix6::from_iterator(self.jacobian.iter().copied());
        let lu = jacobian.transpose().lu();
        // Q = -J^T W  =>  W = -J^{-T} Q (eq. 11 with R_c = -W).
        let pivot = lu.u().diagonal().abs().min();
        let Some(solution) = lu.solve(&Vector6::from_column_slice(&self.reconstructed_load)) else {
            return Err(ControlError::SingularJacobian {
                controller: "idpd-hc",
                time: measurement.time,
                pivot,
            });
        };
        Ok(Some(Wrench {
            force: -Vector3::new(solution[0], solution[1], solution[2]),
            moment: -Vector3::new(solution[3], solution[4], solution[5]),
        }))
    }
}

impl Controller for IdpdHc {
    fn name(&self) -> &'static str {
        "idpd-hc"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        let reconstructed = self.reconstruct(measurement)?;
        pd_acceleration(&self.gains, measurement, desired, &mut self.u);
        forward_kinematics(&self.model, measurement.q, &mut self.dynamics.kinematics);
        let wrench = match reconstructed {
            Some(wrench) => wrench,
            None => {
                let tool = frame_pose(&self.dynamics.kinematics, self.model.tool());
                self.cutting
                    .wrench_on_tool(measurement.time, &(tool.rotation * desired.feed_in_tool))
            }
        };
        let terms = RneaTerms {
            gravity: self.model.gravity,
            tool_wrench: Some(&wrench),
        };
        rnea_at_kinematics(
            &self.model,
            &mut self.dynamics,
            measurement.qd,
            &self.u,
            &terms,
        );
        torque.copy_from_slice(self.dynamics.tau.as_slice());
        frame_jacobian_into(
            &self.model,
            &self.dynamics.kinematics,
            self.model.tool(),
            &mut self.jacobian,
        );
        generalized_load(&self.jacobian, &wrench, &mut self.estimate.generalized);
        self.estimate.wrench = wrench;
        self.estimate.reconstructed = reconstructed.is_some();
        Ok(())
    }

    fn load_estimate(&self) -> &LoadEstimate {
        &self.estimate
    }

    fn reconstructed_load(&self) -> Option<&[f64]> {
        self.estimate
            .reconstructed
            .then_some(self.reconstructed_load.as_slice())
    }
}

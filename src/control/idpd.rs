//! IDPD: inverse dynamics plus PD with the empirical cutting-load estimate (eqs. 2-3).

use super::{
    check_gains, pd_acceleration, ControlError, Controller, Desired, Gains, LoadEstimate,
    Measurement,
};
use crate::cutting::CuttingModel;
use crate::dynamics::rnea::{rnea_at_kinematics, RneaTerms};
use crate::dynamics::Dynamics;
use crate::kinematics::{forward_kinematics, frame_jacobian_into, frame_pose};
use crate::model::RobotModel;
use nalgebra::DMatrix;

pub struct Idpd {
    model: RobotModel,
    gains: Gains,
    cutting: CuttingModel,
    dynamics: Dynamics,
    u: Vec<f64>,
    jacobian: DMatrix<f64>,
    estimate: LoadEstimate,
}

impl Idpd {
    /// `cutting`: the controller's empirical model (its own coefficients).
    pub fn new(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        check_gains(&gains, n)?;
        Ok(Self {
            dynamics: Dynamics::new(&model),
            u: vec![0.0; n],
            jacobian: DMatrix::zeros(6, n),
            estimate: LoadEstimate {
                generalized: vec![0.0; n],
                ..Default::default()
            },
            model,
            gains,
            cutting,
        })
    }
}

impl Controller for Idpd {
    fn name(&self) -> &'static str {
        "idpd"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        pd_acceleration(&self.gains, measurement, desired, &mut self.u);
        // The empirical estimate at the measured tool pose (our FK of the measured q).
        forward_kinematics(&self.model, measurement.q, &mut self.dynamics.kinematics);
        let tool = frame_pose(&self.dynamics.kinematics, self.model.tool());
        let wrench = self
            .cutting
            .wrench_on_tool(measurement.time, &(tool.rotation * desired.feed_in_tool));
        // eq. (2): U = M u + psi + G + Q_hat, with Q_hat = -J^T W_hat: one RNEA pass on the
        // kinematics already computed.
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
        self.estimate.reconstructed = false;
        Ok(())
    }

    fn load_estimate(&self) -> &LoadEstimate {
        &self.estimate
    }
}

/// The paper's `Q = -J^T W` for a wrench W on the tool (J rows: linear, angular).
pub fn generalized_load(
    jacobian: &DMatrix<f64>,
    wrench: &crate::spatial::Wrench,
    q_load: &mut [f64],
) {
    for (k, value) in q_load.iter_mut().enumerate() {
        let column = jacobian.column(k);
        *value = -(column[0] * wrench.force.x
            + column[1] * wrench.force.y
            + column[2] * wrench.force.z
            + column[3] * wrench.moment.x
            + column[4] * wrench.moment.y
            + column[5] * wrench.moment.z);
    }
}

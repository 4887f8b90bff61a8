//! The split control law of eqs. (2)-(3) for a load estimate given as a wrench on the tool:
//! the part IDPD and IDPD-HC share.
//!
//! `U = M(q) u + psi(q, q') + G(q) + Q_hat`, `u = q''_d + K_D e' + K_P e`,
//! `Q_hat = -J_E^T W_hat`: one RNEA pass with the wrench at the tool tip.

use super::{
    check_gains, pd_acceleration, ControlError, Desired, Gains, LoadEstimate, Measurement,
};
use crate::cutting::CuttingModel;
use crate::dynamics::rnea::{rnea_at_transforms, RneaTerms};
use crate::dynamics::Dynamics;
use crate::kinematics::frame_jacobian_from_transforms;
use crate::model::process::CuttingCoefficients;
use crate::model::RobotModel;
use crate::spatial::Wrench;
use nalgebra::{DMatrix, Rotation3, UnitQuaternion};

pub struct SplitLaw {
    pub model: RobotModel,
    gains: Gains,
    /// The controller's empirical load model (its own coefficients).
    cutting: CuttingModel,
    /// Workspace; its joint transforms hold the configuration of the last
    /// [`SplitLaw::set_configuration`], and only that method may change them (it skips the
    /// work when asked for the configuration it holds).
    pub dynamics: Dynamics,
    u: Vec<f64>,
    /// J_E at the last configuration set.
    pub jacobian: DMatrix<f64>,
    /// The configuration the kinematics and `jacobian` hold, when they are valid.
    configured: Option<Vec<f64>>,
    estimate: LoadEstimate,
}

impl SplitLaw {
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
            configured: None,
            estimate: LoadEstimate {
                generalized: vec![0.0; n],
                ..Default::default()
            },
            model,
            gains,
            cutting,
        })
    }

    /// [`SplitLaw::new`] for a controller that inverts the 6 x 6 J_E (eq. 11, or the wrench
    /// a joint-space load stands for): the robot must have six degrees of freedom.
    pub fn six_dof(
        model: RobotModel,
        gains: Gains,
        cutting: CuttingModel,
        controller: &'static str,
    ) -> Result<Self, ControlError> {
        let n = model.dof_count();
        if n != 6 {
            return Err(ControlError::Dimension {
                controller: controller.into(),
                expected: 6,
                got: n,
            });
        }
        Self::new(model, gains, cutting)
    }

    /// The joint transforms and J_E at `q`, kept in the workspace for the calls that follow. When the workspace
    /// already holds exactly this `q` (bit for bit), they are kept as they are: IDPD-HC sets
    /// the previous step's configuration, which its previous update left there.
    pub fn set_configuration(&mut self, q: &[f64]) {
        let held = self.configured.as_deref().is_some_and(|held| {
            held.len() == q.len() && held.iter().zip(q).all(|(a, b)| a.to_bits() == b.to_bits())
        });
        if held {
            return;
        }
        self.dynamics.joint_transforms.fill(&self.model, q);
        frame_jacobian_from_transforms(
            &self.model,
            &self.dynamics.joint_transforms,
            self.model.tool(),
            &mut self.jacobian,
        );
        match self.configured.as_mut() {
            Some(held) if held.len() == q.len() => held.copy_from_slice(q),
            _ => self.configured = Some(q.to_vec()),
        }
    }

    /// The empirical wrench on the tool at the configuration set, its feed frame turned
    /// from the tool frame as the path prescribes.
    pub fn empirical_wrench(&self, time: f64, desired: &Desired) -> Wrench {
        if !desired.cutting {
            return Wrench::default();
        }
        self.cutting
            .wrench_on_tool(time, &(self.world_from_tool() * desired.feed_in_tool))
    }

    /// R_WE, the tool frame's orientation at the configuration set.
    pub fn world_from_tool(&self) -> UnitQuaternion<f64> {
        let tool = self.model.tool();
        let world_from_tool = self.dynamics.joint_transforms.world_rotation[tool.body]
            * tool
                .body_from_frame
                .rotation
                .to_rotation_matrix()
                .into_inner();
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(world_from_tool))
    }

    /// Replaces the coefficients of the empirical model (an identifying controller).
    pub fn set_cutting(&mut self, coefficients: CuttingCoefficients) {
        self.cutting.set_coefficients(coefficients);
    }

    /// eq. (2) at the measured state, compensating `wrench` (the configuration set must be
    /// `measurement.q`). `reconstructed` labels where the estimate came from.
    pub fn torque(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        wrench: Wrench,
        reconstructed: bool,
        torque: &mut [f64],
    ) {
        self.inverse_dynamics(measurement, desired, Some(&wrench));
        torque.copy_from_slice(self.dynamics.tau.as_slice());
        generalized_load(&self.jacobian, &wrench, &mut self.estimate.generalized);
        self.estimate.wrench = wrench;
        self.estimate.reconstructed = reconstructed;
    }

    /// eq. (2) compensating a load given in joint space, `U = M u + psi + G + load` (the
    /// paper's Q); `wrench` is the wrench on the tool that load stands for, for the record.
    pub fn torque_with_generalized_load(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        load: &[f64],
        wrench: Wrench,
        reconstructed: bool,
        torque: &mut [f64],
    ) {
        self.inverse_dynamics(measurement, desired, None);
        for ((u, tau), q) in torque.iter_mut().zip(self.dynamics.tau.iter()).zip(load) {
            *u = tau + q;
        }
        self.estimate.generalized.copy_from_slice(load);
        self.estimate.wrench = wrench;
        self.estimate.reconstructed = reconstructed;
    }

    /// `M u + psi + G - J^T W` (W: `wrench`, or none) into the workspace's `tau`, with
    /// `u` of eq. (3) at the measured state.
    fn inverse_dynamics(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        wrench: Option<&Wrench>,
    ) {
        pd_acceleration(&self.gains, measurement, desired, &mut self.u);
        let terms = RneaTerms {
            gravity: self.model.gravity,
            tool_wrench: wrench,
        };
        rnea_at_transforms(
            &self.model,
            &mut self.dynamics,
            measurement.qd,
            &self.u,
            &terms,
        );
    }

    pub fn estimate(&self) -> &LoadEstimate {
        &self.estimate
    }
}

/// The paper's `Q = -J^T W` for a wrench W on the tool (J rows: linear, angular).
pub fn generalized_load(jacobian: &DMatrix<f64>, wrench: &Wrench, q_load: &mut [f64]) {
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

//! Inverse kinematics of the tool frame E for a 6-joint arm: the full 6-D pose by Newton's
//! method with Levenberg–Marquardt damping, and the joint rates along a path:
//!
//! ```text
//! e(q)  = [p_d - p_E(q);  log(R_d R_E(q)^T)]          (world axes, m and rad)
//! dq    = (Js^T Js + lambda^2 1)^-1 Js^T S e,  Js = S J(q),  S = diag(1/L, 1/L, 1/L, 1, 1, 1)
//! q'_d  = J^-1 x'_d
//! q''_d = J^-1 (x''_d - J'(q_d, q'_d) q'_d)
//! ```
//!
//! Far from the target the damping keeps the steps short (and each step is capped at
//! [`IkSettings::max_step`] rad), so Newton does not jump to another branch of the
//! inverse; near it lambda goes to zero and the iteration is Newton's, converging
//! quadratically to the rounding floor of FK (~1e-16 m). It stops when both
//! `|position error| < position_tolerance` and `|orientation error| < orientation_tolerance`.
//!
//! # Units of the Jacobian
//!
//! J maps rad/s to m/s (three rows) and to rad/s (three rows), so its singular values mix
//! units. Dividing the linear rows by a characteristic length L (S above) makes
//! `Js = S J` dimensionless: `Js q'` is the tool's twist with its linear velocity measured
//! in L per second. Its smallest singular value `sigma_min` is then the least tool motion a
//! unit joint speed can produce, and `1 / sigma_min` bounds the joint speed per unit of
//! scaled tool twist (and the gain of `J^-T` in eq. (11) of the paper). The damping, the
//! Newton error norm and the singularity checks all use Js.
//!
//! # Branches
//!
//! A 6R arm with a spherical wrist reaches a pose with up to eight configurations. The
//! three classical indicators, computed from joint origins and axes (not from the DH
//! angles, so they mean the same for any model loaded as a tree of six revolute joints with
//! the wrist centre at joint 5's origin):
//!
//! - **shoulder** = `(p_w - o_1) . u_1`, m: how far the wrist centre p_w (joint 5's origin)
//!   lies in front of (> 0) or behind joint 1's axis, measured along u_1, the unit offset
//!   from joint 1's axis to joint 2 across the axis. Near zero the wrist centre approaches
//!   axis 1, the shoulder singularity.
//! - **elbow** = `(e x f) . (z x d) / (|e| |f| |d|)`, with `e` joint 2 -> joint 3,
//!   `f` joint 3 -> wrist centre, `d` joint 2 -> wrist centre, z vertical: > 0 when the elbow
//!   is above the line from the shoulder to the wrist ("elbow up"). Zero is the elbow
//!   singularity (link 2 in line with the forearm: the arm stretched or folded).
//! - **wrist** = `(z_4 x z_6) . z_5` of the axes of joints 4, 5, 6, which is `sin(theta_5)`
//!   in the DH convention of Table 1. Zero is the wrist singularity (axes 4 and 6 aligned).
//!
//! A configuration's branch is the three signs. Warm-starting every sample from the
//! previous solution keeps the branch; [`crate::path::checks`] verifies that every sample has
//! the signs of the seed and that no indicator comes near zero without the smallest singular
//! value saying so.

use super::PathError;
use crate::kinematics::{
    body_motions, forward_kinematics, frame_jacobian_dot_times_qd, frame_jacobian_into, frame_pose,
    Kinematics,
};
use crate::model::{JointKind, RobotModel};
use crate::spatial::{angular, Motion};
use nalgebra::{DMatrix, Isometry3, Matrix6, Vector3, Vector6};

/// Joint-space vectors of the 6-joint arm.
pub type Joints = Vector6<f64>;

/// Stopping rules and scaling of the Newton iteration.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSettings {
    /// Converged when the position error is below this, m.
    pub position_tolerance: f64,
    /// ... and the orientation error below this, rad.
    pub orientation_tolerance: f64,
    pub max_iterations: usize,
    /// Largest change of any joint in one iteration, rad.
    pub max_step: f64,
    /// L of the scaling S = diag(1/L, 1/L, 1/L, 1, 1, 1), m.
    pub characteristic_length: f64,
}

impl IkSettings {
    /// 1e-12 m and 1e-12 rad: three to four orders above the rounding floor of FK on an arm
    /// of ~3 m (eps * 3 m ~ 7e-16 m, a few roundings per joint), so Newton reaches them in
    /// one or two quadratic steps from a warm start and never stalls on noise.
    pub fn new(characteristic_length: f64) -> Self {
        Self {
            position_tolerance: 1e-12,
            orientation_tolerance: 1e-12,
            max_iterations: 200,
            max_step: 0.2,
            characteristic_length,
        }
    }
}

/// Size of a pose error.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseResidual {
    /// |p_d - p|, m.
    pub position: f64,
    /// Angle of R_d R^T, rad.
    pub orientation: f64,
}

/// What Newton's method did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOutcome {
    pub converged: bool,
    pub iterations: usize,
    /// The residual at the returned configuration.
    pub residual: PoseResidual,
}

/// Joint rates at one configuration, with the conditioning of J.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRates {
    /// q'_d, rad/s.
    pub qd: Joints,
    /// q''_d, rad/s^2.
    pub qdd: Joints,
    /// Smallest singular value of the scaled Jacobian Js = S J (dimensionless).
    pub sigma_min: f64,
}

/// The three branch indicators of a configuration (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BranchIndicators {
    /// m; > 0: wrist centre in front of joint 1's axis.
    pub shoulder: f64,
    /// Dimensionless; > 0: elbow up.
    pub elbow: f64,
    /// sin(theta_5); > 0: the "positive" wrist.
    pub wrist: f64,
}

/// A branch of the inverse kinematics: the signs of the indicators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Branch {
    /// Wrist centre in front of joint 1's axis.
    pub shoulder_front: bool,
    pub elbow_up: bool,
    /// sin(theta_5) > 0.
    pub wrist_positive: bool,
}

impl Branch {
    pub fn describe(&self) -> String {
        format!(
            "shoulder {}, elbow {}, wrist {}",
            if self.shoulder_front { "front" } else { "back" },
            if self.elbow_up { "up" } else { "down" },
            if self.wrist_positive {
                "positive (sin theta_5 > 0)"
            } else {
                "negative (sin theta_5 < 0)"
            }
        )
    }
}

impl BranchIndicators {
    pub fn branch(&self) -> Branch {
        Branch {
            shoulder_front: self.shoulder > 0.0,
            elbow_up: self.elbow > 0.0,
            wrist_positive: self.wrist > 0.0,
        }
    }
}

/// The solver and its workspace: one FK workspace, the Jacobian and the body-motion buffers
/// of `J' q'`, allocated once in [`PoseIk::new`]; solving allocates nothing.
#[derive(Clone, Debug)]
pub struct PoseIk<'m> {
    model: &'m RobotModel,
    settings: IkSettings,
    kinematics: Kinematics,
    jacobian: DMatrix<f64>,
    velocities: Vec<Motion>,
    accelerations: Vec<Motion>,
    zero_qdd: Vec<f64>,
    /// The body of each of the six joints, in dof order.
    dof_bodies: [usize; 6],
}

/// S: the linear rows divided by L.
fn scaling(characteristic_length: f64) -> Vector6<f64> {
    let inv = 1.0 / characteristic_length;
    Vector6::new(inv, inv, inv, 1.0, 1.0, 1.0)
}

impl<'m> PoseIk<'m> {
    /// A solver for `model`, which must hold a chain of six revolute joints from the world to
    /// the tool frame (the branch indicators read joints 1 to 6 as the shoulder, elbow and
    /// wrist of an industrial arm); bodies welded in between (a URDF's base or flange links)
    /// are fine.
    pub fn new(model: &'m RobotModel, settings: IkSettings) -> Result<Self, PathError> {
        let refuse = || PathError::NotSixRevolute {
            model: model.name.clone(),
            dof: model.dof_count(),
        };
        let mut dof_bodies = [0usize; 6];
        let mut moving = 0;
        for (index, body) in model.bodies.iter().enumerate() {
            match (&body.joint.kind, body.dof) {
                (JointKind::Fixed, _) => {}
                (JointKind::Revolute { .. }, Some(dof)) if dof < 6 => {
                    dof_bodies[dof] = index;
                    moving += 1;
                }
                _ => return Err(refuse()),
            }
        }
        // Serial: each joint's body lies below the previous one's, the tool below the last.
        let descends = |mut body: usize, ancestor: usize| loop {
            if body == ancestor {
                break true;
            }
            match model.bodies[body].parent {
                Some(parent) => body = parent,
                None => break false,
            }
        };
        let serial = (1..6).all(|k| descends(dof_bodies[k], dof_bodies[k - 1]))
            && descends(model.tool().body, dof_bodies[5]);
        if model.dof_count() != 6 || moving != 6 || !serial {
            return Err(refuse());
        }
        if !(settings.characteristic_length.is_finite() && settings.characteristic_length > 0.0) {
            return Err(PathError::Parameter {
                name: "characteristic_length",
                value: settings.characteristic_length,
                reason: "must be a positive finite number",
            });
        }
        let n = model.bodies.len();
        Ok(Self {
            model,
            settings,
            kinematics: Kinematics::new(model),
            jacobian: DMatrix::zeros(6, 6),
            velocities: vec![Motion::zeros(); n],
            accelerations: vec![Motion::zeros(); n],
            zero_qdd: vec![0.0; model.dof_count()],
            dof_bodies,
        })
    }

    pub fn settings(&self) -> &IkSettings {
        &self.settings
    }

    pub fn model(&self) -> &RobotModel {
        self.model
    }

    /// FK of the tool frame E at `q`.
    pub fn tool_pose(&mut self, q: &Joints) -> Isometry3<f64> {
        forward_kinematics(self.model, q.as_slice(), &mut self.kinematics);
        frame_pose(&self.kinematics, self.model.tool())
    }

    /// `[p_d - p; log(R_d R^T)]` at `q`, world axes.
    pub fn pose_error(&mut self, target: &Isometry3<f64>, q: &Joints) -> Vector6<f64> {
        let pose = self.tool_pose(q);
        let dp = target.translation.vector - pose.translation.vector;
        let dr = (target.rotation * pose.rotation.inverse()).scaled_axis();
        Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
    }

    /// J (6 x 6, [linear; angular], world axes) at the configuration of the last FK call.
    fn jacobian_here(&mut self) -> Matrix6<f64> {
        frame_jacobian_into(
            self.model,
            &self.kinematics,
            self.model.tool(),
            &mut self.jacobian,
        );
        Matrix6::from_iterator(self.jacobian.iter().copied())
    }

    /// J of the tool frame at `q`.
    pub fn jacobian(&mut self, q: &Joints) -> Matrix6<f64> {
        forward_kinematics(self.model, q.as_slice(), &mut self.kinematics);
        self.jacobian_here()
    }

    /// Smallest singular value of Js = S J at `q`.
    pub fn sigma_min(&mut self, q: &Joints) -> f64 {
        let s = scaling(self.settings.characteristic_length);
        let scaled = Matrix6::from_diagonal(&s) * self.jacobian(q);
        scaled.singular_values().min()
    }

    /// Newton's method from `q` (updated in place) toward `target`. Returns whether it
    /// converged and the residual at the returned `q`; on failure `q` is the best
    /// configuration found.
    pub fn solve(&mut self, target: &Isometry3<f64>, q: &mut Joints) -> IkOutcome {
        let s = scaling(self.settings.characteristic_length);
        let residual = |e: &Vector6<f64>| PoseResidual {
            position: e.fixed_rows::<3>(0).norm(),
            orientation: e.fixed_rows::<3>(3).norm(),
        };
        let mut error = self.pose_error(target, q);
        let mut lambda = 1e-3;
        for iteration in 0..=self.settings.max_iterations {
            let r = residual(&error);
            if r.position < self.settings.position_tolerance
                && r.orientation < self.settings.orientation_tolerance
            {
                return IkOutcome {
                    converged: true,
                    iterations: iteration,
                    residual: r,
                };
            }
            if iteration == self.settings.max_iterations {
                break;
            }
            // The error and J at q (pose_error left the FK workspace at q).
            let scaled_error = error.component_mul(&s);
            let scaled_jacobian = Matrix6::from_diagonal(&s) * self.jacobian_here();
            let mut accepted = false;
            // Levenberg–Marquardt: shrink lambda after a step that lowers the scaled
            // error, grow it after one that does not.
            for _ in 0..30 {
                let step = if lambda == 0.0 {
                    scaled_jacobian.lu().solve(&scaled_error)
                } else {
                    let normal = scaled_jacobian.transpose() * scaled_jacobian
                        + Matrix6::identity() * (lambda * lambda);
                    normal
                        .cholesky()
                        .map(|c| c.solve(&(scaled_jacobian.transpose() * scaled_error)))
                };
                if let Some(mut dq) = step.filter(|dq| dq.iter().all(|v| v.is_finite())) {
                    let largest = dq.amax();
                    if largest > self.settings.max_step {
                        dq *= self.settings.max_step / largest;
                    }
                    let trial = *q + dq;
                    let trial_error = self.pose_error(target, &trial);
                    if trial_error.component_mul(&s).norm() < scaled_error.norm() {
                        *q = trial;
                        error = trial_error;
                        lambda = if lambda < 1e-9 { 0.0 } else { lambda * 0.1 };
                        accepted = true;
                        break;
                    }
                }
                lambda = (lambda * 10.0).max(1e-6);
            }
            if !accepted {
                // No step lowers the error: a local minimum of |e| (out of reach) or the
                // rounding floor. Restore the FK workspace at q and report.
                let r = residual(&self.pose_error(target, q));
                let converged = r.position < self.settings.position_tolerance
                    && r.orientation < self.settings.orientation_tolerance;
                return IkOutcome {
                    converged,
                    iterations: iteration + 1,
                    residual: r,
                };
            }
        }
        IkOutcome {
            converged: false,
            iterations: self.settings.max_iterations,
            residual: residual(&error),
        }
    }

    /// q'_d = J^-1 x'_d and q''_d = J^-1 (x''_d - J' q'_d) at `q`, with the conditioning of
    /// J. `None` when J is singular to working precision.
    pub fn rates(
        &mut self,
        q: &Joints,
        twist: &Vector6<f64>,
        acceleration: &Vector6<f64>,
    ) -> Option<JointRates> {
        let jacobian = self.jacobian(q);
        let s = scaling(self.settings.characteristic_length);
        let sigma_min = (Matrix6::from_diagonal(&s) * jacobian)
            .singular_values()
            .min();
        let lu = jacobian.lu();
        let qd = lu.solve(twist)?;
        body_motions(
            self.model,
            &self.kinematics,
            qd.as_slice(),
            &self.zero_qdd,
            &Motion::zeros(),
            &mut self.velocities,
            &mut self.accelerations,
        );
        let drift = frame_jacobian_dot_times_qd(
            &self.kinematics,
            self.model.tool(),
            &self.velocities,
            &self.accelerations,
        );
        let qdd = lu.solve(&(acceleration - drift))?;
        Some(JointRates { qd, qdd, sigma_min })
    }

    /// The branch indicators of `q` (see the module docs).
    pub fn branch_indicators(&mut self, q: &Joints) -> BranchIndicators {
        forward_kinematics(self.model, q.as_slice(), &mut self.kinematics);
        let k = &self.kinematics;
        let bodies = self.dof_bodies;
        // Joint i + 1's origin and axis.
        let origin = |i: usize| k.world_from_body[bodies[i]].translation.vector;
        let axis = |i: usize| angular(&k.joint_motion_axis[bodies[i]]);
        let (base, shoulder, elbow, wrist) = (origin(0), origin(1), origin(2), origin(4));
        let axis1 = axis(0);
        // Offset from joint 1's axis to joint 2, perpendicular to the axis.
        let offset = shoulder - base;
        let offset = offset - axis1 * axis1.dot(&offset);
        let shoulder_indicator = if offset.norm() > 1e-9 {
            (wrist - base).dot(&offset.normalize())
        } else {
            // No offset: measure along the arm's plane direction instead.
            let reach = wrist - base;
            let reach = reach - axis1 * axis1.dot(&reach);
            reach.norm()
        };
        let e = elbow - shoulder;
        let f = wrist - elbow;
        let d = wrist - shoulder;
        let elbow_indicator =
            e.cross(&f).dot(&Vector3::z().cross(&d)) / (e.norm() * f.norm() * d.norm());
        let wrist_indicator = axis(3).cross(&axis(5)).dot(&axis(4));
        BranchIndicators {
            shoulder: shoulder_indicator,
            elbow: elbow_indicator,
            wrist: wrist_indicator,
        }
    }
}

//! The twin's excitation: a closed loop that drives any robot through all its joints under
//! a turning tip wrench, MuJoCo as the plant and the [`TwinComparison`] beside it, for the
//! twin of a robot no scenario drives (`millsim twin --urdf`).

use super::twin::TwinComparison;
use crate::dynamics::{rnea, Dynamics};
use crate::model::{JointKind, RobotModel};
use crate::plant::{MujocoPlant, PlantError};
use crate::spatial::Wrench;
use nalgebra::Vector3;

/// Excitation of any robot, for the twin when no scenario drives it: each joint follows
/// `q_i(t) = q0_i + a_i sin(w_i t)` under computed torque with a critically damped PD
/// (`w_n` = 20 1/s), `U = RNEA(q, q', q''_d + K_P e + K_D e', W)`, while a turning tip wrench
/// of about the robot's weight acts (`f = m g (sin 3t, cos 3t, 0.5 sin 2t)`, a moment of
/// 0.05 m times it). Amplitudes 0.3 rad (revolute) and 0.05 m (prismatic),
/// `w_i = 2 pi (0.5 + 0.25 i)` rad/s.
pub struct Excitation {
    q0: Vec<f64>,
    amplitude: Vec<f64>,
    omega: Vec<f64>,
    force_n: f64,
    dynamics: Dynamics,
    qdd_cmd: Vec<f64>,
}

const EXCITATION_NATURAL_FREQUENCY: f64 = 20.0;

impl Excitation {
    pub fn new(model: &RobotModel, q0: &[f64]) -> Self {
        let mut amplitude = vec![0.0; model.dof_count()];
        for body in &model.bodies {
            if let Some(dof) = body.dof {
                amplitude[dof] = match body.joint.kind {
                    JointKind::Prismatic { .. } => 0.05,
                    _ => 0.3,
                };
            }
        }
        let omega = (0..model.dof_count())
            .map(|i| 2.0 * std::f64::consts::PI * (0.5 + 0.25 * i as f64))
            .collect();
        Self {
            q0: q0.to_vec(),
            amplitude,
            omega,
            force_n: model.total_mass() * model.gravity.norm().max(1.0),
            dynamics: Dynamics::new(model),
            qdd_cmd: vec![0.0; model.dof_count()],
        }
    }

    /// `|f|` of the tip wrench, N.
    pub fn force_n(&self) -> f64 {
        self.force_n
    }

    /// The tip wrench at time `t` (on the robot, at the tool frame, world axes).
    pub fn wrench(&self, t: f64) -> Wrench {
        let f =
            self.force_n * Vector3::new((3.0 * t).sin(), (3.0 * t).cos(), 0.5 * (2.0 * t).sin());
        Wrench {
            force: f,
            moment: 0.05 * Vector3::new(f.y, -f.z, f.x),
        }
    }

    /// `U` at `(q, q')` and time `t` with the wrench `wrench` acting, into `tau`.
    pub fn torques(
        &mut self,
        model: &RobotModel,
        t: f64,
        q: &[f64],
        qd: &[f64],
        wrench: &Wrench,
        tau: &mut [f64],
    ) {
        let (kp, kd) = (
            EXCITATION_NATURAL_FREQUENCY * EXCITATION_NATURAL_FREQUENCY,
            2.0 * EXCITATION_NATURAL_FREQUENCY,
        );
        for i in 0..q.len() {
            let (a, w) = (self.amplitude[i], self.omega[i]);
            let (s, c) = (w * t).sin_cos();
            let (q_d, qd_d, qdd_d) = (self.q0[i] + a * s, a * w * c, -a * w * w * s);
            self.qdd_cmd[i] = qdd_d + kp * (q_d - q[i]) + kd * (qd_d - qd[i]);
        }
        let u = rnea(
            model,
            &mut self.dynamics,
            q,
            qd,
            &self.qdd_cmd,
            Some(wrench),
        );
        tau.copy_from_slice(u);
    }
}

/// Runs the plant (loaded from the MJCF emitted from `model`, reduced to rigid-body
/// dynamics, its timestep set) for `steps` steps under the [`Excitation`] from `q0` at rest,
/// the twin beside it. `interrupt` (Ctrl-C) stops it between steps, as an error: a twin
/// compared over part of its steps is no verdict.
pub fn run_excitation(
    model: &RobotModel,
    plant: &mut MujocoPlant,
    q0: &[f64],
    steps: u64,
    comparison: &mut TwinComparison,
    interrupt: &std::sync::atomic::AtomicBool,
) -> Result<(), crate::Error> {
    let n = model.dof_count();
    let mut excitation = Excitation::new(model, q0);
    let mut tau = vec![0.0; n];
    let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
    plant.reset(q0, &vec![0.0; n])?;
    // One more step than compared: the state after step k is read at the start of k + 1.
    for step in 0..=steps {
        if interrupt.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(crate::Error::Interrupted(format!(
                "trajectory twin interrupted at step {step} of {steps}: no verdict, no report \
                 written"
            )));
        }
        let sensors = plant.begin_step()?;
        let t = sensors.time;
        q.copy_from_slice(&sensors.q);
        qd.copy_from_slice(&sensors.qd);
        let wrench = excitation.wrench(t);
        excitation.torques(model, t, &q, &qd, &wrench, &mut tau);
        comparison.observe(step, &q, &qd, &tau, &wrench)?;
        if step == steps {
            break;
        }
        match plant.finish_step(&tau, &wrench) {
            Ok(()) => {}
            Err(e @ PlantError::Diverged { .. }) => {
                return Err(crate::Error::CheckFailed(format!(
                    "trajectory twin: the MuJoCo plant diverged under the excitation: {e}"
                )))
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

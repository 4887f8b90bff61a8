//! IDPD and IDPD-HC on a plant made of our own dynamics (semi-implicit Euler, as MuJoCo's
//! Euler integrator): with the exact load the joint error follows the closed form of eq. (9)
//! for critically damped gains, `e(t) = e0 (1 + w t) exp(-w t)`; IDPD-HC's reconstruction of
//! the previous step's load is exact; with a wrong empirical load IDPD-HC beats IDPD.

use millsim::control::{Controller, Desired, Gains, Idpd, IdpdHc, LastStep, Measurement};
use millsim::cutting::CuttingModel;
use millsim::dynamics::{mass_matrix, rnea, Dynamics};
use millsim::kinematics::{forward_kinematics, frame_pose, Kinematics};
use millsim::model::{process::load_process, robot_file, RobotModel};
use nalgebra::{DMatrix, DVector};
use std::path::Path;

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");

fn robot() -> RobotModel {
    robot_file::load(Path::new(MODEL)).unwrap().robot
}

/// A pose away from singularities, tool roughly vertical.
const Q0: [f64; 6] = [-0.377, -1.405, 0.544, 1.823, -1.853, -0.824];

/// The plant: q'' = M^-1 (U + J^T W - psi - G), then semi-implicit Euler.
struct OurPlant {
    model: RobotModel,
    cutting: CuttingModel,
    dynamics: Dynamics,
    kinematics: Kinematics,
    q: Vec<f64>,
    qd: Vec<f64>,
    dt: f64,
}

impl OurPlant {
    /// Steps once under `torque`; returns q'' and the true generalized load Q = -J^T W.
    fn step(&mut self, time: f64, torque: &[f64]) -> (Vec<f64>, Vec<f64>) {
        forward_kinematics(&self.model, &self.q, &mut self.kinematics);
        let tool = frame_pose(&self.kinematics, self.model.tool());
        let wrench = self.cutting.wrench_on_tool(time, &tool.rotation);
        let n = self.q.len();
        let zeros = vec![0.0; n];
        let loaded = rnea(
            &self.model,
            &mut self.dynamics,
            &self.q,
            &self.qd,
            &zeros,
            Some(&wrench),
        )
        .to_vec();
        let free = rnea(
            &self.model,
            &mut self.dynamics,
            &self.q,
            &self.qd,
            &zeros,
            None,
        )
        .to_vec();
        let q_load: Vec<f64> = loaded.iter().zip(&free).map(|(l, f)| l - f).collect();
        let m: DMatrix<f64> = mass_matrix(&self.model, &mut self.dynamics, &self.q).clone();
        let rhs = DVector::from_iterator(n, (0..n).map(|i| torque[i] - loaded[i]));
        let qdd = m.cholesky().unwrap().solve(&rhs);
        for i in 0..n {
            self.qd[i] += self.dt * qdd[i];
            self.q[i] += self.dt * self.qd[i];
        }
        (qdd.as_slice().to_vec(), q_load)
    }
}

struct Run {
    errors: Vec<Vec<f64>>,
    worst_reconstruction: f64,
}

/// Holds q_d = Q0 (a regulation task) from an initial offset; returns e(t) per step.
fn run(
    controller: &mut dyn Controller,
    plant_case: u32,
    offset: f64,
    steps: usize,
    dt: f64,
) -> Run {
    let process = load_process(Path::new(MODEL)).unwrap();
    let model = robot();
    let mut plant = OurPlant {
        dynamics: Dynamics::new(&model),
        kinematics: Kinematics::new(&model),
        cutting: CuttingModel::new(&process, plant_case).unwrap(),
        model,
        q: Q0.iter().map(|q| q - offset).collect(),
        qd: vec![0.0; 6],
        dt,
    };
    let zeros = [0.0; 6];
    let desired = Desired {
        q: &Q0,
        qd: &zeros,
        qdd: &zeros,
        feed_in_tool: nalgebra::UnitQuaternion::identity(),
        cutting: true,
    };
    let mut torque = vec![0.0; 6];
    let mut last: Option<LastStep> = None;
    let mut last_true_load: Option<Vec<f64>> = None;
    let mut errors = Vec::new();
    let mut worst_reconstruction: f64 = 0.0;
    for k in 0..steps {
        let time = k as f64 * dt;
        let (q, qd) = (plant.q.clone(), plant.qd.clone());
        errors.push(Q0.iter().zip(&q).map(|(d, q)| d - q).collect());
        let measurement = Measurement {
            time,
            q: &q,
            qd: &qd,
            last_step: last.as_ref(),
        };
        controller
            .update(&measurement, &desired, &mut torque)
            .unwrap();
        if let (Some(reconstructed), Some(truth)) =
            (controller.reconstructed_load(), &last_true_load)
        {
            // Relative to the previous torque: eq. (10) subtracts M q'' + psi + G, computed by
            // RNEA, from U_{k-1}, where the plant found q'' with the CRBA's M; both sides are
            // as large as U (far above the load while the 10 mrad offset is corrected), so
            // their rounding scales with |U|, not with the load (~1e2 N*m).
            let previous_torque = &last.as_ref().expect("a reconstruction needs a step").torque;
            let scale = previous_torque.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let error = reconstructed
                .iter()
                .zip(truth)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            worst_reconstruction = worst_reconstruction.max(error / scale);
        }
        let (qdd, true_load) = plant.step(time, &torque);
        last = Some(LastStep {
            time,
            feed_in_tool: nalgebra::UnitQuaternion::identity(),
            cutting: true,
            q,
            qd,
            qdd,
            torque: torque.clone(),
        });
        last_true_load = Some(true_load);
    }
    Run {
        errors,
        worst_reconstruction,
    }
}

fn controllers(controller_case: u32) -> (Idpd, IdpdHc) {
    let process = load_process(Path::new(MODEL)).unwrap();
    let cutting = CuttingModel::new(&process, controller_case).unwrap();
    (
        Idpd::new(robot(), Gains::paper(), cutting.clone()).unwrap(),
        IdpdHc::new(robot(), Gains::paper(), cutting).unwrap(),
    )
}

#[test]
fn exact_load_gives_the_critically_damped_closed_form() {
    // IDPD with the plant's own coefficients: e'' + 2w e' + w^2 e = 0 per joint, sampled by
    // semi-implicit Euler. The discrete solution differs from the continuous one by O(w dt):
    // with dt = 1e-5 s and w = 150 1/s, w dt = 1.5e-3, so 1% of e0 bounds it.
    let (mut idpd, _) = controllers(1);
    let dt = 1e-5;
    let offset = 0.01;
    let result = run(&mut idpd, 1, offset, 4000, dt);
    for (k, e) in result.errors.iter().enumerate() {
        let t = k as f64 * dt;
        for (i, &w) in [150.0, 150.0, 150.0, 150.0, 130.0, 130.0]
            .iter()
            .enumerate()
        {
            let expected = offset * (1.0 + w * t) * (-w * t).exp();
            assert!(
                (e[i] - expected).abs() < 1e-2 * offset,
                "joint {i} t={t}: {} vs {expected}",
                e[i]
            );
        }
    }
}

#[test]
fn hc_reconstructs_the_previous_load_exactly() {
    // Q_{k-1} = U - (M q'' + psi + G) with the plant's own q'' is the load the plant applied,
    // up to rounding: two algorithms (CRBA in the plant, RNEA in the controller) each
    // accurate to a few 1e-16 of |U|, compared after a 6 x 6 solve. Measured 2.3e-15 of
    // |U|; 1e-13 leaves room, while a wrong term of eq. (10) (a missing psi, a load in the
    // wrong axes) is far larger.
    let (_, mut hc) = controllers(2);
    let result = run(&mut hc, 1, 0.01, 2000, 1e-4);
    assert!(
        hc.reconstructed_load().is_some(),
        "the last update reconstructed the load"
    );
    assert!(
        result.worst_reconstruction < 1e-13,
        "{:e}",
        result.worst_reconstruction
    );
}

#[test]
fn hc_tracks_better_than_idpd_with_the_wrong_coefficients() {
    // Plant case 1, controllers' empirical model case 2 (the paper's "error"): IDPD-HC's
    // error after the transient is smaller on every joint.
    let (mut idpd, mut hc) = controllers(2);
    let dt = 1e-4;
    let steps = 3000;
    let a = run(&mut idpd, 1, 0.01, steps, dt);
    let b = run(&mut hc, 1, 0.01, steps, dt);
    let rms = |errors: &[Vec<f64>], joint: usize| {
        let tail = &errors[steps / 2..];
        (tail.iter().map(|e| e[joint] * e[joint]).sum::<f64>() / tail.len() as f64).sqrt()
    };
    for joint in 0..6 {
        let (rms_idpd, rms_hc) = (rms(&a.errors, joint), rms(&b.errors, joint));
        assert!(
            rms_hc < rms_idpd,
            "joint {joint}: idpd {rms_idpd:e}, idpd-hc {rms_hc:e}"
        );
    }
}

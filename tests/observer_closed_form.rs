//! IDPD-DOB against its closed form on a plant made of our own dynamics (the exact model,
//! semi-implicit Euler as MuJoCo's Euler integrator) under a constant generalized load Q:
//! the observer error obeys `r_k - Q = (1 - K_O h)^k (r_0 - Q)`, the discrete first-order
//! response its gain sets (time constant 1 / K_O).
//!
//! Tolerance 1e-7 N*m on loads of ~1e2 N*m: each update's innovation is eq. (10) on the exact
//! model, `U - (M q'' + psi + G)`, with terms of up to ~3e3 N*m (rounding ~1e-12 of that, a
//! few 1e-9 N*m); the observer sums them with weights (1 - K_O h)^j, at most 1 / (K_O h) = 10
//! of them at full weight, so ~1e-8 N*m. A wrong sign, a missing psi or G, or the gain
//! applied twice is off by 1e-1 N*m or more within a few steps.

// Joint loops index several per-joint arrays at once: `i` reads as the joint number.
#![allow(clippy::needless_range_loop)]

use millsim::control::{Controller, Desired, Gains, IdpdDob, Measurement};
use millsim::cutting::CuttingModel;
use millsim::dynamics::{mass_matrix, rnea, Dynamics};
use millsim::model::{process::load_process, robot_file, RobotModel};
use nalgebra::{DMatrix, DVector};
use std::path::Path;

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
const Q0: [f64; 6] = [-0.377, -1.405, 0.544, 1.823, -1.853, -0.824];
const LOAD: [f64; 6] = [120.0, -80.0, 60.0, 15.0, -9.0, 4.0];

fn robot() -> RobotModel {
    robot_file::load(Path::new(MODEL)).unwrap().robot
}

/// q'' = M^-1 (U - psi - G - Q), then semi-implicit Euler.
fn step(
    model: &RobotModel,
    dynamics: &mut Dynamics,
    q: &mut [f64],
    qd: &mut [f64],
    u: &[f64],
    h: f64,
) {
    let zeros = [0.0; 6];
    let bias = rnea(model, dynamics, q, qd, &zeros, None).to_vec();
    let m: DMatrix<f64> = mass_matrix(model, dynamics, q).clone();
    let rhs = DVector::from_iterator(6, (0..6).map(|i| u[i] - bias[i] - LOAD[i]));
    let qdd = m.cholesky().unwrap().solve(&rhs);
    for i in 0..6 {
        qd[i] += h * qdd[i];
        q[i] += h * qd[i];
    }
}

#[test]
fn the_observer_converges_to_a_constant_load_as_its_gain_sets() {
    let model = robot();
    let process = load_process(Path::new(MODEL)).unwrap();
    let cutting = CuttingModel::new(&process, 2).unwrap();
    let (gain, h) = (1000.0, 1e-4);
    let mut dob = IdpdDob::new(model.clone(), Gains::paper(), cutting, gain).unwrap();
    let mut dynamics = Dynamics::new(&model);
    let (mut q, mut qd) = (Q0.to_vec(), vec![0.0; 6]);
    let zeros = [0.0; 6];
    let desired = Desired {
        q: &Q0,
        qd: &zeros,
        qdd: &zeros,
        feed_in_tool: nalgebra::UnitQuaternion::identity(),
        cutting: true,
    };
    let mut torque = vec![0.0; 6];
    let mut initial: Option<Vec<f64>> = None;
    let mut worst: f64 = 0.0;
    for k in 0..3000 {
        let measurement = Measurement {
            time: k as f64 * h,
            q: &q,
            qd: &qd,
            last_step: None,
        };
        dob.update(&measurement, &desired, &mut torque).unwrap();
        let observed = dob.observed_load().to_vec();
        let r0 = initial.get_or_insert_with(|| observed.clone());
        let decay = (1.0 - gain * h).powi(k);
        for i in 0..6 {
            let expected = LOAD[i] + decay * (r0[i] - LOAD[i]);
            worst = worst.max((observed[i] - expected).abs());
        }
        step(&model, &mut dynamics, &mut q, &mut qd, &torque, h);
    }
    assert!(
        worst < 1e-7,
        "largest deviation from the closed form {worst:e} N*m"
    );
    // The start (the empirical estimate of the cutting wrench) is far from the load, so the
    // closed form was tested through the whole transient, not only at its end.
    let r0 = initial.unwrap();
    assert!((0..6).any(|i| (r0[i] - LOAD[i]).abs() > 10.0), "{r0:?}");
    // After 3000 steps (0.3 s = 300 time constants) the observer holds the load.
    for (i, r) in dob.observed_load().iter().enumerate() {
        assert!((r - LOAD[i]).abs() < 1e-7, "joint {i}: {r}");
    }
}

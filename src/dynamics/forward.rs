//! Forward dynamics: the joint accelerations that eq. (1) gives for applied torques,
//!
//! `q'' = M(q)^{-1} (U - psi(q, q') - G(q) + J_E^T W_E)`,
//!
//! by the composite-rigid-body algorithm and a Cholesky solve (Featherstone, RBDA §6.1): the
//! right-hand side is RNEA with `q'' = 0` (`rnea(q, q', 0, W_E) = psi + G - J_E^T W_E`), the
//! mass matrix is CRBA's, and `M = L L^T` is factored in place in a preallocated matrix.
//!
//! Guarantee: `rnea(q, q', forward_dynamics(q, q', U, W_E), W_E) = U` to rounding, ~1e-15
//! relative per operation amplified by at most the condition number of `M` (tested below
//! to 1e-12 relative). No allocation per call.
//!
//! The controllers never use it (they need inverse dynamics only); the trajectory twin
//! (`crate::crosscheck::twin`) integrates it beside MuJoCo.

use super::crba::mass_matrix;
use super::rnea::rnea;
use super::Dynamics;
use crate::model::RobotModel;
use crate::spatial::Wrench;
use nalgebra::{DMatrix, DVector};

/// Why the forward dynamics has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ForwardError {
    /// `M(q)` is not positive definite at a finite state: the subtree moved by dof `dof`
    /// (joint `joint`, link `link`) carries no mass or no inertia about its axis, or an
    /// inertia of the subtree is not physical (URDF imports keep such inertias, with a
    /// warning).
    #[error(
        "robot '{robot}': the mass matrix is not positive definite at dof {dof} (joint '{joint}', \
         link '{link}'): Cholesky pivot {pivot:e}; give the links that joint moves a mass and \
         a positive-definite <inertial>"
    )]
    NotPositiveDefinite {
        robot: String,
        dof: usize,
        joint: String,
        link: String,
        pivot: f64,
    },
    /// A state or torque entry is NaN or infinite: the dynamics of such a state is not
    /// defined (a caller integrating past overflow, or a NaN torque).
    #[error(
        "robot '{robot}': {what}[{dof}] (joint '{joint}', link '{link}') is {value}: the \
         dynamics is defined for finite states and torques only"
    )]
    NotFinite {
        robot: String,
        what: &'static str,
        dof: usize,
        joint: String,
        link: String,
        value: f64,
    },
    #[error("forward dynamics: {what} has {got} entries, the robot '{robot}' {expected} dofs")]
    Dimension {
        robot: String,
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// Workspace of [`forward_dynamics`]: the inverse-dynamics workspace and the solve's buffers,
/// all sized for one model.
#[derive(Clone, Debug)]
pub struct ForwardDynamics {
    /// CRBA's and RNEA's workspace (`dynamics.mass_matrix` holds `M(q)` after a call).
    pub dynamics: Dynamics,
    /// Output: `q''`, rad/s^2 (or m/s^2), length n.
    pub qdd: DVector<f64>,
    /// The Cholesky factor `L` of `M(q)` (lower triangle; the upper is scratch), n x n.
    factor: DMatrix<f64>,
    /// Scratch zeros of length n (the `q'' = 0` argument of RNEA).
    zeros: Vec<f64>,
}

impl ForwardDynamics {
    pub fn new(model: &RobotModel) -> Self {
        let n = model.dof_count();
        Self {
            dynamics: Dynamics::new(model),
            qdd: DVector::zeros(n),
            factor: DMatrix::zeros(n, n),
            zeros: vec![0.0; n],
        }
    }
}

/// `q''` of eq. (1) for torques `tau` (`U`, length n) and the wrench `tool_wrench` (`W_E`: on
/// the robot at the tool frame E, world axes, as [`rnea()`](super::rnea()) takes it) at
/// `(q, q')` (length n each), written to `work.qdd` and returned. Gravity is the model's.
///
/// Errors: [`ForwardError::Dimension`] for a slice of the wrong length,
/// [`ForwardError::NotPositiveDefinite`] when `M(q)` cannot be factored.
pub fn forward_dynamics<'w>(
    model: &RobotModel,
    work: &'w mut ForwardDynamics,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    tool_wrench: Option<&Wrench>,
) -> Result<&'w [f64], ForwardError> {
    let n = model.dof_count();
    for (what, got) in [("q", q.len()), ("qd", qd.len()), ("tau", tau.len())] {
        if got != n || work.qdd.len() != n {
            return Err(ForwardError::Dimension {
                robot: model.name.clone(),
                what,
                expected: n,
                got,
            });
        }
    }
    // A NaN state would show as a NaN pivot and be blamed on an inertia.
    for (what, values) in [("q", q), ("qd", qd), ("tau", tau)] {
        if let Some(dof) = values.iter().position(|v| !v.is_finite()) {
            let (joint, link) = dof_joint_and_link(model, dof);
            return Err(ForwardError::NotFinite {
                robot: model.name.clone(),
                what,
                dof,
                joint,
                link,
                value: values[dof],
            });
        }
    }
    // Right-hand side: U - (psi + G - J_E^T W_E), RNEA at q'' = 0.
    let bias = rnea(model, &mut work.dynamics, q, qd, &work.zeros, tool_wrench);
    for ((out, u), b) in work.qdd.iter_mut().zip(tau).zip(bias) {
        *out = u - b;
    }
    // M(q) by CRBA, factored M = L L^T in place (lower triangle of `factor`).
    let mass = mass_matrix(model, &mut work.dynamics, q);
    work.factor.copy_from(mass);
    if let Err((dof, pivot)) = cholesky_in_place(&mut work.factor) {
        let (joint, link) = dof_joint_and_link(model, dof);
        return Err(ForwardError::NotPositiveDefinite {
            robot: model.name.clone(),
            dof,
            joint,
            link,
            pivot,
        });
    }
    cholesky_solve_in_place(&work.factor, work.qdd.as_mut_slice());
    Ok(work.qdd.as_slice())
}

/// The joint of dof `dof` and the link (body) it moves, for messages.
fn dof_joint_and_link(model: &RobotModel, dof: usize) -> (String, String) {
    model
        .bodies
        .iter()
        .find(|b| b.dof == Some(dof))
        .map_or_else(Default::default, |b| (b.joint.name.clone(), b.name.clone()))
}

/// `A = L L^T` (Cholesky–Banachiewicz), `L` written over the lower triangle of the symmetric
/// `a`. `Err((j, pivot))` when pivot `j` is not positive (or not finite).
fn cholesky_in_place(a: &mut DMatrix<f64>) -> Result<(), (usize, f64)> {
    let n = a.nrows();
    for j in 0..n {
        let mut pivot = a[(j, j)];
        for k in 0..j {
            pivot -= a[(j, k)] * a[(j, k)];
        }
        if !(pivot.is_finite() && pivot > 0.0) {
            return Err((j, pivot));
        }
        let diagonal = pivot.sqrt();
        a[(j, j)] = diagonal;
        for i in j + 1..n {
            let mut value = a[(i, j)];
            for k in 0..j {
                value -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = value / diagonal;
        }
    }
    Ok(())
}

/// Solves `L L^T x = b` in place (`b` becomes `x`): forward substitution with `L`, then back
/// substitution with `L^T`.
fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = b.len();
    for i in 0..n {
        let mut value = b[i];
        for k in 0..i {
            value -= l[(i, k)] * b[k];
        }
        b[i] = value / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut value = b[i];
        for k in i + 1..n {
            value -= l[(k, i)] * b[k];
        }
        b[i] = value / l[(i, i)];
    }
}

#[cfg(test)]
mod tests {
    //! Tolerance: the identity `rnea(q, q', forward(q, q', U, W), W) = U` chains two exact
    //! algorithms and one solve; rounding is ~1e-15 relative per operation, amplified by
    //! cond(M) (~1e3..1e4 on the Table 1 arm at these states), so 1e-12 relative to the
    //! largest torque. A wrong sign, frame or term is O(1) relative.

    use super::*;
    use crate::model::{robot_file, urdf_import};
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const TOL: f64 = 1e-12;

    fn table1() -> RobotModel {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
        robot_file::load(std::path::Path::new(path))
            .unwrap_or_else(|e| panic!("{e}"))
            .robot
    }

    /// Revolute, continuous and prismatic joints with unaligned axes, a massless fixed tool link.
    fn three_joint_arm() -> RobotModel {
        let path = concat!(
            env!("MILLSIM_SOURCE_DIR"),
            "/tests/fixtures/three_joint_arm.urdf"
        );
        urdf_import::load(std::path::Path::new(path), None)
            .unwrap_or_else(|e| panic!("{e}"))
            .model
    }

    fn random(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-scale..scale)).collect()
    }

    #[test]
    fn inverse_of_forward_is_the_identity() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for model in [table1(), three_joint_arm()] {
            let n = model.dof_count();
            let mut work = ForwardDynamics::new(&model);
            let mut check = Dynamics::new(&model);
            for sample in 0..50 {
                let q = random(&mut rng, n, 3.0);
                let qd = random(&mut rng, n, 2.0);
                let tau = random(&mut rng, n, 500.0);
                let wrench = Wrench {
                    force: Vector3::from_iterator(random(&mut rng, 3, 300.0)),
                    moment: Vector3::from_iterator(random(&mut rng, 3, 30.0)),
                };
                let w = (sample % 2 == 0).then_some(&wrench);
                let qdd = forward_dynamics(&model, &mut work, &q, &qd, &tau, w)
                    .unwrap_or_else(|e| panic!("{e}"))
                    .to_vec();
                let back = rnea(&model, &mut check, &q, &qd, &qdd, w);
                let scale = tau.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let worst = back
                    .iter()
                    .zip(&tau)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(
                    worst <= TOL * scale,
                    "{}: sample {sample}: |rnea(forward(U)) - U| = {worst:e}, scale {scale}",
                    model.name
                );
            }
        }
    }

    #[test]
    fn cholesky_solve_matches_nalgebra() {
        let model = table1();
        let mut work = ForwardDynamics::new(&model);
        let q = [0.31, -0.52, 0.83, 0.44, -0.61, 1.12];
        let tau = [10.0, -20.0, 30.0, -4.0, 5.0, -6.0];
        let qdd = forward_dynamics(&model, &mut work, &q, &[0.0; 6], &tau, None)
            .unwrap_or_else(|e| panic!("{e}"))
            .to_vec();
        let mass = work.dynamics.mass_matrix.clone();
        let gravity = crate::dynamics::gravity_forces(&model, &mut work.dynamics, &q).to_vec();
        let rhs = DVector::from_iterator(6, tau.iter().zip(&gravity).map(|(u, g)| u - g));
        let reference = mass
            .cholesky()
            .unwrap_or_else(|| panic!("M not positive definite"))
            .solve(&rhs);
        let scale = reference.amax().max(1.0);
        for (a, b) in qdd.iter().zip(reference.iter()) {
            assert!((a - b).abs() <= TOL * scale, "{a} vs {b}");
        }
    }

    #[test]
    fn a_singular_mass_matrix_names_the_dof() {
        let mut m = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(cholesky_in_place(&mut m), Err((1, 0.0)));
    }

    #[test]
    fn wrong_lengths_are_refused() {
        let model = table1();
        let mut work = ForwardDynamics::new(&model);
        let err = forward_dynamics(&model, &mut work, &[0.0; 5], &[0.0; 6], &[0.0; 6], None)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(
            err,
            ForwardError::Dimension {
                what: "q",
                got: 5,
                ..
            }
        ));
    }

    #[test]
    fn a_non_finite_state_is_named_not_blamed_on_an_inertia() {
        let model = table1();
        let mut work = ForwardDynamics::new(&model);
        let mut qd = [0.0; 6];
        qd[2] = f64::NAN;
        let err = forward_dynamics(&model, &mut work, &[0.0; 6], &qd, &[0.0; 6], None)
            .map(|_| ())
            .unwrap_err();
        assert!(
            matches!(
                &err,
                ForwardError::NotFinite {
                    what: "qd",
                    dof: 2,
                    ..
                }
            ),
            "{err}"
        );
        let (joint, link) = dof_joint_and_link(&model, 2);
        let message = err.to_string();
        assert!(
            message.contains(&joint) && message.contains(&link),
            "{message}"
        );
    }

    #[test]
    fn a_massless_moving_link_is_named() {
        let path = concat!(
            env!("MILLSIM_SOURCE_DIR"),
            "/tests/fixtures/massless_link.urdf"
        );
        let model = urdf_import::load(std::path::Path::new(path), None)
            .unwrap_or_else(|e| panic!("{e}"))
            .model;
        let n = model.dof_count();
        let mut work = ForwardDynamics::new(&model);
        let zeros = vec![0.0; n];
        let err = forward_dynamics(&model, &mut work, &zeros, &zeros, &zeros, None)
            .map(|_| ())
            .unwrap_err();
        let ForwardError::NotPositiveDefinite { ref link, .. } = err else {
            panic!("{err}");
        };
        assert!(err.to_string().contains(&format!("link '{link}'")), "{err}");
        assert!(
            model
                .bodies
                .iter()
                .any(|b| b.name == *link && b.inertia.mass == 0.0),
            "{err}"
        );
    }
}

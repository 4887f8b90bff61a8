//! eqs. (10)-(11): the load of the previous step, reconstructed from its measured q, q', q''
//! and the U applied during it, as a wrench on the tool. Shared by every controller that
//! measures the load (IDPD-HC, IDPD-HC+, IDPD-RLS).
//!
//! `Q_{k-1} = U_{k-1} - (M(q_{k-1}) q''_{k-1} + psi(q_{k-1}, q'_{k-1}) + G(q_{k-1}))` (eq. 10)
//! `R_c = J_E(q_{k-1})^{-T} Q_{k-1}` (eq. 11). In our sign convention the wrench on the tool
//! is `W = -R_c`, and `Q = -J^T W`.

use super::split_law::SplitLaw;
use super::{ControlError, LastStep, Measurement};
use crate::dynamics::rnea::{rnea_at_transforms, RneaTerms};
use crate::spatial::Wrench;
use nalgebra::Vector3;

/// The reconstruction as a controller holds it: the load `Q_{k-1}` it found last, kept for
/// the loop's self-check against what the plant applied.
pub struct Reconstruction {
    controller: &'static str,
    load: Vec<f64>,
}

impl Reconstruction {
    /// For `controller` (named in errors) on a robot of `n` joints.
    pub fn new(controller: &'static str, n: usize) -> Self {
        Self {
            controller,
            load: vec![0.0; n],
        }
    }

    /// The wrench on the tool that explains the previous step; `None` on the first step.
    /// Leaves `law` configured at the previous step's q.
    pub fn previous_wrench(
        &mut self,
        law: &mut SplitLaw,
        measurement: &Measurement,
    ) -> Result<Option<Wrench>, ControlError> {
        match measurement.last_step {
            Some(last) => Ok(Some(reconstruct_previous_load(
                law,
                last,
                measurement.time,
                self.controller,
                &mut self.load,
            )?)),
            None => Ok(None),
        }
    }

    /// `Q_{k-1}` when the last update of `law` compensated a measured load, else `None`.
    pub fn reported(&self, law: &SplitLaw) -> Option<&[f64]> {
        law.estimate().reconstructed.then_some(self.load.as_slice())
    }
}

/// The wrench on the tool (at the tip, world axes) that explains the previous step, and its
/// generalized load `Q_{k-1}` into `load` (the paper's sign). Leaves `law` configured at
/// `last.q`. `time` and `controller` name the instant and the caller in an error.
pub fn reconstruct_previous_load(
    law: &mut SplitLaw,
    last: &LastStep,
    time: f64,
    controller: &'static str,
    load: &mut [f64],
) -> Result<Wrench, ControlError> {
    law.set_configuration(&last.q);
    let free = RneaTerms {
        gravity: law.model.gravity,
        tool_wrench: None,
    };
    rnea_at_transforms(&law.model, &mut law.dynamics, &last.qd, &last.qdd, &free);
    for (i, q_load) in load.iter_mut().enumerate() {
        *q_load = last.torque[i] - law.dynamics.tau[i]; // eq. (10)
    }
    wrench_of_load(law, load, time, controller)
}

/// `W = -J^{-T} Q` at the configuration `law` holds (eq. 11 with R_c = -W).
pub fn wrench_of_load(
    law: &SplitLaw,
    load: &[f64],
    time: f64,
    controller: &str,
) -> Result<Wrench, ControlError> {
    let (solution, pivot) = solve_transposed(law.jacobian.as_slice(), load);
    let Some(solution) = solution else {
        return Err(ControlError::SingularJacobian {
            controller: controller.into(),
            time,
            pivot,
        });
    };
    Ok(Wrench {
        force: -Vector3::new(solution[0], solution[1], solution[2]),
        moment: -Vector3::new(solution[3], solution[4], solution[5]),
    })
}

/// `x` with `J^T x = b` for the 6 x 6 `J` given column-major (`jacobian`, 36 entries):
/// Gaussian elimination with partial pivoting, written out for the fixed size (a generic LU
/// costs about three times as much here, in the loop's hottest path). Also the smallest
/// `|pivot|`; `None` when a pivot is exactly zero (as for nalgebra's `LU::solve`).
fn solve_transposed(jacobian: &[f64], b: &[f64]) -> (Option<[f64; 6]>, f64) {
    if jacobian.len() != 36 || b.len() != 6 {
        return (None, f64::NAN);
    }
    // a = J^T, row-major: a[r][c] = J[c][r] = jacobian[6 r + c] (column r of J is row r of a).
    let mut a = [[0.0; 6]; 6];
    for (r, row) in a.iter_mut().enumerate() {
        row.copy_from_slice(&jacobian[6 * r..6 * r + 6]);
    }
    let mut x = [0.0; 6];
    x.copy_from_slice(b);
    let mut smallest = f64::INFINITY;
    for k in 0..6 {
        let pivot_row = (k..6)
            .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
            .unwrap_or(k);
        a.swap(k, pivot_row);
        x.swap(k, pivot_row);
        let pivot = a[k][k];
        smallest = smallest.min(pivot.abs());
        if pivot == 0.0 {
            return (None, 0.0);
        }
        let row_k = a[k];
        for i in k + 1..6 {
            let factor = a[i][k] / pivot;
            if factor != 0.0 {
                for (a_ij, a_kj) in a[i][k + 1..].iter_mut().zip(&row_k[k + 1..]) {
                    *a_ij -= factor * a_kj;
                }
                x[i] -= factor * x[k];
            }
        }
    }
    for k in (0..6).rev() {
        let tail: f64 = a[k][k + 1..]
            .iter()
            .zip(&x[k + 1..])
            .map(|(a_kj, x_j)| a_kj * x_j)
            .sum();
        x[k] = (x[k] - tail) / a[k][k];
    }
    (Some(x), smallest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn the_fixed_size_solve_is_an_lu_solve() {
        let j = Matrix6::from_fn(|r, c| {
            ((r * 7 + c * 3) % 11) as f64 - 5.0 + if r == c { 9.0 } else { 0.0 }
        });
        let b = Vector6::new(1.0, -2.0, 3.5, 0.25, -7.0, 4.0);
        let expected = j.transpose().lu().solve(&b).unwrap();
        let (x, pivot) = solve_transposed(j.as_slice(), b.as_slice());
        let x = Vector6::from_column_slice(&x.unwrap());
        // Entries of order 1, condition number ~10: rounding ~1e-15; 1e-12 leaves room.
        assert!((x - expected).amax() < 1e-12, "{x} {expected}");
        assert!((j.transpose() * x - b).amax() < 1e-12);
        assert!(pivot > 0.0);
        let mut singular = j;
        singular.set_column(2, &(j.column(0) * 2.0));
        singular.set_column(4, &Vector6::zeros());
        assert!(solve_transposed(singular.as_slice(), b.as_slice())
            .0
            .is_none());
    }
}

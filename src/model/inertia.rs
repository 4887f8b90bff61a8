//! Rigid-body inertia: mass, centre of mass and rotational inertia about the centre of
//! mass, and the physical-consistency checks a loaded body must pass.

use nalgebra::{Isometry3, Matrix3, SymmetricEigen, Vector3};

#[derive(Clone, Debug, PartialEq)]
pub struct RigidInertia {
    /// kg
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, axes of the body frame, kg*m^2.
    pub inertia_about_com: Matrix3<f64>,
}

/// Why an inertia is not physical.
#[derive(Clone, Debug, PartialEq)]
pub enum InertiaDefect {
    NotFinite,
    NegativeMass(f64),
    NotSymmetric,
    /// Smallest principal moment, kg*m^2.
    NotPositiveDefinite(f64),
    /// Principal moments (a, b, c) with a > b + c.
    TriangleInequality([f64; 3]),
}

impl std::fmt::Display for InertiaDefect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "contains a non-finite number"),
            Self::NegativeMass(m) => write!(f, "mass {m} kg is not positive"),
            Self::NotSymmetric => write!(f, "inertia tensor is not symmetric"),
            Self::NotPositiveDefinite(l) => write!(
                f,
                "inertia tensor is not positive definite (smallest principal moment {l:e} kg*m^2)"
            ),
            Self::TriangleInequality(p) => write!(
                f,
                "principal moments {:e}, {:e}, {:e} kg*m^2 violate the triangle inequality (each must be at most the sum of the other two)",
                p[0], p[1], p[2]
            ),
        }
    }
}

impl RigidInertia {
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia_about_com: Matrix3::zeros(),
        }
    }

    /// Builds the tensor from [Ixx, Iyy, Izz, Ixy, Iyz, Izx] tensor elements.
    pub fn tensor_from_elements(elements: [f64; 6]) -> Matrix3<f64> {
        let [xx, yy, zz, xy, yz, zx] = elements;
        Matrix3::new(xx, xy, zx, xy, yy, yz, zx, yz, zz)
    }

    /// The same body seen from another frame: `new_from_old` maps old body coordinates
    /// to new ones.
    pub fn transformed(&self, new_from_old: &Isometry3<f64>) -> Self {
        let rotation = new_from_old.rotation.to_rotation_matrix();
        let r = rotation.matrix();
        Self {
            mass: self.mass,
            com: new_from_old.transform_point(&self.com.into()).coords,
            inertia_about_com: r * self.inertia_about_com * r.transpose(),
        }
    }

    /// Two rigid bodies welded together, in the same frame: masses add, the centre of mass
    /// is the mass-weighted mean, and each rotational inertia moves to the common centre of
    /// mass by the parallel-axis theorem, `I + m (|d|^2 1 - d d^T)`.
    pub fn combined_with(&self, other: &RigidInertia) -> Self {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            // Massless bodies: no centre of mass, and the parallel-axis terms vanish, so the
            // rotational inertias (about any point) simply add.
            return Self {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia_about_com: self.inertia_about_com + other.inertia_about_com,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shifted = |body: &RigidInertia| {
            let d = body.com - com;
            body.inertia_about_com
                + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * body.mass
        };
        Self {
            mass,
            com,
            inertia_about_com: shifted(self) + shifted(other),
        }
    }

    /// Checks mass > 0 (or a massless body when `allow_massless`), symmetry, positive
    /// definiteness and the triangle inequality of the principal moments.
    ///
    /// The relative slack `1e-9` on the triangle inequality admits bodies that are exactly
    /// on its boundary (a thin rod or a flat plate printed to a few digits).
    pub fn check(&self, allow_massless: bool) -> Result<(), InertiaDefect> {
        let all_finite = self.mass.is_finite()
            && self.com.iter().all(|v| v.is_finite())
            && self.inertia_about_com.iter().all(|v| v.is_finite());
        if !all_finite {
            return Err(InertiaDefect::NotFinite);
        }
        if allow_massless && self.mass == 0.0 && self.inertia_about_com.iter().all(|v| *v == 0.0) {
            return Ok(());
        }
        if self.mass <= 0.0 {
            return Err(InertiaDefect::NegativeMass(self.mass));
        }
        let i = &self.inertia_about_com;
        let scale = i.abs().max().max(f64::MIN_POSITIVE);
        if (i - i.transpose()).abs().max() > 1e-12 * scale {
            return Err(InertiaDefect::NotSymmetric);
        }
        let eigen = SymmetricEigen::new(*i);
        let mut principal = [
            eigen.eigenvalues[0],
            eigen.eigenvalues[1],
            eigen.eigenvalues[2],
        ];
        principal.sort_by(|a, b| b.total_cmp(a));
        if principal[2] <= 0.0 {
            return Err(InertiaDefect::NotPositiveDefinite(principal[2]));
        }
        if principal[0] > (principal[1] + principal[2]) * (1.0 + 1e-9) {
            return Err(InertiaDefect::TriangleInequality(principal));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn box_inertia(mass: f64, x: f64, y: f64, z: f64) -> RigidInertia {
        let k = mass / 12.0;
        RigidInertia {
            mass,
            com: Vector3::new(0.1, -0.2, 0.3),
            inertia_about_com: Matrix3::from_diagonal(&Vector3::new(
                k * (y * y + z * z),
                k * (x * x + z * z),
                k * (x * x + y * y),
            )),
        }
    }

    #[test]
    fn solid_box_passes_and_broken_tensors_fail() {
        let good = box_inertia(2.0, 0.1, 0.2, 0.3);
        assert_eq!(good.check(false), Ok(()));

        let mut negative = good.clone();
        negative.mass = -1.0;
        assert_eq!(
            negative.check(false),
            Err(InertiaDefect::NegativeMass(-1.0))
        );

        let mut not_pd = good.clone();
        not_pd.inertia_about_com[(2, 2)] = -0.01;
        assert!(matches!(
            not_pd.check(false),
            Err(InertiaDefect::NotPositiveDefinite(_))
        ));

        // Principal moments 1, 0.1, 0.1: positive definite but no body has them.
        let mut triangle = good.clone();
        triangle.inertia_about_com = Matrix3::from_diagonal(&Vector3::new(1.0, 0.1, 0.1));
        assert!(matches!(
            triangle.check(false),
            Err(InertiaDefect::TriangleInequality(_))
        ));

        let mut nan = good;
        nan.com.x = f64::NAN;
        assert_eq!(nan.check(false), Err(InertiaDefect::NotFinite));
    }

    #[test]
    fn transform_keeps_principal_moments_and_moves_com() {
        let body = box_inertia(3.0, 0.4, 0.1, 0.2);
        let new_from_old = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1),
        );
        let moved = body.transformed(&new_from_old);
        let before = SymmetricEigen::new(body.inertia_about_com).eigenvalues;
        let after = SymmetricEigen::new(moved.inertia_about_com).eigenvalues;
        let (mut b, mut a) = (before.as_slice().to_vec(), after.as_slice().to_vec());
        b.sort_by(f64::total_cmp);
        a.sort_by(f64::total_cmp);
        for (x, y) in a.iter().zip(&b) {
            // Rotation preserves eigenvalues up to rounding of a 3x3 product (~1e-16 relative).
            assert!((x - y).abs() <= 1e-14 * y.abs());
        }
        let expected_com = new_from_old * nalgebra::Point3::from(body.com);
        assert!((moved.com - expected_com.coords).norm() < 1e-15);
    }
}

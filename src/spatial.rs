//! Spatial (6D) vector algebra in Plücker coordinates expressed in the **world frame, about
//! the world origin** (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 2).
//!
//! - A motion vector is `[omega; v_o]`: angular velocity, and the linear velocity of the
//!   body-fixed point that coincides with the world origin.
//! - A force vector is `[n_o; f]`: moment about the world origin, and force.
//!
//! Working in one frame lets the recursive algorithms add parent and child quantities
//! without transforms; the arms handled here span a few metres, so the world-origin
//! moment arms cost no precision worth speaking of in double precision.

use crate::model::{skew, RigidInertia};
use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

pub type Motion = Vector6<f64>;
pub type Force = Vector6<f64>;

#[inline]
pub fn angular(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

#[inline]
pub fn linear(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

#[inline]
pub fn stack(top: &Vector3<f64>, bottom: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(top.x, top.y, top.z, bottom.x, bottom.y, bottom.z)
}

/// `v x m` for motion vectors (Featherstone's crm).
#[inline]
pub fn cross_motion(v: &Motion, m: &Motion) -> Motion {
    let (w, vo) = (angular(v), linear(v));
    let (mw, mo) = (angular(m), linear(m));
    stack(&w.cross(&mw), &(w.cross(&mo) + vo.cross(&mw)))
}

/// `v x* f` for a force vector (Featherstone's crf).
#[inline]
pub fn cross_force(v: &Motion, f: &Force) -> Force {
    let (w, vo) = (angular(v), linear(v));
    let (n, force) = (angular(f), linear(f));
    stack(&(w.cross(&n) + vo.cross(&force)), &w.cross(&force))
}

/// Linear velocity (or spatial-acceleration linear part) of the body point at `point`,
/// from a motion vector about the world origin: `v_p = v_o + omega x p`.
#[inline]
pub fn linear_at_point(m: &Motion, point: &Vector3<f64>) -> Vector3<f64> {
    linear(m) + angular(m).cross(point)
}

/// A wrench: a force and a moment about a stated point, in the axes of a stated frame
/// (for the dynamics: about the tool tip, world axes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wrench {
    /// N
    pub force: Vector3<f64>,
    /// N*m, about the application point.
    pub moment: Vector3<f64>,
}

/// Wrenches about the same point in the same axes add component by component.
impl std::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, other: Wrench) -> Wrench {
        Wrench {
            force: self.force + other.force,
            moment: self.moment + other.moment,
        }
    }
}

impl std::ops::Sub for Wrench {
    type Output = Wrench;
    fn sub(self, other: Wrench) -> Wrench {
        Wrench {
            force: self.force - other.force,
            moment: self.moment - other.moment,
        }
    }
}

impl Wrench {
    /// The same wrench about `new_point`, where it was about `point` (both in the same
    /// axes): `m_new = m + (point - new_point) x f`.
    pub fn moved_to(&self, point: &Vector3<f64>, new_point: &Vector3<f64>) -> Wrench {
        Wrench {
            force: self.force,
            moment: self.moment + (point - new_point).cross(&self.force),
        }
    }

    /// The same wrench as a spatial force about the world origin:
    /// `n_o = n_p + p x f`.
    pub fn at_origin(&self, point: &Vector3<f64>) -> Force {
        stack(&(self.moment + point.cross(&self.force)), &self.force)
    }
}

/// A rigid body's spatial inertia about the world origin, world axes, in the compact form the
/// recursive algorithms use instead of the 6x6 matrix of [`spatial_inertia_world`]:
///
/// `I = [[I_o, [h]x], [[h]x^T, m 1]]`,  `h = m c`,  `I_o = I_c + m [c]x [c]x^T`
///
/// (`c` the world position of the centre of mass, `I_c` the rotational inertia about it in
/// world axes). Applied to a motion `[omega; v_o]` it gives the force (momentum)
/// `[I_o omega + h x v_o; m v_o - h x omega]` with two 3-vector cross products and one 3x3
/// product, and the inertias of a subtree add field by field (CRBA's composite inertia).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldInertia {
    /// m, kg.
    pub mass: f64,
    /// h = m c, kg*m.
    pub first_moment: Vector3<f64>,
    /// I_o, rotational inertia about the world origin, world axes, kg*m^2.
    pub about_origin: Matrix3<f64>,
}

impl WorldInertia {
    pub fn zeros() -> Self {
        Self {
            mass: 0.0,
            first_moment: Vector3::zeros(),
            about_origin: Matrix3::zeros(),
        }
    }

    /// The inertia of a body at pose `world_from_body`: `I_c` turned into world axes,
    /// `R I_body R^T` (symmetric: six entries), plus `m [c]x [c]x^T = m (|c|^2 1 - c c^T)`.
    pub fn of_body(inertia: &RigidInertia, world_from_body: &Isometry3<f64>) -> Self {
        let rotation = world_from_body.rotation.to_rotation_matrix();
        let r = rotation.matrix();
        let c = world_from_body.translation.vector + r * inertia.com;
        let m = inertia.mass;
        // a = R I_body, then (a R^T)_ij = a_i . r_j (rows of a and R).
        let a = r * inertia.inertia_about_com;
        let entry = |i: usize, j: usize| {
            a[(i, 0)] * r[(j, 0)] + a[(i, 1)] * r[(j, 1)] + a[(i, 2)] * r[(j, 2)]
        };
        let c2 = c.norm_squared();
        let (xx, yy, zz) = (
            entry(0, 0) + m * (c2 - c.x * c.x),
            entry(1, 1) + m * (c2 - c.y * c.y),
            entry(2, 2) + m * (c2 - c.z * c.z),
        );
        let (xy, xz, yz) = (
            entry(0, 1) - m * (c.x * c.y),
            entry(0, 2) - m * (c.x * c.z),
            entry(1, 2) - m * (c.y * c.z),
        );
        Self {
            mass: m,
            first_moment: m * c,
            about_origin: Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
        }
    }

    /// `I v`: the force (momentum) of the motion `v`, written out component by component
    /// (the inner loop of RNEA and CRBA).
    #[inline]
    pub fn apply(&self, v: &Motion) -> Force {
        let (wx, wy, wz) = (v[0], v[1], v[2]);
        let (vx, vy, vz) = (v[3], v[4], v[5]);
        let (h, i, m) = (&self.first_moment, &self.about_origin, self.mass);
        Force::new(
            i.m11 * wx + i.m12 * wy + i.m13 * wz + (h.y * vz - h.z * vy),
            i.m21 * wx + i.m22 * wy + i.m23 * wz + (h.z * vx - h.x * vz),
            i.m31 * wx + i.m32 * wy + i.m33 * wz + (h.x * vy - h.y * vx),
            m * vx - (h.y * wz - h.z * wy),
            m * vy - (h.z * wx - h.x * wz),
            m * vz - (h.x * wy - h.y * wx),
        )
    }

    /// The 6x6 matrix (equal to [`spatial_inertia_world`] up to rounding).
    pub fn matrix(&self) -> Matrix6<f64> {
        let h = skew(&self.first_moment);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.about_origin);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&h);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&h.transpose());
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass));
        out
    }
}

impl std::ops::AddAssign for WorldInertia {
    fn add_assign(&mut self, other: Self) {
        self.mass += other.mass;
        self.first_moment += other.first_moment;
        self.about_origin += other.about_origin;
    }
}

/// The 6x6 spatial inertia of a body about the world origin, world axes:
/// `[[I_c + m [c]x [c]x^T, m [c]x], [m [c]x^T, m 1]]`, `c` the world position of the
/// centre of mass.
pub fn spatial_inertia_world(
    inertia: &RigidInertia,
    world_from_body: &Isometry3<f64>,
) -> Matrix6<f64> {
    let rotation = world_from_body.rotation.to_rotation_matrix();
    let r = rotation.matrix();
    let com = world_from_body.transform_point(&inertia.com.into()).coords;
    let about_com = r * inertia.inertia_about_com * r.transpose();
    let m = inertia.mass;
    let c = skew(&com);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(about_com + m * c * c.transpose()));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(m * c));
    out.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(m * c.transpose()));
    out.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() * m));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn spatial_inertia_gives_momentum_of_a_moving_body() {
        // A body translating with velocity u and spinning with omega: its linear momentum is
        // m * v_com and its angular momentum about the origin is I_c omega + c x (m v_com).
        let inertia = RigidInertia {
            mass: 2.5,
            com: Vector3::new(0.1, 0.2, -0.3),
            inertia_about_com: Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.4, 0.03, 0.02, 0.03, 0.5),
        };
        let pose = Isometry3::from_parts(
            Translation3::new(0.5, -1.0, 2.0),
            UnitQuaternion::from_euler_angles(0.2, 0.4, -0.6),
        );
        let omega = Vector3::new(0.7, -0.2, 1.3);
        let v_com = Vector3::new(-0.4, 0.9, 0.1);
        let com = pose.transform_point(&inertia.com.into()).coords;
        let v_origin = v_com - omega.cross(&com);
        let momentum = spatial_inertia_world(&inertia, &pose) * stack(&omega, &v_origin);
        let r = pose.rotation.to_rotation_matrix();
        let i_world = r.matrix() * inertia.inertia_about_com * r.matrix().transpose();
        let expected_angular = i_world * omega + com.cross(&(inertia.mass * v_com));
        // Sums of a few products of O(1) numbers: rounding is ~1e-16; 1e-14 leaves room.
        assert!((linear(&momentum) - inertia.mass * v_com).norm() < 1e-14);
        assert!((angular(&momentum) - expected_angular).norm() < 1e-14);
    }

    #[test]
    fn the_compact_inertia_is_the_6x6_one() {
        let inertia = RigidInertia {
            mass: 36.5,
            com: Vector3::new(0.1, -0.25, 0.4),
            inertia_about_com: Matrix3::new(1.3, 0.02, -0.05, 0.02, 0.9, 0.07, -0.05, 0.07, 1.1),
        };
        let pose = Isometry3::from_parts(
            Translation3::new(0.8, -0.3, 1.4),
            UnitQuaternion::from_euler_angles(-0.7, 0.3, 1.9),
        );
        let compact = WorldInertia::of_body(&inertia, &pose);
        let full = spatial_inertia_world(&inertia, &pose);
        let v = Vector6::new(0.7, -1.2, 0.4, 2.0, -0.5, 1.1);
        // Entries up to ~1e2 (m |c|^2): rounding ~1e-14; 1e-12 leaves room.
        assert!(
            (compact.matrix() - full).amax() < 1e-12,
            "{}",
            compact.matrix() - full
        );
        assert!((compact.apply(&v) - full * v).amax() < 1e-12);
        let mut sum = compact;
        sum += WorldInertia::of_body(&inertia, &Isometry3::identity());
        let expected = full + spatial_inertia_world(&inertia, &Isometry3::identity());
        assert!((sum.matrix() - expected).amax() < 1e-12);
    }

    #[test]
    fn force_cross_is_dual_of_motion_cross() {
        // (v x m) . f = -m . (v x* f) for all v, m, f.
        let v = Vector6::new(0.1, -0.5, 0.3, 1.0, 2.0, -0.7);
        let m = Vector6::new(-0.4, 0.2, 0.9, 0.3, -1.1, 0.5);
        let f = Vector6::new(2.0, 0.1, -0.3, 0.8, 0.6, -1.2);
        let lhs = cross_motion(&v, &m).dot(&f);
        let rhs = -m.dot(&cross_force(&v, &f));
        assert!((lhs - rhs).abs() < 1e-14);
    }
}

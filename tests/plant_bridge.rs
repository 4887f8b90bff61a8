//! The MuJoCo bridge (`millsim::plant`) against closed forms, and against Pinocchio.
//!
//! Needs the project venv: `python/setup.sh --test` (the Pinocchio tests need the test set).
//!
//! Tolerances. MuJoCo evaluates these quantities with O(nv) recursions in double precision,
//! so on these well-scaled models (lengths ~1 m, masses ~1 kg) results agree with the closed
//! forms to a few ulps; `CLOSED_FORM_TOL` = 1e-12 relative (to max(1, |expected|)) leaves
//! three orders of margin above rounding and is still far below any modelling error (a
//! wrong inertia term or a dropped armature is >= 1e-4 here). MuJoCo against Pinocchio:
//! two independent implementations, each also diagonalising or composing inertias, measured
//! to agree to ~4e-15 on the fixture; `REFERENCE_TOL` = 1e-10 relative allows for larger
//! third-party models with ill-conditioned inertias while still catching any real mismatch.

use std::path::{Path, PathBuf};
use std::process::Command;

use millsim::plant::{
    pinocchio_available, pinocchio_reference, python_env, Evaluation, JointType, MujocoPlant,
    PlantError, ToolPoint, PYTHON_TRACEBACK_VAR,
};
use nalgebra::{DMatrix, DVector, Matrix2, UnitQuaternion, Vector3};

const CLOSED_FORM_TOL: f64 = 1e-12;
const REFERENCE_TOL: f64 = 1e-10;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn load_mjcf(name: &str) -> MujocoPlant {
    match MujocoPlant::load_mjcf(&fixture(name)) {
        Ok(plant) => plant,
        Err(e) => panic!("loading {name}: {e}"),
    }
}

#[track_caller]
fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
    let scale = expected.abs().max(1.0);
    assert!(
        (actual - expected).abs() <= tol * scale,
        "{what}: got {actual:e}, expected {expected:e} (diff {:e}, tol {:e})",
        (actual - expected).abs(),
        tol * scale
    );
}

#[track_caller]
fn assert_matrix_close(actual: &DMatrix<f64>, expected: &DMatrix<f64>, tol: f64, what: &str) {
    assert_eq!(actual.shape(), expected.shape(), "{what}: shape");
    for i in 0..expected.nrows() {
        for j in 0..expected.ncols() {
            assert_close(
                actual[(i, j)],
                expected[(i, j)],
                tol,
                &format!("{what}[{i},{j}]"),
            );
        }
    }
}

#[track_caller]
fn assert_vector_close(actual: &DVector<f64>, expected: &DVector<f64>, tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}: length");
    for i in 0..expected.len() {
        assert_close(actual[i], expected[i], tol, &format!("{what}[{i}]"));
    }
}

fn no_wrench() -> ([f64; 3], [f64; 3]) {
    ([0.0; 3], [0.0; 3])
}

// --- single pendulum: tests/fixtures/pendulum.xml ---------------------------------------------

const PENDULUM_MASS: f64 = 1.3;
const PENDULUM_LENGTH: f64 = 0.7;
const PENDULUM_IYY: f64 = 2e-4;
const G: f64 = 9.81;

#[test]
fn pendulum_gravity_torque_is_m_g_l_cos_q() {
    let mut plant = load_mjcf("pendulum.xml");
    let tool = ToolPoint {
        body_name: "rod".into(),
        point_in_body: [PENDULUM_LENGTH, 0.0, 0.0],
    };
    let (f, t) = no_wrench();
    for q in [-1.2, -0.4, 0.0, 0.3, 1.1, 2.5] {
        let e = plant.evaluate(&[q], &[0.0], &[0.0], &tool, f, t).unwrap();
        // Hinge about +y with the COM on +x: the COM height is -l sin q, so
        // g(q) = dV/dq = -m g l cos q. Relative tolerance: cos q is far from 0 at these q.
        let expected = -PENDULUM_MASS * G * PENDULUM_LENGTH * f64::cos(q);
        let rel = (e.gravity[0] - expected).abs() / expected.abs();
        assert!(
            rel <= CLOSED_FORM_TOL,
            "q = {q}: g = {:e}, expected {expected:e}, rel {rel:e}",
            e.gravity[0]
        );
        assert_close(e.bias[0], expected, CLOSED_FORM_TOL, "bias at qd = 0");
    }
}

#[test]
fn pendulum_inverse_dynamics_is_m_qdd_plus_g() {
    let mut plant = load_mjcf("pendulum.xml");
    let tool = ToolPoint {
        body_name: "rod".into(),
        point_in_body: [0.0; 3],
    };
    let (f, t) = no_wrench();
    let (q, qd, qdd) = (0.45, -1.7, 3.2);
    let e = plant.evaluate(&[q], &[qd], &[qdd], &tool, f, t).unwrap();
    // M = m l^2 + I_yy (parallel axis); a single hinge has no velocity-product terms.
    let mass = PENDULUM_MASS * PENDULUM_LENGTH * PENDULUM_LENGTH + PENDULUM_IYY;
    let gravity = -PENDULUM_MASS * G * PENDULUM_LENGTH * f64::cos(q);
    assert_close(e.mass_matrix[(0, 0)], mass, CLOSED_FORM_TOL, "M");
    assert_close(e.bias[0], gravity, CLOSED_FORM_TOL, "bias");
    assert_close(
        e.qfrc_inverse[0],
        mass * qdd + gravity,
        CLOSED_FORM_TOL,
        "tau",
    );
}

// --- planar 2-link arm: tests/fixtures/two_link_arm.xml --------------------------------------

struct Arm {
    m1: f64,
    lc1: f64,
    i1: f64,
    l1: f64,
    m2: f64,
    lc2: f64,
    i2: f64,
    l2: f64,
}

const ARM: Arm = Arm {
    m1: 2.0,
    lc1: 0.3,
    i1: 0.05,
    l1: 0.8,
    m2: 1.5,
    lc2: 0.25,
    i2: 0.03,
    l2: 0.6,
};

impl Arm {
    /// Textbook planar 2R mass matrix (angles from +x, hinges about +z).
    fn mass_matrix(&self, q2: f64) -> Matrix2<f64> {
        let c2 = q2.cos();
        let m11 = self.i1
            + self.i2
            + self.m1 * self.lc1.powi(2)
            + self.m2 * (self.l1.powi(2) + self.lc2.powi(2) + 2.0 * self.l1 * self.lc2 * c2);
        let m12 = self.i2 + self.m2 * (self.lc2.powi(2) + self.l1 * self.lc2 * c2);
        let m22 = self.i2 + self.m2 * self.lc2.powi(2);
        Matrix2::new(m11, m12, m12, m22)
    }

    /// Coriolis/centrifugal plus gravity (gravity along -y, magnitude G).
    fn bias(&self, q: [f64; 2], qd: [f64; 2]) -> [f64; 2] {
        let h = self.m2 * self.l1 * self.lc2 * q[1].sin();
        let c1 = -h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]);
        let c2 = h * qd[0] * qd[0];
        let g1 = (self.m1 * self.lc1 + self.m2 * self.l1) * G * q[0].cos()
            + self.m2 * self.lc2 * G * (q[0] + q[1]).cos();
        let g2 = self.m2 * self.lc2 * G * (q[0] + q[1]).cos();
        [c1 + g1, c2 + g2]
    }

    /// Tip (on link 2 at distance l2) position and its 6 x 2 Jacobian, linear rows first.
    fn tip(&self, q: [f64; 2]) -> (Vector3<f64>, DMatrix<f64>) {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let p = Vector3::new(
            self.l1 * c1 + self.l2 * c12,
            self.l1 * s1 + self.l2 * s12,
            0.0,
        );
        #[rustfmt::skip]
        let j = DMatrix::from_row_slice(6, 2, &[
            -self.l1 * s1 - self.l2 * s12, -self.l2 * s12,
             self.l1 * c1 + self.l2 * c12,  self.l2 * c12,
             0.0, 0.0,
             0.0, 0.0,
             0.0, 0.0,
             1.0, 1.0,
        ]);
        (p, j)
    }
}

fn arm_tip() -> ToolPoint {
    ToolPoint {
        body_name: "link2".into(),
        point_in_body: [ARM.l2, 0.0, 0.0],
    }
}

#[test]
fn two_link_arm_matches_closed_form() {
    let mut plant = load_mjcf("two_link_arm.xml");
    plant.make_rigid_body().unwrap();
    let force = [3.0, -2.0, 0.5];
    let torque = [0.2, -0.1, 0.7];
    let states = [
        ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]),
        ([0.3, -0.9], [1.2, -0.4], [0.5, 2.0]),
        ([-1.4, 2.2], [-2.0, 3.1], [-1.0, 0.25]),
        ([2.9, 0.7], [0.6, 0.9], [4.0, -3.0]),
    ];
    for (q, qd, qdd) in states {
        let e = plant
            .evaluate(&q, &qd, &qdd, &arm_tip(), force, torque)
            .unwrap();
        let label = format!("q = {q:?}, qd = {qd:?}");
        let mass = ARM.mass_matrix(q[1]);
        let mass = DMatrix::from_fn(2, 2, |i, j| mass[(i, j)]);
        assert_matrix_close(
            &e.mass_matrix,
            &mass,
            CLOSED_FORM_TOL,
            &format!("M at {label}"),
        );

        let bias = DVector::from_row_slice(&ARM.bias(q, qd));
        assert_vector_close(&e.bias, &bias, CLOSED_FORM_TOL, &format!("bias at {label}"));
        let gravity = DVector::from_row_slice(&ARM.bias(q, [0.0, 0.0]));
        assert_vector_close(
            &e.gravity,
            &gravity,
            CLOSED_FORM_TOL,
            &format!("gravity at {label}"),
        );

        let tau = &mass * DVector::from_row_slice(&qdd) + &bias;
        assert_vector_close(
            &e.qfrc_inverse,
            &tau,
            CLOSED_FORM_TOL,
            &format!("tau at {label}"),
        );

        let (tip, jacobian) = ARM.tip(q);
        for k in 0..3 {
            assert_close(
                e.point_world[k],
                tip[k],
                CLOSED_FORM_TOL,
                &format!("tip[{k}] at {label}"),
            );
        }
        let jac = DMatrix::from_fn(6, 2, |i, j| e.jacobian[(i, j)]);
        assert_matrix_close(&jac, &jacobian, CLOSED_FORM_TOL, &format!("J at {label}"));

        // Q = J^T [f; t] (eq. 10), from the closed-form J.
        let wrench = DVector::from_row_slice(&[force, torque].concat());
        let qfrc = jacobian.transpose() * wrench;
        assert_vector_close(
            &e.wrench_qfrc,
            &qfrc,
            CLOSED_FORM_TOL,
            &format!("J^T w at {label}"),
        );

        // Body poses: link1 at the origin turned by q1, link2 at l1 (c1, s1) turned by q1 + q2.
        let [link1, link2] = e.world_from_body.as_slice() else {
            panic!("expected 2 bodies, got {}", e.world_from_body.len());
        };
        let z = Vector3::z_axis();
        let origin2 = Vector3::new(ARM.l1 * q[0].cos(), ARM.l1 * q[0].sin(), 0.0);
        assert!(
            link1.translation.vector.norm() <= CLOSED_FORM_TOL,
            "link1 origin"
        );
        assert!(
            (link2.translation.vector - origin2).norm() <= CLOSED_FORM_TOL,
            "link2 origin"
        );
        let r1 = UnitQuaternion::from_axis_angle(&z, q[0]);
        let r2 = UnitQuaternion::from_axis_angle(&z, q[0] + q[1]);
        assert!(
            link1.rotation.angle_to(&r1) <= 1e-9,
            "link1 rotation at {label}"
        );
        assert!(
            link2.rotation.angle_to(&r2) <= 1e-9,
            "link2 rotation at {label}"
        );
    }
}

#[test]
fn rigid_body_reduction_removes_damping_friction_armature_and_limits() {
    let mut plant = load_mjcf("two_link_arm.xml");
    let tool = arm_tip();
    let (f, t) = no_wrench();
    // Outside the shoulder's range (|q1| <= 0.2) and moving: limit, damping, friction loss
    // and armature all act in the model as written.
    let (q, qd, qdd) = ([0.5, 0.4], [0.8, -0.6], [0.3, 0.1]);
    let full = plant.evaluate(&q, &qd, &qdd, &tool, f, t).unwrap();
    plant.make_rigid_body().unwrap();
    assert_eq!(plant.info().integrator, "euler");
    let rigid = plant.evaluate(&q, &qd, &qdd, &tool, f, t).unwrap();

    let mass = ARM.mass_matrix(q[1]);
    // Armature 0.1 on the shoulder adds to M[0,0] only.
    assert_close(
        full.mass_matrix[(0, 0)],
        mass[(0, 0)] + 0.1,
        CLOSED_FORM_TOL,
        "M00 with armature",
    );
    assert_close(
        rigid.mass_matrix[(0, 0)],
        mass[(0, 0)],
        CLOSED_FORM_TOL,
        "M00 rigid",
    );

    let tau = mass * nalgebra::Vector2::from(qdd) + nalgebra::Vector2::from(ARM.bias(q, qd));
    assert_close(rigid.qfrc_inverse[0], tau[0], CLOSED_FORM_TOL, "rigid tau0");
    assert_close(rigid.qfrc_inverse[1], tau[1], CLOSED_FORM_TOL, "rigid tau1");
    // The full model needs more than rigid-body torque: at least the damping term 0.5 * 0.8
    // differs on the shoulder (plus the limit force), so the difference is far above rounding.
    assert!(
        (full.qfrc_inverse[0] - tau[0]).abs() > 0.1,
        "full model adds passive/limit forces"
    );
}

#[test]
fn site_frame_gives_body_and_pose() {
    let mut plant = load_mjcf("two_link_arm.xml");
    let site = plant.site_frame("tool").unwrap();
    assert_eq!(site.body_name, "link2");
    let p = site.body_from_site.translation.vector;
    assert!((p - Vector3::new(ARM.l2, 0.0, 0.0)).norm() <= CLOSED_FORM_TOL);
    let expected = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    assert!(site.body_from_site.rotation.angle_to(&expected) <= 1e-9);

    // The site as the Jacobian point gives the same tip as the closed form.
    let (f, t) = no_wrench();
    let q = [0.4, 0.5];
    let e = plant
        .evaluate(&q, &[0.0; 2], &[0.0; 2], &site.tool_point(), f, t)
        .unwrap();
    let (tip, _) = ARM.tip(q);
    assert!((e.point_world - tip).norm() <= CLOSED_FORM_TOL);
}

#[test]
fn info_lists_names_in_id_order() {
    let plant = load_mjcf("two_link_arm.xml");
    let info = plant.info();
    assert_eq!((info.nq, info.nv, info.nu), (2, 2, 0));
    assert_eq!(info.body_names, ["link1", "link2"]);
    assert_eq!(info.body_parents, [None, Some(0)]);
    assert_eq!(info.joint_names, ["shoulder", "elbow"]);
    assert_eq!(info.joint_types, [JointType::Hinge, JointType::Hinge]);
    assert_eq!(info.joint_bodies, [0, 1]);
    assert_eq!(info.site_names, ["tool"]);
    assert_eq!(info.gravity, Vector3::new(0.0, -9.81, 0.0));
    assert_eq!(info.timestep, 0.001);
    assert_eq!(info.mujoco_version, "4.0.1");
}

#[test]
fn errors_name_the_value_and_the_choices() {
    let mut plant = load_mjcf("two_link_arm.xml");
    let (f, t) = no_wrench();
    let bad_body = ToolPoint {
        body_name: "flange".into(),
        point_in_body: [0.0; 3],
    };
    let err = plant
        .evaluate(&[0.0; 2], &[0.0; 2], &[0.0; 2], &bad_body, f, t)
        .unwrap_err();
    assert!(
        matches!(err, PlantError::UnknownBody { ref name, .. } if name == "flange"),
        "{err}"
    );
    assert!(err.to_string().contains("link1, link2"), "{err}");

    let err = plant
        .evaluate(&[0.0; 3], &[0.0; 2], &[0.0; 2], &arm_tip(), f, t)
        .unwrap_err();
    assert!(
        matches!(
            err,
            PlantError::Dimension {
                what: "q",
                expected: 2,
                got: 3
            }
        ),
        "{err}"
    );
    let err = plant.site_frame("spindle").unwrap_err();
    assert!(matches!(err, PlantError::UnknownSite { .. }), "{err}");
    assert!(err.to_string().contains("tool"), "{err}");

    let missing = fixture("no_such_model.xml");
    let err = MujocoPlant::load_mjcf(&missing).unwrap_err();
    assert!(matches!(err, PlantError::ModelFileMissing { .. }), "{err}");

    // A file MuJoCo refuses (a moving body without mass): one line naming the file, MuJoCo's
    // reason and the element (an MJCF file keeps MuJoCo's line number).
    let broken = std::env::temp_dir().join(format!("millsim_broken_{}.xml", std::process::id()));
    std::fs::write(
        &broken,
        "<mujoco><worldbody><body><joint type='hinge'/></body></worldbody></mujoco>",
    )
    .unwrap();
    let err = MujocoPlant::load_mjcf(&broken).unwrap_err();
    let _ = std::fs::remove_file(&broken);
    assert!(matches!(err, PlantError::MujocoRefused { .. }), "{err}");
    assert_eq!(
        err.to_string(),
        format!(
            "{}: MuJoCo refused the model: mass and inertia of moving bodies must be larger \
             than mjMINVAL (element id 1, line 1)",
            broken.display()
        )
    );

    // Not a model MuJoCo refused but one the adapter cannot read as a URDF: the Python
    // exception as one line; the adapter's traceback follows only when asked for.
    let scene = std::env::temp_dir().join(format!("millsim_scene_{}.urdf", std::process::id()));
    std::fs::write(&scene, "<mujoco/>").unwrap();
    let err = MujocoPlant::load_urdf(&scene).unwrap_err();
    let _ = std::fs::remove_file(&scene);
    assert!(matches!(err, PlantError::Load { .. }), "{err}");
    let text = err.to_string();
    let (first, traceback) = text.split_once('\n').unwrap_or((&text, ""));
    assert_eq!(
        first,
        format!(
            "MuJoCo could not load the URDF file {}: ValueError: not a URDF: the root element \
             is <mujoco>, not <robot>",
            scene.display()
        )
    );
    let asked = std::env::var_os(PYTHON_TRACEBACK_VAR).is_some_and(|v| !v.is_empty());
    assert_eq!(!traceback.is_empty(), asked, "{text}");
}

#[test]
fn python_env_is_the_project_venv() {
    let env = python_env().unwrap();
    let venv = std::fs::canonicalize(millsim::plant::venv_path()).unwrap();
    assert_eq!(env.venv, venv);
    assert!(env.libpython.starts_with(&env.base_prefix), "{env:?}");
    assert!(env.python_version.starts_with("3.11."), "{env:?}");
    assert_eq!(env.mujoco_version, "4.0.1");
}

/// Runs in a child process (the interpreter starts once per process), pointed at a venv
/// that does not exist.
#[test]
fn missing_venv_error_names_setup_script() {
    const CHILD: &str = "MILLSIM_PLANT_BRIDGE_CHILD";
    if std::env::var_os(CHILD).is_some() {
        let err = MujocoPlant::load_mjcf(&fixture("pendulum.xml")).unwrap_err();
        println!("CHILD-ERROR: {err}");
        assert!(matches!(err, PlantError::VenvMissing { .. }), "{err}");
        return;
    }
    let missing = std::env::temp_dir().join("millsim-no-such-venv");
    // The test's name in this binary: its module path without the crate's name.
    let module = module_path!().split_once("::").map_or("", |(_, m)| m);
    let name = format!("{module}::missing_venv_error_names_setup_script");
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", &name, "--nocapture"])
        .env(CHILD, "1")
        .env("MILLSIM_VENV", &missing)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "child failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("CHILD-ERROR: "))
        .unwrap_or_else(|| panic!("no error line in child output:\n{stdout}"));
    assert!(line.contains("python/setup.sh"), "{line}");
    assert!(line.contains(&missing.display().to_string()), "{line}");
}

// --- MuJoCo's URDF import against Pinocchio ----------------------------------------------------

fn require_pinocchio() {
    assert!(
        pinocchio_available(),
        "Pinocchio is not importable in the venv: run python/setup.sh --test"
    );
}

/// Seeded states (splitmix64), reproducible without a dependency.
fn states(seed: u64, count: usize, nv: usize) -> Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0 // uniform in [-1, 1)
    };
    (0..count)
        .map(|_| {
            let q = (0..nv).map(|_| 3.0 * next()).collect();
            let qd = (0..nv).map(|_| 2.0 * next()).collect();
            let qdd = (0..nv).map(|_| 5.0 * next()).collect();
            (q, qd, qdd)
        })
        .collect()
}

fn assert_evaluations_agree(a: &Evaluation, b: &Evaluation, tol: f64, label: &str) {
    assert_vector_close(
        &a.qfrc_inverse,
        &b.qfrc_inverse,
        tol,
        &format!("tau {label}"),
    );
    assert_matrix_close(&a.mass_matrix, &b.mass_matrix, tol, &format!("M {label}"));
    assert_vector_close(&a.bias, &b.bias, tol, &format!("bias {label}"));
    assert_vector_close(&a.gravity, &b.gravity, tol, &format!("gravity {label}"));
    let ja = DMatrix::from_fn(6, a.jacobian.ncols(), |i, j| a.jacobian[(i, j)]);
    let jb = DMatrix::from_fn(6, b.jacobian.ncols(), |i, j| b.jacobian[(i, j)]);
    assert_matrix_close(&ja, &jb, tol, &format!("J {label}"));
    assert_vector_close(
        &a.wrench_qfrc,
        &b.wrench_qfrc,
        tol,
        &format!("J^T w {label}"),
    );
    assert!(
        (a.point_world - b.point_world).norm() <= tol,
        "point {label}"
    );
    assert_eq!(a.world_from_body.len(), b.world_from_body.len());
    for (k, (pa, pb)) in a.world_from_body.iter().zip(&b.world_from_body).enumerate() {
        assert!(
            (pa.translation.vector - pb.translation.vector).norm() <= tol,
            "body {k} position {label}"
        );
        // Compare rotations, not quaternion components (q and -q are the same rotation).
        assert!(
            pa.rotation.angle_to(&pb.rotation) <= 1e-7,
            "body {k} rotation {label}"
        );
    }
}

fn compare_with_pinocchio(urdf: &Path, tool: &ToolPoint, seed: u64) {
    let mut plant = MujocoPlant::load_urdf(urdf).unwrap_or_else(|e| panic!("{e}"));
    plant.make_rigid_body().unwrap();
    let info = plant.info().clone();
    let force = [12.0, -7.0, 30.0];
    let torque = [0.5, 1.5, -0.8];
    for (i, (q, qd, qdd)) in states(seed, 8, info.nv).into_iter().enumerate() {
        let mj = plant.evaluate(&q, &qd, &qdd, tool, force, torque).unwrap();
        let pin = pinocchio_reference(urdf, &info, &q, &qd, &qdd, tool, force, torque)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_evaluations_agree(
            &mj,
            &pin,
            REFERENCE_TOL,
            &format!("{} state {i}", urdf.display()),
        );
    }
}

#[test]
fn urdf_import_keeps_every_link_as_a_body() {
    let plant = MujocoPlant::load_urdf(&fixture("three_joint_arm.urdf")).unwrap();
    let info = plant.info();
    // The massless fixed tool link survives (fusestatic="false"), the meshes did not matter.
    assert_eq!(
        info.body_names,
        ["base_link", "link1", "link2", "link3", "tool0"]
    );
    assert_eq!(info.joint_names, ["j1", "j2", "j3"]);
    assert_eq!(
        info.joint_types,
        [JointType::Hinge, JointType::Hinge, JointType::Slide]
    );
}

#[test]
fn urdf_fixture_agrees_with_pinocchio() {
    require_pinocchio();
    let tool = ToolPoint {
        body_name: "tool0".into(),
        point_in_body: [0.01, -0.02, 0.05],
    };
    compare_with_pinocchio(&fixture("three_joint_arm.urdf"), &tool, 20_240_601);
}

#[test]
fn ur5_agrees_with_pinocchio() {
    require_pinocchio();
    let urdf = millsim::plant::venv_path().join(
        "lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
    );
    assert!(
        urdf.is_file(),
        "{} missing: run python/setup.sh --test",
        urdf.display()
    );
    let tool = ToolPoint {
        body_name: "tool0".into(),
        point_in_body: [0.0, 0.0, 0.1],
    };
    compare_with_pinocchio(&urdf, &tool, 7);
}

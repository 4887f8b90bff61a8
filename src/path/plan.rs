//! Planning a path: the inverse kinematics at every node of a uniform time grid, checked,
//! kept as the table the lockstep loop samples.
//!
//! The first node is solved by Newton's method from the seed configuration of the model
//! file (`path.seed_joint_deg`, which must be on the declared branch); every later node
//! starts from the previous solution extrapolated to second order,
//! `q_i + q'_i h + q''_i h^2 / 2`, which is within `O(h^3 q''')` of the answer, so Newton
//! converges in one or two iterations and stays on the branch. Each node is refused, with
//! where and why, when it is beyond the arm's reach, when Newton does not converge to
//! 1e-12 m and 1e-12 rad, when the scaled Jacobian's smallest singular value drops below the
//! margin, when the branch changes, or when a joint leaves its limits.

use super::checks::{arm_reach, Accumulator, PathReport};
use super::ik::PoseIk;
use super::spec::PathSpec;
use super::table::{JointReference, JointSample, JointTrajectory};
use super::trajectory::{ToolReference, ToolTrajectory};
use super::{PathError, PathPlace};
use crate::model::{JointKind, RobotModel};

/// A checked path: the desired tool motion (a pure function of time), the joint reference
/// table, and the checks' figures.
#[derive(Clone, Debug)]
pub struct PlannedPath {
    pub spec: PathSpec,
    pub tool: ToolTrajectory,
    pub joints: JointTrajectory,
    /// sigma_min of the scaled Jacobian at each table node.
    pub sigma_min: Vec<f64>,
    pub report: PathReport,
}

impl PlannedPath {
    /// T, s.
    pub fn duration(&self) -> f64 {
        self.tool.duration()
    }

    /// x_d, x'_d, x''_d (exact) and q_d, q'_d, q''_d (interpolated in the table) at `t`.
    /// No allocation; O(1).
    pub fn reference(&self, t: f64) -> (ToolReference, JointReference) {
        (self.tool.at(t), self.joints.sample(t))
    }
}

fn place_of(x: &ToolReference) -> PathPlace {
    let p = x.world_from_tool.translation.vector * 1e3;
    PathPlace {
        time_s: x.time,
        arc_length_mm: x.progress.s * 1e3,
        position_mm: [p.x, p.y, p.z],
    }
}

/// The most nodes a planned table may have: 10 million, about 14 hours of path at 200 per
/// second and a few gigabytes with the per-node records.
pub const MAX_TABLE_NODES: usize = 10_000_000;

/// Plans `spec` for `model` with `samples_per_second` table nodes per second of path
/// (at least one node per interval of `1 / samples_per_second`, and the last at T).
pub fn plan(
    model: &RobotModel,
    spec: &PathSpec,
    samples_per_second: f64,
) -> Result<PlannedPath, PathError> {
    if !(samples_per_second.is_finite() && samples_per_second > 0.0) {
        return Err(PathError::Parameter {
            name: "samples_per_second",
            value: samples_per_second,
            reason: "must be a positive finite number",
        });
    }
    let tool = spec.trajectory()?;
    let duration = tool.duration();
    let nodes = (duration * samples_per_second).ceil();
    // Checked before the table is allocated: a pitch of 1e-5 mm asked for petabytes.
    if nodes.is_nan() || nodes > MAX_TABLE_NODES as f64 {
        return Err(PathError::TooLong {
            file: spec.file.clone(),
            duration_s: duration,
            nodes,
            samples_per_second,
            max: MAX_TABLE_NODES,
        });
    }
    let intervals = (nodes as usize).max(1);
    let step = duration / intervals as f64;
    let mut ik = PoseIk::new(model, spec.ik_settings())?;
    let (origin, reach) = arm_reach(model);
    let file = || spec.file.clone();

    let seed_branch = ik.branch_indicators(&spec.seed).branch();
    if seed_branch != spec.branch {
        return Err(PathError::SeedBranch {
            file: file(),
            seed_deg: std::array::from_fn(|i| spec.seed[i].to_degrees()),
            declared: spec.branch.describe(),
            found: seed_branch.describe(),
        });
    }

    let mut acc = Accumulator::new();
    let mut samples: Vec<JointSample> = Vec::with_capacity(intervals + 1);
    let mut sigma_min = Vec::with_capacity(intervals + 1);
    let mut q = spec.seed;
    let mut seed_iterations = 0;
    for i in 0..=intervals {
        let t = if i == intervals {
            duration
        } else {
            i as f64 * step
        };
        let x = tool.at(t);
        let place = place_of(&x);

        // Reach: a bound no configuration can beat, checked before Newton.
        let distance = (x.world_from_tool.translation.vector - origin).norm();
        acc.farthest = acc.farthest.max(distance);
        if distance > reach {
            let c = spec.workpiece.top_face_center * 1e3;
            return Err(PathError::OutOfReach {
                file: file(),
                place,
                distance_m: distance,
                reach_m: reach,
                parameter: "workpiece.top_face_center_mm",
                value: format!("[{}, {}, {}]", c.x, c.y, c.z),
            });
        }

        if let Some(previous) = samples.last() {
            let h = t - previous.time;
            q = previous.q + previous.qd * h + previous.qdd * (0.5 * h * h);
        }
        let outcome = ik.solve(&x.world_from_tool, &mut q);
        if !outcome.converged {
            return Err(PathError::Unreachable {
                file: file(),
                place,
                position_error_m: outcome.residual.position,
                orientation_error_rad: outcome.residual.orientation,
                iterations: outcome.iterations,
            });
        }
        if i == 0 {
            seed_iterations = outcome.iterations;
        } else {
            acc.max_iterations = acc.max_iterations.max(outcome.iterations);
        }
        acc.max_position_residual = acc.max_position_residual.max(outcome.residual.position);
        acc.max_orientation_residual = acc
            .max_orientation_residual
            .max(outcome.residual.orientation);

        for body in &model.bodies {
            if let (
                Some(dof),
                JointKind::Revolute {
                    limits_rad: Some((lo, hi)),
                    ..
                },
            ) = (body.dof, &body.joint.kind)
            {
                if q[dof] < *lo || q[dof] > *hi {
                    return Err(PathError::JointLimit {
                        file: file(),
                        place,
                        joint: body.joint.name.clone(),
                        value_rad: q[dof],
                        lower_rad: *lo,
                        upper_rad: *hi,
                    });
                }
            }
        }

        let rates =
            ik.rates(&q, &x.twist, &x.acceleration)
                .ok_or_else(|| PathError::SingularJacobian {
                    file: file(),
                    place,
                })?;
        for body in &model.bodies {
            if let (Some(dof), Some(limit)) = (body.dof, body.joint.drive.velocity) {
                if rates.qd[dof].abs() > limit {
                    return Err(PathError::VelocityLimit {
                        file: file(),
                        place,
                        joint: body.joint.name.clone(),
                        speed_rad_per_s: rates.qd[dof].abs(),
                        limit_rad_per_s: limit,
                    });
                }
            }
        }
        let indicators = ik.branch_indicators(&q);
        if rates.sigma_min < spec.singular_value_margin {
            return Err(PathError::NearSingular {
                file: file(),
                place,
                sigma_min: rates.sigma_min,
                margin: spec.singular_value_margin,
                characteristic_length_m: spec.characteristic_length,
                shoulder_m: indicators.shoulder,
                elbow: indicators.elbow,
                wrist: indicators.wrist,
            });
        }
        let branch = indicators.branch();
        if branch != spec.branch {
            return Err(PathError::BranchFlip {
                file: file(),
                place,
                expected: spec.branch.describe(),
                found: branch.describe(),
            });
        }
        acc.min_shoulder = acc.min_shoulder.min(indicators.shoulder.abs());
        acc.min_elbow = acc.min_elbow.min(indicators.elbow.abs());
        acc.min_wrist = acc.min_wrist.min(indicators.wrist.abs());
        acc.sigma(rates.sigma_min, place);
        sigma_min.push(rates.sigma_min);
        acc.joints(&q, &rates.qd, &rates.qdd, place);
        let c = &x.curve;
        let (sd, sdd) = (x.progress.speed, x.progress.acceleration);
        acc.heading(
            (x.twist[5], x.acceleration[5]),
            (
                c.curvature * sd,
                c.curvature * sdd + c.curvature_rate * sd * sd,
            ),
            place,
        );
        samples.push(JointSample {
            time: t,
            q,
            qd: rates.qd,
            qdd: rates.qdd,
        });
    }

    let count = samples.len();
    let joints = JointTrajectory::new(step, samples).ok_or(PathError::Parameter {
        name: "samples_per_second",
        value: samples_per_second,
        reason: "gives fewer than two table nodes",
    })?;
    let report = acc
        .finish(
            count,
            step,
            tool.length(),
            duration,
            tool.turns(),
            spec.branch,
            seed_iterations,
            spec.singular_value_margin,
            spec.characteristic_length,
            reach,
        )
        .ok_or(PathError::Parameter {
            name: "samples_per_second",
            value: samples_per_second,
            reason: "gives no samples",
        })?;
    Ok(PlannedPath {
        spec: spec.clone(),
        tool,
        joints,
        sigma_min,
        report,
    })
}

//! Where to put the workpiece for an arm the robot file was not written for: a search over
//! placements of the path in front of the arm, and the IK seed and branch that go with the
//! one chosen.
//!
//! Criterion: a placement is feasible when, at every checked point of the path, Newton's
//! method converges (from the seed found at the first point, warm-started along the path),
//! every joint stays inside its limits by [`LIMIT_MARGIN_RAD`], the branch does not change,
//! and the smallest singular value of the scaled Jacobian (`sigma_min` of
//! [`super::ik`], the measure the path checks use) stays above the path's margin. Among the
//! feasible ones the placement with the largest `sigma_min` along the whole path wins: the
//! farthest from a singularity, so the one where `J^-T` of eq. (11) amplifies least.
//!
//! Candidates: the top face centre at horizontal distances of 35% to 75% of the arm's reach
//! from joint 1's origin, in eight directions, at four heights from the floor (the box standing
//! on z >= 0) to 30% of the reach above joint 1's origin; the tool axis vertical as the path
//! wants it. At the first point, the seeds are the zero configuration, the middle of the joint
//! ranges and eight configurations drawn uniformly inside the ranges (a fixed seed: the same
//! placement every time). The search is coarse and says so: it checks the path at
//! [`CHECKED_POINTS`] points; the planner then checks every node of the chosen one.

use super::checks::arm_reach;
use super::ik::{Branch, Joints, PoseIk};
use super::spec::PathSpec;
use super::trajectory::ToolHeading;
use super::PathError;
use crate::model::{JointKind, RobotModel};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};

/// Joints must stay this far inside their limits at every checked point, rad (5 degrees):
/// the closed loop's error and the table's interpolation move q a little off the checked
/// points.
pub const LIMIT_MARGIN_RAD: f64 = 0.087;

/// Points of the path checked for each candidate (plus both ends).
pub const CHECKED_POINTS: usize = 40;

/// The chosen placement.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    /// Centre of the workpiece's top face, base frame, m.
    pub top_face_center: Vector3<f64>,
    /// The IK solution at the path's first point (the planner's seed), rad.
    pub seed: Joints,
    pub branch: Branch,
    /// The heading of x_E about the tool axis (a fixed heading of the robot file turned by
    /// a multiple of 90 degrees, see [`headings`]).
    pub heading: ToolHeading,
    /// The smallest `sigma_min` over the checked points.
    pub min_sigma: f64,
    /// Candidates tried, and how many were feasible.
    pub candidates: usize,
    pub feasible: usize,
}

/// Searches the placements (see the module docs) for `spec`'s path (its workpiece moved,
/// its shape kept) on `model`.
pub fn place_workpiece(model: &RobotModel, spec: &PathSpec) -> Result<Placement, PathError> {
    let (origin, reach) = arm_reach(model);
    let limits = joint_limits(model);
    let seeds = seeds(&limits);
    let half_height = spec.workpiece.size.z;
    let mut best: Option<Placement> = None;
    let mut candidates = 0;
    let mut feasible = 0;
    let heights = [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0];
    let (z_low, z_high) = (
        half_height.max(origin.z - 0.3 * reach),
        (origin.z + 0.3 * reach).max(half_height),
    );
    for fraction in [0.35, 0.45, 0.55, 0.65, 0.75] {
        for direction in 0..8 {
            let angle = direction as f64 * std::f64::consts::FRAC_PI_4;
            for h in heights {
                candidates += 1;
                let centre = Vector3::new(
                    origin.x + fraction * reach * angle.cos(),
                    origin.y + fraction * reach * angle.sin(),
                    z_low + h * (z_high - z_low),
                );
                let mut any = false;
                for heading in headings(spec.heading) {
                    let mut placed = spec.placed_at(centre);
                    placed.heading = heading;
                    if let Some(found) = check(model, &placed, &limits, &seeds)? {
                        any = true;
                        if best.as_ref().is_none_or(|b| found.min_sigma > b.min_sigma) {
                            best = Some(found);
                        }
                    }
                }
                feasible += usize::from(any);
            }
        }
    }
    match best {
        Some(mut placement) => {
            placement.candidates = candidates;
            placement.feasible = feasible;
            Ok(placement)
        }
        None => Err(PathError::NoPlacement {
            file: spec.file.clone(),
            candidates,
            reach_m: reach,
        }),
    }
}

/// The seed, branch and heading for `spec` where it stands (the scenario placed it): as the
/// search chooses them for a feasible candidate; otherwise the first IK solution at the
/// path's first point inside the joint limits (the planner then names where the path
/// fails); `None` when no seed reaches the first point.
pub fn seed_at(
    model: &RobotModel,
    spec: &PathSpec,
) -> Result<Option<(Joints, Branch, ToolHeading)>, PathError> {
    let limits = joint_limits(model);
    let seeds = seeds(&limits);
    // As the search judges a candidate, so that a placement it printed runs the same.
    let mut best: Option<Placement> = None;
    for heading in headings(spec.heading) {
        let mut turned = spec.clone();
        turned.heading = heading;
        if let Some(found) = check(model, &turned, &limits, &seeds)? {
            if best.as_ref().is_none_or(|b| found.min_sigma > b.min_sigma) {
                best = Some(found);
            }
        }
    }
    if let Some(found) = best {
        return Ok(Some((found.seed, found.branch, found.heading)));
    }
    // Not feasible as a whole: a seed at the first point, for the planner to say where.
    let mut ik = PoseIk::new(model, spec.ik_settings())?;
    for heading in headings(spec.heading) {
        let mut turned = spec.clone();
        turned.heading = heading;
        let tool = turned.trajectory()?;
        if let Some(q) = first_point_seed(&mut ik, &tool.at(0.0).world_from_tool, &limits, &seeds) {
            return Ok(Some((q, ik.branch_indicators(&q).branch(), heading)));
        }
    }
    Ok(None)
}

/// The headings tried: a fixed heading and the same turned by 90, 180 and 270 degrees (the
/// robot file's heading is the Table 1 arm's; another arm's flange may be turned about the
/// tool axis against it, and a wrist joint then has to turn the rest, often past its limit);
/// a feed-following heading as it is.
pub fn headings(heading: ToolHeading) -> Vec<ToolHeading> {
    match heading {
        ToolHeading::Fixed(psi) => (0..4)
            .map(|k| ToolHeading::Fixed(psi + k as f64 * std::f64::consts::FRAC_PI_2))
            .collect(),
        feed => vec![feed],
    }
}

/// Of the IK solutions from `seeds` at `first`: converged, inside the limits, the best
/// conditioned.
fn first_point_seed(
    ik: &mut PoseIk,
    first: &nalgebra::Isometry3<f64>,
    limits: &[(f64, f64)],
    seeds: &[Joints],
) -> Option<Joints> {
    let mut start: Option<(Joints, f64)> = None;
    for seed in seeds {
        let mut q = *seed;
        if !ik.solve(first, &mut q).converged || !inside(&q, limits) {
            continue;
        }
        let sigma = ik.sigma_min(&q);
        if start.is_none_or(|(_, s)| sigma > s) {
            start = Some((q, sigma));
        }
    }
    start.map(|(q, _)| q)
}

/// The position range of each dof, rad (`(-inf, inf)` where the model states none).
fn joint_limits(model: &RobotModel) -> Vec<(f64, f64)> {
    let mut limits = vec![(f64::NEG_INFINITY, f64::INFINITY); model.dof_count()];
    for body in &model.bodies {
        if let (
            Some(dof),
            JointKind::Revolute {
                limits_rad: Some(range),
                ..
            },
        ) = (body.dof, &body.joint.kind)
        {
            limits[dof] = *range;
        }
    }
    limits
}

/// The first-point seeds: zero, the middle of the ranges, eight draws inside them (pi either
/// side of zero where a joint has no range).
fn seeds(limits: &[(f64, f64)]) -> Vec<Joints> {
    let span = |&(lo, hi): &(f64, f64)| {
        let lo = if lo.is_finite() {
            lo
        } else {
            -std::f64::consts::PI
        };
        let hi = if hi.is_finite() {
            hi
        } else {
            std::f64::consts::PI
        };
        (lo, hi)
    };
    let mut seeds = vec![Joints::zeros()];
    seeds.push(Joints::from_fn(|i, _| {
        let (lo, hi) = span(&limits[i]);
        0.5 * (lo + hi)
    }));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6d696c6c);
    for _ in 0..8 {
        seeds.push(Joints::from_fn(|i, _| {
            let (lo, hi) = span(&limits[i]);
            lo + (hi - lo) * rng.random::<f64>()
        }));
    }
    seeds
}

fn inside(q: &Joints, limits: &[(f64, f64)]) -> bool {
    q.iter()
        .zip(limits)
        .all(|(v, (lo, hi))| *v >= lo + LIMIT_MARGIN_RAD && *v <= hi - LIMIT_MARGIN_RAD)
}

/// The placement of `spec` if feasible (see the module docs), with its seed.
fn check(
    model: &RobotModel,
    spec: &PathSpec,
    limits: &[(f64, f64)],
    seeds: &[Joints],
) -> Result<Option<Placement>, PathError> {
    let tool = spec.trajectory()?;
    let duration = tool.duration();
    let mut ik = PoseIk::new(model, spec.ik_settings())?;
    let first = tool.at(0.0).world_from_tool;
    let Some(seed) = first_point_seed(&mut ik, &first, limits, seeds) else {
        return Ok(None);
    };
    let branch = ik.branch_indicators(&seed).branch();
    let mut q = seed;
    let mut min_sigma = f64::INFINITY;
    for k in 0..=CHECKED_POINTS {
        let t = duration * k as f64 / CHECKED_POINTS as f64;
        let x = tool.at(t);
        if !ik.solve(&x.world_from_tool, &mut q).converged || !inside(&q, limits) {
            return Ok(None);
        }
        let indicators = ik.branch_indicators(&q);
        if indicators.branch() != branch {
            return Ok(None);
        }
        let sigma = ik.sigma_min(&q);
        if sigma < spec.singular_value_margin {
            return Ok(None);
        }
        min_sigma = min_sigma.min(sigma);
    }
    Ok(Some(Placement {
        top_face_center: spec.workpiece.top_face_center,
        seed,
        branch,
        heading: spec.heading,
        min_sigma,
        candidates: 0,
        feasible: 0,
    }))
}

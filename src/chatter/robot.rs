//! The robot of a scenario as a structure at the tool tip, for the stability analysis.
//!
//! The arm is linearised at the path's start pose `q0` with the motors held: each elastic
//! joint of the scenario's `[plant]` (`joint_stiffness_nm_per_rad`,
//! `joint_spring_damping_nms_per_rad`) is a coordinate of the link side, with the plant
//! model's link-side mass matrix `M(q0)` (our CRBA, the mismatch included) restricted to
//! those joints, its spring and damper; the rigid joints are locked. The tip's displacement
//! in the feed frame is `r = R_F^T J_v(q0) dq` over the elastic joints (J_v: the tool tip's
//! linear Jacobian, world axes; R_F: the feed frame at the start, `crate::cutting`). What this
//! leaves out: the controller's servo stiffness (the motors are taken as held), the rotor
//! inertias (on the motor side), the helix of the flutes (the stability model has straight
//! teeth), and the path's change of pose.

use super::cut::{Milling, StabilityCut};
use super::structure::Structure;
use crate::dynamics::{crba::mass_matrix, Dynamics};
use crate::kinematics::jacobian::frame_jacobian_from_transforms;
use crate::model::process::MillingMode;
use crate::Error;
use nalgebra::DMatrix;
use std::path::Path;

/// What a scenario gives the stability analysis.
#[derive(Clone, Debug)]
pub struct RobotCut {
    /// `None` when no joint of the plant is elastic: the linearised arm is then rigid.
    pub structure: Option<Structure>,
    /// The elastic joints' names, in the structure's coordinate order (the tool's modes
    /// follow them).
    pub elastic_joints: Vec<String>,
    /// The scenario's tool modes (`[plant] tool_modes`) in the structure.
    pub tool_modes: usize,
    pub cut: StabilityCut,
    /// The scenario's spindle speed (v_c / (pi D)), rpm.
    pub spindle_rpm: f64,
    /// The scenario's axial depth of cut, m.
    pub depth_m: f64,
    /// q0, rad.
    pub start_pose: Vec<f64>,
}

/// The robot and cut of the scenario file at `path`. The scenario is prepared as a run
/// would be (model, arm, placement, path and its inverse kinematics) in a temporary
/// directory, removed afterwards.
pub fn robot_cut(path: &Path) -> Result<RobotCut, Error> {
    let scenario = crate::scenario::Scenario::load(path)?;
    let scratch = std::env::temp_dir().join(format!("millsim-lobes-{}", std::process::id()));
    let prepared = crate::run::prepare_scenario(scenario, scratch.clone());
    let _ = std::fs::remove_dir_all(&scratch);
    let prepared = prepared?;
    let plant = prepared.scenario.plant.resolve(
        prepared.file.robot.dof_count(),
        prepared.scenario.timing.plant_dt_s,
        &path.display().to_string(),
    )?;
    let robot = crate::mismatch::plant_model(&prepared.file.robot, &plant.mismatch);
    let n = robot.dof_count();
    let elastic = &plant.elastic;
    let (tool_ref, joints) = prepared.path.reference(0.0);
    let q0: Vec<f64> = joints.q.iter().copied().collect();
    let process = &prepared.process;
    let case = prepared.scenario.plant.cutting_case;
    let coefficients = process
        .case(case)
        .ok_or_else(|| Error::Input(format!("plant.cutting_case = {case}: no such case")))?
        .coefficients;
    let cut = StabilityCut {
        teeth: process.tool.teeth as u32,
        kt: coefficients.ktc,
        kn: coefficients.krc,
        radial_immersion: (process.radial_width / process.tool.diameter).min(1.0),
        milling: match process.mode {
            MillingMode::Down => Milling::Down,
            MillingMode::Up => Milling::Up,
        },
    };
    let spindle_rpm =
        crate::cutting::timing::spindle_speed_rpm(process.cutting_speed, process.tool.diameter);
    let world_from_feed = crate::cutting::wrench::feed_frame(
        &tool_ref.world_from_tool.rotation,
        &tool_ref.curve.tangent,
    )?;
    let feed_axes = world_from_feed.to_rotation_matrix().into_inner();
    let mut dynamics = Dynamics::new(&robot);
    let mass = mass_matrix(&robot, &mut dynamics, &q0).clone();
    dynamics.joint_transforms.fill(&robot, &q0);
    let mut jacobian = DMatrix::zeros(6, n);
    frame_jacobian_from_transforms(
        &robot,
        &dynamics.joint_transforms,
        robot.tool(),
        &mut jacobian,
    );
    let chosen: Vec<usize> = (0..n)
        .filter(|&j| elastic.get(j).is_some_and(Option::is_some))
        .collect();
    let mut names = vec![String::new(); n];
    for body in &robot.bodies {
        if let Some(d) = body.dof {
            names[d] = body.joint.name.clone();
        }
    }
    let arm = if chosen.is_empty() {
        None
    } else {
        let m = chosen.len();
        let pick =
            |matrix: &DMatrix<f64>| DMatrix::from_fn(m, m, |r, c| matrix[(chosen[r], chosen[c])]);
        let spring = |f: &dyn Fn(&crate::emit::mjcf::ElasticJoint) -> f64| {
            DMatrix::from_fn(m, m, |r, c| {
                if r == c {
                    elastic[chosen[r]].as_ref().map_or(0.0, f)
                } else {
                    0.0
                }
            })
        };
        // r = R_F^T J_v dq: rows x_F and y_F of the linear part.
        let linear = jacobian.rows(0, 3).into_owned();
        let output = DMatrix::from_fn(2, m, |row, c| {
            let axis = feed_axes.column(row);
            axis.dot(&linear.column(chosen[c]))
        });
        Some(Structure::new(
            pick(&mass),
            spring(&|e| e.damping_nms_per_rad),
            spring(&|e| e.stiffness_nm_per_rad),
            output,
        )?)
    };
    let tool_modes = &plant.tool_modes;
    let tool = (!tool_modes.is_empty())
        .then(|| tool_structure(tool_modes, &tool_ref.world_from_tool.rotation, &feed_axes))
        .transpose()?;
    let structure = match (arm, tool) {
        (Some(arm), Some(tool)) => Some(arm.in_series(&tool)?),
        (arm, tool) => arm.or(tool),
    };
    Ok(RobotCut {
        structure,
        tool_modes: tool_modes.len(),
        elastic_joints: chosen.iter().map(|&j| names[j].clone()).collect(),
        cut,
        spindle_rpm,
        depth_m: process.axial_depth,
        start_pose: q0,
    })
}

/// The scenario's tool modes as a structure: each mode a coordinate along its tool-frame axis
/// (x_E or y_E, as the plant's slide joints, `crate::emit::mjcf::write_tool_modes`), seen in
/// the feed frame at the start, `r = R_WF^T R_WE u`.
fn tool_structure(
    modes: &[crate::model::tool_mode::ToolMode],
    world_from_tool: &nalgebra::UnitQuaternion<f64>,
    feed_axes: &nalgebra::Matrix3<f64>,
) -> Result<Structure, Error> {
    let tool = super::ModalTool::new(modes.to_vec()).map_err(|e| Error::Usage(e.to_string()))?;
    let modal = tool.structure();
    let output = DMatrix::from_fn(2, modes.len(), |row, i| {
        let axis = match modes[i].direction {
            crate::model::tool_mode::Direction::Feed => nalgebra::Vector3::x(),
            crate::model::tool_mode::Direction::Normal => nalgebra::Vector3::y(),
        };
        feed_axes.column(row).dot(&(world_from_tool * axis))
    });
    Ok(Structure::new(
        modal.mass.clone(),
        modal.damping.clone(),
        modal.stiffness.clone(),
        output,
    )?)
}

//! The cutting wrench on the tool at a time and a tool pose: what the plant applies (with the
//! process's true coefficients) and what IDPD estimates (with the controller's), from one
//! function so the two differ only by their coefficients and the pose they are given.
//!
//! The caller gives the orientation of the feed frame F in the world: the tool's orientation
//! turned about the tool axis to the feed direction, `R_WF = R_WE R_EF`, with `R_EF` from the
//! path (`crate::path::ToolReference::feed_frame_in_tool`; the identity when the tool's x_E
//! follows the feed). The tool is in cut for the whole run (steady engagement at the radial
//! width and axial depth of the process).

use super::engagement::Cutter;
use super::force::{cutting_load, CuttingLoad};
use super::timing::SpindleTiming;
use super::wrench::wrench_about_tip;
use super::ProcessError;
use crate::model::process::{CuttingCoefficients, MillingProcess};
use crate::spatial::Wrench;
use nalgebra::UnitQuaternion;

/// One set of coefficients applied to the process's cutter and spindle.
#[derive(Clone, Debug)]
pub struct CuttingModel {
    cutter: Cutter,
    coefficients: CuttingCoefficients,
    spindle: SpindleTiming,
}

impl CuttingModel {
    /// The model with the coefficients of Table 2 case `case` of the process.
    pub fn new(process: &MillingProcess, case: u32) -> Result<Self, ProcessError> {
        let coefficients = process
            .case(case)
            .ok_or_else(|| ProcessError::UnknownCase {
                case,
                available: process.cases.iter().map(|c| c.number).collect(),
            })?
            .coefficients;
        Ok(Self {
            cutter: Cutter::from_process(process)?,
            coefficients,
            spindle: SpindleTiming::from_process(process),
        })
    }

    pub fn spindle(&self) -> &SpindleTiming {
        &self.spindle
    }

    /// The load on the tool in the feed frame at time `time` (s).
    pub fn load_at(&self, time: f64) -> CuttingLoad {
        cutting_load(
            &self.cutter,
            &self.coefficients,
            self.spindle.angle_at(time),
        )
    }

    /// The wrench the workpiece exerts on the tool (= on the robot) at time `time`, about the
    /// tool tip, world axes, for the feed frame's orientation `world_from_feed` (R_WF).
    pub fn wrench_on_tool(&self, time: f64, world_from_feed: &UnitQuaternion<f64>) -> Wrench {
        wrench_about_tip(world_from_feed, &self.load_at(time))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::process::load_process;
    use nalgebra::Vector3;

    #[test]
    fn wrench_rotates_with_the_tool_and_cases_differ() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/table1_robot.toml");
        let process = load_process(std::path::Path::new(path)).unwrap();
        let plant = CuttingModel::new(&process, 1).unwrap();
        let estimate = CuttingModel::new(&process, 2).unwrap();
        let t = 1.3e-3;
        let turned = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let load = plant.load_at(t);
        let w = plant.wrench_on_tool(t, &turned);
        // Rx(pi) maps (x, y, z) to (x, -y, -z): exact up to the rounding of cos(pi).
        assert!((w.force - Vector3::new(load.fx, -load.fy, -load.fz)).norm() < 1e-12);
        assert!((w.moment - Vector3::new(0.0, 0.0, -load.mz)).norm() < 1e-14);
        let e = estimate.wrench_on_tool(t, &turned);
        assert!(
            (e.force - w.force).norm() > 1.0,
            "Table 2 cases give different loads"
        );
        assert!(matches!(
            CuttingModel::new(&process, 3),
            Err(ProcessError::UnknownCase { case: 3, .. })
        ));
    }
}

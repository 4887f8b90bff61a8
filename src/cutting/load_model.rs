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
use super::force::{cutting_load, regenerative_cutting_load, CuttingLoad};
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

    pub fn coefficients(&self) -> &CuttingCoefficients {
        &self.coefficients
    }

    /// Replaces the coefficients (no allocation).
    pub fn set_coefficients(&mut self, coefficients: CuttingCoefficients) {
        self.coefficients = coefficients;
    }

    /// The cutter's diameter D, m.
    pub fn diameter(&self) -> f64 {
        self.cutter.spec().diameter
    }

    /// The same cutter and spindle with other coefficients.
    pub fn with_coefficients(&self, coefficients: CuttingCoefficients) -> Self {
        Self {
            coefficients,
            ..self.clone()
        }
    }

    /// The load at `time` of each coefficient alone, at the value `unit` gives it (Ktc, Krc,
    /// Kac, Kte, Kre, Kae): the model is linear in its coefficients (every element force is
    /// `K_c h + K_e` times dz), so the load of coefficients `unit[j] s_j` is
    /// `sum_j s_j regressor[j]`. What recursive least squares identifies the coefficients
    /// with.
    pub fn regressor(&self, time: f64, unit: &CuttingCoefficients) -> [CuttingLoad; 6] {
        let angle = self.spindle.angle_at(time);
        let values = unit.as_array();
        std::array::from_fn(|j| {
            let mut k = [0.0; 6];
            k[j] = values[j];
            cutting_load(&self.cutter, &CuttingCoefficients::from_array(k), angle)
        })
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

    /// [`Self::wrench_on_tool`] with the regenerative chip of a tool displaced by `delta`
    /// (m, feed frame x and y) since the previous tooth
    /// ([`super::force::regenerative_cutting_load`]).
    pub fn regenerative_wrench_on_tool(
        &self,
        time: f64,
        world_from_feed: &UnitQuaternion<f64>,
        delta: [f64; 2],
    ) -> Wrench {
        let load = regenerative_cutting_load(
            &self.cutter,
            &self.coefficients,
            self.spindle.angle_at(time),
            delta,
        );
        wrench_about_tip(world_from_feed, &load)
    }

    /// The angle at which a tooth finishes the surface, rad: the exit in down milling (the
    /// tooth leaves along the finished wall), the entry in up milling.
    pub fn finishing_angle(&self) -> f64 {
        match self.cutter.spec().mode {
            crate::model::process::MillingMode::Down => self.cutter.exit_angle(),
            crate::model::process::MillingMode::Up => self.cutter.entry_angle(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::process::load_process;
    use nalgebra::Vector3;

    #[test]
    fn the_regressor_sums_to_the_load() {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
        let process = load_process(std::path::Path::new(path)).unwrap();
        let model = CuttingModel::new(&process, 1).unwrap();
        let unit = *CuttingModel::new(&process, 2).unwrap().coefficients();
        let scale = [0.5, 1.5, 0.9, 1.1, 2.0, 0.7];
        let mut k = unit.as_array();
        for (kj, sj) in k.iter_mut().zip(scale) {
            *kj *= sj;
        }
        let scaled = model.with_coefficients(CuttingCoefficients::from_array(k));
        for t in [0.0, 1.3e-3, 2.9e-3, 5.5e-3] {
            let regressor = model.regressor(t, &unit);
            let direct = scaled.load_at(t).as_array();
            for (c, value) in direct.iter().enumerate() {
                let sum: f64 = (0..6).map(|j| scale[j] * regressor[j].as_array()[c]).sum();
                // Loads ~1e2 N summed over ~40 slices: rounding ~1e-13 N.
                assert!(
                    (sum - value).abs() < 1e-10 * (1.0 + value.abs()),
                    "{sum} vs {value}"
                );
            }
        }
    }

    #[test]
    fn wrench_rotates_with_the_tool_and_cases_differ() {
        let path = concat!(env!("MILLSIM_SOURCE_DIR"), "/models/table1_robot.toml");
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

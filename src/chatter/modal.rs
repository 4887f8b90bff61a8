//! The tool as modal oscillators in the two directions normal to its axis: each mode a
//! mass-spring-damper of its own (natural frequency, damping ratio, stiffness), driven by the
//! force at the tip along its direction; the tip's displacement in a direction is the sum of
//! that direction's modal coordinates (unit mode shapes at the tip).

use super::structure::Structure;
use super::ChatterError;
pub use crate::model::tool_mode::{Direction, ToolMode};
use nalgebra::{Complex, DMatrix, DVector, Matrix2};

/// The tool's modes (at least one).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModalTool {
    pub modes: Vec<ToolMode>,
}

impl ModalTool {
    pub fn new(modes: Vec<ToolMode>) -> Result<Self, ChatterError> {
        if modes.is_empty() {
            return Err(ChatterError::NoModes);
        }
        for mode in &modes {
            mode.validate()?;
        }
        Ok(Self { modes })
    }

    /// The directions that have at least one mode, in index order (feed before normal).
    pub fn flexible_directions(&self) -> Vec<Direction> {
        [Direction::Feed, Direction::Normal]
            .into_iter()
            .filter(|d| self.modes.iter().any(|m| m.direction == *d))
            .collect()
    }

    /// The tip's receptance matrix G(i omega) (m/N, feed/normal axes): diagonal, each
    /// direction the sum of its modes' receptances.
    pub fn receptance(&self, omega: f64) -> Matrix2<Complex<f64>> {
        let mut g = Matrix2::zeros();
        for mode in &self.modes {
            let i = mode.direction.index();
            g[(i, i)] += mode.receptance(omega);
        }
        g
    }

    /// The tool as a [`Structure`]: one coordinate per mode, diagonal M, C, K, the tip the
    /// sum of each direction's coordinates.
    pub fn structure(&self) -> Structure {
        let n = self.modes.len();
        let diagonal = |f: &dyn Fn(&ToolMode) -> f64| {
            DMatrix::from_diagonal(&DVector::from_iterator(n, self.modes.iter().map(f)))
        };
        let mut output = DMatrix::zeros(2, n);
        for (i, mode) in self.modes.iter().enumerate() {
            output[(mode.direction.index(), i)] = 1.0;
        }
        Structure::new(
            diagonal(&|m| m.modal_mass()),
            diagonal(&|m| 2.0 * m.damping_ratio * m.natural_frequency() * m.modal_mass()),
            diagonal(&|m| m.stiffness_n_per_m),
            output,
        )
        .expect("validated modes make a positive definite diagonal structure")
    }

    /// The lowest and highest natural frequency, rad/s.
    pub fn frequency_span(&self) -> (f64, f64) {
        self.modes
            .iter()
            .map(ToolMode::natural_frequency)
            .fold((f64::INFINITY, 0.0), |(lo, hi), w| (lo.min(w), hi.max(w)))
    }
}

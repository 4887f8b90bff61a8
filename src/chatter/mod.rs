//! Regenerative chatter: stability lobes of a modal tool in milling.
//!
//! - [`modal`]: the tool's modes at its tip, and their receptance.
//! - [`structure`]: any linear structure seen from the tip (the modal tool, a robot
//!   linearised at a pose, both in series).
//! - [`cut`]: the cut's parameters and the directional matrix H(phi) of the regenerative
//!   force.
//! - [`sdm`]: first-order semi-discretization, the Floquet multipliers.
//! - [`zoa`]: the zeroth-order approximation of Altintas & Budak (1995).
//! - [`robot`]: a scenario's robot linearised at the path's start, as a structure.
//! - [`regenerative`]: the regenerative cutting force, chip by chip, and the tip's history.
//! - [`time_domain`]: the modal tool as a MuJoCo plant under that force; the critical depth
//!   by bisection on the growth of its vibration.
//! - [`closed_loop`]: a scenario's robot with its controller, the regenerative chip in the
//!   lockstep loop; the critical depth by bisection on whether the run chatters.
//! - [`lobes`]: the critical depth at each spindle speed, by either method.

pub mod closed_loop;
pub mod cut;
pub mod lobes;
pub mod modal;
pub mod regenerative;
pub mod robot;
pub mod sdm;
pub mod structure;
pub mod time_domain;
pub mod zoa;

pub use cut::{Milling, StabilityCut};
pub use lobes::{LobeMethod, LobePoint, LobeSearch};
pub use modal::{Direction, ModalTool, ToolMode};
pub use sdm::ChatterKind;
pub use structure::Structure;

/// A stability analysis that cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum ChatterError {
    #[error("--mode '{text}': {detail}")]
    Mode { text: String, detail: String },
    #[error("the structure at the tool tip: {0}")]
    Structure(String),
    #[error("no tool mode: give at least one --mode DIRECTION:FN_HZ:ZETA:K_N_PER_M (e.g. feed:922:0.011:1.34e6)")]
    NoModes,
    #[error("{name} = {value}: must be {requirement}")]
    Parameter {
        name: &'static str,
        value: String,
        requirement: &'static str,
    },
}

impl From<crate::model::tool_mode::ToolModeError> for ChatterError {
    fn from(e: crate::model::tool_mode::ToolModeError) -> Self {
        ChatterError::Mode {
            text: e.text,
            detail: e.detail,
        }
    }
}

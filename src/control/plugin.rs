//! A controller in a shared library (`--controller plugin:PATH.so`) implementing the C
//! interface of `include/millsim_controller.h`.

use super::{ControlError, Controller, ControllerContext};
use std::path::Path;

pub fn load_plugin(
    path: &Path,
    _context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    Err(ControlError::Failed {
        controller: format!("plugin:{}", path.display()),
        message: "plug-in controllers are not built yet".into(),
    })
}

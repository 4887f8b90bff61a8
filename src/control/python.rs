//! A controller written in Python: an object with `reset(robot)` and `update(m)` the loop
//! calls once per control period (docs/controllers.md).

use super::{ControlError, Controller, ControllerContext};

pub fn load_class(
    module: &str,
    class: &str,
    _context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    Err(ControlError::Failed {
        controller: format!("python:{module}:{class}"),
        message: "Python controllers are not built yet".into(),
    })
}

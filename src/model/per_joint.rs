//! Small per-joint values shared by the scenario's sections and the code that builds the
//! plant: a value written once for all joints or once per joint, and an elastic joint.

use super::ModelError;
use serde::{Deserialize, Serialize};

/// A per-joint (or per-link) value written once for all joints or once per joint.
#[derive(Deserialize, Serialize, Debug, Clone, PartialEq)]
#[serde(untagged)]
pub enum PerJoint {
    One(f64),
    Each(Vec<f64>),
}

impl PerJoint {
    /// The `n` values; `key` and `origin` name them in the error of a wrong count.
    pub fn values(&self, key: &str, n: usize, origin: &str) -> Result<Vec<f64>, ModelError> {
        match self {
            PerJoint::One(v) => Ok(vec![*v; n]),
            PerJoint::Each(values) if values.len() == n => Ok(values.clone()),
            PerJoint::Each(values) => Err(ModelError::BadValue {
                path: origin.to_string(),
                key: key.to_string(),
                value: format!("{} values", values.len()),
                reason: format!("needs one value for all joints or one per joint ({n})"),
            }),
        }
    }
}

/// A joint made elastic in the plant: motor and link coupled by a torsional spring and
/// damper (the gear), the motor driven by the actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticJoint {
    /// k, N*m/rad.
    pub stiffness_nm_per_rad: f64,
    /// c of the spring, N*m*s/rad.
    pub damping_nms_per_rad: f64,
}

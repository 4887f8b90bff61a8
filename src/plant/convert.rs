//! Conversions from the adapters' plain Python results (dicts of floats and lists) to
//! nalgebra types, with the shape checked and a named error on mismatch.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix6xX, Quaternion, Translation3, UnitQuaternion, Vector3,
};
use pyo3::conversion::FromPyObjectOwned;
use pyo3::prelude::*;

use super::{Evaluation, PlantError};

/// `obj[key]` extracted as `T`.
pub(super) fn field<'py, T>(obj: &Bound<'py, PyAny>, key: &str) -> Result<T, PlantError>
where
    T: FromPyObjectOwned<'py>,
{
    let value = obj.get_item(key).map_err(|e| PlantError::Output {
        key: key.to_owned(),
        detail: format!("missing ({e})"),
    })?;
    value.extract::<T>().map_err(|e| PlantError::Output {
        key: key.to_owned(),
        detail: Into::<PyErr>::into(e).to_string(),
    })
}

fn shape_error(key: &str, expected: String, got: String) -> PlantError {
    PlantError::Output {
        key: key.to_owned(),
        detail: format!("expected {expected}, got {got}"),
    }
}

pub(super) fn vector(
    obj: &Bound<'_, PyAny>,
    key: &str,
    len: usize,
) -> Result<DVector<f64>, PlantError> {
    let values: Vec<f64> = field(obj, key)?;
    if values.len() != len {
        return Err(shape_error(
            key,
            format!("{len} entries"),
            values.len().to_string(),
        ));
    }
    Ok(DVector::from_vec(values))
}

pub(super) fn vector3(obj: &Bound<'_, PyAny>, key: &str) -> Result<Vector3<f64>, PlantError> {
    let [x, y, z]: [f64; 3] = field(obj, key)?;
    Ok(Vector3::new(x, y, z))
}

/// A row-major nested list as a rows x cols matrix.
pub(super) fn matrix(
    obj: &Bound<'_, PyAny>,
    key: &str,
    rows: usize,
    cols: usize,
) -> Result<DMatrix<f64>, PlantError> {
    let values: Vec<Vec<f64>> = field(obj, key)?;
    if values.len() != rows || values.iter().any(|row| row.len() != cols) {
        let got_cols = values.first().map_or(0, Vec::len);
        return Err(shape_error(
            key,
            format!("{rows} x {cols}"),
            format!("{} x {got_cols}", values.len()),
        ));
    }
    Ok(DMatrix::from_fn(rows, cols, |i, j| values[i][j]))
}

/// Poses from parallel lists of positions and (w, x, y, z) quaternions.
pub(super) fn poses(
    obj: &Bound<'_, PyAny>,
    pos_key: &str,
    quat_key: &str,
    count: usize,
) -> Result<Vec<Isometry3<f64>>, PlantError> {
    let positions: Vec<[f64; 3]> = field(obj, pos_key)?;
    let quats: Vec<[f64; 4]> = field(obj, quat_key)?;
    if positions.len() != count {
        return Err(shape_error(
            pos_key,
            format!("{count} bodies"),
            positions.len().to_string(),
        ));
    }
    if quats.len() != count {
        return Err(shape_error(
            quat_key,
            format!("{count} bodies"),
            quats.len().to_string(),
        ));
    }
    Ok(positions
        .iter()
        .zip(&quats)
        .map(|(p, q)| isometry(*p, *q))
        .collect())
}

/// A pose from a position and a MuJoCo (w, x, y, z) quaternion.
pub(super) fn isometry(p: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), rotation)
}

/// The evaluation dict shared by `millsim_plant.evaluate` and `pinocchio_ref.evaluate_urdf`.
pub(super) fn evaluation(
    obj: &Bound<'_, PyAny>,
    nv: usize,
    nbody: usize,
) -> Result<Evaluation, PlantError> {
    let jacobian = matrix(obj, "jacobian", 6, nv)?;
    Ok(Evaluation {
        qfrc_inverse: vector(obj, "qfrc_inverse", nv)?,
        mass_matrix: matrix(obj, "mass_matrix", nv, nv)?,
        bias: vector(obj, "bias", nv)?,
        gravity: vector(obj, "gravity", nv)?,
        world_from_body: poses(obj, "body_pos", "body_quat", nbody)?,
        point_world: vector3(obj, "point_world")?,
        jacobian: Matrix6xX::from_fn(nv, |i, j| jacobian[(i, j)]),
        wrench_qfrc: vector(obj, "wrench_qfrc", nv)?,
    })
}

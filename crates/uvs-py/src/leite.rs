//! `uvs._core` bindings of `uvs_core::leite` and `uvs_core::camera` (Leite–Lizarralde §1.2–1.4).

use crate::convert::{arg, core_err, to_py_matrix, to_py_vector, Real, Vector};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use uvs_core::camera::{self, OpticalAxis};
use uvs_core::leite;

/// Parses the camera convention: "+z" (the seed's) or "-z" (camera looking down).
pub fn optical_axis(value: &str) -> PyResult<OpticalAxis> {
    match value {
        "+z" => Ok(OpticalAxis::PlusZ),
        "-z" => Ok(OpticalAxis::MinusZ),
        other => Err(PyValueError::new_err(format!(
            "optical_axis: expected '+z' or '-z', got {other:?}"
        ))),
    }
}

#[pyfunction]
fn leite_a_perp<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::l)] l: Vector<3>,
    #[pyo3(from_py_with = arg::beta)] beta: Real,
    #[pyo3(from_py_with = arg::f_alpha)] f_alpha: Real,
    #[pyo3(from_py_with = arg::phi)] phi: Real,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let l = l.0;
    let v = leite::a_perp(&l, beta.0, f_alpha.0, phi.0).map_err(core_err)?;
    Ok(to_py_vector(py, &v))
}

#[pyfunction]
fn leite_a_z<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::l)] l: Vector<3>,
    #[pyo3(from_py_with = arg::beta)] beta: Real,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let l = l.0;
    Ok(to_py_vector(py, &leite::a_z(&l, beta.0).map_err(core_err)?))
}

#[pyfunction]
#[pyo3(signature = (theta, a_perp, optical_axis="+z"))]
fn leite_j_perp<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::a_perp)] a_perp: Vector<6>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let m = leite::j_perp(&theta.0, &a_perp.0, axis).map_err(core_err)?;
    Ok(to_py_matrix(py, &m))
}

#[pyfunction]
#[pyo3(signature = (theta, a_z, optical_axis="+z"))]
fn leite_j_z<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::a_z)] a_z: Vector<3>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let m = leite::j_z(&theta.0, &a_z.0, axis).map_err(core_err)?;
    Ok(to_py_matrix(py, &m))
}

#[pyfunction]
#[pyo3(signature = (theta, u, optical_axis="+z"))]
fn leite_y_perp<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::u)] u: Vector<4>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let m = leite::y_perp(&theta.0, &u.0, axis).map_err(core_err)?;
    Ok(to_py_matrix(py, &m))
}

#[pyfunction]
#[pyo3(signature = (theta, u, optical_axis="+z"))]
fn leite_y_z<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::u)] u: Vector<4>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let m = leite::y_z(&theta.0, &u.0, axis).map_err(core_err)?;
    Ok(to_py_matrix(py, &m))
}

#[pyfunction]
#[pyo3(signature = (theta, p_v, u, optical_axis="+z"))]
fn leite_y_bar_perp<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::p_v)] p_v: Vector<3>,
    #[pyo3(from_py_with = arg::u)] u: Vector<4>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let th = theta.0;
    let pv = p_v.0;
    let u = u.0;
    Ok(to_py_matrix(
        py,
        &leite::y_bar_perp(&th, &pv, &u, axis).map_err(core_err)?,
    ))
}

#[pyfunction]
#[pyo3(signature = (theta, p_v, u, o_c, optical_axis="+z"))]
fn leite_y_bar_z<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::p_v)] p_v: Vector<3>,
    #[pyo3(from_py_with = arg::u)] u: Vector<4>,
    #[pyo3(from_py_with = arg::o_c)] o_c: Vector<2>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let th = theta.0;
    let pv = p_v.0;
    let u = u.0;
    let oc = o_c.0;
    Ok(to_py_matrix(
        py,
        &leite::y_bar_z(&th, &pv, &u, &oc, axis).map_err(core_err)?,
    ))
}

#[pyfunction]
#[pyo3(signature = (theta, p_v, a_perp, a_z, o_c, optical_axis="+z"))]
fn leite_image_jacobian<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
    #[pyo3(from_py_with = arg::p_v)] p_v: Vector<3>,
    #[pyo3(from_py_with = arg::a_perp)] a_perp: Vector<6>,
    #[pyo3(from_py_with = arg::a_z)] a_z: Vector<3>,
    #[pyo3(from_py_with = arg::o_c)] o_c: Vector<2>,
    optical_axis: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let axis = self::optical_axis(optical_axis)?;
    let m = leite::image_jacobian(&theta.0, &p_v.0, &a_perp.0, &a_z.0, &o_c.0, axis)
        .map_err(core_err)?;
    Ok(to_py_matrix(py, &m))
}

#[pyfunction]
fn leite_depth_to_area_beta(
    #[pyo3(from_py_with = arg::f_alpha)] f_alpha: Real,
    #[pyo3(from_py_with = arg::side)] side: Real,
) -> PyResult<f64> {
    camera::depth_to_area_beta(f_alpha.0, side.0).map_err(core_err)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(leite_a_perp, m)?)?;
    m.add_function(wrap_pyfunction!(leite_a_z, m)?)?;
    m.add_function(wrap_pyfunction!(leite_j_perp, m)?)?;
    m.add_function(wrap_pyfunction!(leite_j_z, m)?)?;
    m.add_function(wrap_pyfunction!(leite_y_perp, m)?)?;
    m.add_function(wrap_pyfunction!(leite_y_z, m)?)?;
    m.add_function(wrap_pyfunction!(leite_y_bar_perp, m)?)?;
    m.add_function(wrap_pyfunction!(leite_y_bar_z, m)?)?;
    m.add_function(wrap_pyfunction!(leite_image_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(leite_depth_to_area_beta, m)?)?;
    Ok(())
}

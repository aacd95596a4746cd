//! `uvs._core` bindings of `uvs_core::gen3` (Leite–Lizarralde §1.1).

use crate::convert::{arg, core_err, to_py_matrix, to_py_vector, Vector};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use uvs_core::gen3::{self, Links};

/// Pose (4×4) of the target frame from Table 2 for θ1…θ7.
#[pyfunction]
fn gen3_fk_dh<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::q7)] q7: Vector<7>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pose = gen3::fk_dh(&q7.0.into()).map_err(core_err)?;
    Ok(to_py_matrix(py, &pose.to_homogeneous()))
}

/// `[p_x, p_y, p_z, φ]` of the reduced model, theta = [θ1, θ2, θ4, θ6].
#[pyfunction]
fn gen3_fk<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let th = theta.0;
    Ok(to_py_vector(
        py,
        &gen3::fk(&Links::SEED, &th).map_err(core_err)?,
    ))
}

/// The 4×4 Jacobian of `gen3_fk`.
#[pyfunction]
fn gen3_jacobian<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let th = theta.0;
    Ok(to_py_matrix(
        py,
        &gen3::jacobian(&Links::SEED, &th).map_err(core_err)?,
    ))
}

/// Expands theta = [θ1, θ2, θ4, θ6] to θ1…θ7 with the locked joints.
#[pyfunction]
fn gen3_expand<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: Vector<4>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let th = theta.0;
    Ok(PyArray1::from_slice(py, &gen3::expand(&th)))
}

/// The URDF angles of the reduced Gen3 from the seed's `[θ1, θ2, θ4, θ6]` (the one sign map).
#[pyfunction]
fn gen3_seed_to_urdf(#[pyo3(from_py_with = arg::theta)] theta: Vector<4>) -> [f64; 4] {
    uvs_core::gen3::seed_to_urdf(&theta.0.into())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GEN3_FIXED_JOINTS", gen3::FIXED_JOINTS.to_vec())?;
    let l = Links::SEED;
    m.add("GEN3_LINKS", vec![l.l1, l.l2, l.l3, l.l4])?;
    m.add_function(wrap_pyfunction!(gen3_fk_dh, m)?)?;
    m.add_function(wrap_pyfunction!(gen3_fk, m)?)?;
    m.add_function(wrap_pyfunction!(gen3_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(gen3_expand, m)?)?;
    m.add_function(wrap_pyfunction!(gen3_seed_to_urdf, m)?)?;
    Ok(())
}

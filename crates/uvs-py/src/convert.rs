//! Conversion and validation between Python objects and fixed-size Rust values.
//!
//! Every function names the argument in its error, and every error is a `ValueError`.

use nalgebra::{SMatrix, SVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyList, PyString, PyTuple};
use uvs_core::UvsError;

/// Maps a core error to a Python `ValueError` (the message names the argument).
pub fn core_err(err: UvsError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

/// Reads `obj` as a float64 array: NumPy arrays of any real dtype, lists, tuples and scalars.
/// Strings, booleans, complex and object arrays are refused with a `ValueError` naming `name`.
pub fn f64_array<'py>(
    name: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(arr) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
        return Ok(arr);
    }
    let bad = || PyValueError::new_err(format!("{name}: expected an array of real numbers"));
    if obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance_of::<PyBool>()
    {
        return Err(bad());
    }
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|_| bad())?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f") {
        return Err(bad());
    }
    let arr = arr.call_method1("astype", ("float64",))?;
    let arr = arr.cast_into::<PyArrayDyn<f64>>().map_err(|_| bad())?;
    Ok(arr.readonly())
}

fn check_all_finite(name: &str, values: impl Iterator<Item = f64>) -> PyResult<()> {
    for v in values {
        if !v.is_finite() {
            return Err(PyValueError::new_err(format!(
                "{name}: contains a non-finite value"
            )));
        }
    }
    Ok(())
}

/// A finite vector of exactly `N` numbers (shape `(N,)`).
pub fn vector<const N: usize>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<SVector<f64, N>> {
    // Fast path for a list or tuple of exactly N Python floats (no NumPy round trip); anything
    // else, including ints and wrong lengths, takes the general path and its error messages.
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        if let Ok(v) = obj.extract::<[f64; N]>() {
            check_all_finite(name, v.iter().copied())?;
            return Ok(SVector::<f64, N>::from(v));
        }
    }
    let arr = f64_array(name, obj)?;
    let view = arr.as_array();
    if view.ndim() != 1 || view.len() != N {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({N},), got {:?}",
            view.shape()
        )));
    }
    check_all_finite(name, view.iter().copied())?;
    Ok(SVector::<f64, N>::from_iterator(view.iter().copied()))
}

/// A finite vector of any length (shape `(n,)`).
pub fn dvector(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let arr = f64_array(name, obj)?;
    let view = arr.as_array();
    if view.ndim() != 1 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a 1-D array, got shape {:?}",
            view.shape()
        )));
    }
    check_all_finite(name, view.iter().copied())?;
    Ok(view.iter().copied().collect())
}

/// A finite matrix of exactly `R x C` numbers.
pub fn matrix<const R: usize, const C: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyResult<SMatrix<f64, R, C>> {
    let arr = f64_array(name, obj)?;
    let view = arr.as_array();
    if view.shape() != [R, C] {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({R}, {C}), got {:?}",
            view.shape()
        )));
    }
    check_all_finite(name, view.iter().copied())?;
    Ok(SMatrix::<f64, R, C>::from_fn(|i, j| view[[i, j]]))
}

/// A finite scalar.
pub fn scalar(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    let arr = f64_array(name, obj)?;
    let view = arr.as_array();
    if view.len() != 1 || view.ndim() > 1 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a real number, got shape {:?}",
            view.shape()
        )));
    }
    let v = view.iter().copied().next().unwrap_or(f64::NAN);
    check_all_finite(name, std::iter::once(v))?;
    Ok(v)
}

/// A NumPy (N,) array from a fixed-size vector.
pub fn to_py_vector<'py, const N: usize>(
    py: Python<'py>,
    v: &SVector<f64, N>,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A NumPy (R, C) array from a fixed-size matrix.
pub fn to_py_matrix<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A NumPy (r, c) array from a row-major slice.
pub fn to_py_dmatrix<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: &[f64],
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows, cols), |(i, j)| data[i * cols + j]).into_pyarray(py)
}

/// A finite vector of exactly `n ≤ N` numbers into fixed storage (no allocation for lists,
/// tuples and float64 arrays): the joint-state arguments of the 1 kHz calls.
pub fn fixed_vector<const N: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
    n: usize,
) -> PyResult<[f64; N]> {
    let mut out = [0.0; N];
    let wrong =
        |got: String| PyValueError::new_err(format!("{name}: expected shape ({n},), got {got}"));
    if n > N {
        return Err(PyValueError::new_err(format!(
            "{name}: at most {N} entries"
        )));
    }
    if let Ok(arr) = obj.extract::<numpy::PyReadonlyArray1<'_, f64>>() {
        let v = arr.as_array();
        if v.len() != n {
            return Err(wrong(format!("({},)", v.len())));
        }
        for (o, x) in out.iter_mut().zip(v.iter()) {
            *o = *x;
        }
    } else if (obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>())
        && obj.len().is_ok_and(|l| l == n)
        && obj
            .try_iter()
            .map(|it| {
                it.zip(out.iter_mut())
                    .all(|(x, o)| x.and_then(|x| x.extract::<f64>()).map(|x| *o = x).is_ok())
            })
            .unwrap_or(false)
    {
    } else {
        let arr = f64_array(name, obj)?;
        let v = arr.as_array();
        if v.ndim() != 1 || v.len() != n {
            return Err(wrong(format!("{:?}", v.shape())));
        }
        for (o, x) in out.iter_mut().zip(v.iter()) {
            *o = *x;
        }
    }
    check_all_finite(name, out[..n].iter().copied())?;
    Ok(out)
}

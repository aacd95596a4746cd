//! Bindings of the Wang & Liu kernels (`uvs_core::wang_liu`) as flat `wl_*` functions of
//! `uvs._core`. Conversion and validation only; errors are `ValueError`s naming the argument.

use nalgebra::{Matrix2x4, Vector2, Vector3, Vector4};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uvs_core::wang_liu::{self as wl, Dims, JointVector, PointJacobian, QMatrix, Theta};

use crate::convert::{
    core_err, dvector, f64_array, matrix, scalar, to_py_dmatrix, to_py_matrix, to_py_vector, vector,
};

fn theta_arg(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Theta> {
    vector::<11>(name, obj)
}

/// A finite (k, C) array as k fixed vectors, 1 ≤ k ≤ 8.
fn points<const C: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyResult<Vec<nalgebra::SVector<f64, C>>> {
    let arr = f64_array(name, obj)?;
    let v = arr.as_array();
    if v.ndim() != 2 || v.shape()[1] != C || v.shape()[0] == 0 || v.shape()[0] > wl::K_MAX {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (k, {C}) with 1 <= k <= {}, got {:?}",
            wl::K_MAX,
            v.shape()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: contains a non-finite value"
        )));
    }
    Ok((0..v.shape()[0])
        .map(|i| nalgebra::SVector::<f64, C>::from_fn(|c, _| v[[i, c]]))
        .collect())
}

/// A finite (k, 3, n) array of point Jacobians, 1 ≤ n ≤ 7.
fn jacobians(
    name: &str,
    obj: &Bound<'_, PyAny>,
    k: usize,
) -> PyResult<(Vec<PointJacobian>, usize)> {
    let arr = f64_array(name, obj)?;
    let v = arr.as_array();
    if v.ndim() != 3
        || v.shape()[0] != k
        || v.shape()[1] != 3
        || v.shape()[2] == 0
        || v.shape()[2] > wl::N_MAX
    {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({k}, 3, n) with 1 <= n <= {}, got {:?}",
            wl::N_MAX,
            v.shape()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: contains a non-finite value"
        )));
    }
    let n = v.shape()[2];
    let js = (0..k)
        .map(|i| PointJacobian::from_fn(|r, c| if c < n { v[[i, r, c]] } else { 0.0 }))
        .collect();
    Ok((js, n))
}

fn same_k(name: &str, got: usize, k: usize) -> PyResult<()> {
    if got != k {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {k} points, got {got}"
        )));
    }
    Ok(())
}

fn joint_vec(name: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<JointVector> {
    let v = dvector(name, obj)?;
    if v.len() != n {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({n},), got ({},)",
            v.len()
        )));
    }
    let mut out = JointVector::zeros();
    out.as_mut_slice()[..n].copy_from_slice(&v);
    Ok(out)
}

fn q_block<'py>(
    py: Python<'py>,
    q: &QMatrix,
    rows: usize,
    cols: usize,
) -> Bound<'py, PyArray2<f64>> {
    let data: Vec<f64> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| q[(r, c)]))
        .collect();
    to_py_dmatrix(py, rows, cols, &data)
}

fn pinv_of(q: &QMatrix, dims: Dims) -> PyResult<wl::Pinv> {
    let mut p = wl::Pinv::new();
    p.factor(q, dims, &wl::PinvConfig::default())
        .map_err(core_err)?;
    Ok(p)
}

/// Wang & Liu §II: θ (11,) from M (3, 4) (m34 dropped; normalise first).
#[pyfunction]
fn wl_theta_from_m<'py>(
    py: Python<'py>,
    m: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(to_py_vector(
        py,
        &wl::theta_from_m(&matrix::<3, 4>("m", m)?),
    ))
}

/// Wang & Liu §II: M (3, 4) from θ and m34.
#[pyfunction]
fn wl_m_from_theta<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Ok(to_py_matrix(
        py,
        &wl::m_from_theta(&theta_arg("theta", theta)?, scalar("m34", m34)?),
    ))
}

/// Property 1: M rescaled to the given m34.
#[pyfunction]
fn wl_normalize_m<'py>(
    py: Python<'py>,
    m: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let out = wl::normalize_m(&matrix::<3, 4>("m", m)?, scalar("m34", m34)?).map_err(core_err)?;
    Ok(to_py_matrix(py, &out))
}

/// Wang & Liu eq. (3): depth m3ᵀx.
#[pyfunction]
fn wl_depth(
    theta: &Bound<'_, PyAny>,
    m34: &Bound<'_, PyAny>,
    x: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    Ok(wl::depth(
        &theta_arg("theta", theta)?,
        scalar("m34", m34)?,
        &vector::<3>("x", x)?,
    ))
}

/// Wang & Liu eq. (2): projection y = P x / c_z.
#[pyfunction]
fn wl_project<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let y = wl::project(
        &theta_arg("theta", theta)?,
        scalar("m34", m34)?,
        &vector::<3>("x", x)?,
    )
    .map_err(core_err)?;
    Ok(to_py_vector(py, &y))
}

/// Wang & Liu eq. (5): A (2, 4).
#[pyfunction]
fn wl_interaction_matrix<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a: Matrix2x4<f64> = wl::interaction_matrix(
        &theta_arg("theta", theta)?,
        scalar("m34", m34)?,
        &vector::<2>("y", y)?,
    );
    Ok(to_py_matrix(py, &a))
}

/// Wang & Liu eq. (6): Q (2k, n) from y (k, 2) and jacobians (k, 3, n).
#[pyfunction]
fn wl_combined_q<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    jacobians: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let th = theta_arg("theta", theta)?;
    let m34 = scalar("m34", m34)?;
    let ys = points::<2>("y", y)?;
    let (js, n) = self::jacobians("jacobians", jacobians, ys.len())?;
    let dims = Dims::new(ys.len(), n).map_err(core_err)?;
    let mut q = QMatrix::zeros();
    wl::combined_matrix_q(&th, m34, &ys, &js, dims, &mut q).map_err(core_err)?;
    Ok(q_block(py, &q, dims.rows(), n))
}

/// Wang & Liu eq. (8): D(ρ, y) (2, 11).
#[pyfunction]
fn wl_regressor_d<'py>(
    py: Python<'py>,
    rho: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rho: Vector4<f64> = vector::<4>("rho", rho)?;
    Ok(to_py_matrix(
        py,
        &wl::regressor_d(&rho, &vector::<2>("y", y)?),
    ))
}

/// Wang & Liu eqs. (15)–(16): the (damped) Moore–Penrose pseudo-inverse of q (r, n), r even.
#[pyfunction]
fn wl_pinv<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let arr = f64_array("q", q)?;
    let v = arr.as_array();
    if v.ndim() != 2
        || v.shape()[0] % 2 != 0
        || v.shape()[0] == 0
        || v.shape()[0] > wl::R_MAX
        || v.shape()[1] == 0
        || v.shape()[1] > wl::N_MAX
    {
        return Err(PyValueError::new_err(format!(
            "q: expected shape (2k, n) with k <= 8, n <= 7, got {:?}",
            v.shape()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err("q: contains a non-finite value"));
    }
    let (r, n) = (v.shape()[0], v.shape()[1]);
    let dims = Dims::new(r / 2, n).map_err(core_err)?;
    let qm = QMatrix::from_fn(|i, j| if i < r && j < n { v[[i, j]] } else { 0.0 });
    let p = pinv_of(&qm, dims)?.matrix(&qm);
    let data: Vec<f64> = (0..n)
        .flat_map(|a| (0..r).map(move |b| p[(a, b)]))
        .collect();
    Ok(to_py_dmatrix(py, n, r, &data))
}

/// Wang & Liu eqs. (11)–(17): nominal references. Returns a dict with `dy` (k,2), `ydot_r`
/// (k,2), `s_y` (k,2), `depth_hat` (k,), `h_hat` (2k,), `qdot_r` (n,), `s_q` (n,).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_nominal_references<'py>(
    py: Python<'py>,
    theta_hat: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    jacobians: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    y_dot: &Bound<'py, PyAny>,
    y_d: &Bound<'py, PyAny>,
    yd_dot: &Bound<'py, PyAny>,
    qdot: &Bound<'py, PyAny>,
    lambda_: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let th = theta_arg("theta_hat", theta_hat)?;
    let m34 = scalar("m34", m34)?;
    let xs = points::<3>("x", x)?;
    let k = xs.len();
    let (js, n) = self::jacobians("jacobians", jacobians, k)?;
    let ys = points::<2>("y", y)?;
    same_k("y", ys.len(), k)?;
    let yv = points::<2>("y_dot", y_dot)?;
    same_k("y_dot", yv.len(), k)?;
    let yd = points::<2>("y_d", y_d)?;
    same_k("y_d", yd.len(), k)?;
    let ydv = points::<2>("yd_dot", yd_dot)?;
    same_k("yd_dot", ydv.len(), k)?;
    let qd = joint_vec("qdot", qdot, n)?;
    let lam = scalar("lambda_", lambda_)?;
    let dims = Dims::new(k, n).map_err(core_err)?;
    // The composition WangLiu::step itself uses (uvs_core::wang_liu::nominal_references).
    let inp = wl::StepInput {
        x: &xs,
        jacobians: &js,
        y: &ys,
        y_dot: &yv,
        qdot: &qd.as_slice()[..n],
        y_d: &yd,
        yd_dot: &ydv,
        qdot_null: None,
    };
    let mut r = wl::NominalReferences::new();
    wl::nominal_references(
        &th,
        m34,
        lam,
        &inp,
        dims,
        &wl::PinvConfig::default(),
        &mut r,
    )
    .map_err(core_err)?;
    let flat =
        |v: &[Vector2<f64>]| -> Vec<f64> { v[..k].iter().flat_map(|p| [p.x, p.y]).collect() };
    let (dy, yr, sy) = (flat(&r.dy), flat(&r.ydot_r), flat(&r.s_y));
    let dz = r.depth_hat[..k].to_vec();
    let (hh, qr, sq) = (r.h_hat, r.qdot_r, r.s_q);
    let out = PyDict::new(py);
    out.set_item("dy", to_py_dmatrix(py, k, 2, &dy))?;
    out.set_item("ydot_r", to_py_dmatrix(py, k, 2, &yr))?;
    out.set_item("s_y", to_py_dmatrix(py, k, 2, &sy))?;
    out.set_item("depth_hat", Array1::from(dz).into_pyarray(py))?;
    out.set_item("h_hat", PyArray1::from_slice(py, &hh.as_slice()[..2 * k]))?;
    out.set_item("qdot_r", PyArray1::from_slice(py, &qr.as_slice()[..n]))?;
    out.set_item("s_q", PyArray1::from_slice(py, &sq.as_slice()[..n]))?;
    Ok(out)
}

/// Wang & Liu eq. (20): bracket regressor G (2k, 11) with velocities w (k, 2).
#[pyfunction]
fn wl_bracket_regressor<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    jacobians: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    w: &Bound<'py, PyAny>,
    qdot: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xs = points::<3>("x", x)?;
    let k = xs.len();
    let (js, n) = self::jacobians("jacobians", jacobians, k)?;
    let ys = points::<2>("y", y)?;
    same_k("y", ys.len(), k)?;
    let ws = points::<2>("w", w)?;
    same_k("w", ws.len(), k)?;
    let qd = joint_vec("qdot", qdot, n)?;
    let dims = Dims::new(k, n).map_err(core_err)?;
    let mut g = wl::StackedRegressor::zeros();
    wl::stacked_bracket_regressor(&xs, &js, &ys, &ws, &qd, dims, &mut g).map_err(core_err)?;
    let data: Vec<f64> = (0..2 * k)
        .flat_map(|r| (0..11).map(move |c| g[(r, c)]))
        .collect();
    Ok(to_py_dmatrix(py, 2 * k, 11, &data))
}

/// Wang & Liu eq. (21): Y (11, 2k) = −Gᵀ Π K3 with Q̂ from θ̂ and velocities w (k, 2)
/// (w = ẏ_r with true depths, or w = ẏ with estimated depths).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_regressor_y<'py>(
    py: Python<'py>,
    theta_hat: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    jacobians: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    w: &Bound<'py, PyAny>,
    qdot: &Bound<'py, PyAny>,
    k3: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let th = theta_arg("theta_hat", theta_hat)?;
    let m34 = scalar("m34", m34)?;
    let xs = points::<3>("x", x)?;
    let k = xs.len();
    let (js, n) = self::jacobians("jacobians", jacobians, k)?;
    let ys = points::<2>("y", y)?;
    same_k("y", ys.len(), k)?;
    let ws = points::<2>("w", w)?;
    same_k("w", ws.len(), k)?;
    let qd = joint_vec("qdot", qdot, n)?;
    let alpha = scalar("k3", k3)?;
    let dims = Dims::new(k, n).map_err(core_err)?;
    let mut q = QMatrix::zeros();
    wl::combined_matrix_q(&th, m34, &ys, &js, dims, &mut q).map_err(core_err)?;
    let p = pinv_of(&q, dims)?;
    let pi = p.projector(&q);
    let mut g = wl::StackedRegressor::zeros();
    wl::stacked_bracket_regressor(&xs, &js, &ys, &ws, &qd, dims, &mut g).map_err(core_err)?;
    let ym = wl::regressor_y(&g, &pi, alpha, dims);
    let data: Vec<f64> = (0..11)
        .flat_map(|r| (0..2 * k).map(move |c| ym[(r, c)]))
        .collect();
    Ok(to_py_dmatrix(py, 11, 2 * k, &data))
}

/// Wang & Liu eq. (22): L (n, 11) = −K3 Q̂ᵀ S with Q̂ from θ̂, s_y (k, 2).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_regressor_l<'py>(
    py: Python<'py>,
    theta_hat: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    jacobians: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    s_y: &Bound<'py, PyAny>,
    k3: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let th = theta_arg("theta_hat", theta_hat)?;
    let m34 = scalar("m34", m34)?;
    let xs = points::<3>("x", x)?;
    let k = xs.len();
    let (js, n) = self::jacobians("jacobians", jacobians, k)?;
    let ys = points::<2>("y", y)?;
    same_k("y", ys.len(), k)?;
    let ss = points::<2>("s_y", s_y)?;
    same_k("s_y", ss.len(), k)?;
    let alpha = scalar("k3", k3)?;
    let dims = Dims::new(k, n).map_err(core_err)?;
    let mut q = QMatrix::zeros();
    wl::combined_matrix_q(&th, m34, &ys, &js, dims, &mut q).map_err(core_err)?;
    let l = wl::regressor_l(&q, alpha, &xs, &ss, dims).map_err(core_err)?;
    let data: Vec<f64> = (0..n)
        .flat_map(|r| (0..11).map(move |c| l[(r, c)]))
        .collect();
    Ok(to_py_dmatrix(py, n, 11, &data))
}

/// Wang & Liu eq. (31): W(x, y) (2, 11).
#[pyfunction]
fn wl_regressor_w<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xv: Vector3<f64> = vector::<3>("x", x)?;
    let yv: Vector2<f64> = vector::<2>("y", y)?;
    Ok(to_py_matrix(py, &wl::regressor_w(&xv, &yv)))
}

/// Wang & Liu eq. (28): e = ĉz y − P̂ x (2,).
#[pyfunction]
fn wl_projection_error<'py>(
    py: Python<'py>,
    theta_hat: &Bound<'py, PyAny>,
    m34: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let e = wl::projection_error(
        &theta_arg("theta_hat", theta_hat)?,
        scalar("m34", m34)?,
        &vector::<3>("x", x)?,
        &vector::<2>("y", y)?,
    );
    Ok(to_py_vector(py, &e))
}

/// The potential's parameters; `gamma_name` is the caller's name of γ (`gamma` in the potential
/// functions, `gamma_u` in the controller, where `gamma` is Γ).
fn potential_params(
    eta: &Bound<'_, PyAny>,
    gamma: &Bound<'_, PyAny>,
    gamma_name: &str,
    epsilon: &Bound<'_, PyAny>,
    phi: &Bound<'_, PyAny>,
) -> PyResult<wl::PotentialParams> {
    wl::PotentialParams::new(
        scalar("eta", eta)?,
        scalar(gamma_name, gamma)?,
        scalar("epsilon", epsilon)?,
        scalar("phi", phi)?,
    )
    .map_err(core_err)
}

/// p(θ̂) = det of the left 3×3 block of M̂.
#[pyfunction]
fn wl_singularity_measure(theta: &Bound<'_, PyAny>) -> PyResult<f64> {
    Ok(wl::potential::singularity_measure(&theta_arg(
        "theta", theta,
    )?))
}

/// Wang & Liu eqs. (26)–(27): ∂U/∂θ̂ (11,).
#[pyfunction]
fn wl_potential_gradient<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    eta: &Bound<'py, PyAny>,
    gamma: &Bound<'py, PyAny>,
    epsilon: &Bound<'py, PyAny>,
    phi: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pp = potential_params(eta, gamma, "gamma", epsilon, phi)?;
    Ok(to_py_vector(
        py,
        &wl::potential::potential_gradient(&pp, &theta_arg("theta", theta)?),
    ))
}

/// U(θ̂) whose gradient is eq. (26).
#[pyfunction]
fn wl_potential_value(
    theta: &Bound<'_, PyAny>,
    eta: &Bound<'_, PyAny>,
    gamma: &Bound<'_, PyAny>,
    epsilon: &Bound<'_, PyAny>,
    phi: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let pp = potential_params(eta, gamma, "gamma", epsilon, phi)?;
    Ok(wl::potential::potential_value(
        &pp,
        &theta_arg("theta", theta)?,
    ))
}

/// Tuning aid: diagonal Γ (11,) = Σ_i ‖W_i[:, j]‖² / kappa over points x (k, 3), y (k, 2).
#[pyfunction]
fn wl_gamma_from_regressor_scale<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    kappa: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let xs = points::<3>("x", x)?;
    let ys = points_k::<2>("y", y, xs.len())?;
    let g = wl::gamma_from_regressor_scale(&xs, &ys, scalar("kappa", kappa)?).map_err(core_err)?;
    Ok(to_py_vector(py, &g))
}

/// Registers the `wl_*` functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(wl_theta_from_m, m)?)?;
    m.add_function(wrap_pyfunction!(wl_m_from_theta, m)?)?;
    m.add_function(wrap_pyfunction!(wl_normalize_m, m)?)?;
    m.add_function(wrap_pyfunction!(wl_depth, m)?)?;
    m.add_function(wrap_pyfunction!(wl_project, m)?)?;
    m.add_function(wrap_pyfunction!(wl_interaction_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(wl_combined_q, m)?)?;
    m.add_function(wrap_pyfunction!(wl_regressor_d, m)?)?;
    m.add_function(wrap_pyfunction!(wl_pinv, m)?)?;
    m.add_function(wrap_pyfunction!(wl_nominal_references, m)?)?;
    m.add_function(wrap_pyfunction!(wl_bracket_regressor, m)?)?;
    m.add_function(wrap_pyfunction!(wl_regressor_y, m)?)?;
    m.add_function(wrap_pyfunction!(wl_regressor_l, m)?)?;
    m.add_function(wrap_pyfunction!(wl_regressor_w, m)?)?;
    m.add_function(wrap_pyfunction!(wl_projection_error, m)?)?;
    m.add_function(wrap_pyfunction!(wl_singularity_measure, m)?)?;
    m.add_function(wrap_pyfunction!(wl_potential_gradient, m)?)?;
    m.add_function(wrap_pyfunction!(wl_potential_value, m)?)?;
    m.add_function(wrap_pyfunction!(wl_gamma_from_regressor_scale, m)?)?;
    m.add_class::<PyWangLiu>()?;
    m.add_class::<PyImageVelocityEstimator>()?;
    Ok(())
}

fn theta_diag(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Theta> {
    let arr = f64_array(name, obj)?;
    let v = arr.as_array();
    if v.len() == 1 && v.ndim() <= 1 {
        let s = v.iter().copied().next().unwrap_or(f64::NAN);
        if !s.is_finite() {
            return Err(PyValueError::new_err(format!(
                "{name}: contains a non-finite value"
            )));
        }
        return Ok(Theta::repeat(s));
    }
    vector::<11>(name, obj)
}

fn points_k<const C: usize>(
    name: &str,
    obj: &Bound<'_, PyAny>,
    k: usize,
) -> PyResult<Vec<nalgebra::SVector<f64, C>>> {
    let p = points::<C>(name, obj)?;
    same_k(name, p.len(), k)?;
    Ok(p)
}

/// (positions, velocities) as two (k, 2) arrays.
type PointsPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn py_points<'py>(py: Python<'py>, v: &[Vector2<f64>]) -> Bound<'py, PyArray2<f64>> {
    let data: Vec<f64> = v.iter().flat_map(|p| [p[0], p[1]]).collect();
    to_py_dmatrix(py, v.len(), 2, &data)
}

/// The Wang & Liu kinematic/vision controller (`uvs_core::wang_liu::WangLiu`): one `step` per
/// control period, then `torque(F φ̂)` gives eq. (34).
#[pyclass(name = "WangLiuKinematics", module = "uvs._core")]
pub struct PyWangLiu {
    inner: wl::WangLiu,
    k: usize,
    n: usize,
}

#[pymethods]
impl PyWangLiu {
    #[new]
    #[pyo3(signature = (k, n, m34, theta0, lambda_, k1, k2, k3, gamma, b1, b2, eta, gamma_u, epsilon, phi, qddot_r_tau=0.005, law="implementable", damping_band=1e-3, singular_tol=1e-7))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        k: usize,
        n: usize,
        m34: &Bound<'_, PyAny>,
        theta0: &Bound<'_, PyAny>,
        lambda_: &Bound<'_, PyAny>,
        k1: &Bound<'_, PyAny>,
        k2: &Bound<'_, PyAny>,
        k3: &Bound<'_, PyAny>,
        gamma: &Bound<'_, PyAny>,
        b1: &Bound<'_, PyAny>,
        b2: &Bound<'_, PyAny>,
        eta: &Bound<'_, PyAny>,
        gamma_u: &Bound<'_, PyAny>,
        epsilon: &Bound<'_, PyAny>,
        phi: &Bound<'_, PyAny>,
        qddot_r_tau: f64,
        law: &str,
        damping_band: f64,
        singular_tol: f64,
    ) -> PyResult<Self> {
        let dims = Dims::new(k, n).map_err(core_err)?;
        let k1v = {
            let arr = f64_array("k1", k1)?;
            let v = arr.as_array();
            if v.len() == 1 && v.ndim() <= 1 {
                JointVector::repeat(v.iter().copied().next().unwrap_or(f64::NAN))
            } else {
                joint_vec("k1", k1, n)?
            }
        };
        let b1a = f64_array("b1", b1)?;
        let b1v = b1a.as_array();
        let b1v = match (b1v.ndim(), b1v.len()) {
            (0, 1) | (1, 1) => Vector2::repeat(b1v.iter().copied().next().unwrap_or(f64::NAN)),
            (1, 2) => Vector2::new(b1v[0], b1v[1]),
            _ => {
                return Err(PyValueError::new_err(
                    "b1: expected a scalar or shape (2,) (B1 is 2x2 diagonal)",
                ))
            }
        };
        let law = match law {
            "implementable" => wl::AdaptiveLaw::Implementable,
            "printed" => wl::AdaptiveLaw::Printed,
            _ => {
                return Err(PyValueError::new_err(
                    "law: expected 'implementable' or 'printed'",
                ))
            }
        };
        let model = wl::WangLiuModel {
            dims,
            m34: scalar("m34", m34)?,
            gains: wl::WangLiuGains {
                lambda: scalar("lambda_", lambda_)?,
                k1: k1v,
                k2: scalar("k2", k2)?,
                k3: scalar("k3", k3)?,
                gamma: theta_diag("gamma", gamma)?,
                b1: b1v,
                b2: theta_diag("b2", b2)?,
            },
            potential: potential_params(eta, gamma_u, "gamma_u", epsilon, phi)?,
            pinv: wl::PinvConfig {
                damping_band,
                singular_tol,
            },
            qddot_r_tau,
            law,
        };
        let inner = wl::WangLiu::new(model, theta_arg("theta0", theta0)?).map_err(core_err)?;
        Ok(Self { inner, k, n })
    }

    /// One control period: eqs. (11)–(17), (26), (28), (32), image part of (34); integrates θ̂.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        x: &Bound<'_, PyAny>,
        jacobians: &Bound<'_, PyAny>,
        y: &Bound<'_, PyAny>,
        y_dot: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        y_d: &Bound<'_, PyAny>,
        yd_dot: &Bound<'_, PyAny>,
        dt: f64,
    ) -> PyResult<()> {
        let k = self.k;
        let xs = points_k::<3>("x", x, k)?;
        let (js, n) = self::jacobians("jacobians", jacobians, k)?;
        if n != self.n {
            return Err(PyValueError::new_err(format!(
                "jacobians: expected n = {}, got {n}",
                self.n
            )));
        }
        let ys = points_k::<2>("y", y, k)?;
        let yv = points_k::<2>("y_dot", y_dot, k)?;
        let yd = points_k::<2>("y_d", y_d, k)?;
        let ydv = points_k::<2>("yd_dot", yd_dot, k)?;
        let qd = joint_vec("qdot", qdot, self.n)?;
        let inp = wl::StepInput {
            x: &xs,
            jacobians: &js,
            y: &ys,
            y_dot: &yv,
            qdot: &qd.as_slice()[..self.n],
            y_d: &yd,
            yd_dot: &ydv,
            qdot_null: None,
        };
        self.inner.step(&inp, dt).map_err(core_err)
    }

    /// Eq. (34): τ = f_phi + image torque, with f_phi = F(q, q̇, q̇_r, q̈_r) φ̂.
    fn torque<'py>(
        &self,
        py: Python<'py>,
        f_phi: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let f = joint_vec("f_phi", f_phi, self.n)?;
        let mut tau = vec![0.0; self.n];
        self.inner
            .torque(&f.as_slice()[..self.n], &mut tau)
            .map_err(core_err)?;
        Ok(PyArray1::from_slice(py, &tau))
    }

    /// Overwrites θ̂ (resets the q̈_r filter).
    fn set_theta_hat(&mut self, theta: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner
            .set_theta_hat(theta_arg("theta", theta)?)
            .map_err(core_err)
    }

    #[getter]
    fn theta_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py_vector(py, self.inner.theta_hat())
    }
    #[getter]
    fn theta_rate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py_vector(py, self.inner.theta_rate())
    }
    #[getter]
    fn qdot_r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.qdot_r())
    }
    #[getter]
    fn qddot_r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.qddot_r())
    }
    #[getter]
    fn s_q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.s_q())
    }
    #[getter]
    fn image_torque<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.image_torque())
    }
    #[getter]
    fn h_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.h_hat())
    }
    #[getter]
    fn depths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.depths())
    }
    #[getter]
    fn projection_errors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        py_points(py, self.inner.projection_errors())
    }
    #[getter]
    fn image_errors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        py_points(py, self.inner.image_errors())
    }
    /// (p(θ̂), ‖∂U/∂θ̂‖) of the last step.
    #[getter]
    fn potential_state(&self) -> (f64, f64) {
        self.inner.potential_state()
    }
    /// (σ_min/σ_max of Q̂, damping μ²) of the last step.
    #[getter]
    fn pinv_state(&self) -> (f64, f64) {
        self.inner.pinv_state()
    }
}

/// Alpha–beta–gamma image-velocity estimator (`uvs_core::wang_liu::ImageVelocityEstimator`).
#[pyclass(name = "ImageVelocityEstimator", module = "uvs._core")]
pub struct PyImageVelocityEstimator {
    inner: wl::ImageVelocityEstimator,
    k: usize,
}

#[pymethods]
impl PyImageVelocityEstimator {
    #[new]
    #[pyo3(signature = (k, xi=0.6, max_gap=0.25, max_extrapolation=0.25))]
    fn new(k: usize, xi: f64, max_gap: f64, max_extrapolation: f64) -> PyResult<Self> {
        if !(xi > 0.0 && xi < 1.0) {
            return Err(PyValueError::new_err("xi: expected 0 < xi < 1"));
        }
        let cfg = wl::AlphaBetaConfig::fading_memory(xi, max_gap, max_extrapolation);
        Ok(Self {
            inner: wl::ImageVelocityEstimator::new(cfg, k).map_err(core_err)?,
            k,
        })
    }

    /// A frame of all k points (shape (k, 2)) captured at time t (s).
    fn update(&mut self, t: f64, y: &Bound<'_, PyAny>) -> PyResult<()> {
        let ys = points_k::<2>("y", y, self.k)?;
        self.inner.update(t, &ys).map_err(core_err)
    }

    /// (positions (k, 2), velocities (k, 2)) extrapolated to time t.
    fn estimate<'py>(&self, py: Python<'py>, t: f64) -> PyResult<PointsPair<'py>> {
        let mut y = vec![Vector2::zeros(); self.k];
        let mut v = vec![Vector2::zeros(); self.k];
        self.inner.estimate(t, &mut y, &mut v).map_err(core_err)?;
        Ok((py_points(py, &y), py_points(py, &v)))
    }
}

//! Bindings of the Wang & Liu kernels (`uvs_core::wang_liu`) as flat `wl_*` functions of
//! `uvs._core`, and the classes `WangLiuKinematics` and `ImageVelocityEstimator`. Conversion
//! and validation only (the argument types of `crate::convert`); bad input is a `ValueError`
//! naming the argument, a controller step that cannot continue a `ControllerError`.

use nalgebra::Vector2;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uvs_core::wang_liu::{self as wl, Dims, JointVector, QMatrix};

use crate::convert::{
    arg, arg_error, controller_err, core_err, to_py_block, to_py_matrix, to_py_points,
    to_py_vector, FloatVec, Jacobians, Matrix, Points, Positive, Real, ScalarOr, Table, Vector,
};

/// θ: the 11 entries of M other than m34.
type ThetaArg = Vector<11>;

/// A joint-space vector of exactly `n` entries in the fixed storage of the kernels.
fn joint_vector(name: &str, v: &FloatVec, n: usize) -> PyResult<JointVector> {
    let v = v.with_len(name, n)?;
    let mut out = JointVector::zeros();
    out.as_mut_slice()[..n].copy_from_slice(v);
    Ok(out)
}

/// The sizes of a call with `k` points and the Jacobians' `n` joints.
fn dims(k: usize, jacobians: &Jacobians) -> PyResult<Dims> {
    Dims::new(k, jacobians.dof()).map_err(core_err)
}

/// Wang & Liu §II: θ (11,) from M (3, 4) (m34 dropped; normalise first).
#[pyfunction]
fn wl_theta_from_m<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::m)] m: Matrix<3, 4>,
) -> Bound<'py, PyArray1<f64>> {
    to_py_vector(py, &wl::theta_from_m(&m.0))
}

/// Wang & Liu §II: M (3, 4) from θ and m34.
#[pyfunction]
fn wl_m_from_theta<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
) -> Bound<'py, PyArray2<f64>> {
    to_py_matrix(py, &wl::m_from_theta(&theta.0, m34.0))
}

/// Property 1: M rescaled to the given m34.
#[pyfunction]
fn wl_normalize_m<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::m)] m: Matrix<3, 4>,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let out = wl::normalize_m(&m.0, m34.0).map_err(core_err)?;
    Ok(to_py_matrix(py, &out))
}

/// Wang & Liu eq. (3): depth m3ᵀx.
#[pyfunction]
fn wl_depth(
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Vector<3>,
) -> f64 {
    wl::depth(&theta.0, m34.0, &x.0)
}

/// Wang & Liu eq. (2): projection y = P x / c_z.
#[pyfunction]
fn wl_project<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Vector<3>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let y = wl::project(&theta.0, m34.0, &x.0).map_err(core_err)?;
    Ok(to_py_vector(py, &y))
}

/// Wang & Liu eq. (5): A (2, 4).
#[pyfunction]
fn wl_interaction_matrix<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::y)] y: Vector<2>,
) -> Bound<'py, PyArray2<f64>> {
    to_py_matrix(py, &wl::interaction_matrix(&theta.0, m34.0, &y.0))
}

/// Wang & Liu eq. (6): Q (2k, n) from y (k, 2) and jacobians (k, 3, n).
#[pyfunction]
fn wl_combined_q<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let k = y.len();
    let dims = dims(k, &jacobians)?;
    let js = jacobians.with_len("jacobians", k)?;
    let mut q = QMatrix::zeros();
    wl::combined_matrix_q(&theta.0, m34.0, y.as_slice(), js, dims, &mut q).map_err(core_err)?;
    Ok(to_py_block(py, &q, dims.rows(), dims.n()))
}

/// Wang & Liu eq. (8): D(ρ, y) (2, 11).
#[pyfunction]
fn wl_regressor_d<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::rho)] rho: Vector<4>,
    #[pyo3(from_py_with = arg::y)] y: Vector<2>,
) -> Bound<'py, PyArray2<f64>> {
    to_py_matrix(py, &wl::regressor_d(&rho.0, &y.0))
}

/// Wang & Liu eqs. (15)–(16): the (damped) Moore–Penrose pseudo-inverse of q (r, n), r even.
#[pyfunction]
fn wl_pinv<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::q)] q: Table,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (r, n) = (q.rows, q.cols);
    if r % 2 != 0 || r == 0 || r > wl::R_MAX || n == 0 || n > wl::N_MAX {
        return Err(arg_error(
            "q",
            format!(
                "expected shape (2k, n) with k <= {}, n <= {}, got ({r}, {n})",
                wl::K_MAX,
                wl::N_MAX
            ),
        ));
    }
    let dims = Dims::new(r / 2, n).map_err(core_err)?;
    let qm = QMatrix::from_fn(|i, j| {
        if i < r && j < n {
            q.data[i * n + j]
        } else {
            0.0
        }
    });
    let p = wl::pseudo_inverse(&qm, dims, &wl::PinvConfig::default()).map_err(core_err)?;
    Ok(to_py_block(py, &p, n, r))
}

/// Wang & Liu eqs. (11)–(17): nominal references. Returns a dict with `dy` (k,2), `ydot_r`
/// (k,2), `s_y` (k,2), `depth_hat` (k,), `h_hat` (2k,), `qdot_r` (n,), `s_q` (n,).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_nominal_references<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta_hat)] theta_hat: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Points<3>,
    #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::y_dot)] y_dot: Points<2>,
    #[pyo3(from_py_with = arg::y_d)] y_d: Points<2>,
    #[pyo3(from_py_with = arg::yd_dot)] yd_dot: Points<2>,
    #[pyo3(from_py_with = arg::qdot)] qdot: FloatVec,
    #[pyo3(from_py_with = arg::lambda_)] lambda_: Real,
) -> PyResult<Bound<'py, PyDict>> {
    let k = x.len();
    let dims = dims(k, &jacobians)?;
    let n = dims.n();
    // The composition WangLiu::step itself uses (uvs_core::wang_liu::nominal_references).
    let inp = wl::StepInput {
        x: x.as_slice(),
        jacobians: jacobians.with_len("jacobians", k)?,
        y: y.with_len("y", k)?,
        y_dot: y_dot.with_len("y_dot", k)?,
        qdot: qdot.with_len("qdot", n)?,
        y_d: y_d.with_len("y_d", k)?,
        yd_dot: yd_dot.with_len("yd_dot", k)?,
        qdot_null: None,
    };
    let mut r = wl::NominalReferences::new();
    wl::nominal_references(
        &theta_hat.0,
        m34.0,
        lambda_.0,
        &inp,
        dims,
        &wl::PinvConfig::default(),
        &mut r,
    )
    .map_err(core_err)?;
    let out = PyDict::new(py);
    out.set_item("dy", to_py_points(py, &r.dy[..k]))?;
    out.set_item("ydot_r", to_py_points(py, &r.ydot_r[..k]))?;
    out.set_item("s_y", to_py_points(py, &r.s_y[..k]))?;
    out.set_item(
        "depth_hat",
        Array1::from(r.depth_hat[..k].to_vec()).into_pyarray(py),
    )?;
    out.set_item(
        "h_hat",
        PyArray1::from_slice(py, &r.h_hat.as_slice()[..2 * k]),
    )?;
    out.set_item(
        "qdot_r",
        PyArray1::from_slice(py, &r.qdot_r.as_slice()[..n]),
    )?;
    out.set_item("s_q", PyArray1::from_slice(py, &r.s_q.as_slice()[..n]))?;
    Ok(out)
}

/// Wang & Liu eq. (20): bracket regressor G (2k, 11) with velocities w (k, 2).
#[pyfunction]
fn wl_bracket_regressor<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::x)] x: Points<3>,
    #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::w)] w: Points<2>,
    #[pyo3(from_py_with = arg::qdot)] qdot: FloatVec,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let k = x.len();
    let dims = dims(k, &jacobians)?;
    let mut g = wl::StackedRegressor::zeros();
    wl::stacked_bracket_regressor(
        x.as_slice(),
        jacobians.with_len("jacobians", k)?,
        y.with_len("y", k)?,
        w.with_len("w", k)?,
        &joint_vector("qdot", &qdot, dims.n())?,
        dims,
        &mut g,
    )
    .map_err(core_err)?;
    Ok(to_py_block(py, &g, dims.rows(), wl::N_THETA))
}

/// Wang & Liu eq. (21): Y (11, 2k) = −Gᵀ Π K3 with Q̂ from θ̂ and velocities w (k, 2)
/// (w = ẏ_r with true depths, or w = ẏ with estimated depths).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_regressor_y<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta_hat)] theta_hat: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Points<3>,
    #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::w)] w: Points<2>,
    #[pyo3(from_py_with = arg::qdot)] qdot: FloatVec,
    #[pyo3(from_py_with = arg::k3)] k3: Real,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let k = x.len();
    let dims = dims(k, &jacobians)?;
    let ym = wl::regressor_y_at(
        &theta_hat.0,
        m34.0,
        x.as_slice(),
        jacobians.with_len("jacobians", k)?,
        y.with_len("y", k)?,
        w.with_len("w", k)?,
        &joint_vector("qdot", &qdot, dims.n())?,
        k3.0,
        dims,
        &wl::PinvConfig::default(),
    )
    .map_err(core_err)?;
    Ok(to_py_block(py, &ym, wl::N_THETA, dims.rows()))
}

/// Wang & Liu eq. (22): L (n, 11) = −K3 Q̂ᵀ S with Q̂ from θ̂, s_y (k, 2).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn wl_regressor_l<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta_hat)] theta_hat: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Points<3>,
    #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::s_y)] s_y: Points<2>,
    #[pyo3(from_py_with = arg::k3)] k3: Real,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let k = x.len();
    let dims = dims(k, &jacobians)?;
    let l = wl::regressor_l_at(
        &theta_hat.0,
        m34.0,
        x.as_slice(),
        jacobians.with_len("jacobians", k)?,
        y.with_len("y", k)?,
        s_y.with_len("s_y", k)?,
        k3.0,
        dims,
    )
    .map_err(core_err)?;
    Ok(to_py_block(py, &l, dims.n(), wl::N_THETA))
}

/// Wang & Liu eq. (31): W(x, y) (2, 11).
#[pyfunction]
fn wl_regressor_w<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::x)] x: Vector<3>,
    #[pyo3(from_py_with = arg::y)] y: Vector<2>,
) -> Bound<'py, PyArray2<f64>> {
    to_py_matrix(py, &wl::regressor_w(&x.0, &y.0))
}

/// Wang & Liu eq. (28): e = ĉz y − P̂ x (2,).
#[pyfunction]
fn wl_projection_error<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta_hat)] theta_hat: ThetaArg,
    #[pyo3(from_py_with = arg::m34)] m34: Real,
    #[pyo3(from_py_with = arg::x)] x: Vector<3>,
    #[pyo3(from_py_with = arg::y)] y: Vector<2>,
) -> Bound<'py, PyArray1<f64>> {
    to_py_vector(py, &wl::projection_error(&theta_hat.0, m34.0, &x.0, &y.0))
}

/// p(θ̂) = det of the left 3×3 block of M̂.
#[pyfunction]
fn wl_singularity_measure(#[pyo3(from_py_with = arg::theta)] theta: ThetaArg) -> f64 {
    wl::potential::singularity_measure(&theta.0)
}

/// The potential's parameters (eqs. (26)–(27)).
fn potential(eta: Real, gamma: Real, epsilon: Real, phi: Real) -> PyResult<wl::PotentialParams> {
    wl::PotentialParams::new(eta.0, gamma.0, epsilon.0, phi.0).map_err(core_err)
}

/// Wang & Liu eqs. (26)–(27): ∂U/∂θ̂ (11,).
#[pyfunction]
fn wl_potential_gradient<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::eta)] eta: Real,
    #[pyo3(from_py_with = arg::gamma)] gamma: Real,
    #[pyo3(from_py_with = arg::epsilon)] epsilon: Real,
    #[pyo3(from_py_with = arg::phi)] phi: Real,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pp = potential(eta, gamma, epsilon, phi)?;
    Ok(to_py_vector(
        py,
        &wl::potential::potential_gradient(&pp, &theta.0),
    ))
}

/// U(θ̂) whose gradient is eq. (26).
#[pyfunction]
fn wl_potential_value(
    #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    #[pyo3(from_py_with = arg::eta)] eta: Real,
    #[pyo3(from_py_with = arg::gamma)] gamma: Real,
    #[pyo3(from_py_with = arg::epsilon)] epsilon: Real,
    #[pyo3(from_py_with = arg::phi)] phi: Real,
) -> PyResult<f64> {
    let pp = potential(eta, gamma, epsilon, phi)?;
    Ok(wl::potential::potential_value(&pp, &theta.0))
}

/// Tuning aid: diagonal Γ (11,) = Σ_i ‖W_i[:, j]‖² / kappa over points x (k, 3), y (k, 2).
#[pyfunction]
fn wl_gamma_from_regressor_scale<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::x)] x: Points<3>,
    #[pyo3(from_py_with = arg::y)] y: Points<2>,
    #[pyo3(from_py_with = arg::kappa)] kappa: Real,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let g = wl::gamma_from_regressor_scale(x.as_slice(), y.with_len("y", x.len())?, kappa.0)
        .map_err(core_err)?;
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

/// (positions, velocities) as two (k, 2) arrays.
type PointsPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// The Wang & Liu kinematic/vision controller (`uvs_core::wang_liu::WangLiu`): one `step` per
/// control period, then `torque(F φ̂)` gives eq. (34).
#[pyclass(name = "WangLiuKinematics", module = "uvs._core")]
pub struct PyWangLiu {
    inner: wl::WangLiu,
    k: usize,
    n: usize,
}

fn adaptive_law(law: &str) -> PyResult<wl::AdaptiveLaw> {
    match law {
        "implementable" => Ok(wl::AdaptiveLaw::Implementable),
        "printed" => Ok(wl::AdaptiveLaw::Printed),
        _ => Err(PyValueError::new_err(
            "law: expected 'implementable' or 'printed'",
        )),
    }
}

#[pymethods]
impl PyWangLiu {
    #[new]
    #[pyo3(signature = (k, n, m34, theta0, lambda_, k1, k2, k3, gamma, b1, b2, eta, gamma_u, epsilon, phi, qddot_r_tau=0.005, law="implementable", damping_band=1e-3, singular_tol=1e-7))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        k: usize,
        n: usize,
        #[pyo3(from_py_with = arg::m34)] m34: Real,
        #[pyo3(from_py_with = arg::theta0)] theta0: ThetaArg,
        #[pyo3(from_py_with = arg::lambda_)] lambda_: Real,
        #[pyo3(from_py_with = arg::k1)] k1: ScalarOr<FloatVec>,
        #[pyo3(from_py_with = arg::k2)] k2: Real,
        #[pyo3(from_py_with = arg::k3)] k3: Real,
        #[pyo3(from_py_with = arg::gamma)] gamma: ScalarOr<ThetaArg>,
        #[pyo3(from_py_with = arg::b1)] b1: ScalarOr<Vector<2>>,
        #[pyo3(from_py_with = arg::b2)] b2: ScalarOr<ThetaArg>,
        #[pyo3(from_py_with = arg::eta)] eta: Real,
        #[pyo3(from_py_with = arg::gamma_u)] gamma_u: Real,
        #[pyo3(from_py_with = arg::epsilon)] epsilon: Real,
        #[pyo3(from_py_with = arg::phi)] phi: Real,
        qddot_r_tau: f64,
        law: &str,
        damping_band: f64,
        singular_tol: f64,
    ) -> PyResult<Self> {
        let dims = Dims::new(k, n).map_err(core_err)?;
        let k1 = match &k1 {
            ScalarOr::Scalar(s) => JointVector::repeat(*s),
            ScalarOr::Values(v) => joint_vector("k1", v, n)?,
        };
        let model = wl::WangLiuModel {
            dims,
            m34: m34.0,
            gains: wl::WangLiuGains {
                lambda: lambda_.0,
                k1,
                k2: k2.0,
                k3: k3.0,
                gamma: gamma.diagonal(),
                b1: b1.diagonal(),
                b2: b2.diagonal(),
            },
            // the potential's γ is `gamma_u` here (`gamma` is Γ)
            potential: potential(eta, gamma_u, epsilon, phi)?,
            pinv: wl::PinvConfig {
                damping_band,
                singular_tol,
            },
            qddot_r_tau,
            law: adaptive_law(law)?,
        };
        let inner = wl::WangLiu::new(model, theta0.0).map_err(core_err)?;
        Ok(Self { inner, k, n })
    }

    /// One control period: eqs. (11)–(17), (26), (28), (32), image part of (34); integrates θ̂.
    /// Bad arguments raise `ValueError`; a period the law cannot compute (a point estimated
    /// behind the camera, a singular Q̂, a diverging θ̂) raises `ControllerError`.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        #[pyo3(from_py_with = arg::x)] x: Points<3>,
        #[pyo3(from_py_with = arg::jacobians)] jacobians: Jacobians,
        #[pyo3(from_py_with = arg::y)] y: Points<2>,
        #[pyo3(from_py_with = arg::y_dot)] y_dot: Points<2>,
        #[pyo3(from_py_with = arg::qdot)] qdot: FloatVec,
        #[pyo3(from_py_with = arg::y_d)] y_d: Points<2>,
        #[pyo3(from_py_with = arg::yd_dot)] yd_dot: Points<2>,
        #[pyo3(from_py_with = arg::dt)] dt: Positive,
    ) -> PyResult<()> {
        let k = self.k;
        if jacobians.dof() != self.n {
            return Err(arg_error(
                "jacobians",
                format!("expected n = {}, got {}", self.n, jacobians.dof()),
            ));
        }
        let inp = wl::StepInput {
            x: x.with_len("x", k)?,
            jacobians: jacobians.with_len("jacobians", k)?,
            y: y.with_len("y", k)?,
            y_dot: y_dot.with_len("y_dot", k)?,
            qdot: qdot.with_len("qdot", self.n)?,
            y_d: y_d.with_len("y_d", k)?,
            yd_dot: yd_dot.with_len("yd_dot", k)?,
            qdot_null: None,
        };
        self.inner.step(&inp, dt.0).map_err(controller_err)
    }

    /// Eq. (34): τ = f_phi + image torque, with f_phi = F(q, q̇, q̇_r, q̈_r) φ̂.
    fn torque<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::f_phi)] f_phi: FloatVec,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let f = f_phi.with_len("f_phi", self.n)?;
        let mut tau = [0.0; wl::N_MAX];
        self.inner
            .torque(f, &mut tau[..self.n])
            .map_err(controller_err)?;
        Ok(PyArray1::from_slice(py, &tau[..self.n]))
    }

    /// Overwrites θ̂ (resets the q̈_r filter).
    fn set_theta_hat(
        &mut self,
        #[pyo3(from_py_with = arg::theta)] theta: ThetaArg,
    ) -> PyResult<()> {
        self.inner.set_theta_hat(theta.0).map_err(core_err)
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
        to_py_points(py, self.inner.projection_errors())
    }
    #[getter]
    fn image_errors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py_points(py, self.inner.image_errors())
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
    /// `start`: `"rest"` (v̂ = â = 0 at the first sample, the default) or `"differences"`
    /// (finite differences of the first samples) — `uvs_core::wang_liu::TrackerStart`.
    #[pyo3(signature = (k, xi=0.6, max_gap=0.25, max_extrapolation=0.25, start="rest"))]
    fn new(k: usize, xi: f64, max_gap: f64, max_extrapolation: f64, start: &str) -> PyResult<Self> {
        if !(xi > 0.0 && xi < 1.0) {
            return Err(PyValueError::new_err("xi: expected 0 < xi < 1"));
        }
        let start = match start {
            "rest" => wl::TrackerStart::Rest,
            "differences" => wl::TrackerStart::Differences,
            _ => {
                return Err(PyValueError::new_err(
                    "start: expected \"rest\" or \"differences\"",
                ))
            }
        };
        let cfg = wl::AlphaBetaConfig {
            start,
            ..wl::AlphaBetaConfig::fading_memory(xi, max_gap, max_extrapolation)
        };
        Ok(Self {
            inner: wl::ImageVelocityEstimator::new(cfg, k).map_err(core_err)?,
            k,
        })
    }

    /// A frame of all k points (shape (k, 2)) captured at time t (s).
    fn update(&mut self, t: f64, #[pyo3(from_py_with = arg::y)] y: Points<2>) -> PyResult<()> {
        let ys = y.with_len("y", self.k)?;
        self.inner.update(t, ys).map_err(core_err)
    }

    /// (positions (k, 2), velocities (k, 2)) extrapolated to time t.
    fn estimate<'py>(&self, py: Python<'py>, t: f64) -> PyResult<PointsPair<'py>> {
        let mut y = [Vector2::zeros(); wl::K_MAX];
        let mut v = [Vector2::zeros(); wl::K_MAX];
        let k = self.k;
        self.inner
            .estimate(t, &mut y[..k], &mut v[..k])
            .map_err(core_err)?;
        Ok((to_py_points(py, &y[..k]), to_py_points(py, &v[..k])))
    }
}

//! `uvs._core` bindings of `uvs_core::identify`: batch identification of the base parameters,
//! exciting trajectories and their runs on the Rust plant. Conversion and validation only.

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uvs_core::identify::{
    self as id, BaseParameters, ExcitationBounds, ExcitationOptions, FourierTrajectory, Friction,
    IdentifyOptions, JointLog, TrackingGains, Weighting,
};

use crate::convert::{
    arg, arg_error, core_err, run_err, to_py_dmatrix, ArgError, Convert, FloatVec, NonNegative,
    Positive, Table,
};
use crate::dynamics::RobotModel;
use crate::sim::ScenarioArg;

/// A joint log of a robot with `n` joints: `t` (rows,), `q`, `dq`, `tau` (rows, n).
fn joint_log(n: usize, t: FloatVec, q: Table, dq: Table, tau: Table) -> PyResult<JointLog> {
    let (q, dq, tau) = (
        q.with_cols("q", n)?,
        dq.with_cols("dq", n)?,
        tau.with_cols("tau", n)?,
    );
    for (name, r) in [("q", q.rows), ("dq", dq.rows), ("tau", tau.rows)] {
        if r != t.len() {
            return Err(arg_error(
                name,
                format!("{r} rows, but t has {} samples", t.len()),
            ));
        }
    }
    Ok(JointLog {
        dof: n,
        t: t.as_slice().to_vec(),
        q: q.data,
        dq: dq.data,
        tau: tau.data,
    })
}

/// The weighting of the least squares: `"per-joint"`, `"uniform"` or per-joint sigmas.
struct WeightingArg(Weighting);

impl<'py> Convert<'py> for WeightingArg {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        if let Ok(s) = obj.extract::<String>() {
            return match s.as_str() {
                "per-joint" => Ok(WeightingArg(Weighting::PerJoint)),
                "uniform" => Ok(WeightingArg(Weighting::Uniform)),
                _ => Err(ArgError::Msg(
                    "expected \"per-joint\", \"uniform\" or per-joint sigmas".into(),
                )),
            };
        }
        Ok(WeightingArg(Weighting::Sigma(
            FloatVec::convert(obj)?.as_slice().to_vec(),
        )))
    }
}

fn friction(s: &str) -> PyResult<Friction> {
    Friction::parse(s).map_err(core_err)
}

#[allow(clippy::too_many_arguments)]
fn options(
    friction_s: &str,
    cutoff_hz: Option<f64>,
    stride: usize,
    holdout: f64,
    weighting: Weighting,
    ridge: f64,
    base_samples: usize,
    seed: u64,
) -> PyResult<IdentifyOptions> {
    let cutoff_hz = cutoff_hz
        .map(|c| Positive::new("cutoff_hz", c).map(|c| c.0))
        .transpose()?;
    Ok(IdentifyOptions {
        friction: friction(friction_s)?,
        cutoff_hz,
        stride,
        holdout,
        weighting,
        ridge,
        base_samples,
        seed,
    })
}

fn base_dict<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, base: &BaseParameters) -> PyResult<()> {
    let r = base.rank();
    d.set_item("rank", r)?;
    d.set_item("friction", base.friction.name())?;
    d.set_item("names", base.names())?;
    d.set_item(
        "standard_names",
        id::base::standard_names(base.dof, base.friction),
    )?;
    d.set_item("independent", base.independent.clone())?;
    d.set_item("dependent", base.dependent.clone())?;
    d.set_item(
        "projection",
        to_py_dmatrix(py, r, base.n_standard, &base.projection_matrix()),
    )?;
    Ok(())
}

/// Batch identification of the base parameters from a log (see `uvs.identify`). Returns a
/// dict of the estimate and its diagnostics.
#[pyfunction]
#[pyo3(signature = (robot, t, q, dq, tau, friction="viscous", cutoff_hz=None, stride=1,
    holdout=0.0, weighting=None, ridge=0.0, base_samples=400, seed=1))]
#[allow(clippy::too_many_arguments)]
fn identify_log<'py>(
    py: Python<'py>,
    robot: &RobotModel,
    #[pyo3(from_py_with = arg::t)] t: FloatVec,
    #[pyo3(from_py_with = arg::q)] q: Table,
    #[pyo3(from_py_with = arg::dq)] dq: Table,
    #[pyo3(from_py_with = arg::tau)] tau: Table,
    friction: &str,
    cutoff_hz: Option<f64>,
    stride: usize,
    holdout: f64,
    #[pyo3(from_py_with = arg::weighting)] weighting: Option<WeightingArg>,
    ridge: f64,
    base_samples: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = robot.model();
    let log = joint_log(model.dof(), t, q, dq, tau)?;
    let w = weighting.map_or(Weighting::PerJoint, |w| w.0);
    let opts = options(
        friction,
        cutoff_hz,
        stride,
        holdout,
        w,
        ridge,
        base_samples,
        seed,
    )?;
    let res = py
        .detach(|| id::identify(model, &log, &opts))
        .map_err(core_err)?;
    let d = PyDict::new(py);
    base_dict(py, &d, &res.base)?;
    let r = res.beta.len();
    d.set_item("beta", PyArray1::from_slice(py, &res.beta))?;
    d.set_item("std_err", PyArray1::from_slice(py, &res.std_err))?;
    d.set_item("covariance", to_py_dmatrix(py, r, r, &res.covariance))?;
    d.set_item("beta_nominal", PyArray1::from_slice(py, &res.beta_nominal))?;
    d.set_item("cond", res.cond)?;
    d.set_item("cond_scaled", res.cond_scaled)?;
    d.set_item("sigma", PyArray1::from_slice(py, &res.sigma))?;
    d.set_item("n_train", res.n_train)?;
    d.set_item("n_holdout", res.n_holdout)?;
    d.set_item("train_error", PyArray1::from_slice(py, &res.train_error))?;
    d.set_item("train_error_total", res.train_error_total)?;
    d.set_item(
        "holdout_error",
        PyArray1::from_slice(py, &res.holdout_error),
    )?;
    d.set_item("holdout_error_total", res.holdout_error_total)?;
    d.set_item("standard", PyArray1::from_slice(py, &res.standard))?;
    d.set_item("physically_consistent", res.physically_consistent.clone())?;
    Ok(d)
}

/// Torques predicted by standard parameters `params` on the held-out part of a log (the whole
/// log for `holdout=0`): (predicted (rows, n), measured (rows, n), per-joint relative error,
/// total relative error).
#[pyfunction]
#[pyo3(signature = (robot, t, q, dq, tau, params, friction="viscous", cutoff_hz=None, stride=1,
    holdout=0.0, base_samples=400, seed=1))]
#[allow(clippy::too_many_arguments)]
fn identify_predict<'py>(
    py: Python<'py>,
    robot: &RobotModel,
    #[pyo3(from_py_with = arg::t)] t: FloatVec,
    #[pyo3(from_py_with = arg::q)] q: Table,
    #[pyo3(from_py_with = arg::dq)] dq: Table,
    #[pyo3(from_py_with = arg::tau)] tau: Table,
    #[pyo3(from_py_with = arg::params)] params: FloatVec,
    friction: &str,
    cutoff_hz: Option<f64>,
    stride: usize,
    holdout: f64,
    base_samples: usize,
    seed: u64,
) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
    let model = robot.model();
    let n = model.dof();
    let log = joint_log(n, t, q, dq, tau)?;
    let opts = options(
        friction,
        cutoff_hz,
        stride,
        holdout,
        Weighting::PerJoint,
        0.0,
        base_samples,
        seed,
    )?;
    let base = id::base_parameters(model, opts.friction, opts.base_samples, opts.seed)
        .map_err(core_err)?;
    if params.len() != base.n_standard {
        return Err(arg_error(
            "params",
            format!(
                "expected length {} (10 per body then friction), got {}",
                base.n_standard,
                params.len()
            ),
        ));
    }
    let pi = params.as_slice();
    let (pred, meas, per, total) = py
        .detach(|| id::predict_standard(model, &base, &log, &opts, pi))
        .map_err(core_err)?;
    let rows = pred.len() / n;
    pyo3::types::PyTuple::new(
        py,
        [
            to_py_dmatrix(py, rows, n, &pred).into_any(),
            to_py_dmatrix(py, rows, n, &meas).into_any(),
            PyArray1::from_slice(py, &per).into_any(),
            total.into_pyobject(py)?.into_any(),
        ],
    )
}

/// The base parameters of a model: dict with rank, names, independent, dependent and the
/// projection matrix K (β = K π).
#[pyfunction]
#[pyo3(signature = (robot, friction="viscous", samples=400, seed=1))]
fn identify_base_parameters<'py>(
    py: Python<'py>,
    robot: &RobotModel,
    friction: &str,
    samples: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let f = self::friction(friction)?;
    let base = id::base_parameters(robot.model(), f, samples, seed).map_err(core_err)?;
    let d = PyDict::new(py);
    base_dict(py, &d, &base)?;
    Ok(d)
}

pub(crate) fn trajectory_dict<'py>(
    py: Python<'py>,
    tr: &FourierTrajectory,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (n, l) = (tr.dof(), tr.harmonics);
    d.set_item("period_s", tr.period_s)?;
    d.set_item("harmonics", l)?;
    d.set_item("q0", PyArray1::from_slice(py, &tr.q0))?;
    d.set_item("a", to_py_dmatrix(py, n, l, &tr.a))?;
    d.set_item("b", to_py_dmatrix(py, n, l, &tr.b))?;
    Ok(d)
}

fn trajectory(period_s: f64, q0: FloatVec, a: Table, b: Table) -> PyResult<FourierTrajectory> {
    let n = q0.len();
    if a.rows != n || a.cols == 0 {
        return Err(arg_error(
            "a",
            format!(
                "expected shape ({n}, harmonics), got ({}, {})",
                a.rows, a.cols
            ),
        ));
    }
    let l = a.cols;
    let b = b.with_cols("b", l)?;
    if b.rows != n {
        return Err(arg_error(
            "b",
            format!("expected shape ({n}, {l}), got ({}, {l})", b.rows),
        ));
    }
    FourierTrajectory::new(period_s, l, q0.as_slice(), &a.data, &b.data).map_err(core_err)
}

/// Designs an exciting Fourier trajectory for `robot` starting at rest at `q0`: dict with the
/// trajectory (period_s, harmonics, q0, a, b) and cond, cond_initial, torque_ratio.
#[pyfunction]
#[pyo3(signature = (robot, q0, period_s=10.0, harmonics=5, samples=100, iterations=300, seed=7,
    friction="viscous", margin=0.1, velocity_fraction=0.5, acceleration=3.0,
    torque_fraction=0.8))]
#[allow(clippy::too_many_arguments)]
fn identify_design_excitation<'py>(
    py: Python<'py>,
    robot: &RobotModel,
    #[pyo3(from_py_with = arg::q0)] q0: FloatVec,
    period_s: f64,
    harmonics: usize,
    samples: usize,
    iterations: usize,
    seed: u64,
    friction: &str,
    margin: f64,
    velocity_fraction: f64,
    acceleration: f64,
    torque_fraction: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = robot.model();
    let q0 = q0.with_len("q0", model.dof())?;
    let f = self::friction(friction)?;
    for (name, v) in [
        ("period_s", period_s),
        ("velocity_fraction", velocity_fraction),
        ("acceleration", acceleration),
        ("torque_fraction", torque_fraction),
    ] {
        Positive::new(name, v)?;
    }
    if harmonics == 0 {
        return Err(PyValueError::new_err("harmonics: must be at least 1"));
    }
    let opts = ExcitationOptions {
        period_s,
        harmonics,
        samples,
        iterations,
        seed,
        friction: f,
    };
    let ex = py
        .detach(|| {
            let base = id::base_parameters(model, f, 400, seed)?;
            let bounds = ExcitationBounds::from_model(
                model,
                q0,
                margin,
                velocity_fraction,
                acceleration,
                torque_fraction,
            )?;
            id::design_excitation(model, &base, q0, &bounds, &opts)
        })
        .map_err(core_err)?;
    let d = trajectory_dict(py, &ex.trajectory)?;
    d.set_item("cond", ex.cond)?;
    d.set_item("cond_initial", ex.cond_initial)?;
    d.set_item("torque_ratio", ex.torque_ratio)?;
    Ok(d)
}

/// Position, velocity and acceleration (rows, n) of a Fourier trajectory at times `t`.
#[pyfunction]
fn identify_fourier_eval<'py>(
    py: Python<'py>,
    period_s: f64,
    #[pyo3(from_py_with = arg::q0)] q0: FloatVec,
    #[pyo3(from_py_with = arg::a)] a: Table,
    #[pyo3(from_py_with = arg::b)] b: Table,
    #[pyo3(from_py_with = arg::t)] t: FloatVec,
) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
    let tr = trajectory(period_s, q0, a, b)?;
    let t = t.as_slice();
    let n = tr.dof();
    let (mut q, mut dq, mut ddq) = (
        vec![0.0; t.len() * n],
        vec![0.0; t.len() * n],
        vec![0.0; t.len() * n],
    );
    for (k, tk) in t.iter().enumerate() {
        let s = k * n..(k + 1) * n;
        tr.eval(
            *tk,
            &mut q[s.clone()],
            &mut dq[s.clone()],
            &mut ddq[s.clone()],
        );
    }
    let rows = t.len();
    pyo3::types::PyTuple::new(
        py,
        [
            to_py_dmatrix(py, rows, n, &q),
            to_py_dmatrix(py, rows, n, &dq),
            to_py_dmatrix(py, rows, n, &ddq),
        ],
    )
}

fn log_dict<'py>(py: Python<'py>, log: &JointLog) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (rows, n) = (log.rows(), log.dof);
    d.set_item("t", PyArray1::from_slice(py, &log.t))?;
    d.set_item("q", to_py_dmatrix(py, rows, n, &log.q))?;
    d.set_item("dq", to_py_dmatrix(py, rows, n, &log.dq))?;
    d.set_item("tau", to_py_dmatrix(py, rows, n, &log.tau))?;
    Ok(d)
}

/// Runs a Fourier trajectory on the Rust plant (true model `plant`, viscous `damping`) under
/// computed-torque tracking with `nominal`: logs {t, q, dq, tau}.
#[pyfunction]
#[pyo3(signature = (plant, nominal, period_s, q0, a, b, duration=20.0, dt=1e-3, damping=0.0,
    kp=100.0, kd=20.0))]
#[allow(clippy::too_many_arguments)]
fn identify_run_excitation<'py>(
    py: Python<'py>,
    plant: &RobotModel,
    nominal: &RobotModel,
    period_s: f64,
    #[pyo3(from_py_with = arg::q0)] q0: FloatVec,
    #[pyo3(from_py_with = arg::a)] a: Table,
    #[pyo3(from_py_with = arg::b)] b: Table,
    duration: f64,
    dt: f64,
    damping: f64,
    kp: f64,
    kd: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let tr = trajectory(period_s, q0, a, b)?;
    let gains = TrackingGains {
        kp: NonNegative::new("kp", kp)?.0,
        kd: NonNegative::new("kd", kd)?.0,
    };
    let damping = NonNegative::new("damping", damping)?.0;
    let (pm, nm) = (plant.model(), nominal.model());
    // a plant or tracking failure mid-run is not bad input
    let log = py
        .detach(|| id::run_on_plant(pm, nm, &tr, duration, dt, damping, gains))
        .map_err(run_err)?;
    log_dict(py, &log)
}

/// Runs a scenario on the Rust plant logging {t, q, dq, tau} every period and the
/// adaptive controller's φ̂ every `phi_every` periods ({phi_t, phi_hat}), with the plant's
/// true parameters `phi_true`.
#[pyfunction]
#[pyo3(signature = (scenario, urdf, duration=None, phi_every=100))]
fn identify_run_adaptive<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::scenario)] scenario: ScenarioArg,
    urdf: &str,
    duration: Option<f64>,
    phi_every: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let s = scenario.0;
    // the adaptive controller (or the plant) that cannot continue is a ControllerError
    let out = py
        .detach(|| id::run_adaptive(&s, urdf, duration, phi_every))
        .map_err(run_err)?;
    let d = log_dict(py, &out.joints)?;
    let w = out.phi_true.len();
    let rows = out.phi_t.len();
    d.set_item("phi_t", PyArray1::from_slice(py, &out.phi_t))?;
    if out.phi_hat.is_empty() {
        d.set_item("phi_hat", to_py_dmatrix(py, 0, w, &[]))?;
    } else {
        d.set_item("phi_hat", to_py_dmatrix(py, rows, w, &out.phi_hat))?;
    }
    d.set_item("phi_true", PyArray1::from_slice(py, &out.phi_true))?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(identify_log, m)?)?;
    m.add_function(wrap_pyfunction!(identify_predict, m)?)?;
    m.add_function(wrap_pyfunction!(identify_base_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(identify_design_excitation, m)?)?;
    m.add_function(wrap_pyfunction!(identify_fourier_eval, m)?)?;
    m.add_function(wrap_pyfunction!(identify_run_excitation, m)?)?;
    m.add_function(wrap_pyfunction!(identify_run_adaptive, m)?)?;
    Ok(())
}

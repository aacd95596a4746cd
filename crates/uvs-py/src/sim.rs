//! `uvs._core` bindings of `uvs_core::sim`: the parsed `Scenario`, the `SimController` that both
//! plants drive, the metrics accumulator both plants use, and runs on the Rust plant.
//!
//! Errors: bad arguments are `ValueError`s naming the argument (checked here, at the boundary);
//! a law that cannot produce a torque from valid arguments raises `ControllerError` (a
//! `RuntimeError`).

use crate::convert::{
    arg, arg_error, core_err, to_py_dmatrix, ArgError, Convert, Corners, FloatVec, Frame,
};
use nalgebra::Vector2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use uvs_core::control::servo::Events;
use uvs_core::control::servo::Features;
use uvs_core::sim::faults::FaultInjector;
use uvs_core::sim::metrics::{Metrics, MetricsAccumulator};
use uvs_core::sim::runner::{self, ScenarioController};
use uvs_core::sim::scenario::{Scenario, SuccessConfig};
use uvs_core::wang_liu::N_MAX;

create_exception!(
    _core,
    RunInterrupted,
    PyKeyboardInterrupt,
    "A Rust-plant run stopped by Ctrl-C: `logs` and `metrics` hold what was simulated."
);

create_exception!(
    _core,
    ControllerError,
    PyRuntimeError,
    "A control law cannot continue from valid arguments (e.g. a singular configuration)."
);

/// A scenario parsed, normalised and validated once by Rust.
#[pyclass(name = "Scenario", module = "uvs._core", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyScenario {
    pub inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// Parses a scenario from its JSON text (what `uvs.scenarios` sends).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(PyScenario {
            inner: Scenario::from_json(text).map_err(core_err)?,
        })
    }
    /// Parses a scenario from a TOML document.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Ok(PyScenario {
            inner: Scenario::from_toml(text).map_err(core_err)?,
        })
    }
    /// The normalised scenario as JSON.
    fn to_json(&self) -> PyResult<String> {
        self.inner.to_json().map_err(core_err)
    }
    /// The normalised scenario as TOML.
    fn to_toml(&self) -> PyResult<String> {
        self.inner.to_toml().map_err(core_err)
    }
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    #[getter]
    fn controller_kind(&self) -> &str {
        self.inner.controller_kind()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }
    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, controller={:?}, robot={:?})",
            self.inner.name,
            self.inner.controller_kind(),
            self.inner.robot.urdf_name()
        )
    }
}

/// A scenario argument: a `Scenario`, or its JSON text (parsed here; its errors name the
/// scenario's field).
pub struct ScenarioArg(pub Scenario);

impl<'py> Convert<'py> for ScenarioArg {
    fn convert(obj: &Bound<'py, PyAny>) -> Result<Self, ArgError> {
        if let Ok(s) = obj.cast::<PyScenario>() {
            return Ok(ScenarioArg(s.get().inner.clone()));
        }
        if let Ok(text) = obj.extract::<&str>() {
            return Ok(ScenarioArg(Scenario::from_json(text).map_err(core_err)?));
        }
        Err(ArgError::Msg(
            "expected a uvs._core.Scenario or its JSON text".into(),
        ))
    }
}

pub(crate) fn scenario_arg(obj: &Bound<'_, PyAny>) -> PyResult<Scenario> {
    use crate::convert::FromArg;
    ScenarioArg::from_arg("scenario", obj).map(|s| s.0)
}

/// The registered control laws: [(kind, summary)].
#[pyfunction]
fn sim_laws() -> Vec<(&'static str, &'static str)> {
    uvs_core::control::registry::Registry::builtin()
        .entries()
        .iter()
        .map(|e| (e.kind, e.summary))
        .collect()
}

/// One scenario's controller (see `uvs.ScenarioController`).
#[pyclass(module = "uvs._core", unsendable)]
pub struct SimController {
    inner: ScenarioController,
    dt: f64,
    success: SuccessConfig,
}

fn telemetry_dict<'py>(
    py: Python<'py>,
    sc: &mut ScenarioController,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let tau = PyArray1::from_slice(py, sc.tau());
    let names = sc.estimate_names();
    let tel = sc.telemetry();
    d.set_item("vision_ok", tel.vision_ok)?;
    d.set_item("saturated", tel.saturated)?;
    d.set_item("desired", PyArray1::from_slice(py, tel.desired()))?;
    d.set_item("estimates", PyArray1::from_slice(py, tel.estimates()))?;
    d.set_item("estimate_names", PyList::new(py, names)?)?;
    d.set_item("estimate_error", tel.estimate_error)?;
    d.set_item("lyapunov", tel.lyapunov)?;
    d.set_item("tau", tau)?;
    if let Some(p) = tel.p_hat_xy {
        d.set_item(
            "observer_error",
            PyArray1::from_slice(py, &tel.observer_error),
        )?;
        d.set_item("p_hat_xy", PyArray1::from_slice(py, &p))?;
    }
    Ok(d)
}

#[pymethods]
impl SimController {
    /// `scenario`: a `Scenario` (or its JSON text); `urdf`: the text of its URDF.
    #[new]
    fn new(
        #[pyo3(from_py_with = arg::scenario)] scenario: ScenarioArg,
        urdf: &str,
    ) -> PyResult<Self> {
        let s = scenario.0;
        let inner = ScenarioController::new(&s, urdf).map_err(core_err)?;
        Ok(SimController {
            inner,
            dt: s.dt,
            success: s.success.clone(),
        })
    }

    /// Torques (n,) for time `t`, joint state `q`, `dq` (n,) and the newest frame.
    #[pyo3(signature = (t, q, dq, frame=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
        #[pyo3(from_py_with = arg::frame)] frame: Option<Frame>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        if !t.is_finite() {
            return Err(PyValueError::new_err("t: not finite"));
        }
        let n = self.inner.dof();
        let (q, dq) = (q.with_len("q", n)?, dq.with_len("dq", n)?);
        let tau = self
            .inner
            .step(t, self.dt, q, dq, frame.as_ref().map(Frame::get))
            .map_err(|e| ControllerError::new_err(e.to_string()))?;
        Ok(PyArray1::from_slice(py, tau))
    }

    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }

    /// Number of image points the law uses (1 for Leite's centroid and area, 0 for a
    /// joint-space law).
    #[getter]
    fn points(&self) -> usize {
        self.inner.points()
    }

    /// Whether the law tracks joint positions (e.g. `joint-tracking`) rather than image features.
    #[getter]
    fn joint_space(&self) -> bool {
        self.inner.features().is_joint_space()
    }

    /// The designed joint-space trajectory of `[trajectory] kind = "excitation"` as a dict
    /// (`period_s`, `harmonics`, `q0`, `a`, `b`: the Fourier coefficients, (dof, harmonics)), or
    /// None for an image-space trajectory.
    fn joint_trajectory<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .joint_trajectory()
            .map(|tr| crate::identify::trajectory_dict(py, tr))
            .transpose()
    }

    /// Number of active joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// The active joints' names (URDF), in order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.model().joint_names().to_vec()
    }

    /// The initial joint angles (URDF convention).
    #[getter]
    fn q0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.q0())
    }

    /// The torque limits of the active joints.
    #[getter]
    fn tau_limit<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.tau_limit())
    }

    /// The marker's corners in the tip link's frame (4, 3).
    #[getter]
    fn marker_corners<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let c = self.inner.marker_corners();
        let flat: Vec<f64> = c.iter().flatten().copied().collect();
        to_py_dmatrix(py, 4, 3, &flat)
    }

    /// The camera model of the scenario: (K (3,3), R_cw (3,3), t_cw (3,), M (3,4)).
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let c = self.inner.camera();
        let k = c.k();
        let m = c.projection_matrix();
        let kk = to_py_dmatrix(py, 3, 3, k.transpose().as_slice());
        let r = to_py_dmatrix(py, 3, 3, c.r_cw.transpose().as_slice());
        let t = PyArray1::from_slice(py, c.t_cw.as_slice());
        let mm = to_py_dmatrix(py, 3, 4, m.transpose().as_slice());
        PyTuple::new(
            py,
            [kk.into_any(), r.into_any(), t.into_any(), mm.into_any()],
        )
    }

    /// The law's telemetry after the last step: vision_ok, saturated, desired, estimates (and
    /// their names), estimate_error, lyapunov, tau (and the observer for Leite).
    fn state<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        telemetry_dict(py, &mut self.inner)
    }

    /// A metrics accumulator for a run of `steps` periods of this law (its torque and joint
    /// limits, and the scenario's `[success]` criterion).
    fn metrics_accumulator(&self, steps: usize) -> PyResult<SimMetrics> {
        Ok(SimMetrics {
            inner: self
                .inner
                .metrics_accumulator(steps, &self.success)
                .map_err(core_err)?,
            features: self.inner.features(),
        })
    }

    /// Everything handled without stopping so far: {name: count} (`Events::NAMES`).
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let e = self.inner.events();
        for (k, v) in Events::NAMES.iter().zip(e.values()) {
            d.set_item(*k, v)?;
        }
        Ok(d)
    }

    /// A fresh injector of the scenario's `[[faults]]` (one per run).
    fn fault_injector(&self) -> PyResult<PyFaultInjector> {
        Ok(PyFaultInjector {
            inner: self.inner.fault_injector().map_err(core_err)?,
            n: self.inner.dof(),
        })
    }
}

/// The closed-loop metrics both plants compute (`uvs_core::sim::metrics`).
#[pyclass(module = "uvs._core", unsendable)]
pub struct SimMetrics {
    inner: MetricsAccumulator,
    features: Features,
}

/// The metrics of one run as a dict (the keys of `sim_run`, `SimMetrics.summary`, the batch).
/// The tracking metrics are `None` for a run aborted before its last 20 %; the event counts are
/// flat keys `events.<name>`.
pub(crate) fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let md = PyDict::new(py);
    // A joint-space law has no image metrics, an image law no joint-tracking ones (None).
    let tracked = if m.joint_space {
        m.joint_rms_last.is_finite() || m.aborted_at_s.is_none()
    } else {
        m.rms_px_last.is_finite() || m.aborted_at_s.is_none()
    };
    let image = |v: f64| (tracked && !m.joint_space).then_some(v);
    let joint = |v: f64| (tracked && m.joint_space).then_some(v);
    md.set_item("rms_px_last", image(m.rms_px_last))?;
    md.set_item("max_px_last", image(m.max_px_last))?;
    md.set_item("area_err_rel_last", image(m.area_err_rel_last))?;
    md.set_item("joint_space", m.joint_space)?;
    md.set_item("joint_rms_last", joint(m.joint_rms_last))?;
    md.set_item("joint_max_last", joint(m.joint_max_last))?;
    md.set_item("max_abs_torque", m.max_abs_torque)?;
    md.set_item("torque_within_limits", m.torque_within_limits)?;
    md.set_item("saturated_steps", m.saturated_steps)?;
    md.set_item("steps", m.steps)?;
    md.set_item("frames", m.frames)?;
    md.set_item("frames_lost", m.frames_not_visible)?;
    md.set_item("frames_dropped", m.frames_dropped)?;
    md.set_item("joints_within_limits", m.joints_within_limits)?;
    md.set_item(
        "min_joint_margin",
        m.min_joint_margin.is_finite().then_some(m.min_joint_margin),
    )?;
    for (k, v) in Events::NAMES.iter().zip(m.events.values()) {
        md.set_item(format!("events.{k}"), v)?;
    }
    md.set_item("success", m.success)?;
    md.set_item("failure_reason", &m.failure_reason)?;
    md.set_item("aborted_at_s", m.aborted_at_s)?;
    md.set_item("error", (!m.error.is_empty()).then_some(&m.error))?;
    md.set_item("wall_s", m.wall_s)?;
    md.set_item("realtime_factor", m.realtime_factor)?;
    Ok(md)
}

#[pymethods]
impl SimMetrics {
    /// Records period `step`: the true image of the marker's corners (4, 2), the law's desired
    /// features and the torques. Returns `(error_px, area_error)`.
    fn record(
        &mut self,
        step: usize,
        #[pyo3(from_py_with = arg::corners_px)] corners_px: Corners,
        #[pyo3(from_py_with = arg::desired)] desired: FloatVec,
        #[pyo3(from_py_with = arg::tau)] tau: FloatVec,
    ) -> PyResult<(f64, f64)> {
        let d = desired.with_len("desired", self.features.width())?;
        if tau.len() > N_MAX {
            return Err(arg_error("tau", format!("at most {N_MAX} entries")));
        }
        Ok(self.inner.record(step, &corners_px.0, d, tau.as_slice()))
    }

    /// Records the true joint state `q`, `dq` (n,) of one period (limits and margins).
    fn record_joints(
        &mut self,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
    ) -> PyResult<()> {
        let n = self.inner.dof();
        self.inner
            .record_joints(q.with_len("q", n)?, dq.with_len("dq", n)?);
        Ok(())
    }

    /// Takes the controller's event counts (at the end of the run, or at its abort).
    fn set_events(&mut self, controller: PyRef<'_, SimController>) {
        self.inner.set_events(controller.inner.events());
    }

    /// The run stopped at period `step`, time `t`, on `error` (not a success).
    fn abort(&mut self, step: usize, t: f64, error: &str) {
        self.inner.abort(step, t, error);
    }

    /// The summary after `wall_s` of wall time for `duration` simulated seconds.
    fn summary<'py>(
        &self,
        py: Python<'py>,
        wall_s: f64,
        duration: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.inner.snapshot(wall_s, duration))
    }
}

/// The camera's frame timing and pixel noise (`uvs_core::sim::camera::FrameClock`): the one
/// implementation the Rust plant and the PyBullet lab share.
#[pyclass(name = "FrameClock", module = "uvs._core")]
pub struct PyFrameClock {
    inner: uvs_core::sim::camera::FrameClock,
}

#[pymethods]
impl PyFrameClock {
    #[new]
    #[pyo3(signature = (rate_hz, latency_s, noise_px, seed, drop_rate=0.0))]
    fn new(
        rate_hz: f64,
        latency_s: f64,
        noise_px: f64,
        seed: u64,
        drop_rate: f64,
    ) -> PyResult<Self> {
        Ok(PyFrameClock {
            inner: uvs_core::sim::camera::FrameClock::new(rate_hz, latency_s, noise_px, seed)
                .and_then(|c| c.with_drop_rate(drop_rate))
                .map_err(core_err)?,
        })
    }
    /// Whether a frame is due at `t`.
    fn due(&self, t: f64) -> bool {
        self.inner.due(t)
    }
    /// Exposes a frame at `t`: (index, delivery time, its corner noise (4, 2) in px, whether
    /// the frame is dropped).
    fn expose<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
    ) -> PyResult<(u64, f64, Bound<'py, numpy::PyArray2<f64>>, bool)> {
        if !t.is_finite() {
            return Err(PyValueError::new_err("t: not finite"));
        }
        let e = self.inner.expose(t);
        let mut n = [Vector2::zeros(); 4];
        self.inner.add_noise(&mut n);
        let flat: Vec<f64> = n.iter().flat_map(|p| [p.x, p.y]).collect();
        Ok((
            e.index,
            e.t_deliver,
            to_py_dmatrix(py, 4, 2, &flat),
            e.dropped,
        ))
    }
    /// Frames dropped so far.
    #[getter]
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
    /// Whether a frame to be delivered at `t_deliver` is due at `t`.
    fn deliverable(&self, t_deliver: f64, t: f64) -> bool {
        self.inner.deliverable(t_deliver, t)
    }
    #[getter]
    fn exposed(&self) -> u64 {
        self.inner.exposed()
    }
    #[getter]
    fn period(&self) -> f64 {
        self.inner.period()
    }
}

/// A joint sample `(q, dq)` as two arrays.
type JointPair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The scenario's `[[faults]]` (`uvs_core::sim::faults::FaultInjector`), applied by the PyBullet
/// lab exactly where the Rust runner applies them.
#[pyclass(name = "FaultInjector", module = "uvs._core", unsendable)]
pub struct PyFaultInjector {
    inner: FaultInjector,
    n: usize,
}

#[pymethods]
impl PyFaultInjector {
    /// Whether a frame exposed at `t` misses the marker (an occlusion).
    fn hidden(&self, t: f64) -> bool {
        self.inner.hidden(t)
    }

    /// The frame the controller receives at step time `t`, given the delivered one
    /// (`None` or `(t_capture, corners (4, 2))`): `None` or `(t_capture, corners (4, 2) array)`.
    #[pyo3(signature = (t, frame=None))]
    fn frame<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        #[pyo3(from_py_with = arg::frame)] frame: Option<Frame>,
    ) -> PyResult<Option<(f64, Bound<'py, numpy::PyArray2<f64>>)>> {
        if !t.is_finite() {
            return Err(PyValueError::new_err("t: not finite"));
        }
        Ok(self
            .inner
            .frame(t, frame.map(|f| (f.0, f.1)))
            .map(|(tc, c)| {
                let flat: Vec<f64> = c.iter().flat_map(|p| [p.x, p.y]).collect();
                (tc, to_py_dmatrix(py, 4, 2, &flat))
            }))
    }

    /// The joint sample `(q, dq)` the controller receives at `t` (copies; the inputs are kept).
    fn joints<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        #[pyo3(from_py_with = arg::q)] q: FloatVec,
        #[pyo3(from_py_with = arg::dq)] dq: FloatVec,
    ) -> PyResult<JointPair<'py>> {
        let n = self.n;
        let (mut qv, mut dqv) = ([0.0; N_MAX], [0.0; N_MAX]);
        qv[..n].copy_from_slice(q.with_len("q", n)?);
        dqv[..n].copy_from_slice(dq.with_len("dq", n)?);
        self.inner.joints(t, &mut qv[..n], &mut dqv[..n]);
        Ok((
            PyArray1::from_slice(py, &qv[..n]),
            PyArray1::from_slice(py, &dqv[..n]),
        ))
    }

    /// Faults applied so far.
    #[getter]
    fn applied(&self) -> u64 {
        self.inner.applied()
    }
}

/// Wall time of one chunk of a Rust-plant run between two checks for signals (Ctrl-C).
const CHUNK_WALL_S: f64 = 0.1;

/// The logs of a run as {name: array}: `(rows,)` for one-column channels, `(rows, width)`
/// otherwise. The arrays take the runner's buffers over (no copy).
fn logs_dict<'py>(py: Python<'py>, channels: Vec<runner::Channel>) -> PyResult<Bound<'py, PyDict>> {
    let logs = PyDict::new(py);
    let rows = channels
        .iter()
        .find(|c| c.name == "t")
        .map_or(0, |t| t.data.len());
    for c in channels {
        let (name, width) = (c.name, c.width);
        let arr = if width == 1 {
            numpy::ndarray::Array1::from_vec(c.data)
                .into_pyarray(py)
                .into_any()
        } else {
            numpy::ndarray::Array2::from_shape_vec((rows, width), c.data)
                .map_err(|e| PyRuntimeError::new_err(format!("logs: {name}: {e}")))?
                .into_pyarray(py)
                .into_any()
        };
        logs.set_item(name, arr)?;
    }
    Ok(logs)
}

/// Runs a scenario on the Rust plant: (logs {name: (rows, width) array}, metrics dict). A run
/// that stops on an error mid-run still returns its logs and metrics (`success` False,
/// `aborted_at_s`, `error`).
///
/// The run goes in chunks of about 0.1 s of wall time, without the GIL; between chunks the
/// signal handlers run. When one raises `KeyboardInterrupt` (Ctrl-C), the run stops there and
/// `RunInterrupted` (a `KeyboardInterrupt`) is raised with the partial results as its `logs`
/// and `metrics` attributes (`success` False, `interrupted` True, `aborted_at_s` the simulated
/// time reached); any other exception a handler raises propagates as it is.
#[pyfunction]
#[pyo3(signature = (scenario, urdf, duration=None))]
fn sim_run<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    urdf: &str,
    duration: Option<f64>,
) -> PyResult<Bound<'py, PyTuple>> {
    let s = scenario_arg(scenario)?;
    if let Some(d) = duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(PyValueError::new_err("duration: must be positive"));
        }
        if (d / s.dt).round() > runner::MAX_STEPS as f64 {
            return Err(PyValueError::new_err(format!(
                "duration: {d} s is more than {} control periods of {} s",
                runner::MAX_STEPS,
                s.dt
            )));
        }
    }
    let mut run = py
        .detach(|| runner::Runner::new(&s, urdf, duration))
        .map_err(|e| match e {
            uvs_core::UvsError::Model(_) => core_err(e),
            uvs_core::UvsError::Domain {
                arg: "duration", ..
            } => core_err(e),
            e => ControllerError::new_err(e.to_string()),
        })?;
    // Chunk lengths adapt to the law's cost so that each takes about CHUNK_WALL_S; the results
    // do not depend on them (`Runner::advance`).
    let mut chunk: usize = 64;
    let mut signal: Option<PyErr> = None;
    loop {
        let t0 = std::time::Instant::now();
        if py.detach(|| run.advance(chunk)) {
            break;
        }
        let el = t0.elapsed().as_secs_f64().max(1e-6);
        let scale = (CHUNK_WALL_S / el).clamp(0.25, 4.0);
        chunk = ((chunk as f64 * scale) as usize).clamp(1, 1 << 20);
        if let Err(e) = py.check_signals() {
            let what = if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                "interrupted (Ctrl-C)".to_string()
            } else {
                format!("interrupted ({})", e.value(py))
            };
            run.stop(&what);
            signal = Some(e);
            break;
        }
    }
    let dt = s.dt;
    let out = run.finish();
    let md = metrics_dict(py, &out.metrics)?;
    md.set_item("interrupted", signal.is_some())?;
    let logs = logs_dict(py, out.channels)?;
    match signal {
        None => PyTuple::new(py, [logs.into_any(), md.into_any()]),
        Some(e) if e.is_instance_of::<PyKeyboardInterrupt>(py) => {
            let t = out.metrics.steps as f64 * dt;
            let exc = RunInterrupted::new_err(format!(
                "interrupted at t = {t:.3} s (partial results: .logs, .metrics)"
            ));
            let v = exc.value(py);
            v.setattr("logs", logs)?;
            v.setattr("metrics", md)?;
            exc.set_cause(py, Some(e));
            Err(exc)
        }
        Some(e) => Err(e),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ControllerError", m.py().get_type::<ControllerError>())?;
    m.add("RunInterrupted", m.py().get_type::<RunInterrupted>())?;
    // The controllers' event counters, in the order of `Events::NAMES` (one list for Python).
    m.add("EVENT_NAMES", Events::NAMES.to_vec())?;
    m.add_class::<PyScenario>()?;
    m.add_class::<SimController>()?;
    m.add_class::<SimMetrics>()?;
    m.add_class::<PyFrameClock>()?;
    m.add_class::<PyFaultInjector>()?;
    m.add_function(wrap_pyfunction!(sim_laws, m)?)?;
    m.add_function(wrap_pyfunction!(sim_run, m)?)?;
    Ok(())
}

//! `uvs._core.testing`: kernels exported only for the test suite (cross-checks of the two
//! plants and of the bindings' conventions), not part of the public API. Conversion and
//! validation only, as the rest of the crate.

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::convert::{arg, core_err, to_py_dmatrix, FloatVec, Table};
use crate::sim::ControllerError;
use crate::sim::ScenarioArg;

/// The Rust plant of a scenario driven open loop by the torque rows `tau` (steps, n) from the
/// scenario's `initial_q` at rest: `(q, dq)`, each (steps + 1, n) (row 0 the initial state).
/// For comparisons of the two plants (joint limits, dynamics).
#[pyfunction]
fn sim_plant_rollout<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::scenario)] scenario: ScenarioArg,
    urdf: &str,
    #[pyo3(from_py_with = arg::tau)] tau: Table,
) -> PyResult<Bound<'py, PyTuple>> {
    let s = scenario.0;
    let n = uvs_core::sim::runner::scenario_model(&s, urdf)
        .map_err(core_err)?
        .dof();
    let tau = tau.with_cols("tau", n)?;
    let out = py
        .detach(|| uvs_core::sim::plant::rollout(&s, urdf, &tau.data))
        .map_err(core_err)?;
    if let Some((k, e)) = out.failed {
        // a plant step that fails from valid arguments
        return Err(ControllerError::new_err(format!("step {k}: {e}")));
    }
    let rows = tau.rows + 1;
    let q = to_py_dmatrix(py, rows, n, &out.q);
    let dq = to_py_dmatrix(py, rows, n, &out.dq);
    PyTuple::new(py, [q.into_any(), dq.into_any()])
}

/// What a `#[pyo3(from_py_with = arg::q)] q: FloatVec` argument received: the values, or the
/// conversion's error. For the test of the argument convention (`tests/test_validation.py`):
/// errors are `ValueError`s that start with the argument's name.
#[pyfunction]
fn echo_vector<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = arg::q)] q: FloatVec,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, q.as_slice())
}

/// The same conversion through the types' `FromPyObject` (a plain argument, no `from_py_with`):
/// PyO3 passes a `ValueError` of an extraction on unchanged, without the argument's name, so
/// the bindings do not use this form.
#[pyfunction]
fn echo_vector_unnamed<'py>(py: Python<'py>, q: FloatVec) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, q.as_slice())
}

/// Registers the submodule `uvs._core.testing` (also in `sys.modules`, so that
/// `import uvs._core.testing` works).
pub fn register(parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = parent.py();
    let m = PyModule::new(py, "testing")?;
    m.add_function(wrap_pyfunction!(sim_plant_rollout, &m)?)?;
    m.add_function(wrap_pyfunction!(echo_vector, &m)?)?;
    m.add_function(wrap_pyfunction!(echo_vector_unnamed, &m)?)?;
    m.setattr("__name__", "uvs._core.testing")?;
    parent.add_submodule(&m)?;
    py.import("sys")?
        .getattr("modules")?
        .set_item("uvs._core.testing", &m)?;
    Ok(())
}

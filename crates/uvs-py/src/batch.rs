//! `uvs._core.sim_run_batch`: many Rust-plant runs on a thread pool with the GIL released once
//! for the whole batch (`uvs_core::sim::batch`). Metrics only; a run that fails is its error
//! message, never an exception.

use crate::convert::{arg, Positive};
use crate::sim::metrics_dict;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use uvs_core::sim::batch::{run_batch, Job};
use uvs_core::sim::runner;
use uvs_core::sim::scenario::Scenario;

/// Runs `scenarios` (JSON documents) on the Rust plant, `urdfs[i]` the URDF text of
/// `scenarios[i]`'s robot, for `duration` s each (default: each scenario's), on `threads`
/// threads (0: one per core). Returns one item per scenario, in order: the metrics dict, or the
/// error message (str) of a run that failed. Malformed scenarios raise `ValueError` (naming the
/// index) before any run.
#[pyfunction]
#[pyo3(signature = (scenarios, urdfs, duration=None, threads=0))]
fn sim_run_batch<'py>(
    py: Python<'py>,
    scenarios: Vec<String>,
    urdfs: Vec<String>,
    #[pyo3(from_py_with = arg::duration)] duration: Option<Positive>,
    threads: usize,
) -> PyResult<Bound<'py, PyList>> {
    if urdfs.len() != scenarios.len() {
        return Err(PyValueError::new_err(format!(
            "urdfs: expected one URDF per scenario ({}), got {}",
            scenarios.len(),
            urdfs.len()
        )));
    }
    let duration = duration.map(|d| d.0);
    if threads > 1024 {
        return Err(PyValueError::new_err("threads: at most 1024"));
    }
    let results = py.detach(|| -> Result<_, String> {
        let mut parsed = Vec::with_capacity(scenarios.len());
        for (i, json) in scenarios.iter().enumerate() {
            let s = Scenario::from_json(json).map_err(|e| format!("scenarios[{i}]: {e}"))?;
            let d = duration.unwrap_or(s.duration_s);
            if (d / s.dt).round() > runner::MAX_STEPS as f64 {
                return Err(format!(
                    "scenarios[{i}]: duration: {d} s is more than {} control periods of {} s",
                    runner::MAX_STEPS,
                    s.dt
                ));
            }
            parsed.push(s);
        }
        let jobs: Vec<Job<'_>> = parsed
            .iter()
            .zip(urdfs.iter())
            .map(|(s, u)| Job {
                scenario: s,
                urdf: u,
                duration,
            })
            .collect();
        run_batch(&jobs, threads).map_err(|e| e.to_string())
    });
    let results = results.map_err(PyValueError::new_err)?;
    let out = PyList::empty(py);
    for r in &results {
        match r {
            Ok(m) => out.append(metrics_dict(py, m)?)?,
            Err(msg) => out.append(msg)?,
        }
    }
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sim_run_batch, m)?)?;
    Ok(())
}

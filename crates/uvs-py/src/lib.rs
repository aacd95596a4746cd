//! PyO3 bindings of uvs-core, built by maturin as `uvs._core`.
//!
//! This crate converts and validates only: every computation lives in uvs-core. Each submodule
//! of `uvs._core` has its own Rust file with a `register` function.

use pyo3::prelude::*;

mod batch;
pub(crate) mod convert;
mod dynamics;
mod gen3;
mod identify;
mod leite;
mod sim;
mod testing;
mod wang_liu;

/// The native extension module `uvs._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    gen3::register(m)?;
    identify::register(m)?;
    leite::register(m)?;
    sim::register(m)?;
    batch::register(m)?;
    dynamics::register(m)?;
    wang_liu::register(m)?;
    testing::register(m)?;
    Ok(())
}

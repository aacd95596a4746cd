//! # uvs-core
//!
//! The pure-Rust core of **uvs**, a library for uncalibrated visual servoing of robot arms.
//!
//! * [`dh`] — standard Denavit–Hartenberg serial chains: frames and point Jacobians.
//! * [`gen3`] — the Kinova Gen3 of Leite–Lizarralde Table 2 and its 4-DoF reduced model (§1.1).
//! * [`camera`] — the pinhole target model of Leite–Lizarralde §1.2 (eqs. 1–3).
//! * [`leite`] — the parameterisations and regressors of Leite–Lizarralde §1.3–1.4 and Table 1.
//! * [`dynamics`] — rigid-body dynamics of a URDF serial chain: RNEA, CRBA, Christoffel-consistent
//!   Coriolis matrix, Slotine–Li torque and regressor, forward dynamics.
//! * [`identify`] — offline identification of the dynamic parameters from logged trajectories
//!   (base parameters, weighted least squares on faer, exciting trajectories).
//! * [`wang_liu`] — the Wang & Liu kinematic/vision kernels and controller (eqs. (3)–(38)).
//!
//! Hot-path functions take fixed-size `nalgebra` types or slices, allocate nothing and return
//! [`UvsError`] instead of panicking.
#![forbid(unsafe_code)]

pub mod camera;
pub mod control;
pub mod dh;
pub mod dynamics;
pub mod error;
pub mod gen3;
pub mod identify;
pub mod leite;
pub mod sim;
pub mod sincos;
pub mod wang_liu;

pub use error::{Result, UvsError};

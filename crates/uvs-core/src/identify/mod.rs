//! Offline identification of the dynamic parameters from a logged trajectory.
//!
//! The adaptive controllers estimate the inertial parameters on line, and their estimates need
//! only make the arm track, not be the real ones. This module is the standard answer to "are
//! they the real ones?": batch least squares over a logged, exciting trajectory with the same
//! Slotine–Li regressor (docs/identification.md).
//!
//! * [`base`] — the identification regressor `[Y(q, q̇, q̇, q̈) | friction]` and the base
//!   parameters `β = π_I + B π_D` (QR with column pivoting of the regressor stacked at random
//!   states, faer).
//! * [`filter`] — the acceleration estimate: a symmetric (zero-phase) second difference of the
//!   positions, after an optional zero-phase Butterworth low-pass applied alike to q, q̇ and τ.
//! * [`lstsq`] — stacking over the log, (two-step weighted) least squares by QR with standard
//!   errors, the condition number, a ridge toward the nominal parameters, held-out prediction
//!   error and a physical-consistency check ([`identify`]).
//! * [`consistency`] — is there a physically consistent π with `K π = β̂`? (alternating
//!   projections between the affine set and the pseudo-inertia cones).
//! * [`excite`] — exciting trajectories (finite Fourier series within the joint limits,
//!   optimised for the condition number) and their execution on the Rust plant
//!   ([`excitation_log`] is the one-call entry point for a scenario trajectory kind).
//!
//! * [`adaptive`] — a scenario run on the Rust plant that also logs the adaptive φ̂.
//!
//! Dense, tall and dynamically sized matrices live here, on faer; nothing in this module runs
//! on the 1 kHz control path, which stays on nalgebra.

pub mod adaptive;
pub mod base;
pub mod consistency;
pub mod excite;
pub mod filter;
pub mod lstsq;
#[cfg(test)]
mod tests;

pub use adaptive::{run_adaptive, AdaptiveLog};
pub use base::{base_parameters, identification_regressor, BaseParameters, Friction};
pub use excite::{
    add_torque_noise, design_excitation, excitation_condition, run_on_plant, Excitation,
    ExcitationBounds, ExcitationOptions, FourierTrajectory, TrackingGains,
};
pub use lstsq::{
    identify, identify_with_base, nearest_standard, predict, predict_standard, relative_errors,
    stack_log, Identification, IdentifyOptions, JointLog, Stacked, Weighting,
};

use crate::dynamics::Model;
use crate::Result;

/// Settings of [`excitation_log`]: the design ([`ExcitationOptions`]), the bounds and the run.
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationRun {
    pub design: ExcitationOptions,
    /// Start pose (URDF joint angles of the active joints).
    pub q0: Vec<f64>,
    /// Position margin to the joint limits (rad).
    pub margin: f64,
    pub velocity_fraction: f64,
    /// Acceleration bound (rad/s²).
    pub acceleration: f64,
    pub torque_fraction: f64,
    pub duration_s: f64,
    pub dt: f64,
    /// Viscous damping of the plant (N·m·s/rad).
    pub damping: f64,
    pub gains: TrackingGains,
}

impl ExcitationRun {
    /// Defaults for a model: start at `q0`, 20 s at 1 kHz, 0.1 rad margin, half the velocity
    /// limits, 3 rad/s², 80 % of the effort limits, no damping.
    pub fn new(q0: &[f64]) -> ExcitationRun {
        ExcitationRun {
            design: ExcitationOptions::default(),
            q0: q0.to_vec(),
            margin: 0.1,
            velocity_fraction: 0.5,
            acceleration: 3.0,
            torque_fraction: 0.8,
            duration_s: 20.0,
            dt: 1e-3,
            damping: 0.0,
            gains: TrackingGains::default(),
        }
    }
}

/// Designs an exciting trajectory for `nominal` ([`design_excitation`]) and runs it on the Rust
/// plant whose true model is `plant_model` ([`run_on_plant`]): the log to identify from and
/// the design. This is the function a scenario trajectory kind `"excitation"` calls.
pub fn excitation_log(
    plant_model: &Model,
    nominal: &Model,
    run: &ExcitationRun,
) -> Result<(JointLog, Excitation)> {
    let base = base_parameters(nominal, run.design.friction, 400, run.design.seed)?;
    let bounds = ExcitationBounds::from_model(
        nominal,
        &run.q0,
        run.margin,
        run.velocity_fraction,
        run.acceleration,
        run.torque_fraction,
    )?;
    let ex = design_excitation(nominal, &base, &run.q0, &bounds, &run.design)?;
    let log = run_on_plant(
        plant_model,
        nominal,
        &ex.trajectory,
        run.duration_s,
        run.dt,
        run.damping,
        run.gains,
    )?;
    Ok((log, ex))
}

/// The exciting trajectory of a scenario's `[trajectory] kind = "excitation"` section for the arm
/// `model` (the nominal model: the URDF's parameters) starting at rest at `q0`, with the
/// scenario's torque limits `tau_limit` and the design seed `seed` (the section's `seed`, else
/// the scenario's). The bounds are [`ExcitationBounds::from_model`] with the section's margin and
/// fractions, the position range shrunk about `q0` by `amplitude_fraction` and the torque bound
/// `torque_fraction · tau_limit`; then [`design_excitation`]. Called once, at construction.
pub fn design_from_config(
    model: &Model,
    q0: &[f64],
    tau_limit: &[f64],
    cfg: &crate::sim::scenario::ExcitationConfig,
    scenario_seed: u64,
) -> Result<Excitation> {
    cfg.validate()?;
    crate::error::check_len("tau_limit", model.dof(), tau_limit.len())?;
    let seed = cfg.seed.unwrap_or(scenario_seed);
    let friction = cfg.friction_model()?;
    let base = base_parameters(model, friction, 400, seed)?;
    let mut bounds = ExcitationBounds::from_model(
        model,
        q0,
        cfg.margin_rad,
        cfg.velocity_fraction,
        cfg.acceleration_max,
        cfg.torque_fraction,
    )
    .map_err(|e| match e {
        crate::UvsError::Domain { arg: "q0", .. } => crate::UvsError::Model(format!(
            "scenario: robot.initial_q must lie inside the joint limits by more than \
             trajectory.margin_rad = {} rad",
            cfg.margin_rad
        )),
        e => e,
    })?;
    let f = cfg.amplitude_fraction;
    for (j, &q) in q0.iter().enumerate() {
        bounds.lower[j] = q - f * (q - bounds.lower[j]);
        bounds.upper[j] = q + f * (bounds.upper[j] - q);
        bounds.torque[j] = cfg.torque_fraction * tau_limit[j];
    }
    let opts = ExcitationOptions {
        period_s: cfg.period_s,
        harmonics: cfg.harmonics,
        samples: cfg.samples,
        iterations: cfg.iterations,
        seed,
        friction,
    };
    design_excitation(model, &base, q0, &bounds, &opts)
}

//! A scenario's closed loop on the Rust plant, logging what identification needs: the joint
//! state and torques, and the adaptive controller's dynamic-parameter estimate φ̂ over time.
//!
//! The loop is the one of [`crate::sim::runner::run`] (plant, ideal camera with rate, latency
//! and noise, [`ScenarioController`]) without its image metrics; it exists so that the final φ̂
//! can be compared with the identified base parameters (docs/identification.md).

use nalgebra::Vector4;

use super::lstsq::JointLog;
use crate::dynamics::Model;
use crate::error::{Result, UvsError};
use crate::sim::camera::CameraSim;
use crate::sim::plant::Plant;
use crate::sim::runner::{ScenarioController, ACTIVE_JOINTS, LOCKED_JOINTS, SEED_SIGN};
use crate::sim::scenario::Scenario;

/// The log of an adaptive run: joint state and torques at every period, and φ̂ every
/// `phi_every` periods (row-major, `phi_t.len()` rows of `10·dof`).
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveLog {
    pub joints: JointLog,
    pub phi_t: Vec<f64>,
    pub phi_hat: Vec<f64>,
    /// The plant's true parameters (URDF, plus the scenario's payload).
    pub phi_true: Vec<f64>,
}

/// The reduced Gen3 model of the scenarios (active joints 1, 2, 4, 6).
pub fn scenario_model(urdf: &str, s: &Scenario) -> Result<Model> {
    Model::from_urdf_str(
        urdf,
        "base_link",
        &s.robot.target_link,
        Some(&ACTIVE_JOINTS),
        &LOCKED_JOINTS,
    )
}

/// Runs `scenario` on the Rust plant for `duration` s (default: the scenario's), logging every
/// period and φ̂ every `phi_every` periods.
pub fn run_adaptive(
    scenario: &Scenario,
    urdf: &str,
    duration: Option<f64>,
    phi_every: usize,
) -> Result<AdaptiveLog> {
    let s = scenario;
    let mut ctl = ScenarioController::new(s, urdf)?;
    let duration = duration.unwrap_or(s.duration_s);
    if !(duration.is_finite() && duration > 0.0) || phi_every == 0 {
        return Err(UvsError::Domain {
            arg: "duration",
            reason: "duration must be positive and phi_every at least 1",
        });
    }
    let dt = s.dt;
    let steps = (duration / dt).round() as usize;
    let model = scenario_model(urdf, s)?;
    let q0 = Vector4::from(s.robot.initial_theta).component_mul(&Vector4::from(SEED_SIGN));
    let mut plant = Plant::new(
        model,
        &s.robot.target_link,
        s.robot.marker_side,
        s.robot.marker_z,
        s.robot.damping,
        s.robot.payload_kg,
        q0.as_slice(),
    )?;
    let phi_true = plant.model().parameters().to_vec();
    let c = &s.camera;
    let mut camsim = CameraSim::new(
        *ctl.camera(),
        c.rate_hz,
        c.latency_s,
        c.noise_px,
        s.seed ^ 0xC0FFEE,
    )?;
    let n = 4;
    let mut joints = JointLog {
        dof: n,
        t: Vec::with_capacity(steps),
        q: Vec::with_capacity(steps * n),
        dq: Vec::with_capacity(steps * n),
        tau: Vec::with_capacity(steps * n),
    };
    let (mut phi_t, mut phi_hat) = (Vec::new(), Vec::new());
    for step in 0..steps {
        let t = step as f64 * dt;
        let corners = plant.marker_corners()?;
        if camsim.due(t) {
            camsim.capture(t, &corners);
        }
        let frame = camsim.deliver(t).filter(|f| f.visible);
        let q = Vector4::from_column_slice(plant.q());
        let dq = Vector4::from_column_slice(plant.dq());
        let tau = ctl.step(
            t,
            dt,
            &q,
            &dq,
            frame.as_ref().map(|f| (f.t_capture, &f.corners)),
        )?;
        joints.t.push(t);
        joints.q.extend_from_slice(q.as_slice());
        joints.dq.extend_from_slice(dq.as_slice());
        joints.tau.extend_from_slice(tau.as_slice());
        if step % phi_every == 0 || step + 1 == steps {
            phi_t.push(t);
            phi_hat.extend_from_slice(ctl.dynamics_estimate());
        }
        plant.step(tau.as_slice(), dt)?;
    }
    Ok(AdaptiveLog {
        joints,
        phi_t,
        phi_hat,
        phi_true,
    })
}

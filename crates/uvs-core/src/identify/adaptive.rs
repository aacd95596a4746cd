//! A scenario's closed loop on the Rust plant, logging what identification needs: the joint
//! state and torques, and the adaptive controller's dynamic-parameter estimate φ̂ over time.
//!
//! The loop is the one of [`crate::sim::runner::run`] (plant, ideal camera with rate, latency
//! and noise, [`ScenarioController`]) without its image metrics; it exists so that the final φ̂
//! can be compared with the identified base parameters (docs/identification.md).

use super::lstsq::JointLog;
use crate::error::{Result, UvsError};
use crate::sim::camera::CameraSim;
use crate::sim::plant::Plant;
use crate::sim::runner::{ScenarioController, MAX_STEPS};
use crate::sim::scenario::Scenario;
use crate::wang_liu::N_MAX;

/// The log of an adaptive run: joint state and torques at every period, and φ̂ every
/// `phi_every` periods (row-major, `phi_t.len()` rows of `10·dof`; empty if the law adapts
/// no dynamic parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveLog {
    pub joints: JointLog,
    pub phi_t: Vec<f64>,
    pub phi_hat: Vec<f64>,
    /// The plant's true parameters (URDF, plus the scenario's payload).
    pub phi_true: Vec<f64>,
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
    let steps_f = (duration / dt).round();
    if !(1.0..=MAX_STEPS as f64).contains(&steps_f) {
        return Err(UvsError::Domain {
            arg: "duration",
            reason: "between one and 36,000,000 control periods",
        });
    }
    let steps = steps_f as usize;
    let n = ctl.dof();
    let mut plant = Plant::new(
        ctl.model().clone(),
        s.robot.tip(),
        ctl.marker_corners(),
        s.robot.damping,
        s.robot.payload_kg,
        ctl.q0(),
    )?;
    let phi_true = plant.model().parameters().to_vec();
    let c = &s.camera;
    let mut camsim = CameraSim::new(*ctl.camera(), c.rate_hz, c.latency_s, c.noise_px, s.seed)?;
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
            camsim.capture(t, &corners, false);
        }
        let frame = camsim.deliver(t).filter(|f| f.visible);
        let (mut q, mut dq) = ([0.0; N_MAX], [0.0; N_MAX]);
        q[..n].copy_from_slice(plant.q());
        dq[..n].copy_from_slice(plant.dq());
        let mut tau = [0.0; N_MAX];
        tau[..n].copy_from_slice(ctl.step(
            t,
            dt,
            &q[..n],
            &dq[..n],
            frame.as_ref().map(|f| (f.t_capture, &f.corners)),
        )?);
        joints.t.push(t);
        joints.q.extend_from_slice(&q[..n]);
        joints.dq.extend_from_slice(&dq[..n]);
        joints.tau.extend_from_slice(&tau[..n]);
        if step % phi_every == 0 || step + 1 == steps {
            phi_t.push(t);
            phi_hat.extend_from_slice(ctl.dynamics_estimate());
        }
        plant.step(&tau[..n], dt)?;
    }
    Ok(AdaptiveLog {
        joints,
        phi_t,
        phi_hat,
        phi_true,
    })
}

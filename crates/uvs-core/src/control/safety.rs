//! The law-independent safety layer every scenario's servo runs inside (both plants):
//!
//! ```text
//! frame  ─► FrameGate ─────────┐
//! q, dq  ─► JointSampleGate ───┴─► servo.step ─► JointLimitShield ─► saturation ─► τ
//! ```
//!
//! - [`FrameGate`] passes a frame on only if its capture time is after the last accepted one
//!   (a repeated or out-of-order frame is stale) and not after the step's time (a future stamp
//!   is a clock fault), and its corners are finite.
//! - [`JointSampleGate`] replaces a joint sample that no arm within its velocity limits could
//!   produce (a jump of the position beyond what the last velocity predicts, or a velocity far
//!   beyond the joint's limit) by the prediction from the last accepted sample.
//! - [`JointLimitShield`] adds a torque that pushes a joint back out of a margin band at its
//!   position limits and damps its velocity into them and beyond its velocity limit; outside
//!   the bands it is exactly zero, so the law's own analysis holds there (docs/theory.md,
//!   "Safety layer").
//!
//! Each counts what it did in an [`Events`]. Everything is allocation-free and panic-free.

use crate::control::servo::Events;
use crate::dynamics::JointLimits;
use crate::error::{Result, UvsError};
use crate::wang_liu::N_MAX;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// `[safety]` of a scenario: which parts of the safety layer run, and their sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Reject repeated, out-of-order and future-stamped frames.
    pub frame_gate: bool,
    /// Replace physically impossible joint samples by their prediction.
    pub joint_gate: bool,
    /// Push joints back from their position limits and damp them at their velocity limits.
    pub joint_limit_shield: bool,
    /// Width of the band inside each position limit where the shield acts (rad).
    pub limit_margin_rad: f64,
    /// Fraction of each velocity limit above which the shield damps the joint.
    pub velocity_margin: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            frame_gate: true,
            joint_gate: true,
            joint_limit_shield: true,
            limit_margin_rad: 0.15,
            velocity_margin: 0.9,
        }
    }
}

impl SafetyConfig {
    /// Checks the sizes.
    pub fn validate(&self) -> Result<()> {
        if !(self.limit_margin_rad.is_finite() && self.limit_margin_rad > 0.0) {
            return Err(UvsError::Model(
                "scenario: safety.limit_margin_rad must be positive".into(),
            ));
        }
        if !(self.velocity_margin.is_finite()
            && self.velocity_margin > 0.0
            && self.velocity_margin <= 1.0)
        {
            return Err(UvsError::Model(
                "scenario: safety.velocity_margin must be in (0, 1]".into(),
            ));
        }
        Ok(())
    }
}

/// Tolerance on a capture stamp being "in the future" (s): clock rounding, not a fault.
pub const FUTURE_TOLERANCE_S: f64 = 1e-9;

/// Rejects stale (repeated or out-of-order), future-stamped and non-finite frames.
#[derive(Debug, Clone, Default)]
pub struct FrameGate {
    last_capture: Option<f64>,
}

/// What [`FrameGate::admit`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameVerdict {
    Accepted,
    Stale,
    Future,
    Invalid,
}

impl FrameGate {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a frame captured at `t_capture` with `corners`, arriving at step time `t`,
    /// may reach the law; counts the verdict in `ev`.
    pub fn admit(
        &mut self,
        t: f64,
        t_capture: f64,
        corners: &[Vector2<f64>; 4],
        ev: &mut Events,
    ) -> FrameVerdict {
        let finite =
            t_capture.is_finite() && corners.iter().all(|c| c.iter().all(|v| v.is_finite()));
        let verdict = if !finite {
            FrameVerdict::Invalid
        } else if t_capture > t + FUTURE_TOLERANCE_S {
            FrameVerdict::Future
        } else if self.last_capture.is_some_and(|l| t_capture <= l) {
            FrameVerdict::Stale
        } else {
            FrameVerdict::Accepted
        };
        match verdict {
            FrameVerdict::Accepted => {
                self.last_capture = Some(t_capture);
                ev.frames_accepted += 1;
            }
            FrameVerdict::Stale => ev.frames_stale += 1,
            FrameVerdict::Future => ev.frames_future += 1,
            FrameVerdict::Invalid => ev.frames_invalid += 1,
        }
        verdict
    }
}

/// Velocity assumed for a joint whose URDF gives none (rad/s).
pub const DEFAULT_VELOCITY_LIMIT: f64 = 10.0;
/// A joint sample may differ from its prediction by this much plus two periods at the
/// velocity limit before it is rejected (rad).
pub const JOINT_JUMP_TOLERANCE: f64 = 0.05;
/// A measured velocity may exceed the joint's limit by this factor before it is rejected.
pub const VELOCITY_SAMPLE_FACTOR: f64 = 3.0;
/// After this many consecutive rejections the gate accepts the sample anyway (it re-syncs
/// rather than trusting a stale prediction for ever).
pub const MAX_CONSECUTIVE_REJECTIONS: u32 = 20;

/// Replaces physically impossible joint samples by the prediction from the last accepted one.
#[derive(Debug, Clone)]
pub struct JointSampleGate {
    n: usize,
    vmax: [f64; N_MAX],
    q: [f64; N_MAX],
    dq: [f64; N_MAX],
    primed: bool,
    rejected_in_a_row: u32,
}

impl JointSampleGate {
    pub fn new(limits: &[JointLimits]) -> Self {
        let n = limits.len().min(N_MAX);
        let mut vmax = [DEFAULT_VELOCITY_LIMIT; N_MAX];
        for (v, l) in vmax.iter_mut().zip(limits) {
            if l.velocity.is_finite() && l.velocity > 0.0 {
                *v = l.velocity;
            }
        }
        JointSampleGate {
            n,
            vmax,
            q: [0.0; N_MAX],
            dq: [0.0; N_MAX],
            primed: false,
            rejected_in_a_row: 0,
        }
    }

    /// Whether the sample `(q, dq)` at period `dt` is plausible given the last accepted one.
    /// Safety layer (docs/theory.md): `|q − (q⁻ + dt·q̇⁻)| ≤ 0.05 + 2·dt·v_max` and
    /// `|q̇| ≤ 3·v_max` for every joint.
    pub fn plausible(&self, dt: f64, q: &[f64], dq: &[f64]) -> bool {
        if !self.primed {
            return true;
        }
        (0..self.n).all(|i| {
            let pred = self.q[i] + dt * self.dq[i];
            (q[i] - pred).abs() <= JOINT_JUMP_TOLERANCE + 2.0 * dt * self.vmax[i]
                && dq[i].abs() <= VELOCITY_SAMPLE_FACTOR * self.vmax[i]
        })
    }

    /// Filters one sample: copies the accepted sample, or the prediction, into `q_out`,
    /// `dq_out`; counts rejections in `ev`.
    pub fn filter(
        &mut self,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        q_out: &mut [f64],
        dq_out: &mut [f64],
        ev: &mut Events,
    ) {
        let n = self
            .n
            .min(q.len())
            .min(dq.len())
            .min(q_out.len())
            .min(dq_out.len());
        if self.plausible(dt, q, dq) || self.rejected_in_a_row >= MAX_CONSECUTIVE_REJECTIONS {
            self.q[..n].copy_from_slice(&q[..n]);
            self.dq[..n].copy_from_slice(&dq[..n]);
            self.primed = true;
            self.rejected_in_a_row = 0;
        } else {
            for i in 0..n {
                self.q[i] += dt * self.dq[i];
            }
            self.rejected_in_a_row += 1;
            ev.joint_samples_rejected += 1;
        }
        q_out[..n].copy_from_slice(&self.q[..n]);
        dq_out[..n].copy_from_slice(&self.dq[..n]);
    }
}

/// Damping of the shield, in units of `τ_max / v_max`.
pub const SHIELD_DAMPING: f64 = 4.0;

/// The joint-limit shield: zero away from the limits, a push-back and damping inside the
/// bands (docs/theory.md, "Safety layer").
#[derive(Debug, Clone)]
pub struct JointLimitShield {
    n: usize,
    lower: [f64; N_MAX],
    upper: [f64; N_MAX],
    vmax: [f64; N_MAX],
    tau_max: [f64; N_MAX],
    margin: f64,
    velocity_margin: f64,
}

impl JointLimitShield {
    /// `limits`: the URDF limits of the active joints; `tau_limit`: their torque limits.
    /// A joint with `lower >= upper` or infinite limits (continuous) has no position band.
    pub fn new(limits: &[JointLimits], tau_limit: &[f64], cfg: &SafetyConfig) -> Self {
        let n = limits.len().min(tau_limit.len()).min(N_MAX);
        let mut s = JointLimitShield {
            n,
            lower: [f64::NEG_INFINITY; N_MAX],
            upper: [f64::INFINITY; N_MAX],
            vmax: [f64::INFINITY; N_MAX],
            tau_max: [0.0; N_MAX],
            margin: cfg.limit_margin_rad,
            velocity_margin: cfg.velocity_margin,
        };
        for i in 0..n {
            let l = &limits[i];
            if l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper {
                s.lower[i] = l.lower;
                s.upper[i] = l.upper;
            }
            if l.velocity.is_finite() && l.velocity > 0.0 {
                s.vmax[i] = l.velocity;
            }
            s.tau_max[i] = tau_limit[i];
        }
        s
    }

    /// The band width of joint `i` (the margin, at most a quarter of its range).
    fn band(&self, i: usize) -> f64 {
        self.margin.min(0.25 * (self.upper[i] - self.lower[i]))
    }

    /// Safety layer, docs/theory.md: inside the band of depth `s ∈ (0, 1]` at a position
    /// limit, the law's torque component toward the limit is scaled by `1 − s`, and
    /// `τ_max·s² − b·s·q̇_toward` pushes back (`b = 4τ_max / v_max`); above
    /// `velocity_margin·v_max`, `−b·(|q̇| − velocity_margin·v_max)·sign q̇` damps. Modifies
    /// `tau` in place; returns whether any torque changed.
    pub fn apply(&self, q: &[f64], dq: &[f64], tau: &mut [f64]) -> bool {
        let n = self.n.min(q.len()).min(dq.len()).min(tau.len());
        let mut changed = false;
        for i in 0..n {
            let tmax = self.tau_max[i];
            let v = if self.vmax[i].is_finite() {
                self.vmax[i]
            } else {
                DEFAULT_VELOCITY_LIMIT
            };
            let b = SHIELD_DAMPING * tmax / v;
            let t0 = tau[i];
            if self.lower[i].is_finite() {
                let w = self.band(i);
                let s_lo = ((self.lower[i] + w - q[i]) / w).clamp(0.0, 1.0);
                if s_lo > 0.0 {
                    if tau[i] < 0.0 {
                        tau[i] *= 1.0 - s_lo;
                    }
                    tau[i] += tmax * s_lo * s_lo - b * s_lo * dq[i].min(0.0);
                }
                let s_hi = ((q[i] - (self.upper[i] - w)) / w).clamp(0.0, 1.0);
                if s_hi > 0.0 {
                    if tau[i] > 0.0 {
                        tau[i] *= 1.0 - s_hi;
                    }
                    tau[i] -= tmax * s_hi * s_hi + b * s_hi * dq[i].max(0.0);
                }
            }
            if self.vmax[i].is_finite() {
                let over = dq[i].abs() - self.velocity_margin * self.vmax[i];
                if over > 0.0 {
                    tau[i] -= b * over * dq[i].signum();
                }
            }
            if tau[i] != t0 {
                changed = true;
            }
            tau[i] = tau[i].clamp(-tmax, tmax);
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    /// One rejection per rule of `SafetyConfig::validate`, and the accepted boundaries.
    #[test]
    fn safety_config_validate_rejects_each_rule() {
        let ok = SafetyConfig::default();
        assert!(ok.validate().is_ok());
        let edge = SafetyConfig {
            limit_margin_rad: 1e-9,
            velocity_margin: 1.0,
            ..SafetyConfig::default()
        };
        assert!(edge.validate().is_ok());
        for v in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let c = SafetyConfig {
                limit_margin_rad: v,
                ..SafetyConfig::default()
            };
            assert!(c.validate().is_err(), "limit_margin_rad = {v}");
        }
        for v in [0.0, -0.1, 1.0001, f64::NAN, f64::INFINITY] {
            let c = SafetyConfig {
                velocity_margin: v,
                ..SafetyConfig::default()
            };
            assert!(c.validate().is_err(), "velocity_margin = {v}");
        }
    }

    fn lim(lower: f64, upper: f64, velocity: f64) -> JointLimits {
        JointLimits {
            lower,
            upper,
            effort: 10.0,
            velocity,
        }
    }

    #[test]
    fn frame_gate_rejects_repeated_out_of_order_future_and_non_finite_frames() {
        let mut g = FrameGate::new();
        let mut ev = Events::default();
        let c = [Vector2::new(1.0, 2.0); 4];
        assert_eq!(g.admit(0.10, 0.09, &c, &mut ev), FrameVerdict::Accepted);
        assert_eq!(g.admit(0.11, 0.09, &c, &mut ev), FrameVerdict::Stale);
        assert_eq!(g.admit(0.12, 0.08, &c, &mut ev), FrameVerdict::Stale);
        assert_eq!(g.admit(0.13, 0.20, &c, &mut ev), FrameVerdict::Future);
        let mut bad = c;
        bad[2].x = f64::NAN;
        assert_eq!(g.admit(0.14, 0.12, &bad, &mut ev), FrameVerdict::Invalid);
        // A future stamp does not poison the gate: the next honest frame passes.
        assert_eq!(g.admit(0.15, 0.14, &c, &mut ev), FrameVerdict::Accepted);
        assert_eq!(
            (
                ev.frames_accepted,
                ev.frames_stale,
                ev.frames_future,
                ev.frames_invalid
            ),
            (2, 2, 1, 1)
        );
    }

    #[test]
    fn joint_gate_replaces_wild_samples_by_the_prediction_and_resyncs() {
        let limits = [lim(-2.0, 2.0, 1.0), lim(-2.0, 2.0, 1.0)];
        let mut g = JointSampleGate::new(&limits);
        let mut ev = Events::default();
        let (mut qo, mut dqo) = ([0.0; 2], [0.0; 2]);
        let dt = 1e-3;
        g.filter(dt, &[0.1, 0.2], &[0.5, 0.0], &mut qo, &mut dqo, &mut ev);
        assert_eq!(qo, [0.1, 0.2]);
        // A plausible next sample passes unchanged.
        g.filter(dt, &[0.1005, 0.2], &[0.5, 0.0], &mut qo, &mut dqo, &mut ev);
        assert_eq!(qo, [0.1005, 0.2]);
        // +3 rad on one joint: replaced by the prediction q + dt·dq.
        g.filter(dt, &[3.1, 0.2], &[0.5, 0.0], &mut qo, &mut dqo, &mut ev);
        assert!((qo[0] - 0.101).abs() < 1e-12, "{qo:?}");
        assert_eq!(dqo, [0.5, 0.0]);
        // A 1000 rad/s velocity spike: rejected too.
        g.filter(
            dt,
            &[0.1015, 0.2],
            &[1000.0, 0.0],
            &mut qo,
            &mut dqo,
            &mut ev,
        );
        assert!((dqo[0] - 0.5).abs() < 1e-12);
        assert_eq!(ev.joint_samples_rejected, 2);
        // A real jump (e.g. after a reset) is accepted after MAX_CONSECUTIVE_REJECTIONS.
        for _ in 0..=MAX_CONSECUTIVE_REJECTIONS {
            g.filter(dt, &[1.5, 0.2], &[0.0, 0.0], &mut qo, &mut dqo, &mut ev);
        }
        assert_eq!(qo, [1.5, 0.2]);
    }

    #[test]
    fn shield_is_zero_away_from_limits_and_pushes_back_inside_the_band() {
        let cfg = SafetyConfig::default();
        let limits = [
            lim(-1.0, 1.0, 2.0),
            lim(f64::NEG_INFINITY, f64::INFINITY, 2.0),
        ];
        let sh = JointLimitShield::new(&limits, &[10.0, 10.0], &cfg);
        let mut tau = [3.0, -4.0];
        assert!(!sh.apply(&[0.0, 100.0], &[0.5, 1.0], &mut tau));
        assert_eq!(tau, [3.0, -4.0]);
        // At the upper limit with the law pushing further: the push is removed and the shield
        // returns the full limit torque, negative.
        let mut tau = [3.0, 0.0];
        assert!(sh.apply(&[1.0, 0.0], &[0.0, 0.0], &mut tau));
        assert!((tau[0] + 10.0).abs() < 1e-12, "{tau:?}");
        // Half-way into the lower band, moving into the limit: a positive (outward) torque.
        let mut tau = [0.0, 0.0];
        sh.apply(&[-1.0 + 0.075, 0.0], &[-0.5, 0.0], &mut tau);
        assert!(tau[0] > 0.0);
        // Beyond 90 % of the velocity limit: damped against the motion.
        let mut tau = [0.0, 0.0];
        assert!(sh.apply(&[0.0, 0.0], &[0.0, 1.95], &mut tau));
        assert!(tau[1] < 0.0);
    }

    #[test]
    fn shield_keeps_a_driven_joint_inside_its_limit() {
        // A unit-inertia joint driven toward its upper limit at the full torque limit (it could
        // stop from its velocity limit within 1/20 of the band: a_max = 10 rad/s², v = 1 rad/s).
        let cfg = SafetyConfig::default();
        let limits = [lim(-1.0, 1.0, 1.0)];
        let sh = JointLimitShield::new(&limits, &[10.0], &cfg);
        let (mut q, mut dq, dt) = (0.0f64, 0.0f64, 1e-3);
        let mut qmax = f64::NEG_INFINITY;
        for _ in 0..20_000 {
            let mut tau = [10.0];
            sh.apply(&[q], &[dq], &mut tau);
            dq += dt * tau[0];
            q += dt * dq;
            qmax = qmax.max(q);
        }
        assert!(qmax < 1.0, "joint passed its limit: {qmax}");
        assert!(dq.abs() < 1e-3, "not at rest: {dq}");
    }
}

//! Image-velocity estimation for the Wang & Liu law (the seed needs `ẏ_i` in eqs. (13), (14),
//! (20) but does not say how to obtain it; its experiment differentiates at 120 fps).
//!
//! One alpha–beta–gamma tracker (constant-acceleration model) per image point, per coordinate,
//! with timestamp handling:
//!
//! * [`ImagePointTracker::update`] is called when a camera sample arrives, with the sample's
//!   **capture** time (arrival time minus the known latency); the interval `dt` between captures
//!   can vary (missing frames are simply a longer `dt`):
//!   `ŷ⁻ = ŷ + v̂ dt + â dt²/2`, `v̂⁻ = v̂ + â dt`, `r = y − ŷ⁻`,
//!   `ŷ = ŷ⁻ + α r`, `v̂ = v̂⁻ + (β/dt) r`, `â = â + (2γ/dt²) r`.
//!   The first sample sets `ŷ`; how the velocity and acceleration start is
//!   [`TrackerStart`]: from rest (`v̂ = â = 0`, the steady-state gains from the second sample
//!   on; the default) or from two- and three-point finite differences. A gap longer than
//!   `max_gap` restarts the tracker.
//! * [`ImagePointTracker::estimate`] extrapolates to the controller time `t` (τ = t − t_capture):
//!   `ŷ(t) = ŷ + v̂ τ + â τ²/2`, `ẏ̂(t) = v̂ + â τ`, which compensates the latency and fills the
//!   controller periods between frames. Older than `max_extrapolation` is an error (stale).
//!
//! Default gains: the critically damped fading-memory (discounted least-squares) filter with
//! discount ξ = 0.6: `α = 1 − ξ³`, `β = 1.5 (1 − ξ)² (1 + ξ)`, `γ = 0.5 (1 − ξ)³`. A constant
//! velocity model (alpha–beta) was tried first and lost against the circle test (velocity lag of
//! `a·(latency + period)` at the controller time): see the tests.

use nalgebra::Vector2;

use super::K_MAX;
use crate::error::{check_finite, check_len, Result, UvsError};

/// How an [`ImagePointTracker`] starts (at its first sample and after each restart).
///
/// `Differences` takes the velocity from the first two samples and the acceleration from the
/// first three: exact for noise-free polynomial motion, but with pixel noise σ at frame
/// interval `h` the start-up acceleration has a standard deviation of about `√6·σ/h²`
/// (≈ 25,000 px/s² for σ = 0.7 px at 120 Hz), which the extrapolation to the controller time
/// turns into a position error growing as `âτ²/2` and which the innovation gate then takes for
/// the truth (later frames rejected as outliers). `Rest` starts from `v̂ = â = 0`, the state of
/// an arm at rest, and runs the steady-state gains from the second sample on: the start-up
/// transient is then that of the filter (a few `1/(1 − ξ)` frames) and its noise gain is the
/// steady-state one (issue 10: the first-frame velocity kick of `wang-liu-circle`'s envelope).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrackerStart {
    /// `v̂ = â = 0` at the first sample, steady-state gains from the second.
    #[default]
    Rest,
    /// Two-point velocity at the second sample, three-point acceleration at the third.
    Differences,
}

/// Gains and time limits of the alpha–beta–gamma trackers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaBetaConfig {
    /// Position gain α ∈ (0, 1].
    pub alpha: f64,
    /// Velocity gain β ∈ (0, 4 − 2α).
    pub beta: f64,
    /// Acceleration gain γ ∈ [0, β) (0 gives the constant-velocity alpha–beta filter).
    pub gamma: f64,
    /// A gap between captures longer than this (s) restarts the tracker.
    pub max_gap: f64,
    /// Extrapolating further than this (s) past the last capture is an error.
    pub max_extrapolation: f64,
    /// How the tracker starts (and restarts).
    pub start: TrackerStart,
}

impl Default for AlphaBetaConfig {
    fn default() -> Self {
        Self::fading_memory(0.6, 0.25, 0.25)
    }
}

impl AlphaBetaConfig {
    /// Critically damped fading-memory gains for the discount `xi` ∈ (0, 1) (larger = smoother).
    pub fn fading_memory(xi: f64, max_gap: f64, max_extrapolation: f64) -> Self {
        let c = 1.0 - xi;
        Self {
            alpha: 1.0 - xi * xi * xi,
            beta: 1.5 * c * c * (1.0 + xi),
            gamma: 0.5 * c * c * c,
            max_gap,
            max_extrapolation,
            start: TrackerStart::Rest,
        }
    }

    /// Constant-velocity (alpha–beta) gains, Benedict–Bordner `β = α²/(2 − α)`, γ = 0.
    pub fn benedict_bordner(alpha: f64, max_gap: f64, max_extrapolation: f64) -> Self {
        Self {
            alpha,
            beta: alpha * alpha / (2.0 - alpha),
            gamma: 0.0,
            max_gap,
            max_extrapolation,
            start: TrackerStart::Rest,
        }
    }

    /// Checks the gain ranges and positive time limits.
    pub fn validate(&self) -> Result<()> {
        let ok = self.alpha.is_finite()
            && self.beta.is_finite()
            && self.alpha > 0.0
            && self.alpha <= 1.0
            && self.beta > 0.0
            && self.beta < 4.0 - 2.0 * self.alpha
            && self.gamma.is_finite()
            && self.gamma >= 0.0
            && self.gamma < self.beta
            && self.max_gap > 0.0
            && self.max_extrapolation > 0.0;
        if ok {
            Ok(())
        } else {
            Err(UvsError::Domain {
                arg: "estimator",
                reason: "need 0<alpha<=1, 0<beta<4-2alpha, 0<=gamma<beta, positive time limits",
            })
        }
    }
}

/// Alpha–beta–gamma tracker of one image point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImagePointTracker {
    y: Vector2<f64>,
    v: Vector2<f64>,
    a: Vector2<f64>,
    t: f64,
    count: u32,
    /// Running mean of the squared innovation per coordinate, `E[r²]/2` of the 2-vector
    /// (exponential window of [`INNOVATION_WINDOW`] frames, from the first full prediction on:
    /// the second sample from rest, the fourth from differences; see [`TrackerStart`]).
    r2: f64,
}

/// Frames of the exponential window of the innovation statistics.
pub const INNOVATION_WINDOW: f64 = 200.0;

impl ImagePointTracker {
    /// Incorporates the sample `y` captured at time `t` (must increase strictly).
    pub fn update(&mut self, cfg: &AlphaBetaConfig, t: f64, y: &Vector2<f64>) -> Result<()> {
        check_finite("t", &[t])?;
        check_finite("y", y.as_slice())?;
        if self.count == 0 {
            *self = Self {
                y: *y,
                v: Vector2::zeros(),
                a: Vector2::zeros(),
                t,
                count: 1,
                r2: 0.0,
            };
            return Ok(());
        }
        let dt = t - self.t;
        if dt <= 0.0 {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "capture times must increase",
            });
        }
        if dt > cfg.max_gap {
            *self = Self {
                y: *y,
                v: Vector2::zeros(),
                a: Vector2::zeros(),
                t,
                count: 1,
                r2: self.r2,
            };
            return Ok(());
        }
        let differences = cfg.start == TrackerStart::Differences;
        if differences && self.count == 1 {
            self.v = (y - self.y) / dt;
            self.y = *y;
        } else if differences && self.count == 2 && cfg.gamma > 0.0 {
            let v = (y - self.y) / dt;
            self.a = (v - self.v) / dt;
            self.v = v;
            self.y = *y;
        } else {
            let pred = self.y + self.v * dt + self.a * (0.5 * dt * dt);
            let vpred = self.v + self.a * dt;
            let r = y - pred;
            self.y = pred + r * cfg.alpha;
            self.v = vpred + r * (cfg.beta / dt);
            self.a += r * (2.0 * cfg.gamma / (dt * dt));
            // The statistics start with the first innovation of a full prediction: the second
            // sample from rest, the fourth (third without γ) from differences.
            let first = if differences { 3 } else { 1 };
            let w =
                1.0 / INNOVATION_WINDOW.min(f64::from(self.count.saturating_sub(first - 1).max(1)));
            self.r2 += w * (0.5 * r.norm_squared() - self.r2);
        }
        self.t = t;
        self.count = self.count.saturating_add(1);
        Ok(())
    }

    /// `(ŷ(t), ẏ̂(t))`, extrapolated from the last capture.
    pub fn estimate(&self, cfg: &AlphaBetaConfig, t: f64) -> Result<(Vector2<f64>, Vector2<f64>)> {
        check_finite("t", &[t])?;
        self.extrapolate(cfg, t)
    }

    /// [`Self::estimate`] for a `t` already checked finite.
    #[inline]
    fn extrapolate(&self, cfg: &AlphaBetaConfig, t: f64) -> Result<(Vector2<f64>, Vector2<f64>)> {
        if self.count == 0 {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "no image sample received yet",
            });
        }
        let dt = t - self.t;
        if dt > cfg.max_extrapolation {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "last image sample is stale",
            });
        }
        Ok((
            self.y + self.v * dt + self.a * (0.5 * dt * dt),
            self.v + self.a * dt,
        ))
    }

    /// Number of samples since the last (re)start.
    pub fn samples(&self) -> u32 {
        self.count
    }

    /// The innovation `y − ŷ⁻` a sample `y` captured at `t` would have (`None` before the
    /// tracker has its velocity and acceleration, i.e. fewer than three samples, or when `t`
    /// does not follow the last capture within `max_gap`).
    pub fn innovation(
        &self,
        cfg: &AlphaBetaConfig,
        t: f64,
        y: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let dt = t - self.t;
        if self.count < 3 || !(dt > 0.0 && dt <= cfg.max_gap) {
            return None;
        }
        Some(y - (self.y + self.v * dt + self.a * (0.5 * dt * dt)))
    }

    /// RMS innovation per coordinate (px), the tracker's measured noise level: for white
    /// measurement noise of standard deviation σ the innovation variance is σ² plus the
    /// variance of the one-frame prediction, so this bounds σ from above; 0 before the first full
    /// prediction.
    pub fn innovation_rms(&self) -> f64 {
        self.r2.max(0.0).sqrt()
    }
}

/// The innovation gate of [`ImageVelocityEstimator::update_gated`]: a frame is an outlier when
/// a point's innovation exceeds `px + sigmas · σ̂` (σ̂ the tracker's RMS innovation); after
/// `max_rejects` consecutive outlier frames the next one is accepted and restarts the trackers
/// (the image really moved: a real jump is not rejected for ever).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnovationGate {
    /// Fixed part of the threshold (px).
    pub px: f64,
    /// Noise-relative part (multiples of the RMS innovation).
    pub sigmas: f64,
    /// Consecutive rejections after which the frame is accepted as a restart.
    pub max_rejects: u32,
}

impl InnovationGate {
    /// Checks non-negative, finite thresholds.
    pub fn validate(&self) -> Result<()> {
        if self.px.is_finite() && self.px > 0.0 && self.sigmas.is_finite() && self.sigmas >= 0.0 {
            Ok(())
        } else {
            Err(UvsError::Domain {
                arg: "gate",
                reason: "need px > 0 and sigmas >= 0 (finite)",
            })
        }
    }
}

/// What [`ImageVelocityEstimator::update_gated`] did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateOutcome {
    /// Incorporated.
    Accepted,
    /// Rejected as an outlier (trackers unchanged).
    Outlier,
    /// Accepted after `max_rejects` consecutive outliers: the trackers restarted from it.
    Restarted,
}

/// Trackers for `k ≤ K_MAX` points sharing one configuration.
#[derive(Debug, Clone)]
pub struct ImageVelocityEstimator {
    cfg: AlphaBetaConfig,
    k: usize,
    trackers: [ImagePointTracker; K_MAX],
    rejects: u32,
}

impl ImageVelocityEstimator {
    /// Validates the configuration and `1 ≤ k ≤ K_MAX`.
    pub fn new(cfg: AlphaBetaConfig, k: usize) -> Result<Self> {
        cfg.validate()?;
        if k == 0 || k > K_MAX {
            return Err(UvsError::Domain {
                arg: "k",
                reason: "number of feature points must be in 1..=8",
            });
        }
        Ok(Self {
            cfg,
            k,
            trackers: [ImagePointTracker::default(); K_MAX],
            rejects: 0,
        })
    }

    /// [`Self::update`] behind the innovation gate: the frame is rejected (nothing changes) if
    /// any point's innovation exceeds `gate.px + gate.sigmas · σ̂_i`; after `gate.max_rejects`
    /// consecutive rejections the frame restarts the trackers instead. Errors as `update`.
    pub fn update_gated(
        &mut self,
        t: f64,
        y: &[Vector2<f64>],
        gate: &InnovationGate,
    ) -> Result<GateOutcome> {
        check_len("y", self.k, y.len())?;
        for yi in y {
            check_finite("y", yi.as_slice())?;
        }
        let outlier = (0..self.k).any(|i| {
            let tr = &self.trackers[i];
            tr.innovation(&self.cfg, t, &y[i]).is_some_and(|r| {
                r.norm() > gate.px + gate.sigmas * tr.innovation_rms() * std::f64::consts::SQRT_2
            })
        });
        if !outlier {
            self.update(t, y)?;
            self.rejects = 0;
            return Ok(GateOutcome::Accepted);
        }
        if self.rejects < gate.max_rejects {
            self.rejects += 1;
            return Ok(GateOutcome::Outlier);
        }
        check_finite("t", &[t])?;
        for (tr, yi) in self.trackers.iter_mut().zip(y.iter()) {
            let r2 = tr.r2;
            *tr = ImagePointTracker {
                y: *yi,
                v: Vector2::zeros(),
                a: Vector2::zeros(),
                t,
                count: 1,
                r2,
            };
        }
        self.rejects = 0;
        Ok(GateOutcome::Restarted)
    }

    /// The configuration.
    pub fn config(&self) -> &AlphaBetaConfig {
        &self.cfg
    }

    /// The largest RMS innovation of the `k` trackers (px per coordinate): the measured image
    /// noise level the dead zone of the robust law is sized from.
    pub fn noise_level(&self) -> f64 {
        self.trackers[..self.k]
            .iter()
            .map(ImagePointTracker::innovation_rms)
            .fold(0.0, f64::max)
    }

    /// A camera sample of all `k` points captured at `t`. Atomic: on error nothing changes.
    pub fn update(&mut self, t: f64, y: &[Vector2<f64>]) -> Result<()> {
        check_len("y", self.k, y.len())?;
        for yi in y {
            check_finite("y", yi.as_slice())?;
        }
        // A tracker's update fails only on a non-finite t or y, or a capture time not after its
        // last one (`ImagePointTracker::update`): all checked here first, with the same errors,
        // so the trackers are updated in place and nothing changes on error (no copy of the
        // K_MAX trackers).
        check_finite("t", &[t])?;
        for tr in &self.trackers[..self.k] {
            if tr.count != 0 && t - tr.t <= 0.0 {
                return Err(UvsError::Domain {
                    arg: "t",
                    reason: "capture times must increase",
                });
            }
        }
        for (tr, yi) in self.trackers.iter_mut().zip(y.iter()) {
            tr.update(&self.cfg, t, yi)?;
        }
        Ok(())
    }

    /// Estimates at controller time `t` into `y_out`, `v_out` (length k each).
    pub fn estimate(
        &self,
        t: f64,
        y_out: &mut [Vector2<f64>],
        v_out: &mut [Vector2<f64>],
    ) -> Result<()> {
        check_len("y_out", self.k, y_out.len())?;
        check_len("v_out", self.k, v_out.len())?;
        check_finite("t", &[t])?;
        for ((tr, yo), vo) in self.trackers.iter().zip(y_out).zip(v_out) {
            let (y, v) = tr.extrapolate(&self.cfg, t)?;
            *yo = y;
            *vo = v;
        }
        Ok(())
    }

    /// The tracker of point `i`, if any.
    pub fn tracker(&self, i: usize) -> Option<&ImagePointTracker> {
        if i < self.k {
            self.trackers.get(i)
        } else {
            None
        }
    }
}

//! Closed-loop metrics, the one implementation both plants use (the Rust runner and, through
//! the bindings, the PyBullet lab): tracking error of the true image of the marker against the
//! law's desired features, torque statistics and frame counts, summarised over the run and over
//! its last 20 %.

use crate::control::servo::Features;
use crate::error::{Result, UvsError};
use crate::sim::camera::{quad_area, quad_centroid};
use crate::wang_liu::N_MAX;
use nalgebra::Vector2;

/// Fraction of the run at its end over which the tracking metrics are taken.
pub const LAST_FRACTION: f64 = 0.2;

/// Summary of a run (the `--metrics` JSON).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    /// RMS image-position error (px) over the last 20 % of the run (true projections).
    pub rms_px_last: f64,
    pub max_px_last: f64,
    /// Centroid-and-area laws only: largest relative area error over the last 20 %.
    pub area_err_rel_last: f64,
    pub max_abs_torque: f64,
    /// Whether every torque stayed within the scenario's limits.
    pub torque_within_limits: bool,
    pub saturated_steps: usize,
    pub steps: usize,
    pub frames: usize,
    pub frames_not_visible: usize,
    pub wall_s: f64,
    pub realtime_factor: f64,
}

/// Accumulates [`Metrics`] one control period at a time (allocation-free).
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    features: Features,
    last_from: usize,
    tau_limit: [f64; N_MAX],
    n: usize,
    sq_sum: f64,
    n_last: usize,
    m: Metrics,
}

impl MetricsAccumulator {
    /// For a run of `steps` periods of a law tracking `features`, with `tau_limit` per joint.
    pub fn new(features: Features, steps: usize, tau_limit: &[f64]) -> Result<Self> {
        let n = tau_limit.len();
        if n == 0 || n > N_MAX {
            return Err(UvsError::Domain {
                arg: "tau_limit",
                reason: "one limit per active joint (1 to 7)",
            });
        }
        if let Features::Points(k) = features {
            if !matches!(k, 1 | 4) {
                return Err(UvsError::Domain {
                    arg: "features",
                    reason: "1 or 4 image points",
                });
            }
        }
        let mut lim = [0.0; N_MAX];
        lim[..n].copy_from_slice(tau_limit);
        Ok(MetricsAccumulator {
            features,
            last_from: (steps as f64 * (1.0 - LAST_FRACTION)) as usize,
            tau_limit: lim,
            n,
            sq_sum: 0.0,
            n_last: 0,
            m: Metrics {
                torque_within_limits: true,
                steps,
                ..Metrics::default()
            },
        })
    }

    /// Tracking error of one period: the true image of the marker's corners `px` against the
    /// law's `desired` features. Centroid and area: `(|c − c_d|, |a − a_d|/a_d)`; one point: the
    /// centroid's distance; four points: `√(Σ|y_i − y_id|²)/2` (the RMS corner error).
    pub fn tracking_error(
        features: Features,
        px: &[Vector2<f64>; 4],
        desired: &[f64],
    ) -> (f64, f64) {
        let centre = quad_centroid(px).unwrap_or_else(Vector2::zeros);
        let d = |i: usize| desired.get(i).copied().unwrap_or(f64::NAN);
        match features {
            Features::CentroidArea => (
                (centre - Vector2::new(d(0), d(1))).norm(),
                (quad_area(px) - d(2)).abs() / d(2),
            ),
            Features::Points(1) => ((centre - Vector2::new(d(0), d(1))).norm(), 0.0),
            Features::Points(_) => (
                (0..4)
                    .map(|i| (px[i] - Vector2::new(d(2 * i), d(2 * i + 1))).norm_squared())
                    .sum::<f64>()
                    .sqrt()
                    / 2.0,
                0.0,
            ),
        }
    }

    /// The measured features of a true image (what the logs' `features` channel holds).
    pub fn features_of(features: Features, px: &[Vector2<f64>; 4], out: &mut Vec<f64>) {
        let centre = quad_centroid(px).unwrap_or_else(Vector2::zeros);
        match features {
            Features::CentroidArea => out.extend_from_slice(&[centre.x, centre.y, quad_area(px)]),
            Features::Points(1) => out.extend_from_slice(centre.as_slice()),
            Features::Points(_) => px.iter().for_each(|p| out.extend_from_slice(p.as_slice())),
        }
    }

    /// The first period of the last 20 % (from which the tracking error counts).
    pub fn last_from(&self) -> usize {
        self.last_from
    }

    /// Records the torques of a period before the last 20 % (the only statistics such a period
    /// contributes).
    pub fn record_torques(&mut self, tau: &[f64]) {
        let lim = &self.tau_limit[..self.n];
        for t in tau {
            self.m.max_abs_torque = self.m.max_abs_torque.max(t.abs());
        }
        if tau
            .iter()
            .zip(lim.iter())
            .any(|(t, l)| t.abs() > l * (1.0 + 1e-12))
        {
            self.m.torque_within_limits = false;
        }
        if tau
            .iter()
            .zip(lim.iter())
            .any(|(t, l)| t.abs() >= l * (1.0 - 1e-12))
        {
            self.m.saturated_steps += 1;
        }
    }

    /// Records period `step`; returns its `(error_px, area_error)`.
    pub fn record(
        &mut self,
        step: usize,
        px: &[Vector2<f64>; 4],
        desired: &[f64],
        tau: &[f64],
    ) -> (f64, f64) {
        let (err, area_err) = Self::tracking_error(self.features, px, desired);
        self.record_torques(tau);
        if step >= self.last_from {
            self.sq_sum += err * err;
            self.n_last += 1;
            self.m.max_px_last = self.m.max_px_last.max(err);
            self.m.area_err_rel_last = self.m.area_err_rel_last.max(area_err);
        }
        (err, area_err)
    }

    /// Counts a captured camera frame.
    pub fn frame_captured(&mut self) {
        self.m.frames += 1;
    }

    /// Counts a delivered frame in which the marker was not (entirely) visible.
    pub fn frame_not_visible(&mut self) {
        self.m.frames_not_visible += 1;
    }

    /// The summary after `wall_s` seconds of wall time for `duration` simulated seconds.
    pub fn finish(mut self, wall_s: f64, duration: f64) -> Metrics {
        self.m.wall_s = wall_s;
        self.m.rms_px_last = if self.n_last > 0 {
            (self.sq_sum / self.n_last as f64).sqrt()
        } else {
            0.0
        };
        self.m.realtime_factor = if wall_s > 0.0 {
            duration / wall_s
        } else {
            f64::INFINITY
        };
        self.m
    }

    /// The summary so far (for partial results).
    pub fn snapshot(&self, wall_s: f64, duration: f64) -> Metrics {
        self.clone().finish(wall_s, duration)
    }
}

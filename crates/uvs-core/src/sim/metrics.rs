//! Closed-loop metrics, the one implementation both plants use (the Rust runner and, through
//! the bindings, the PyBullet lab): tracking error of the true image of the marker against the
//! law's desired features (or, for a joint-space law, of the true joint positions against the
//! desired ones), torque statistics and frame counts, summarised over the run and over its last
//! 20 %.

use crate::control::servo::{Events, Features};
use crate::dynamics::JointLimits;
use crate::error::{Result, UvsError};
use crate::sim::camera::{quad_area, quad_centroid};
use crate::sim::scenario::SuccessConfig;
use crate::wang_liu::N_MAX;
use nalgebra::Vector2;

/// Fraction of the run at its end over which the tracking metrics are taken.
pub const LAST_FRACTION: f64 = 0.2;

/// How far (rad) a joint may be beyond a position limit and still count as within it: a joint
/// that reaches its stop at more than `JOINT_LIMIT_TOL_RAD / dt` (0.1 rad/s at 1 kHz) penetrates
/// it by more than this for one period on both plants (PyBullet's limit constraint acts only
/// once the joint is past the limit, and so does the Rust plant's).
pub const JOINT_LIMIT_TOL_RAD: f64 = 1e-4;
/// Relative tolerance on the velocity limits.
pub const JOINT_VELOCITY_TOL: f64 = 1e-6;

/// Summary of a run (the `--metrics` JSON).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    /// RMS image-position error (px) over the last 20 % of the run (true projections); NaN for
    /// a joint-space law (`joint_space`).
    pub rms_px_last: f64,
    pub max_px_last: f64,
    /// Whether the law tracks joint positions (`Features::Joints`): the joint-tracking metrics
    /// below apply and the image ones do not.
    pub joint_space: bool,
    /// Joint-space laws: RMS over the last 20 % of the joint-tracking error `‖q_d − q‖` (rad,
    /// true joint state; NaN for an image-space law).
    pub joint_rms_last: f64,
    /// Joint-space laws: the largest `|q_d,j − q_j|` of any joint over the last 20 % (rad).
    pub joint_max_last: f64,
    /// Centroid-and-area laws only: largest relative area error over the last 20 %.
    pub area_err_rel_last: f64,
    pub max_abs_torque: f64,
    /// Whether every torque stayed within the scenario's limits.
    pub torque_within_limits: bool,
    pub saturated_steps: usize,
    pub steps: usize,
    pub frames: usize,
    pub frames_not_visible: usize,
    /// Exposed frames lost by the camera (`camera.drop_rate`).
    pub frames_dropped: usize,
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// Whether every joint with position limits stayed within `[lower, upper]` (to
    /// [`JOINT_LIMIT_TOL_RAD`]) and every joint's speed within its URDF velocity limit, over the
    /// whole run (true state of the plant).
    pub joints_within_limits: bool,
    /// The closest any joint came to a position limit (rad; negative: beyond it; `+∞` when no
    /// joint has position limits).
    pub min_joint_margin: f64,
    /// What the controller handled without stopping ([`crate::sim::runner::ScenarioController::events`]).
    pub events: Events,
    /// Whether the run meets the scenario's `[success]` criterion.
    pub success: bool,
    /// Every failed criterion, `"; "`-separated (empty on success).
    pub failure_reason: String,
    /// Simulated time at which the run stopped on an error (`None`: it ran to the end).
    pub aborted_at_s: Option<f64>,
    /// The error that stopped the run (empty if none).
    pub error: String,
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
    /// Position limits (lower, upper; ±∞ for none) and velocity limits (+∞ for none).
    q_lim: [(f64, f64, f64); N_MAX],
    q_out: [bool; N_MAX],
    dq_out: [bool; N_MAX],
    /// The joint positions of the last `record_joints` (a joint-space law's tracking error).
    q_last: [f64; N_MAX],
    joint_names: Vec<String>,
    success: SuccessConfig,
    m: Metrics,
}

/// Sets `m.success` and `m.failure_reason` from the criterion `c`: the run was not aborted,
/// `rms_px_last < rms_px_max` (a joint-space law: `joint_rms_last < joint_rms_max`), and (when
/// required) torques and joints within their limits.
/// `joint_failures` lists, per joint, its name and whether it left its position limits and its
/// velocity limit. The one definition of success of both plants and of `uvs sweep`.
pub fn evaluate_success(m: &mut Metrics, c: &SuccessConfig, joint_failures: &[(&str, bool, bool)]) {
    let mut why: Vec<String> = Vec::new();
    if let Some(t) = m.aborted_at_s {
        why.push(format!("aborted at t = {t:.3} s: {}", m.error));
    }
    if m.joint_space {
        if m.aborted_at_s.is_some() && !m.joint_rms_last.is_finite() {
            // aborted before the last 20 %: no tracking error to judge
        } else if !m.joint_rms_last.is_finite() {
            why.push("joint_rms_last is not finite".into());
        } else if m.joint_rms_last >= c.joint_rms_max {
            why.push(format!(
                "joint_rms_last {:.3e} rad >= {} rad",
                m.joint_rms_last, c.joint_rms_max
            ));
        }
    } else if m.aborted_at_s.is_some() && !m.rms_px_last.is_finite() {
        // aborted before the last 20 %: no tracking error to judge
    } else if !m.rms_px_last.is_finite() {
        why.push("rms_px_last is not finite".into());
    } else if m.rms_px_last >= c.rms_px_max {
        why.push(format!(
            "rms_px_last {:.3} px >= {} px",
            m.rms_px_last, c.rms_px_max
        ));
    }
    if c.require_torques_within_limits && !m.torque_within_limits {
        why.push("torques beyond their limits".into());
    }
    if c.require_joints_within_limits {
        for (name, pos, vel) in joint_failures {
            if *pos {
                why.push(format!("{name} left its limits"));
            }
            if *vel {
                why.push(format!("{name} exceeded its velocity limit"));
            }
        }
    }
    m.success = why.is_empty();
    m.failure_reason = why.join("; ");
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
        match features {
            Features::Points(k) if !matches!(k, 1 | 4) => {
                return Err(UvsError::Domain {
                    arg: "features",
                    reason: "1 or 4 image points",
                });
            }
            Features::Joints(k) if k != n => {
                return Err(UvsError::Domain {
                    arg: "features",
                    reason: "a joint-space law tracks every active joint",
                });
            }
            _ => {}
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
            q_lim: [(f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY); N_MAX],
            q_out: [false; N_MAX],
            dq_out: [false; N_MAX],
            q_last: [f64::NAN; N_MAX],
            joint_names: (1..=n).map(|i| format!("joint {i}")).collect(),
            success: SuccessConfig::default(),
            m: Metrics {
                torque_within_limits: true,
                joints_within_limits: true,
                min_joint_margin: f64::INFINITY,
                joint_space: features.is_joint_space(),
                steps,
                ..Metrics::default()
            },
        })
    }

    /// The accumulator with the arm's joint limits (URDF: position limits where `lower < upper`
    /// and both finite, velocity limits where positive and finite), its joint names (for the
    /// failure reasons) and the scenario's success criterion.
    pub fn with_joints(
        mut self,
        names: &[String],
        limits: &[JointLimits],
        success: &SuccessConfig,
    ) -> Result<Self> {
        if names.len() != self.n || limits.len() != self.n {
            return Err(UvsError::Domain {
                arg: "joint_limits",
                reason: "one name and one limit per active joint",
            });
        }
        for (o, l) in self.q_lim.iter_mut().zip(limits) {
            let pos = l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper;
            let vel = l.velocity.is_finite() && l.velocity > 0.0;
            *o = (
                if pos { l.lower } else { f64::NEG_INFINITY },
                if pos { l.upper } else { f64::INFINITY },
                if vel { l.velocity } else { f64::INFINITY },
            );
        }
        self.joint_names = names.to_vec();
        self.success = success.clone();
        Ok(self)
    }

    /// Records the true joint state of one period (allocation-free); a joint-space law's
    /// tracking error ([`MetricsAccumulator::record`]) is taken against these positions.
    pub fn record_joints(&mut self, q: &[f64], dq: &[f64]) {
        for (i, (&qi, &vi)) in q.iter().zip(dq.iter()).take(self.n).enumerate() {
            self.q_last[i] = qi;
            let (lo, hi, vmax) = self.q_lim[i];
            let margin = (qi - lo).min(hi - qi);
            if margin.is_nan() || margin < -JOINT_LIMIT_TOL_RAD {
                self.q_out[i] = true;
                self.m.joints_within_limits = false;
            }
            if margin < self.m.min_joint_margin || margin.is_nan() {
                self.m.min_joint_margin = margin;
            }
            if vi.is_nan() || vi.abs() > vmax * (1.0 + JOINT_VELOCITY_TOL) {
                self.dq_out[i] = true;
                self.m.joints_within_limits = false;
            }
        }
    }

    /// The controller's event counts at the end of the run (or at its abort).
    pub fn set_events(&mut self, events: Events) {
        self.m.events = events;
    }

    /// Counts an exposed frame the camera dropped.
    pub fn frame_dropped(&mut self) {
        self.m.frames_dropped += 1;
    }

    /// The run stopped at period `step` (time `t`) on `error`: the metrics cover the periods
    /// before it, and the run is not a success.
    pub fn abort(&mut self, step: usize, t: f64, error: &str) {
        self.m.aborted_at_s = Some(t);
        self.m.error = error.to_string();
        self.m.steps = step;
    }

    /// Tracking error of one period: the true image of the marker's corners `px` against the
    /// law's `desired` features. Centroid and area: `(|c − c_d|, |a − a_d|/a_d)`; one point: the
    /// centroid's distance; four points: `√(Σ|y_i − y_id|²)/2` (the RMS corner error). Joint
    /// features are not in the image: `(NaN, 0)` (see [`MetricsAccumulator::joint_error`]).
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
            Features::Joints(_) => (f64::NAN, 0.0),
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

    /// A joint-space law's tracking error: `(‖q_d − q‖, max_j |q_d,j − q_j|)` (rad).
    pub fn joint_error(q: &[f64], desired: &[f64]) -> (f64, f64) {
        let (mut sq, mut mx) = (0.0f64, 0.0f64);
        for (i, qi) in q.iter().enumerate() {
            let e = desired.get(i).copied().unwrap_or(f64::NAN) - qi;
            sq += e * e;
            mx = if e.is_nan() {
                f64::NAN
            } else {
                mx.max(e.abs())
            };
        }
        (sq.sqrt(), mx)
    }

    /// The measured features (what the logs' `features` channel holds): of the true image `px`,
    /// or the joint positions `q` for a joint-space law.
    pub fn features_of(features: Features, px: &[Vector2<f64>; 4], q: &[f64], out: &mut Vec<f64>) {
        let centre = quad_centroid(px).unwrap_or_else(Vector2::zeros);
        match features {
            Features::Joints(n) => out.extend_from_slice(&q[..n.min(q.len())]),
            Features::CentroidArea => out.extend_from_slice(&[centre.x, centre.y, quad_area(px)]),
            Features::Points(1) => out.extend_from_slice(centre.as_slice()),
            Features::Points(_) => px.iter().for_each(|p| out.extend_from_slice(p.as_slice())),
        }
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.n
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

    /// Records period `step`; returns its `(error_px, area_error)` — for a joint-space law
    /// `(‖q_d − q‖ (rad), 0)`, taken against the positions of the last
    /// [`MetricsAccumulator::record_joints`].
    pub fn record(
        &mut self,
        step: usize,
        px: &[Vector2<f64>; 4],
        desired: &[f64],
        tau: &[f64],
    ) -> (f64, f64) {
        self.record_torques(tau);
        if self.features.is_joint_space() {
            let (err, mx) = Self::joint_error(&self.q_last[..self.n], desired);
            if step >= self.last_from {
                self.sq_sum += err * err;
                self.n_last += 1;
                self.m.joint_max_last = if mx.is_nan() {
                    f64::NAN
                } else {
                    self.m.joint_max_last.max(mx)
                };
            }
            return (err, 0.0);
        }
        let (err, area_err) = Self::tracking_error(self.features, px, desired);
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
        let rms = if self.n_last > 0 {
            (self.sq_sum / self.n_last as f64).sqrt()
        } else if self.m.aborted_at_s.is_some() {
            f64::NAN
        } else {
            0.0
        };
        if self.m.joint_space {
            self.m.joint_rms_last = rms;
            self.m.rms_px_last = f64::NAN;
            self.m.max_px_last = f64::NAN;
            self.m.area_err_rel_last = f64::NAN;
        } else {
            self.m.rms_px_last = rms;
            self.m.joint_rms_last = f64::NAN;
            self.m.joint_max_last = f64::NAN;
        }
        self.m.realtime_factor = if wall_s > 0.0 {
            duration / wall_s
        } else {
            f64::INFINITY
        };
        let fails: Vec<(&str, bool, bool)> = (0..self.n)
            .map(|i| (self.joint_names[i].as_str(), self.q_out[i], self.dq_out[i]))
            .collect();
        evaluate_success(&mut self.m, &self.success, &fails);
        self.m
    }

    /// The summary so far (for partial results).
    pub fn snapshot(&self, wall_s: f64, duration: f64) -> Metrics {
        self.clone().finish(wall_s, duration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acc() -> MetricsAccumulator {
        let lim = |lower, upper, velocity| JointLimits {
            lower,
            upper,
            effort: 10.0,
            velocity,
        };
        let names = ["a".to_string(), "b".to_string()];
        MetricsAccumulator::new(Features::Points(1), 10, &[10.0, 10.0])
            .unwrap()
            .with_joints(
                &names,
                &[
                    lim(-1.0, 1.0, 2.0),
                    lim(f64::NEG_INFINITY, f64::INFINITY, 3.0),
                ],
                &SuccessConfig::default(),
            )
            .unwrap()
    }

    #[test]
    fn joint_limits_margins_and_the_verdict() {
        let mut a = acc();
        a.record_joints(&[0.5, 100.0], &[1.0, -2.9]);
        a.record_joints(&[-0.9, -100.0], &[-2.0, 2.9]);
        let m = a.snapshot(1.0, 1.0);
        assert!(m.joints_within_limits && m.success, "{}", m.failure_reason);
        assert!((m.min_joint_margin - 0.1).abs() < 1e-12);
        assert!(m.failure_reason.is_empty());
        // within the tolerance beyond the limit, then beyond it; a speed over its limit
        a.record_joints(&[1.0 + 0.5 * JOINT_LIMIT_TOL_RAD, 0.0], &[0.0, 0.0]);
        assert!(a.snapshot(1.0, 1.0).joints_within_limits);
        a.record_joints(&[1.01, 0.0], &[0.0, 3.1]);
        let m = a.snapshot(1.0, 1.0);
        assert!(!m.joints_within_limits && !m.success);
        assert!((m.min_joint_margin + 0.01).abs() < 1e-12);
        assert_eq!(
            m.failure_reason,
            "a left its limits; b exceeded its velocity limit"
        );
        // the verdict lists every failed criterion, the abort first
        let mut a = acc();
        a.record_torques(&[11.0, 0.0]);
        a.abort(3, 0.25, "singular");
        let m = a.snapshot(1.0, 1.0);
        assert_eq!(m.aborted_at_s, Some(0.25));
        assert_eq!(m.steps, 3);
        assert_eq!(
            m.failure_reason,
            "aborted at t = 0.250 s: singular; torques beyond their limits"
        );
        let mut m = Metrics {
            rms_px_last: 3.2,
            torque_within_limits: true,
            ..Metrics::default()
        };
        evaluate_success(
            &mut m,
            &SuccessConfig::default(),
            &[("joint_6", true, false)],
        );
        assert_eq!(
            m.failure_reason,
            "rms_px_last 3.200 px >= 1 px; joint_6 left its limits"
        );
        let lax = SuccessConfig {
            rms_px_max: 5.0,
            joint_rms_max: 0.01,
            require_torques_within_limits: false,
            require_joints_within_limits: false,
        };
        evaluate_success(&mut m, &lax, &[("joint_6", true, false)]);
        assert!(m.success && m.failure_reason.is_empty());
    }

    #[test]
    fn a_joint_space_law_is_judged_by_its_joint_tracking_error() {
        let lim = JointLimits {
            lower: -1.0,
            upper: 1.0,
            effort: 10.0,
            velocity: 2.0,
        };
        let names = ["a".to_string(), "b".to_string()];
        let strict = SuccessConfig {
            joint_rms_max: 0.004,
            ..SuccessConfig::default()
        };
        let mut a = MetricsAccumulator::new(Features::Joints(2), 10, &[10.0, 10.0])
            .unwrap()
            .with_joints(&names, &[lim, lim], &strict)
            .unwrap();
        assert!(MetricsAccumulator::new(Features::Joints(3), 10, &[10.0, 10.0]).is_err());
        let px = [Vector2::zeros(); 4];
        for step in 0..10 {
            // error (0.003, 0.004): norm 0.005, counted in the last 20 % (steps 8 and 9)
            a.record_joints(&[0.1, 0.2], &[0.0, 0.0]);
            let (e, area) = a.record(step, &px, &[0.103, 0.196], &[1.0, 1.0]);
            assert!((e - 0.005).abs() < 1e-12 && area == 0.0);
        }
        let m = a.snapshot(1.0, 1.0);
        assert!(m.joint_space && m.rms_px_last.is_nan() && m.max_px_last.is_nan());
        assert!((m.joint_rms_last - 0.005).abs() < 1e-12);
        assert!((m.joint_max_last - 0.004).abs() < 1e-12);
        assert!(!m.success);
        assert_eq!(m.failure_reason, "joint_rms_last 5.000e-3 rad >= 0.004 rad");
        let mut m2 = m.clone();
        evaluate_success(&mut m2, &SuccessConfig::default(), &[]);
        assert!(m2.success, "{}", m2.failure_reason);
        // the features of a joint-space law are the joint positions
        let mut out = Vec::new();
        MetricsAccumulator::features_of(Features::Joints(2), &px, &[0.1, 0.2], &mut out);
        assert_eq!(out, vec![0.1, 0.2]);
        // an image law is not judged by joint error
        let mut b = acc();
        b.record_joints(&[0.1, 0.2], &[0.0, 0.0]);
        let m = b.snapshot(1.0, 1.0);
        assert!(!m.joint_space && m.joint_rms_last.is_nan() && m.rms_px_last == 0.0);
    }
}

//! The one servo interface every control law implements, and what the laws share: the camera
//! frame they consume, the desired features they track, and the typed telemetry they expose.
//!
//! A law is built once from its scenario section and a robot model (see
//! [`crate::control::registry`]) and then stepped once per control period with the time, the
//! joint state of the active joints (URDF convention) and the newest camera frame:
//!
//! ```text
//! servo.step(t, dt, q, dq, frame, &mut tau)?;   // allocation-free, never panics
//! let tel = servo.telemetry();                 // status, estimates, Lyapunov value
//! ```
//!
//! A frame is the marker's four detected corners (top-left, top-right, bottom-right,
//! bottom-left) with their capture time; each law extracts the features it needs from them with
//! [`centroid_and_area`] or [`corner_points`] (the one implementation of feature extraction,
//! used by both plants).

use crate::error::{check_finite, Result, UvsError};
use crate::sim::camera::{quad_area, quad_centroid};
use crate::sim::trajectory::{Circle, Translation};
use crate::wang_liu::{K_MAX, N_MAX};
use nalgebra::{Vector2, Vector3};

/// Largest number of camera estimates a law reports in its [`Telemetry`].
pub const MAX_ESTIMATES: usize = 16;
/// Largest number of desired-feature values (2 per image point).
pub const MAX_FEATURES: usize = 2 * K_MAX;

/// The newest camera frame: capture time and the marker's four corners (px).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    pub t_capture: f64,
    pub corners: &'a [Vector2<f64>; 4],
}

/// What a law tracks in the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Features {
    /// The marker's centroid and area (Leite–Lizarralde): 3 values `[u, v, area]`.
    CentroidArea,
    /// `k` image points: the centroid (`k = 1`) or the four corners (`k = 4`); `2k` values.
    Points(usize),
    /// The positions of the `n` active joints (a joint-space law, e.g. `joint-tracking`): `n`
    /// values (rad), no image points.
    Joints(usize),
}

impl Features {
    /// Number of feature values (3, or `2k`).
    pub fn width(self) -> usize {
        match self {
            Features::CentroidArea => 3,
            Features::Points(k) => 2 * k,
            Features::Joints(n) => n,
        }
    }
    /// Number of image points (1 for the centroid and area, 0 for joint positions).
    pub fn points(self) -> usize {
        match self {
            Features::CentroidArea => 1,
            Features::Points(k) => k,
            Features::Joints(_) => 0,
        }
    }
    /// Whether the law tracks joint positions rather than image features.
    pub fn is_joint_space(self) -> bool {
        matches!(self, Features::Joints(_))
    }
}

/// The marker's centroid and area from its corners (the Leite–Lizarralde features).
pub fn centroid_and_area(corners: &[Vector2<f64>; 4]) -> Result<Vector3<f64>> {
    check_finite(
        "frame",
        &[corners[0].x, corners[0].y, corners[1].x, corners[1].y],
    )?;
    check_finite(
        "frame",
        &[corners[2].x, corners[2].y, corners[3].x, corners[3].y],
    )?;
    let c = quad_centroid(corners).ok_or(UvsError::Domain {
        arg: "frame",
        reason: "degenerate marker corners",
    })?;
    Ok(Vector3::new(c.x, c.y, quad_area(corners)))
}

/// The `k` image points of a frame: the centroid (`k = 1`) or the four corners (`k = 4`).
pub fn corner_points(
    k: usize,
    corners: &[Vector2<f64>; 4],
    out: &mut [Vector2<f64>],
) -> Result<()> {
    for c in corners {
        check_finite("frame", c.as_slice())?;
    }
    match k {
        1 if !out.is_empty() => {
            out[0] = quad_centroid(corners).ok_or(UvsError::Domain {
                arg: "frame",
                reason: "degenerate marker corners",
            })?;
            Ok(())
        }
        4 if out.len() >= 4 => {
            out[..4].copy_from_slice(corners);
            Ok(())
        }
        _ => Err(UvsError::Domain {
            arg: "points",
            reason: "1 (the marker centre) or 4 (its corners)",
        }),
    }
}

/// The desired trajectory of a scenario in image space, with the initial corner offsets that
/// four-point laws keep around the moving centre.
#[derive(Debug, Clone, Copy)]
pub enum Trajectory {
    Translation(Translation),
    Circle(Circle),
}

/// Desired features over time.
#[derive(Debug, Clone, Copy)]
pub struct Desired {
    pub trajectory: Trajectory,
    /// Offsets of the four corners from the centroid in the first image.
    pub offsets: [Vector2<f64>; 4],
}

impl Desired {
    /// Centroid `[u, v]` and its velocity at time `t`.
    pub fn centre(&self, t: f64) -> (Vector2<f64>, Vector2<f64>) {
        match self.trajectory {
            Trajectory::Translation(tr) => {
                let (p, dp) = tr.at(t);
                (Vector2::new(p.x, p.y), Vector2::new(dp.x, dp.y))
            }
            Trajectory::Circle(c) => c.at(t),
        }
    }

    /// `[u, v, area]` and its rate (translation trajectories; `None` for a circle).
    pub fn centroid_area(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        match self.trajectory {
            Trajectory::Translation(tr) => Some(tr.at(t)),
            Trajectory::Circle(_) => None,
        }
    }

    /// The `k` desired points and their velocities at `t` (centre, or centre + corner offsets).
    pub fn points(&self, t: f64, k: usize, y: &mut [Vector2<f64>], v: &mut [Vector2<f64>]) {
        let (c, dc) = self.centre(t);
        for i in 0..k.min(y.len()).min(v.len()) {
            y[i] = if k == 1 { c } else { c + self.offsets[i % 4] };
            v[i] = dc;
        }
    }
}

/// The image side every point law shares: the desired points at `t`, the `k` image points of
/// a frame, and the desired features for the telemetry (fixed storage, allocation-free).
#[derive(Debug, Clone)]
pub struct PointReference {
    pub desired: Desired,
    pub k: usize,
    pub pts: [Vector2<f64>; K_MAX],
    pub yd: [Vector2<f64>; K_MAX],
    pub ydd: [Vector2<f64>; K_MAX],
}

impl PointReference {
    pub fn new(desired: Desired, k: usize) -> Self {
        PointReference {
            desired,
            k,
            pts: [Vector2::zeros(); K_MAX],
            yd: [Vector2::zeros(); K_MAX],
            ydd: [Vector2::zeros(); K_MAX],
        }
    }

    /// Updates the desired points for time `t` and extracts the frame's points (if any);
    /// returns whether a frame was given (its points are then in `pts[..k]`).
    pub fn update(&mut self, t: f64, frame: Option<&Frame<'_>>) -> Result<bool> {
        self.desired.points(t, self.k, &mut self.yd, &mut self.ydd);
        match frame {
            Some(f) => {
                corner_points(self.k, f.corners, &mut self.pts)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Writes the desired points into the telemetry's desired features.
    pub fn report(&self, tel: &mut Telemetry) {
        let mut d = [0.0; MAX_FEATURES];
        for i in 0..self.k {
            d[2 * i] = self.yd[i].x;
            d[2 * i + 1] = self.yd[i].y;
        }
        tel.set_desired(&d[..2 * self.k]);
    }
}

/// Counts of the events a servo handled without stopping, since it was built. A law fills the
/// ones that concern it; the scenario wrapper ([`crate::sim::runner::ScenarioController`])
/// adds the law-independent ones (frame timing, joint samples, the joint-limit shield).
/// Allocation-free, `Copy`; [`Events::merge`] adds two counts field by field.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Events {
    /// Frames passed to the law's update.
    pub frames_accepted: u64,
    /// Frames rejected as repeated or out of order (capture time not after the last accepted).
    pub frames_stale: u64,
    /// Frames rejected as stamped in the future (capture time after the step's time).
    pub frames_future: u64,
    /// Frames rejected by the law's innovation gate (an outlier detection).
    pub frames_outlier: u64,
    /// Frames rejected as unusable (degenerate corners, a point behind the estimated camera).
    pub frames_invalid: u64,
    /// Times vision was lost (no accepted frame for longer than the law's timeout).
    pub vision_lost: u64,
    /// Control periods spent holding the arm without vision.
    pub hold_steps: u64,
    /// Control periods whose image Jacobian was too ill-conditioned for the plain inverse and
    /// was regularised.
    pub regularised_steps: u64,
    /// Control periods in which a parameter projection or bound clipped the adaptation.
    pub projection_steps: u64,
    /// Control periods in which the adaptation was frozen (dead zone, hold, gate).
    pub adaptation_frozen_steps: u64,
    /// Joint samples rejected as physically impossible (replaced by the prediction).
    pub joint_samples_rejected: u64,
    /// Control periods in which the joint-limit shield changed a torque.
    pub joint_limit_steps: u64,
    /// Control periods in which the rank barrier (Wang & Liu eq. (26)) was active:
    /// `|p(θ̂)| ≤ ε`, so `∂U/∂θ̂ ≠ 0` pushed the estimate away from rank < 3.
    pub barrier_steps: u64,
}

impl Events {
    /// Field names, in the order of [`Events::values`].
    pub const NAMES: [&'static str; 13] = [
        "frames_accepted",
        "frames_stale",
        "frames_future",
        "frames_outlier",
        "frames_invalid",
        "vision_lost",
        "hold_steps",
        "regularised_steps",
        "projection_steps",
        "adaptation_frozen_steps",
        "joint_samples_rejected",
        "joint_limit_steps",
        "barrier_steps",
    ];

    /// The counts, in the order of [`Events::NAMES`].
    pub fn values(&self) -> [u64; 13] {
        [
            self.frames_accepted,
            self.frames_stale,
            self.frames_future,
            self.frames_outlier,
            self.frames_invalid,
            self.vision_lost,
            self.hold_steps,
            self.regularised_steps,
            self.projection_steps,
            self.adaptation_frozen_steps,
            self.joint_samples_rejected,
            self.joint_limit_steps,
            self.barrier_steps,
        ]
    }

    /// The field-by-field sum of two counts.
    pub fn merge(&self, o: &Events) -> Events {
        Events {
            frames_accepted: self.frames_accepted + o.frames_accepted,
            frames_stale: self.frames_stale + o.frames_stale,
            frames_future: self.frames_future + o.frames_future,
            frames_outlier: self.frames_outlier + o.frames_outlier,
            frames_invalid: self.frames_invalid + o.frames_invalid,
            vision_lost: self.vision_lost + o.vision_lost,
            hold_steps: self.hold_steps + o.hold_steps,
            regularised_steps: self.regularised_steps + o.regularised_steps,
            projection_steps: self.projection_steps + o.projection_steps,
            adaptation_frozen_steps: self.adaptation_frozen_steps + o.adaptation_frozen_steps,
            joint_samples_rejected: self.joint_samples_rejected + o.joint_samples_rejected,
            joint_limit_steps: self.joint_limit_steps + o.joint_limit_steps,
            barrier_steps: self.barrier_steps + o.barrier_steps,
        }
    }
}

/// Everything a law reports after a step, in one typed struct (no per-kind accessors).
#[derive(Debug, Clone, PartialEq)]
pub struct Telemetry {
    /// Whether the last step had a recent enough camera frame.
    pub vision_ok: bool,
    /// Whether any torque was clamped at its limit in the last step.
    pub saturated: bool,
    /// Desired features after the last step (`[u, v, area]` or `2k` point coordinates).
    pub desired: [f64; MAX_FEATURES],
    pub n_desired: usize,
    /// Camera estimates (Leite `[â⊥ (6), â_z (3)]`, Wang–Liu `θ̂` (11), none for IBVS).
    pub estimates: [f64; MAX_ESTIMATES],
    pub n_estimates: usize,
    /// Distance of the camera estimate from the truth the law was built with (0 if none).
    pub estimate_error: f64,
    /// The law's Lyapunov function at the truth (NaN where it cannot be evaluated; 0 if none).
    pub lyapunov: f64,
    /// The terms of the law's Lyapunov function where it has them (Wang–Liu (38): `[½s_qᵀHs_q,
    /// ½ΔθᵀΓΔθ, ½ΔφᵀK4Δφ, ½‖θ̂ − θ̂_prev‖²_Γ]`, the last the Euler step since the previous
    /// refresh); zeros otherwise.
    pub lyapunov_terms: [f64; 4],
    /// Observer error `e_o` (Leite) or zeros.
    pub observer_error: [f64; 2],
    /// Observer estimate `p̂_xy` (Leite only).
    pub p_hat_xy: Option<[f64; 2]>,
    /// What the law handled without stopping (cumulative; see [`Events`]).
    pub events: Events,
}

impl Default for Telemetry {
    fn default() -> Self {
        Telemetry {
            vision_ok: false,
            saturated: false,
            desired: [0.0; MAX_FEATURES],
            n_desired: 0,
            estimates: [0.0; MAX_ESTIMATES],
            n_estimates: 0,
            estimate_error: 0.0,
            lyapunov: 0.0,
            lyapunov_terms: [0.0; 4],
            observer_error: [0.0; 2],
            p_hat_xy: None,
            events: Events::default(),
        }
    }
}

impl Telemetry {
    /// The desired features as a slice.
    pub fn desired(&self) -> &[f64] {
        &self.desired[..self.n_desired]
    }
    /// The camera estimates as a slice.
    pub fn estimates(&self) -> &[f64] {
        &self.estimates[..self.n_estimates]
    }
    /// Copies `values` into the desired features.
    pub fn set_desired(&mut self, values: &[f64]) {
        let n = values.len().min(MAX_FEATURES);
        self.desired[..n].copy_from_slice(&values[..n]);
        self.n_desired = n;
    }
    /// Copies `values` into the estimates.
    pub fn set_estimates(&mut self, values: &[f64]) {
        let n = values.len().min(MAX_ESTIMATES);
        self.estimates[..n].copy_from_slice(&values[..n]);
        self.n_estimates = n;
    }
}

/// A control law behind one interface: built from its scenario section and a robot model,
/// stepped at the control rate. Implementations allocate nothing in `step` and `telemetry`,
/// never panic, and return an error only when they cannot produce a torque.
pub trait Servo: Send {
    /// The law's registry name (`"leite"`, `"wang-liu"`, `"ibvs"`, …).
    fn kind(&self) -> &'static str;
    /// Number of active joints the law drives.
    fn dof(&self) -> usize;
    /// What the law tracks: image features, or joint positions for a joint-space law.
    fn features(&self) -> Features;
    /// Names of the camera estimates of [`Telemetry::estimates`].
    fn estimate_names(&self) -> &'static [&'static str] {
        &[]
    }
    /// One control period at time `t` (length `dt`): `q`, `dq` of the active joints (URDF
    /// convention, length [`Servo::dof`]), the newest camera frame if one arrived since the last
    /// step; writes the saturated torques to `tau` (length [`Servo::dof`]).
    fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        frame: Option<Frame<'_>>,
        tau: &mut [f64],
    ) -> Result<()>;
    /// The telemetry of the last step (the Lyapunov value and estimate error are evaluated
    /// here, not in `step`).
    fn telemetry(&mut self) -> &Telemetry;
    /// The telemetry as the last step left it (its desired features; the other fields as of the
    /// last [`Servo::telemetry`] call), evaluating nothing.
    fn last_telemetry(&self) -> &Telemetry;
    /// The law's current estimate of the robot's dynamic parameters (10 per body, the URDF
    /// model's order), or empty if it adapts none (the default). For offline identification.
    fn dynamics_estimate(&self) -> &[f64] {
        &[]
    }
}

/// Checks the joint-state arguments of a [`Servo::step`].
pub fn check_joint_args(
    n: usize,
    t: f64,
    dt: f64,
    q: &[f64],
    dq: &[f64],
    tau: &[f64],
) -> Result<()> {
    crate::error::check_len("q", n, q.len())?;
    crate::error::check_len("dq", n, dq.len())?;
    crate::error::check_len("tau", n, tau.len())?;
    check_finite("t", &[t])?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(UvsError::Domain {
            arg: "dt",
            reason: "must be positive and finite",
        });
    }
    check_finite("q", q)?;
    check_finite("dq", dq)?;
    if n > N_MAX {
        return Err(UvsError::Domain {
            arg: "q",
            reason: "at most 7 active joints",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Events::merge` is the field-by-field sum (distinct counts in every field, both orders).
    #[test]
    fn merge_is_the_field_by_field_sum() {
        let mut a = Events::default();
        let mut b = Events::default();
        for (i, (fa, fb)) in [
            (&mut a.frames_accepted, &mut b.frames_accepted),
            (&mut a.frames_stale, &mut b.frames_stale),
            (&mut a.frames_future, &mut b.frames_future),
            (&mut a.frames_outlier, &mut b.frames_outlier),
            (&mut a.frames_invalid, &mut b.frames_invalid),
            (&mut a.vision_lost, &mut b.vision_lost),
            (&mut a.hold_steps, &mut b.hold_steps),
            (&mut a.regularised_steps, &mut b.regularised_steps),
            (&mut a.projection_steps, &mut b.projection_steps),
            (
                &mut a.adaptation_frozen_steps,
                &mut b.adaptation_frozen_steps,
            ),
            (&mut a.joint_samples_rejected, &mut b.joint_samples_rejected),
            (&mut a.joint_limit_steps, &mut b.joint_limit_steps),
            (&mut a.barrier_steps, &mut b.barrier_steps),
        ]
        .into_iter()
        .enumerate()
        {
            *fa = 1000 * (i as u64 + 1);
            *fb = i as u64 + 1;
        }
        let want: Vec<u64> = (1..=13).map(|i| 1001 * i).collect();
        assert_eq!(a.merge(&b).values().to_vec(), want);
        assert_eq!(b.merge(&a).values().to_vec(), want);
        assert_eq!(a.merge(&Events::default()), a);
    }
}

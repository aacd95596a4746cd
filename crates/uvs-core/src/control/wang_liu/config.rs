//! The Wang & Liu law behind the [`Servo`] interface: its `[controller]` section, its builder
//! (initial projection-matrix estimate from the scenario's truth and errors, Γ scaled to the
//! scene) and its registry entry. Any arm of 1–7 active joints; a redundant arm (`n > 2k`) gets
//! the joint-centring null-space task.

use super::WangLiuController;
use crate::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use crate::control::servo::{check_joint_args, Features, Frame, PointReference, Servo, Telemetry};
use crate::control::NullSpaceTask;
use crate::error::{Result, UvsError};
use crate::sim::camera::PinholeCamera;
use crate::wang_liu::{
    m_from_theta, potential::singularity_measure, regressor_w, theta_from_m, AdaptiveLaw,
    AlphaBetaConfig, Dims, ImageVelocityEstimator, InnovationGate, JointVector, PinvConfig,
    PotentialParams, RobustParams, Theta, TrackerStart, WangLiu, WangLiuGains, WangLiuModel,
    N_THETA,
};
use nalgebra::{Matrix3, Matrix3x4, Rotation3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The registry entry.
pub const LAW: LawEntry = LawEntry {
    kind: "wang-liu",
    summary: "Wang & Liu: adaptive depth-independent IBVS, 11 projection parameters, dynamics",
    normalize,
    build,
};

fn default_timeout() -> f64 {
    0.1
}
fn default_law() -> String {
    "robust".to_string()
}
fn default_min_depth_ratio() -> f64 {
    RobustParams::default().min_depth_ratio
}
fn default_ball_ratio() -> f64 {
    RobustParams::default().ball_ratio
}
fn default_dead_zone_sigmas() -> f64 {
    RobustParams::default().dead_zone_sigmas
}
fn default_adapt_xi() -> f64 {
    0.9
}
fn default_gate_px() -> f64 {
    15.0
}
fn default_gate_sigmas() -> f64 {
    6.0
}
fn default_gate_max_rejects() -> u32 {
    12
}
fn default_hold_gain() -> f64 {
    2.0
}
fn default_xi() -> f64 {
    0.6
}
fn default_tracker_start() -> String {
    "rest".to_string()
}
fn default_null_target() -> String {
    "center".to_string()
}
fn default_null_gain() -> f64 {
    0.5
}

/// `[controller]` of `kind = "wang-liu"`: gains of eqs. (11), (26)–(27), (32)–(34).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WangLiuConfig {
    /// Feature points: 1 (the marker centre) or 4 (its corners).
    pub points: usize,
    pub lambda: f64,
    /// diag K1: one entry per active joint (or one entry for all).
    pub k1: Vec<f64>,
    pub k2: f64,
    pub k3: f64,
    /// Γ of eq. (32) is `gamma · diag(scale)`, the scale making every parameter's rate
    /// commensurate (see `docs/theory.md`).
    pub gamma: f64,
    pub b1: f64,
    pub b2: f64,
    /// K4 of eq. (33) (scalar times identity).
    pub k4: f64,
    pub qddot_r_tau: f64,
    /// Form of eq. (32): `"robust"` (default; `docs/theory.md`, "The robust law"),
    /// `"implementable"` (exact V̇ of (43) with the measured ẏ in the regressor) or `"printed"`
    /// (the seed's (32) with estimated depths; no Lyapunov argument, erratum WL-E6).
    #[serde(default = "default_law")]
    pub law: String,
    /// Robust law: `z_min` of the depth half-spaces as a fraction of the first estimated depth.
    #[serde(default = "default_min_depth_ratio")]
    pub min_depth_ratio: f64,
    /// Robust law: radius of the Γ-ball around θ̂(0), as a multiple of `‖θ̂(0)‖_Γ`.
    #[serde(default = "default_ball_ratio")]
    pub ball_ratio: f64,
    /// Robust law: dead zone of the projection error in multiples of the measured noise.
    #[serde(default = "default_dead_zone_sigmas")]
    pub dead_zone_sigmas: f64,
    /// Robust law: fixed part of the dead zone (px).
    #[serde(default)]
    pub dead_zone_px: f64,
    /// Robust law: gain B3 of the velocity-prediction term (0 disables it).
    #[serde(default)]
    pub b3: f64,
    /// Robust law: also integrate the printed regression terms of (32) (no Lyapunov argument).
    #[serde(default)]
    pub printed_terms: bool,
    /// Robust law: forgetting time (s) of the information filter (0: Γ-gradient instead; R9).
    #[serde(default = "default_memory_s")]
    pub memory_s: f64,
    /// Robust law: prior weight of the information filter, in first-frame informations.
    #[serde(default = "default_prior_frames")]
    pub prior_frames: f64,
    /// Robust law: prior of the image-offset parameters m14, m24 relative to Γ (R9a).
    #[serde(default = "default_offset_prior_ratio")]
    pub offset_prior_ratio: f64,
    /// Robust law: keep θ̂ out of the rank barrier's inner branch across steps (R10).
    #[serde(default = "default_true")]
    pub rank_guard: bool,
    /// Robust law: discount ξ of the smoother α–β–γ tracker whose velocities feed the
    /// velocity-prediction term.
    #[serde(default = "default_adapt_xi")]
    pub adapt_velocity_xi: f64,
    /// Innovation gate (robust law): a frame whose point moved more than `gate_px +
    /// gate_sigmas·σ̂` from the tracker's prediction is an outlier; `gate_max_rejects`
    /// consecutive outliers restart the trackers.
    #[serde(default = "default_gate_px")]
    pub gate_px: f64,
    #[serde(default = "default_gate_sigmas")]
    pub gate_sigmas: f64,
    #[serde(default = "default_gate_max_rejects")]
    pub gate_max_rejects: u32,
    /// Joint stiffness (1/s) of the hold without vision: `τ = ĝ − K1(q̇ + k_h(q − q_hold))`.
    #[serde(default = "default_hold_gain")]
    pub hold_gain: f64,
    /// Image-velocity tracker memory ξ of the fading-memory α–β filter.
    #[serde(default = "default_xi")]
    pub velocity_xi: f64,
    /// How both image trackers start and restart: `"rest"` (default: v̂ = â = 0) or
    /// `"differences"` (finite differences of the first samples) — [`TrackerStart`].
    #[serde(default = "default_tracker_start")]
    pub tracker_start: String,
    #[serde(default = "default_timeout")]
    pub sample_timeout: f64,
    /// Gain of the joint-centring null-space task (redundant arms only; 0 disables it).
    #[serde(default = "default_null_gain")]
    pub null_space_gain: f64,
    /// What the null-space task pulls the joints towards: `"center"` (the middle of each
    /// range, the default) or `"initial"` (the initial configuration) — [`NullSpaceTask`].
    #[serde(default = "default_null_target")]
    pub null_space_target: String,
    /// ε of the rank barrier, eqs. (26)–(27), as a fraction of `|p(θ̂(0))|` (0 < r < 1; φ = ε/4,
    /// see [`PotentialParams::relative_to`]).
    #[serde(default = "default_barrier_ratio")]
    pub barrier_ratio: f64,
    /// Refuse to build when K2 is below the corrected bound of eq. (44) (erratum WL-E17),
    /// `σξ√(2V(0)/γ_min)` with σ = `k2_sigma`, V(0) of eq. (38) at the start (the arm at rest,
    /// `s_q = 0`, Δθ in the Γ-metric) — [`check_k2`].
    #[serde(default)]
    pub k2_check: bool,
    #[serde(default = "default_k2_sigma")]
    pub k2_sigma: f64,
    /// Integral action on the image error (R11): gain λ_i (1/s²; 0: off) and the limit of
    /// `λ_i‖z_i‖` (px/s).
    #[serde(default)]
    pub integral_gain: f64,
    #[serde(default = "default_integral_limit")]
    pub integral_limit: f64,
}

fn default_integral_limit() -> f64 {
    20.0
}

fn default_k2_sigma() -> f64 {
    1.1
}

fn default_true() -> bool {
    true
}
fn default_barrier_ratio() -> f64 {
    0.5
}

fn default_memory_s() -> f64 {
    RobustParams::default().memory_s
}
fn default_prior_frames() -> f64 {
    RobustParams::default().prior_frames
}
fn default_offset_prior_ratio() -> f64 {
    RobustParams::default().offset_prior_ratio
}

/// The [`TrackerStart`] named by `controller.tracker_start`.
fn tracker_start(name: &str) -> Option<TrackerStart> {
    match name {
        "rest" => Some(TrackerStart::Rest),
        "differences" => Some(TrackerStart::Differences),
        _ => None,
    }
}

fn validate(c: &WangLiuConfig) -> Result<()> {
    let bad = |m: &str| Err(UvsError::Model(format!("scenario: controller.{m}")));
    if !matches!(c.points, 1 | 4) {
        return bad("points must be 1 or 4");
    }
    if !matches!(c.law.as_str(), "robust" | "implementable" | "printed") {
        return bad("law must be \"robust\", \"implementable\" or \"printed\"");
    }
    if !matches!(c.null_space_target.as_str(), "center" | "initial") {
        return bad("null_space_target must be \"center\" or \"initial\"");
    }
    if tracker_start(&c.tracker_start).is_none() {
        return bad("tracker_start must be \"rest\" or \"differences\"");
    }
    if !(c.integral_gain.is_finite()
        && c.integral_gain >= 0.0
        && c.integral_limit.is_finite()
        && c.integral_limit > 0.0)
    {
        return bad("integral_gain must be non-negative and integral_limit positive");
    }
    if !(c.k2_sigma.is_finite() && c.k2_sigma > 1.0) {
        return bad("k2_sigma must be greater than 1");
    }
    if !(c.barrier_ratio.is_finite() && c.barrier_ratio > 0.0 && c.barrier_ratio < 1.0) {
        return bad("barrier_ratio must be in (0, 1)");
    }
    if !(c.hold_gain.is_finite() && c.hold_gain >= 0.0) {
        return bad("hold_gain must be non-negative");
    }
    if !(c.gate_px.is_finite()
        && c.gate_px > 0.0
        && c.gate_sigmas.is_finite()
        && c.gate_sigmas >= 0.0)
    {
        return bad("gate_px must be positive and gate_sigmas non-negative");
    }
    robust_params(c)
        .validate()
        .map_err(|e| UvsError::Model(format!("scenario: controller: {e}")))?;
    if c.k1.is_empty() || c.k1.len() > crate::wang_liu::N_MAX {
        return bad("k1 must hold one gain per active joint (or one for all)");
    }
    if !(c.null_space_gain.is_finite() && c.null_space_gain >= 0.0) {
        return bad("null_space_gain must be non-negative");
    }
    Ok(())
}

fn robust_params(c: &WangLiuConfig) -> RobustParams {
    RobustParams {
        min_depth_ratio: c.min_depth_ratio,
        ball_ratio: c.ball_ratio,
        dead_zone_sigmas: c.dead_zone_sigmas,
        dead_zone_px: c.dead_zone_px,
        b3: c.b3,
        printed_terms: c.printed_terms,
        memory_s: c.memory_s,
        prior_frames: c.prior_frames,
        offset_prior_ratio: c.offset_prior_ratio,
        rank_guard: c.rank_guard,
    }
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<WangLiuConfig>("wang-liu", t, validate)
}

/// A per-joint gain list: `n` entries, or one broadcast to all.
pub fn joint_gains(arg: &str, v: &[f64], n: usize) -> Result<JointVector> {
    let mut out = JointVector::zeros();
    match v.len() {
        1 => out.as_mut_slice()[..n].fill(v[0]),
        m if m == n => out.as_mut_slice()[..n].copy_from_slice(v),
        m => {
            return Err(UvsError::Model(format!(
                "scenario: controller.{arg}: {m} gains for {n} active joints (give {n}, or 1)"
            )))
        }
    }
    Ok(out)
}

/// Names of the camera estimates in the telemetry (θ of eq. (2), `m34` fixed).
pub const ESTIMATE_NAMES: [&str; N_THETA] = [
    "m11", "m12", "m13", "m14", "m21", "m22", "m23", "m24", "m31", "m32", "m33",
];

/// A camera estimate: intrinsics scaled by `1 + e`, rotated by `rot_deg` about a fixed oblique
/// axis and shifted by `e` times 10 cm along it.
pub fn perturbed_camera(cam: &PinholeCamera, e: f64, rot_deg: f64) -> Matrix3x4<f64> {
    let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
    let r = Rotation3::from_axis_angle(&axis, rot_deg.to_radians());
    let k = Matrix3::new(
        cam.fx * (1.0 + e),
        0.0,
        cam.cx * (1.0 + e),
        0.0,
        cam.fy * (1.0 + e),
        cam.cy * (1.0 - e),
        0.0,
        0.0,
        1.0,
    );
    let r_cw = r.matrix() * cam.r_cw;
    let t = r.matrix() * cam.t_cw + axis.into_inner() * (0.1 * e);
    let mut rt = Matrix3x4::zeros();
    rt.fixed_columns_mut::<3>(0).copy_from(&r_cw);
    rt.set_column(3, &t);
    k * rt
}

/// The feature points in the tip link's frame: the marker centre, or its four corners.
pub fn feature_points(ctx: &BuildContext<'_>, k: usize) -> Vec<[f64; 3]> {
    if k == 1 {
        vec![ctx.marker_centre]
    } else {
        ctx.marker_corners.to_vec()
    }
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let g: WangLiuConfig = parse_config(table)?;
    let s = ctx.scenario;
    let cam = ctx.camera;
    let n = ctx.model.dof();
    let k = g.points;
    let e = s.estimates.camera_error;
    let m_true = cam.projection_matrix();
    let m0 = match &s.estimates.theta {
        Some(v) if v.len() == N_THETA + 1 => {
            m_from_theta(&Theta::from_column_slice(&v[..N_THETA]), v[N_THETA])
        }
        Some(_) => {
            return Err(UvsError::Model(
                "estimates.theta must hold the 12 entries of M, row-major".into(),
            ))
        }
        None => perturbed_camera(cam, e, s.estimates.camera_rotation_deg),
    };
    let m34 = m0[(2, 3)];
    let theta0 = theta_from_m(&m0);
    let theta_true = theta_from_m(&(m_true * (m34 / m_true[(2, 3)])));
    let pts_local = feature_points(ctx, k);
    // Γ scaled per parameter by the projection-error regressor at the start (eq. 31).
    let pose = crate::dynamics::link_pose(
        ctx.model,
        &mut crate::dynamics::Data::new(ctx.model),
        ctx.q0,
        ctx.model.link_index(ctx.model.tip_link())?,
    )?;
    let mut scale = Theta::zeros();
    for p in &pts_local {
        let x = pose.apply_point(&Vector3::from(*p));
        // A coordinate near zero (a point on a coordinate plane of the base frame) would give
        // its parameters a vanishing Γ, i.e. an unbounded rate: floor each coordinate's
        // magnitude at 10 % of the point's distance from the origin for the scaling.
        let floor = 0.1 * x.norm();
        let x = x.map(|c| {
            if c.abs() >= floor {
                c
            } else {
                floor.copysign(c)
            }
        });
        let y = cam
            .project(&x)
            .unwrap_or_else(|| Vector2::new(cam.cx, cam.cy));
        let w = regressor_w(&x, &y);
        for j in 0..N_THETA {
            scale[j] += w[(0, j)].powi(2) + w[(1, j)].powi(2);
        }
    }
    let law = match g.law.as_str() {
        "printed" => AdaptiveLaw::Printed,
        "implementable" => AdaptiveLaw::Implementable,
        _ => AdaptiveLaw::Robust,
    };
    // The robust law regularises instead of erroring: the damped pseudo-inverse all the way
    // down (only a zero Q̂ is left, and it is held).
    let pinv = if law == AdaptiveLaw::Robust {
        PinvConfig {
            singular_tol: 0.0,
            ..PinvConfig::default()
        }
    } else {
        PinvConfig::default()
    };
    let k1 = joint_gains("k1", &g.k1, n)?;
    let wl_model = WangLiuModel {
        dims: Dims::new(k, n)?,
        m34,
        gains: WangLiuGains {
            lambda: g.lambda,
            k1,
            k2: g.k2,
            k3: g.k3,
            gamma: scale * g.gamma,
            b1: Vector2::repeat(g.b1),
            b2: Theta::repeat(g.b2),
        },
        potential: PotentialParams::relative_to(singularity_measure(&theta0), g.barrier_ratio)?,
        pinv,
        qddot_r_tau: g.qddot_r_tau,
        law,
    };
    let mut wl = WangLiu::new(wl_model, theta0)?;
    wl.set_robust(robust_params(&g))?;
    let start = tracker_start(&g.tracker_start).unwrap_or_default();
    let vel = ImageVelocityEstimator::new(
        AlphaBetaConfig {
            start,
            ..AlphaBetaConfig::fading_memory(g.velocity_xi, g.sample_timeout, g.sample_timeout)
        },
        k,
    )?;
    let null_space = (n > 2 * k && g.null_space_gain > 0.0)
        .then(|| {
            if g.null_space_target == "initial" {
                NullSpaceTask::toward(g.null_space_gain, ctx.q0, ctx.model.joint_limits())
            } else {
                NullSpaceTask::from_limits(g.null_space_gain, ctx.model.joint_limits())
            }
        })
        .transpose()?;
    let ctl = WangLiuController::new(
        wl,
        ctx.model.clone(),
        ctx.model.tip_link(),
        &pts_local,
        ctx.phi0,
        g.k4,
        ctx.tau_limit,
        g.sample_timeout,
        vel,
        null_space,
    )?;
    let mut ctl = ctl;
    if law == AdaptiveLaw::Robust {
        ctl.set_gate(InnovationGate {
            px: g.gate_px,
            sigmas: g.gate_sigmas,
            max_rejects: g.gate_max_rejects,
        })?;
        ctl.set_hold_gain(g.hold_gain)?;
        ctl.set_integral(g.integral_gain, g.integral_limit)?;
        ctl.set_adaptation_estimator(ImageVelocityEstimator::new(
            AlphaBetaConfig {
                start,
                ..AlphaBetaConfig::fading_memory(
                    g.adapt_velocity_xi,
                    g.sample_timeout,
                    g.sample_timeout,
                )
            },
            k,
        )?);
    }
    let phi_true = ctx.model.parameters().to_vec();
    if g.k2_check {
        check_k2(&mut ctl, ctx.q0, &theta_true, &phi_true, g.k2_sigma)?;
    }
    Ok(Box::new(WangLiuServo {
        ctl,
        theta_true,
        phi_true,
        refs: PointReference::new(ctx.desired, k),
        n,
        q: [0.0; crate::wang_liu::N_MAX],
        tel: Telemetry::default(),
    }))
}

/// Wang & Liu eq. (44), corrected (erratum WL-E17), checked when a scenario is built:
/// `K2 ≥ σξ√(2V(0)/γ_min)` ([`crate::wang_liu::potential::k2_lower_bound`]) with V(0) of
/// eq. (38) before the first step — the arm at rest (`s_q = 0`), `½ΔθᵀΓΔθ + ½ΔφᵀK4Δφ` against
/// the simulation's truth. The condition makes the potential term of (43) non-positive on the
/// whole sublevel set `V ≤ V(0)`; it is exact for `law = "implementable"` (whose V̇ is (43)) and a
/// condition at t = 0 only for the robust law, whose camera term changes metric at the first
/// frame (R9). Returns the bound; a K2 below it is a [`UvsError::Model`] naming both numbers.
pub fn check_k2(
    ctl: &mut WangLiuController,
    q0: &[f64],
    theta_true: &Theta,
    phi_true: &[f64],
    sigma: f64,
) -> Result<f64> {
    let dtheta = ctl.kinematic().theta_hat() - theta_true;
    let g = &ctl.kinematic().model().gains;
    let (gamma, b2, k2) = (g.gamma, g.b2, g.k2);
    ctl.lyapunov(q0, theta_true, phi_true)?;
    let v_dyn = ctl.lyapunov_terms()[2];
    let v_cam = 0.5 * dtheta.component_mul(&gamma).dot(&dtheta);
    let bound = crate::wang_liu::potential::k2_lower_bound(v_cam + v_dyn, &gamma, &b2, sigma)?;
    if k2 < bound {
        return Err(UvsError::Model(format!(
            "scenario: controller.k2 = {k2:e} is below the bound of eq. (44) (corrected, \
             WL-E17): K2 >= sigma*xi*sqrt(2V(0)/gamma_min) = {bound:e} (V(0) = {:e}, sigma = \
             {sigma}); raise k2 or set k2_check = false",
            v_cam + v_dyn
        )));
    }
    Ok(bound)
}

/// [`WangLiuController`] behind [`Servo`], with the truth its telemetry compares against.
pub struct WangLiuServo {
    ctl: WangLiuController,
    theta_true: Theta,
    phi_true: Vec<f64>,
    refs: PointReference,
    n: usize,
    q: [f64; crate::wang_liu::N_MAX],
    tel: Telemetry,
}

impl WangLiuServo {
    /// The controller itself.
    pub fn controller(&self) -> &WangLiuController {
        &self.ctl
    }
    /// The controller itself, mutable (tests and benchmarks step it directly).
    pub fn controller_mut(&mut self) -> &mut WangLiuController {
        &mut self.ctl
    }
}

impl Servo for WangLiuServo {
    fn kind(&self) -> &'static str {
        "wang-liu"
    }
    fn dof(&self) -> usize {
        self.n
    }
    fn features(&self) -> Features {
        Features::Points(self.refs.k)
    }
    fn estimate_names(&self) -> &'static [&'static str] {
        &ESTIMATE_NAMES
    }
    fn dynamics_estimate(&self) -> &[f64] {
        self.ctl.phi_hat()
    }

    fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        frame: Option<Frame<'_>>,
        tau: &mut [f64],
    ) -> Result<()> {
        let (k, n) = (self.refs.k, self.n);
        check_joint_args(n, t, dt, q, dq, tau)?;
        let r = &mut self.refs;
        let sample = r
            .update(t, frame.as_ref())?
            .then(|| (frame.map_or(0.0, |f| f.t_capture), &r.pts[..k]));
        let out = self
            .ctl
            .step(t, dt, q, dq, sample, &r.yd[..k], &r.ydd[..k])?;
        tau.copy_from_slice(&out.as_slice()[..n]);
        self.q[..n].copy_from_slice(q);
        self.refs.report(&mut self.tel);
        self.tel.events = self.ctl.events();
        Ok(())
    }

    fn last_telemetry(&self) -> &Telemetry {
        &self.tel
    }

    fn telemetry(&mut self) -> &Telemetry {
        let n = self.n;
        let q = self.q;
        self.tel.lyapunov = self
            .ctl
            .lyapunov(&q[..n], &self.theta_true, &self.phi_true)
            .unwrap_or(f64::NAN);
        self.tel.lyapunov_terms = self.ctl.lyapunov_terms();
        let st = self.ctl.status();
        self.tel.vision_ok = st.vision_ok;
        self.tel.saturated = st.saturated;
        let wl = self.ctl.kinematic();
        self.tel.set_estimates(wl.theta_hat().as_slice());
        let m34 = wl.model().m34;
        let mt = m_from_theta(&self.theta_true, m34);
        let me = m_from_theta(wl.theta_hat(), m34);
        self.tel.estimate_error = (me / me.norm() - mt / mt.norm()).norm();
        &self.tel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> toml::Table {
        toml::from_str(
            "kind = \"wang-liu\"\npoints = 1\nlambda = 15.0\nk1 = [1.0, 1.0, 0.2]\nk2 = 1e-6\n\
             k3 = 1e-6\ngamma = 3e-6\nb1 = 2e-6\nb2 = 1e-9\nk4 = 100.0\nqddot_r_tau = 0.01\n",
        )
        .unwrap()
    }

    fn with(key: &str, v: toml::Value) -> Result<toml::Table> {
        let mut t = base();
        t.insert(key.into(), v);
        normalize(&t)
    }

    /// One rejection per rule of `validate`, and the accepted boundary values.
    #[test]
    fn validate_rejects_each_rule() {
        use toml::Value::{Array, Float, Integer, String as S};
        let n = normalize(&base()).unwrap();
        assert_eq!(n["kind"].as_str(), Some("wang-liu"));
        assert_eq!(n["law"].as_str(), Some("robust"));
        for (k, v) in [
            ("points", Integer(4)),
            ("law", S("printed".into())),
            ("law", S("implementable".into())),
            ("hold_gain", Float(0.0)),
            ("gate_sigmas", Float(0.0)),
            ("null_space_gain", Float(0.0)),
            ("k1", Array(vec![Float(1.0); 7])),
            ("barrier_ratio", Float(0.95)),
            ("k2_check", toml::Value::Boolean(true)),
            ("k2_sigma", Float(1.5)),
            ("integral_gain", Float(0.0)),
            ("integral_gain", Float(8.0)),
            ("rank_guard", toml::Value::Boolean(false)),
            ("tracker_start", S("rest".into())),
            ("tracker_start", S("differences".into())),
            ("null_space_target", S("initial".into())),
            ("null_space_target", S("center".into())),
        ] {
            assert!(with(k, v.clone()).is_ok(), "{k} = {v} refused");
        }
        for (k, v) in [
            ("points", Integer(2)),
            ("points", Integer(0)),
            ("law", S("gradient".into())),
            ("tracker_start", S("Rest".into())),
            ("tracker_start", S("".into())),
            ("null_space_target", S("q0".into())),
            ("barrier_ratio", Float(0.0)),
            ("barrier_ratio", Float(1.0)),
            ("barrier_ratio", Float(f64::NAN)),
            ("k2_sigma", Float(1.0)),
            ("integral_gain", Float(-1.0)),
            ("integral_gain", Float(f64::NAN)),
            ("integral_limit", Float(0.0)),
            ("integral_limit", Float(f64::INFINITY)),
            ("k2_sigma", Float(f64::INFINITY)),
            ("hold_gain", Float(-0.1)),
            ("hold_gain", Float(f64::NAN)),
            ("gate_px", Float(0.0)),
            ("gate_px", Float(f64::INFINITY)),
            ("gate_sigmas", Float(-1.0)),
            ("gate_sigmas", Float(f64::NAN)),
            ("min_depth_ratio", Float(1.0)),
            ("ball_ratio", Float(0.0)),
            ("dead_zone_sigmas", Float(-1.0)),
            ("dead_zone_px", Float(-1.0)),
            ("b3", Float(-1.0)),
            ("memory_s", Float(-1.0)),
            ("prior_frames", Float(0.0)),
            ("k1", Array(vec![])),
            ("k1", Array(vec![Float(1.0); 8])),
            ("null_space_gain", Float(-0.5)),
            ("null_space_gain", Float(f64::INFINITY)),
        ] {
            assert!(
                matches!(with(k, v.clone()), Err(UvsError::Model(_))),
                "{k} = {v} accepted"
            );
        }
    }

    #[test]
    fn joint_gains_broadcast_copy_or_refuse() {
        let g = joint_gains("k1", &[2.0], 3).unwrap();
        assert_eq!(&g.as_slice()[..4], &[2.0, 2.0, 2.0, 0.0]);
        let g = joint_gains("k1", &[1.0, 2.0, 3.0], 3).unwrap();
        assert_eq!(&g.as_slice()[..4], &[1.0, 2.0, 3.0, 0.0]);
        assert!(joint_gains("k1", &[1.0, 2.0], 3).is_err());
    }
}

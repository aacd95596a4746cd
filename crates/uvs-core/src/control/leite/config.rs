//! The Leite–Lizarralde law behind the [`Servo`] interface: its `[controller]` section, its
//! builder (initial estimates from the scenario's truth and errors) and its registry entry.
//!
//! The law is written for the reduced Gen3 (closed-form regressors of §1.3–1.4 on
//! `[θ1, θ2, θ4, θ6]`), so the builder refuses any other arm. It converts the URDF joint state to
//! the seed's angles with [`crate::gen3::urdf_to_seed`] on the way in and the torques back on
//! the way out — the one place the sign map is applied.

use super::projective::FilterGains;
use super::{
    kinematic_lyapunov, CameraModel, FeatureReference, LeiteController, LeiteGains, LeiteLaw,
    RobustGains,
};
use crate::camera::OpticalAxis;
use crate::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use crate::control::servo::{
    centroid_and_area, check_joint_args, Features, Frame, Servo, Telemetry, Trajectory,
};
use crate::control::ModelRegressor;
use crate::error::{Result, UvsError};
use crate::gen3::{Links, URDF_SIGN};
use crate::leite::{a_perp, a_z, planar_lengths};
use crate::sim::scenario::REDUCED_GEN3_ACTIVE;
use nalgebra::{SVector, Vector2, Vector3, Vector4, Vector6};
use serde::{Deserialize, Serialize};

/// The registry entry.
pub const LAW: LawEntry = LawEntry {
    kind: "leite",
    summary: "Leite-Lizarralde: adaptive IBVS of centroid and area, observer, Slotine-Li torque",
    normalize,
    build,
};

fn default_timeout() -> f64 {
    0.1
}
fn default_law() -> String {
    "robust".into()
}
fn d_k3() -> f64 {
    3.0
}
fn d_k_o() -> f64 {
    10.0
}
fn d_gamma_perp() -> f64 {
    0.1
}
fn d_gamma_z() -> f64 {
    2e-9
}
fn d_gamma_d() -> f64 {
    0.01
}
fn d_k_d() -> [f64; 4] {
    [20.0, 20.0, 10.0, 2.0]
}
fn d_ref_filter_tau() -> f64 {
    0.01
}
fn d_pinv_eps() -> f64 {
    1.0
}
fn d_pinv_lambda_max() -> f64 {
    0.5
}
fn d_pitch_gain() -> f64 {
    2.0
}
fn d_gamma_perp_rel() -> f64 {
    RobustGains::default().gamma_perp_rel
}
fn d_gamma_z_rel() -> f64 {
    RobustGains::default().gamma_z_rel
}
fn d_pinv_eps_rel() -> f64 {
    RobustGains::default().pinv_eps_rel
}
fn d_pinv_lambda_rel() -> f64 {
    RobustGains::default().pinv_lambda_rel
}
fn d_dead_zone_px() -> f64 {
    RobustGains::default().dead_zone_px
}
fn d_sigma_mod() -> f64 {
    RobustGains::default().sigma_mod
}
fn d_param_ratio() -> f64 {
    RobustGains::default().param_ratio
}
fn d_gate_rel() -> f64 {
    RobustGains::default().gate_rel
}
fn d_gate_min_px() -> f64 {
    RobustGains::default().gate_min_px
}
fn d_gate_area_rel() -> f64 {
    RobustGains::default().gate_area_rel
}
fn d_gate_reset_s() -> f64 {
    RobustGains::default().gate_reset_s
}
fn d_ref_blend_s() -> f64 {
    RobustGains::default().ref_blend_s
}
fn d_ref_blend_speed() -> f64 {
    RobustGains::default().ref_blend_speed
}
fn d_true() -> bool {
    true
}
fn d_limit_gain() -> f64 {
    RobustGains::default().limit_gain
}
fn d_limit_margin() -> f64 {
    RobustGains::default().limit_margin
}
fn d_u_max() -> f64 {
    RobustGains::default().u_max
}
fn d_scale_id_s() -> f64 {
    RobustGains::default().scale_id_s
}

/// `[controller]` of `kind = "leite"`: the gains of Table 1 and of its robust form.
///
/// `law = "printed"` runs Table 1 as printed with the absolute gains `gamma_perp`, `gamma_z`,
/// `pinv_eps`, `pinv_lambda_max`; `law = "robust"` (the default) runs the robust form of
/// `control::leite::robust` with the relative gains `*_rel` and the keys after them
/// (docs/theory.md § Robust Leite–Lizarralde). `k_xy`, `k_a`, `k_o` (1/s), `gamma_d`, `k_d`,
/// `ref_filter_tau`, the pitch task and `sample_timeout` are shared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeiteConfig {
    /// `"printed"` or `"robust"`.
    #[serde(default = "default_law")]
    pub law: String,
    /// `"+z"` or `"-z"`: the camera convention the controller assumes.
    pub optical_axis: String,
    #[serde(default = "d_k3")]
    pub k_xy: f64,
    #[serde(default = "d_k3")]
    pub k_a: f64,
    #[serde(default = "d_k_o")]
    pub k_o: f64,
    /// Printed law: absolute `Γ⊥`, `Γ_z`.
    #[serde(default = "d_gamma_perp")]
    pub gamma_perp: f64,
    #[serde(default = "d_gamma_z")]
    pub gamma_z: f64,
    #[serde(default = "d_gamma_d")]
    pub gamma_d: f64,
    #[serde(default = "d_k_d")]
    pub k_d: [f64; 4],
    #[serde(default = "d_ref_filter_tau")]
    pub ref_filter_tau: f64,
    /// Printed law: absolute singular-value threshold and damping of the pseudo-inverse.
    #[serde(default = "d_pinv_eps")]
    pub pinv_eps: f64,
    #[serde(default = "d_pinv_lambda_max")]
    pub pinv_lambda_max: f64,
    /// Null-space pitch task gain (0 disables it) and the held pitch (rad; default: the initial
    /// pitch `θ2 − θ4 − θ6`).
    #[serde(default = "d_pitch_gain")]
    pub pitch_gain: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_d: Option<f64>,
    #[serde(default = "default_timeout")]
    pub sample_timeout: f64,
    /// Robust law: dimensionless adaptation gains (`Γ = γ |â(0)|²/a_ref`).
    #[serde(default = "d_gamma_perp_rel")]
    pub gamma_perp_rel: f64,
    #[serde(default = "d_gamma_z_rel")]
    pub gamma_z_rel: f64,
    /// Robust law: pseudo-inverse threshold and damping relative to `σ_max` of the scaled Ĵ_v.
    #[serde(default = "d_pinv_eps_rel")]
    pub pinv_eps_rel: f64,
    #[serde(default = "d_pinv_lambda_rel")]
    pub pinv_lambda_rel: f64,
    /// Robust law: dead-zone radius (px) of the adaptation, ≳ the centroid noise.
    #[serde(default = "d_dead_zone_px")]
    pub dead_zone_px: f64,
    /// Robust law: σ-modification leakage (1/s, 0 = off).
    #[serde(default = "d_sigma_mod")]
    pub sigma_mod: f64,
    /// Robust law: the projection set allows magnitudes in `[|â(0)|/ρ, ρ|â(0)|]`.
    #[serde(default = "d_param_ratio")]
    pub param_ratio: f64,
    /// Robust law: innovation gate `max(gate_min_px, gate_rel·√a_v)` px, area change
    /// `gate_area_rel`, re-acquisition after `gate_reset_s` s of rejections.
    #[serde(default = "d_gate_rel")]
    pub gate_rel: f64,
    #[serde(default = "d_gate_min_px")]
    pub gate_min_px: f64,
    #[serde(default = "d_gate_area_rel")]
    pub gate_area_rel: f64,
    #[serde(default = "d_gate_reset_s")]
    pub gate_reset_s: f64,
    /// Robust law (R8): shortest duration (s) of the transition from the measured features to
    /// the trajectory (start off the trajectory, resume after a loss), and the bound on its
    /// rate in marker sides per second (0: none) that lengthens it for a large offset.
    #[serde(default = "d_ref_blend_s")]
    pub ref_blend_s: f64,
    #[serde(default = "d_ref_blend_speed")]
    pub ref_blend_speed: f64,
    /// Robust law: compensate the camera latency with the joint motion since capture.
    #[serde(default = "d_true")]
    pub latency_comp: bool,
    /// Robust law: joint-limit task in the spare DoF — gain (rad/s at the limit), margin (rad).
    #[serde(default = "d_limit_gain")]
    pub limit_gain: f64,
    #[serde(default = "d_limit_margin")]
    pub limit_margin: f64,
    /// Robust law: largest joint-velocity command (rad/s).
    #[serde(default = "d_u_max")]
    pub u_max: f64,
    /// Robust law: window (s) of the initial scale identification (0: off).
    #[serde(default = "d_scale_id_s")]
    pub scale_id_s: f64,
    /// Robust law: integral action on the centroid error, gain relative to `K_xy²/4` (0: off),
    /// and its limit (px/s).
    #[serde(default)]
    pub integral_ratio: f64,
    #[serde(default = "d_integral_limit")]
    pub integral_limit: f64,
    /// Robust law (R14): each joint's command bounded by this fraction of its URDF velocity
    /// limit (and by `u_max`); 0: `u_max` alone.
    #[serde(default = "d_velocity_ratio")]
    pub velocity_ratio: f64,
    /// Robust law (R15): velocity damper on the position limits, gain (1/s; 0: off) and
    /// safety distance (rad) from the limit.
    #[serde(default = "d_damper_gain")]
    pub damper_gain: f64,
    #[serde(default = "d_damper_margin")]
    pub damper_margin: f64,
    /// Robust law (R16): adapt only the camera through the known link lengths (`a⊥` in
    /// `span{[l; 0], [0; l]}`, `a_z` in `span{l}`; the initial estimates projected onto them).
    #[serde(default)]
    pub known_links: bool,
    /// Robust law (R17): `"table1"` (Table 1's restricted camera and adaptation laws) or
    /// `"projective"` (the projective model fitted to the positions by recursive least squares).
    #[serde(default = "d_camera_model")]
    pub camera_model: String,
    /// Robust law (R17): the filter's forgetting time (s), prior weight (frames) and the offset
    /// term's relative prior weight.
    #[serde(default = "d_memory_s")]
    pub memory_s: f64,
    #[serde(default = "d_prior_frames")]
    pub prior_frames: f64,
    #[serde(default = "d_offset_prior_ratio")]
    pub offset_prior_ratio: f64,
    #[serde(default = "d_tilt_prior_frames")]
    pub tilt_prior_frames: f64,
}

fn d_camera_model() -> String {
    "projective".into()
}
fn d_memory_s() -> f64 {
    RobustGains::default().filter.memory_s
}
fn d_prior_frames() -> f64 {
    RobustGains::default().filter.prior_frames
}
fn d_tilt_prior_frames() -> f64 {
    RobustGains::default().filter.tilt_prior_frames
}
fn d_offset_prior_ratio() -> f64 {
    RobustGains::default().filter.offset_prior_ratio
}

fn d_integral_limit() -> f64 {
    RobustGains::default().integral_limit
}
fn d_velocity_ratio() -> f64 {
    RobustGains::default().velocity_ratio
}
fn d_damper_gain() -> f64 {
    RobustGains::default().damper_gain
}
fn d_damper_margin() -> f64 {
    RobustGains::default().damper_margin
}

fn validate(c: &LeiteConfig) -> Result<()> {
    if !matches!(c.law.as_str(), "printed" | "robust") {
        return Err(UvsError::Model(
            "scenario: controller.law must be \"printed\" or \"robust\"".into(),
        ));
    }
    if !matches!(c.camera_model.as_str(), "table1" | "projective") {
        return Err(UvsError::Model(
            "scenario: controller.camera_model must be \"table1\" or \"projective\"".into(),
        ));
    }
    if !matches!(c.optical_axis.as_str(), "+z" | "-z") {
        return Err(UvsError::Model(
            "scenario: controller.optical_axis must be \"+z\" or \"-z\"".into(),
        ));
    }
    Ok(())
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<LeiteConfig>("leite", t, validate)
}

/// Names of the camera estimates in the telemetry.
pub const ESTIMATE_NAMES: [&str; 9] = [
    "a_perp_1", "a_perp_2", "a_perp_3", "a_perp_4", "a_perp_5", "a_perp_6", "a_z_1", "a_z_2",
    "a_z_3",
];

/// The camera's rotation about the base z-axis as seen by the Leite parameterisation:
/// `x_c = (cφ, sφ, 0)`.
fn axis_angle(r_cw: &nalgebra::Matrix3<f64>) -> f64 {
    r_cw[(0, 1)].atan2(r_cw[(0, 0)])
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let g: LeiteConfig = parse_config(table)?;
    validate(&g)?;
    let s = ctx.scenario;
    let model = ctx.model;
    let names: Vec<&str> = model.joint_names().iter().map(String::as_str).collect();
    if names != REDUCED_GEN3_ACTIVE {
        return Err(UvsError::Model(format!(
            "scenario: the leite controller is written for the reduced Gen3 (active joints {}); \
             this robot's are {}",
            REDUCED_GEN3_ACTIVE.join(", "),
            names.join(", ")
        )));
    }
    if matches!(ctx.desired.trajectory, Trajectory::Circle(_)) {
        return Err(UvsError::Model(
            "scenario: the leite controller needs a translation trajectory (centroid and area)"
                .into(),
        ));
    }
    let cam = ctx.camera;
    let e = s.estimates.camera_error;
    let axis = if g.optical_axis == "-z" {
        OpticalAxis::MinusZ
    } else {
        OpticalAxis::PlusZ
    };
    let l = planar_lengths(&Links::SEED);
    let beta = 1.0 / (cam.fy * s.robot.marker_side);
    let phi = axis_angle(&cam.r_cw);
    let ap_true = a_perp(&l, beta, cam.fy, phi)?;
    let az_true = a_z(&l, beta)?;
    let ap0 = match s.estimates.a_perp {
        Some(v) => Vector6::from(v),
        None => a_perp(
            &(l * (1.0 + e)),
            beta * (1.0 + e),
            cam.fy * (1.0 + e),
            phi + s.estimates.camera_rotation_deg.to_radians(),
        )?,
    };
    let az0 = match s.estimates.a_z {
        Some(v) => Vector3::from(v),
        None => a_z(&(l * (1.0 + e)), beta * (1.0 + e))?,
    };
    // R16: the initial estimates in the span of the known links (unchanged when built from
    // them, as above).
    let (ap0, az0) = if g.known_links && g.law == "robust" {
        let n = l / l.norm();
        let px = n * n.dot(&Vector3::new(ap0[0], ap0[1], ap0[2]));
        let py = n * n.dot(&Vector3::new(ap0[3], ap0[4], ap0[5]));
        (
            Vector6::new(px[0], px[1], px[2], py[0], py[1], py[2]),
            n * n.dot(&az0),
        )
    } else {
        (ap0, az0)
    };
    let tau_limit = Vector4::from_column_slice(ctx.tau_limit);
    // The held pitch defaults to the initial pitch φ = θ2 − θ4 − θ6 (θ = URDF_SIGN ∘ q).
    let theta0: [f64; 4] = core::array::from_fn(|i| URDF_SIGN[i] * ctx.q0[i]);
    let pitch_d = g.pitch_d.unwrap_or(theta0[1] - theta0[2] - theta0[3]);
    // URDF limits in the seed's convention: θ = s q maps [lo, hi] to [−hi, −lo] for s = −1.
    let mut joint_limits = [[f64::NEG_INFINITY, f64::INFINITY]; 4];
    let mut joint_velocity = [f64::INFINITY; 4];
    for (i, l) in model.joint_limits().iter().enumerate().take(4) {
        if l.velocity.is_finite() && l.velocity > 0.0 {
            joint_velocity[i] = l.velocity;
        }
        let (lo, hi) = if l.lower < l.upper {
            (l.lower, l.upper)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        joint_limits[i] = if URDF_SIGN[i] > 0.0 {
            [lo, hi]
        } else {
            [-hi, -lo]
        };
    }
    let gains = LeiteGains {
        k_xy: Vector2::repeat(g.k_xy),
        k_a: g.k_a,
        k_o: Vector2::repeat(g.k_o),
        gamma_perp: Vector6::repeat(g.gamma_perp),
        gamma_z: Vector3::repeat(g.gamma_z),
        gamma_d: vec![g.gamma_d; ctx.phi0.len()],
        k_d: Vector4::from(g.k_d),
        ref_filter_tau: g.ref_filter_tau,
        pinv_eps: g.pinv_eps,
        pinv_lambda_max: g.pinv_lambda_max,
        pitch_task: (g.pitch_gain > 0.0).then_some((g.pitch_gain, pitch_d)),
        tau_limit,
        sample_timeout: g.sample_timeout,
        law: if g.law == "printed" {
            LeiteLaw::Printed
        } else {
            LeiteLaw::Robust
        },
        robust: RobustGains {
            gamma_perp_rel: g.gamma_perp_rel,
            gamma_z_rel: g.gamma_z_rel,
            pinv_eps_rel: g.pinv_eps_rel,
            pinv_lambda_rel: g.pinv_lambda_rel,
            dead_zone_px: g.dead_zone_px,
            sigma_mod: g.sigma_mod,
            param_ratio: g.param_ratio,
            gate_rel: g.gate_rel,
            gate_min_px: g.gate_min_px,
            gate_area_rel: g.gate_area_rel,
            gate_reset_s: g.gate_reset_s,
            ref_blend_s: g.ref_blend_s,
            ref_blend_speed: g.ref_blend_speed,
            latency_comp: g.latency_comp,
            limit_gain: g.limit_gain,
            limit_margin: g.limit_margin,
            joint_limits,
            u_max: g.u_max,
            scale_id_s: g.scale_id_s,
            integral_ratio: g.integral_ratio,
            integral_limit: g.integral_limit,
            joint_velocity,
            velocity_ratio: g.velocity_ratio,
            damper_gain: g.damper_gain,
            damper_margin: g.damper_margin,
            link_shape: if g.known_links {
                [l[0], l[1], l[2]]
            } else {
                [0.0; 3]
            },
            camera_model: if g.camera_model == "projective" {
                CameraModel::Projective
            } else {
                CameraModel::Table1
            },
            filter: FilterGains {
                memory_s: g.memory_s,
                prior_frames: g.prior_frames,
                offset_prior_ratio: g.offset_prior_ratio,
                tilt_prior_frames: g.tilt_prior_frames,
            },
        },
    };
    let reg = ModelRegressor::new(model.clone(), SVector::from(URDF_SIGN))?;
    let o_c = Vector2::new(cam.cx, cam.cy);
    let ctl = LeiteController::new(gains, axis, o_c, reg, ap0, az0, ctx.phi0)?;
    Ok(Box::new(LeiteServo {
        ctl,
        ap_true,
        az_true,
        desired: ctx.desired,
        tel: Telemetry::default(),
        robust: g.law != "printed",
        frames_invalid: 0,
    }))
}

/// [`LeiteController`] behind [`Servo`], with the truth its telemetry compares against.
pub struct LeiteServo {
    ctl: LeiteController<ModelRegressor<4>>,
    ap_true: Vector6<f64>,
    az_true: Vector3<f64>,
    desired: crate::control::servo::Desired,
    tel: Telemetry,
    robust: bool,
    frames_invalid: u64,
}

impl LeiteServo {
    /// The controller itself.
    pub fn controller(&self) -> &LeiteController<ModelRegressor<4>> {
        &self.ctl
    }
}

impl Servo for LeiteServo {
    fn kind(&self) -> &'static str {
        "leite"
    }
    fn dof(&self) -> usize {
        4
    }
    fn features(&self) -> Features {
        Features::CentroidArea
    }
    fn estimate_names(&self) -> &'static [&'static str] {
        &ESTIMATE_NAMES
    }
    fn dynamics_estimate(&self) -> &[f64] {
        &self.ctl.state().a_d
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
        check_joint_args(4, t, dt, q, dq, tau)?;
        let sign = Vector4::from(URDF_SIGN);
        let (p_vd, dp_vd) = self
            .desired
            .centroid_area(t)
            .unwrap_or((Vector3::zeros(), Vector3::zeros()));
        let sample = match frame {
            Some(f) => match centroid_and_area(f.corners) {
                Ok(p) => Some((f.t_capture, p)),
                // The robust law drops an unusable detection (counted); the printed one stops.
                Err(_) if self.robust => {
                    self.frames_invalid += 1;
                    None
                }
                Err(e) => return Err(e),
            },
            None => None,
        };
        let theta = Vector4::from_column_slice(q).component_mul(&sign);
        let dtheta = Vector4::from_column_slice(dq).component_mul(&sign);
        let out = self.ctl.step(
            t,
            dt,
            &theta,
            &dtheta,
            sample,
            &FeatureReference { p_vd, dp_vd },
        )?;
        tau.copy_from_slice(out.component_mul(&sign).as_slice());
        self.tel.set_desired(p_vd.as_slice());
        let mut ev = *self.ctl.events();
        ev.frames_invalid += self.frames_invalid;
        self.tel.events = ev;
        Ok(())
    }

    fn last_telemetry(&self) -> &Telemetry {
        &self.tel
    }

    fn telemetry(&mut self) -> &Telemetry {
        let st = self.ctl.state();
        let mut est = [0.0; 9];
        est[..6].copy_from_slice(st.a_perp.as_slice());
        est[6..].copy_from_slice(st.a_z.as_slice());
        self.tel.set_estimates(&est);
        self.tel.vision_ok = st.vision_ok;
        self.tel.saturated = st.saturated;
        self.tel.estimate_error = (st.a_perp - self.ap_true).norm() / self.ap_true.norm();
        self.tel.lyapunov = kinematic_lyapunov(st, self.ctl.gains(), &self.ap_true, &self.az_true);
        self.tel.observer_error = [st.e_o.x, st.e_o.y];
        self.tel.p_hat_xy = Some([st.p_hat_xy.x, st.p_hat_xy.y]);
        &self.tel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(key: &str, v: &str) -> Result<toml::Table> {
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String("leite".into()));
        t.insert("optical_axis".into(), toml::Value::String("-z".into()));
        t.insert(key.into(), toml::Value::String(v.into()));
        normalize(&t)
    }

    /// A section with only `optical_axis` takes every default: the printed gains' own values
    /// and, for the robust keys, `RobustGains::default()` (and its filter's) key by key.
    #[test]
    fn omitted_keys_take_the_defaults() {
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String("leite".into()));
        t.insert("optical_axis".into(), toml::Value::String("-z".into()));
        let c: LeiteConfig = parse_config(&normalize(&t).unwrap()).unwrap();
        assert_eq!(
            (c.law.as_str(), c.camera_model.as_str()),
            ("robust", "projective")
        );
        assert_eq!((c.k_xy, c.k_a, c.k_o), (3.0, 3.0, 10.0));
        assert_eq!((c.gamma_perp, c.gamma_z, c.gamma_d), (0.1, 2e-9, 0.01));
        assert_eq!(c.k_d, [20.0, 20.0, 10.0, 2.0]);
        assert_eq!(
            (c.ref_filter_tau, c.pinv_eps, c.pinv_lambda_max),
            (0.01, 1.0, 0.5)
        );
        assert_eq!(
            (c.pitch_gain, c.pitch_d, c.sample_timeout),
            (2.0, None, 0.1)
        );
        let r = RobustGains::default();
        let got = [
            c.gamma_perp_rel,
            c.gamma_z_rel,
            c.pinv_eps_rel,
            c.pinv_lambda_rel,
            c.dead_zone_px,
            c.sigma_mod,
            c.param_ratio,
            c.gate_rel,
            c.gate_min_px,
            c.gate_area_rel,
            c.gate_reset_s,
            c.ref_blend_s,
            c.ref_blend_speed,
            c.limit_gain,
            c.limit_margin,
            c.u_max,
            c.scale_id_s,
            c.integral_ratio,
            c.integral_limit,
            c.velocity_ratio,
            c.damper_gain,
            c.damper_margin,
            c.memory_s,
            c.prior_frames,
            c.offset_prior_ratio,
            c.tilt_prior_frames,
        ];
        let want = [
            r.gamma_perp_rel,
            r.gamma_z_rel,
            r.pinv_eps_rel,
            r.pinv_lambda_rel,
            r.dead_zone_px,
            r.sigma_mod,
            r.param_ratio,
            r.gate_rel,
            r.gate_min_px,
            r.gate_area_rel,
            r.gate_reset_s,
            r.ref_blend_s,
            r.ref_blend_speed,
            r.limit_gain,
            r.limit_margin,
            r.u_max,
            r.scale_id_s,
            r.integral_ratio,
            r.integral_limit,
            r.velocity_ratio,
            r.damper_gain,
            r.damper_margin,
            r.filter.memory_s,
            r.filter.prior_frames,
            r.filter.offset_prior_ratio,
            r.filter.tilt_prior_frames,
        ];
        assert_eq!(got, want);
        assert_eq!((c.latency_comp, c.known_links), (r.latency_comp, false));
    }

    /// One rejection per rule of `validate`, and the accepted values.
    #[test]
    fn validate_rejects_each_rule() {
        for (k, v) in [
            ("law", "printed"),
            ("law", "robust"),
            ("optical_axis", "+z"),
            ("optical_axis", "-z"),
            ("camera_model", "table1"),
            ("camera_model", "projective"),
        ] {
            assert!(with(k, v).is_ok(), "{k} = {v} refused");
        }
        for (k, v) in [
            ("law", "implementable"),
            ("optical_axis", "z"),
            ("camera_model", "pinhole"),
        ] {
            assert!(
                matches!(with(k, v), Err(UvsError::Model(_))),
                "{k} = {v} accepted"
            );
        }
    }
}

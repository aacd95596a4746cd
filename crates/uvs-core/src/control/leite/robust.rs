//! The robust form of Leite–Lizarralde Table 1 (`controller.law = "robust"`, the default).
//!
//! The printed law ([`super::LeiteController::step`] with [`LeiteLaw::Printed`]) is kept as it
//! is; this module adds, each in one named function whose doc comment cites `docs/theory.md`
//! § "Robust Leite–Lizarralde":
//!
//! * R1 [`area_weight`] — the area error weighted by `w_a = 1/(4 a_ref)` in `V` (all errors in px),
//!   which makes the law invariant under image scaling together with
//! * R2 [`relative_adaptation_gains`] — `Γ⊥ = γ⊥ |â⊥(0)|²/a_ref`, `Γ_z = γ_z |â_z(0)|²/a_ref`;
//! * R3 [`scaled_damped_pinv`] — the pseudo-inverse of the row-scaled Jacobian with damping
//!   relative to its largest singular value (counted in `regularised_steps`);
//! * R4 [`ParamSet`] / [`project_pair`] — projection of `â⊥` and `â_z` onto a convex set derived
//!   from the parameterisation (counted in `projection_steps`);
//! * R5 [`in_dead_zone`] — adaptation frozen while the errors are inside a noise-sized ball;
//! * R6 [`sigma_modification`] — optional leakage towards the initial estimate;
//! * R7 [`innovation_gate`] — outlier rejection of detections by the observer innovation;
//! * R8 [`blended_reference`] / [`transition_duration`] — a smooth (minimum-jerk) transition of
//!   finite duration from the measured features to the desired trajectory (start off the
//!   trajectory, resume after a loss), lengthened when the offset is large;
//! * R9 [`predict_features`] — latency compensation of the held measurement by the joint motion
//!   since its capture time;
//! * R10 [`joint_limit_velocity`] — the spare DoF keeps the joints inside their limits;
//! * R11 [`limit_command`] — the direction-preserving velocity bound, per joint since R14
//!   [`velocity_bounds`] (a fraction of each joint's URDF velocity limit);
//! * R15 [`damper_bounds`] / [`saturate_in_task`] — a velocity damper on the position limits:
//!   a joint's command towards its limit is clamped and the image task is re-solved on the
//!   other joints;
//! * R16 [`link_subspace_rates`] — optionally, only the camera is adapted through the known
//!   link lengths (3 unknowns instead of 9).
//! * R17 the projective camera model ([`super::projective`]): Table 1's Jacobians from a camera
//!   with no restriction on its orientation, fitted to the feature positions by recursive least
//!   squares (`camera_model = "projective"`).

use super::projective::{
    embed_leite, leite_part, measured_outputs, projective_jacobians, regressor_phi, FilterGains,
    PositionFilter, ProjParams,
};
use super::LeiteState;
use super::{
    output_errors, pitch_task, torque_law_with_sin_cos, FeatureReference, LeiteController,
    ReferenceFilter,
};
use crate::camera::OpticalAxis;
use crate::control::servo::Events;
use crate::control::{saturate, SlotineLiRegressor};
use crate::error::{all_finite, all_finite_in};
use crate::gen3::Trig;
use crate::leite::{
    feature_jacobian, feature_jacobian_mul, j_perp_trig, j_z_trig, y_bar_perp_from, y_bar_z_from,
    y_perp_trig, y_z_trig,
};
use nalgebra::{
    Matrix2x4, Matrix3, Matrix3x4, Matrix4, Matrix4x3, RowVector4, Vector2, Vector3, Vector4,
    Vector6,
};

/// The camera Jacobians `J⊥`, `J_z` the robust law uses: Table 1's from `â⊥`, `â_z`, or R17's
/// from the projective estimate.
fn camera_jacobians(
    rg: &RobustGains,
    rs: &RobustState,
    st: &LeiteState,
    trig: &Trig,
    axis: OpticalAxis,
) -> (Matrix2x4<f64>, RowVector4<f64>) {
    match rg.camera_model {
        CameraModel::Table1 => (
            j_perp_trig(trig, &st.a_perp, axis),
            j_z_trig(trig, &st.a_z, axis),
        ),
        CameraModel::Projective => projective_jacobians(&rs.proj, trig),
    }
}

/// Which form of Table 1 the controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeiteLaw {
    /// Table 1 as printed (absolute gains, plain damped inverse, no projection, no gate).
    Printed,
    /// Table 1 with the modifications R1–R10 of this module.
    Robust,
}

/// Gains of the robust modifications (all relative to the image and the scene).
#[derive(Debug, Clone, PartialEq)]
pub struct RobustGains {
    /// Dimensionless adaptation gains `γ⊥`, `γ_z` of [`relative_adaptation_gains`].
    pub gamma_perp_rel: f64,
    pub gamma_z_rel: f64,
    /// Relative singular-value threshold `ε` and maximum relative damping `λ` of
    /// [`scaled_damped_pinv`].
    pub pinv_eps_rel: f64,
    pub pinv_lambda_rel: f64,
    /// Radius (px) of the dead zone of [`in_dead_zone`].
    pub dead_zone_px: f64,
    /// Leakage rate σ (1/s) of [`sigma_modification`] (0: off).
    pub sigma_mod: f64,
    /// Ratio `ρ > 1` of [`ParamSet`]: the magnitudes may range over `[|â(0)|/ρ, ρ|â(0)|]`.
    pub param_ratio: f64,
    /// Innovation gate of [`innovation_gate`]: `max(gate_min_px, gate_rel √a_v)` px on the
    /// centroid, `gate_area_rel` on the relative area change; a gate closed for longer than
    /// `gate_reset_s` re-acquires the target.
    pub gate_rel: f64,
    pub gate_min_px: f64,
    pub gate_area_rel: f64,
    pub gate_reset_s: f64,
    /// Shortest duration (s) of [`blended_reference`]'s transition and the bound (marker sides
    /// per second; 0: none) on its rate that lengthens it, see [`transition_duration`].
    pub ref_blend_s: f64,
    pub ref_blend_speed: f64,
    /// Whether [`predict_features`] compensates the camera latency.
    pub latency_comp: bool,
    /// Joint-limit task of [`joint_limit_velocity`]: gain (rad/s at the limit) and margin (rad).
    pub limit_gain: f64,
    pub limit_margin: f64,
    /// Joint limits `[lo, hi]` in the seed's convention (θ1, θ2, θ4, θ6); infinite: none.
    pub joint_limits: [[f64; 2]; 4],
    /// Largest joint-velocity command (rad/s) of [`limit_command`].
    pub u_max: f64,
    /// Window (s) of the initial scale identification [`scale_from_motion`] (0: off).
    pub scale_id_s: f64,
    /// R13: integral gain on the centroid error relative to `K_xy²/4` (0: off) and the limit
    /// (px/s) of the integral term, see [`centroid_integral`].
    pub integral_ratio: f64,
    pub integral_limit: f64,
    /// R14: the joints' velocity limits (rad/s, the URDF's; +∞: none) and the fraction
    /// `velocity_ratio` of them the command may use (0: off), see [`velocity_bounds`].
    pub joint_velocity: [f64; 4],
    pub velocity_ratio: f64,
    /// R15: velocity damper gain (1/s; 0: off) and safety distance (rad) of [`damper_bounds`].
    pub damper_gain: f64,
    pub damper_margin: f64,
    /// R16: the planar link lengths `l` whose span the adaptation is restricted to (zero: off),
    /// see [`link_subspace_rates`].
    pub link_shape: [f64; 3],
    /// R17: Table 1's restricted camera adapted by its gradient laws, or the projective model
    /// fitted to the positions ([`super::projective`]).
    pub camera_model: CameraModel,
    /// R17: the settings of [`PositionFilter`].
    pub filter: FilterGains,
}

/// R17: which camera model the robust law estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraModel {
    /// Table 1's `a⊥`, `a_z` (optical axis parallel to joint 1), adapted by Table 1's laws with
    /// R1–R6 and R12.
    Table1,
    /// R17: the projective model `Θ` of [`super::projective`], fitted by [`PositionFilter`];
    /// Table 1's adaptation laws (and R5, R6, R12, R16) are not used.
    Projective,
}

impl Default for RobustGains {
    fn default() -> Self {
        RobustGains {
            gamma_perp_rel: 2.0,
            gamma_z_rel: 2.0,
            pinv_eps_rel: 0.005,
            pinv_lambda_rel: 0.05,
            dead_zone_px: 0.3,
            sigma_mod: 0.0,
            param_ratio: 8.0,
            gate_rel: 1.0,
            gate_min_px: 15.0,
            gate_area_rel: 0.5,
            gate_reset_s: 0.5,
            ref_blend_s: 1.0,
            ref_blend_speed: 2.0,
            latency_comp: true,
            limit_gain: 2.0,
            limit_margin: 0.35,
            joint_limits: [[f64::NEG_INFINITY, f64::INFINITY]; 4],
            u_max: 1.0,
            scale_id_s: 0.5,
            integral_ratio: 0.0,
            integral_limit: 20.0,
            joint_velocity: [f64::INFINITY; 4],
            velocity_ratio: 0.4,
            damper_gain: 1.0,
            damper_margin: 0.02,
            link_shape: [0.0; 3],
            camera_model: CameraModel::Projective,
            filter: FilterGains {
                memory_s: 10.0,
                prior_frames: 0.01,
                offset_prior_ratio: 0.01,
                tilt_prior_frames: 0.01,
            },
        }
    }
}

/// R11 (theory.md § Robust, "R11 velocity bound"): `u ← u · min(1, u_max/max_i|u_i|)` (the
/// direction is kept; `Ĵ_v u` becomes `κ(ṗ_vd' − K_v e)`, `κ ∈ (0, 1]`).
/// It is [`limit_command_per_joint`] with the same bound on every joint.
pub fn limit_command(u: &Vector4<f64>, u_max: f64) -> Vector4<f64> {
    limit_command_per_joint(u, &Vector4::repeat(u_max))
}

/// R14 (theory.md § Robust, "R14 per-joint velocity bound"): the bound of each joint's command,
/// `b_i = min(u_max, r·q̇_max,i)` (`r = velocity_ratio`, `q̇_max` the URDF velocity limit; `r = 0`
/// or no limit: `u_max` alone; `u_max = 0`: no bound, `+∞`). The torque loop tracks `u` with a
/// lag and an overshoot, so `r < 1` leaves the realised velocity room below its limit.
pub fn velocity_bounds(u_max: f64, ratio: f64, vlim: &[f64; 4]) -> Vector4<f64> {
    Vector4::from_fn(|i, _| {
        let a = if u_max > 0.0 { u_max } else { f64::INFINITY };
        let b = if ratio > 0.0 && vlim[i] > 0.0 {
            ratio * vlim[i]
        } else {
            f64::INFINITY
        };
        a.min(b)
    })
}

/// R11 with R14: `u ← κu`, `κ = min(1, min_i b_i/|u_i|)` — the direction is kept (the image
/// task is slowed, not turned) and every `|u_i| ≤ b_i`. Non-positive or NaN bounds are ignored.
pub fn limit_command_per_joint(u: &Vector4<f64>, b: &Vector4<f64>) -> Vector4<f64> {
    let mut k: f64 = 1.0;
    for i in 0..4 {
        let m = u[i].abs();
        if b[i] > 0.0 && m > b[i] {
            k = k.min(b[i] / m);
        }
    }
    u * k
}

/// R16 (theory.md § Robust, "R16 known links"): the orthogonal projection of the adaptation
/// rates onto the parameters of a camera seen through known links. By §1.3–1.4
/// `a⊥ = βfα [l cφ; l sφ]` and `a_z = β l`: with the planar link lengths `l` known (the robot's
/// kinematics; the camera is what is unknown) `a⊥` lies in `span{[l; 0], [0; l]}` and `a_z` in
/// `span{l}` — 3 unknowns instead of 9. Each block of 3 (`a⊥` x, `a⊥` y, `a_z`) is replaced by
/// `n nᵀ ·` its rate, `n = l/|l|`. With scalar Γ per block, the projection is Γ-orthogonal, and
/// for a true parameter in the span the cross terms of `V̇` still cancel exactly (the removed
/// part is orthogonal to every `Δa` in the span). `l` zero or not finite: unchanged.
pub fn link_subspace_rates(
    d_perp: &Vector6<f64>,
    d_z: &Vector3<f64>,
    l: &[f64; 3],
) -> (Vector6<f64>, Vector3<f64>) {
    let l = Vector3::from(*l);
    let n2 = l.norm_squared();
    if !(n2.is_finite() && n2 > 0.0) {
        return (*d_perp, *d_z);
    }
    let n = l / n2.sqrt();
    let px = n * n.dot(&Vector3::new(d_perp[0], d_perp[1], d_perp[2]));
    let py = n * n.dot(&Vector3::new(d_perp[3], d_perp[4], d_perp[5]));
    (
        Vector6::new(px[0], px[1], px[2], py[0], py[1], py[2]),
        n * n.dot(d_z),
    )
}

/// R15 (theory.md § Robust, "R15 velocity damper"): the interval `[lo_i, hi_i]` of joint `i`'s
/// command that keeps it off its position limits, `u_i ≤ k_d (θ_hi − d_s − θ_i)` and
/// `u_i ≥ −k_d (θ_i − θ_lo − d_s)` (Faverjon–Tournassoud's velocity damper: the distance to
/// `θ_hi − d_s` decays at most exponentially, at rate `k_d`, so it is never crossed by a
/// tracked command; past it the bound turns negative and pushes back). `k_d = 0` or no limit:
/// `(−∞, +∞)`. Always `lo_i ≤ hi_i`. Limits `lo < +∞`, `hi > −∞` and a finite margin, as
/// [`super::LeiteGains::validate`] requires.
pub fn damper_bounds(
    theta: &Vector4<f64>,
    limits: &[[f64; 2]; 4],
    gain: f64,
    margin: f64,
) -> [[f64; 2]; 4] {
    let mut b = [[f64::NEG_INFINITY, f64::INFINITY]; 4];
    if gain.is_nan() || gain <= 0.0 {
        return b;
    }
    for i in 0..4 {
        let [lo, hi] = limits[i];
        // No test of the limits' finiteness: `hi = +∞` gives `+∞` and `lo = −∞` gives `−∞`
        // (finite θ, margin and gain), the unbounded side.
        b[i] = [
            -gain * (theta[i] - lo - margin),
            gain * (hi - margin - theta[i]),
        ];
        if b[i][0] > b[i][1] {
            // A range narrower than 2 d_s: head for its middle.
            let mid = gain * (0.5 * (lo + hi) - theta[i]);
            b[i] = [mid, mid];
        }
    }
    b
}

/// R15: the command `u` within the damper intervals `b`, the image task re-solved on the free
/// joints (the saturation-in-the-null-space scheme of Flacco, De Luca & Khatib, 2012, for one
/// task): while some free joint is outside its interval, the one furthest outside (relative to
/// its interval's width from zero) is fixed at its nearest bound `c_i`, and
/// `u = c + J_f^† (v − Ĵ_v c)` with `J_f` the Jacobian with the fixed columns zeroed and `J_f^†`
/// the damped inverse of R3 (a zero column gets a zero row: the fixed joints keep `c`). With one
/// joint fixed and the other three spanning the image, `Ĵ_v u = v` exactly (the task is met,
/// the spare DoF is spent on the limit); the null-space terms of `u` (pitch, R10) are dropped
/// once a joint is fixed. Returns `u` and the number of fixed joints; when the inverse fails the
/// plain clamp of `u`. Never panics (`max`/`min`, not `clamp`, for any interval).
pub fn saturate_in_task(
    u: &Vector4<f64>,
    j_v: &Matrix3x4<f64>,
    a_v: f64,
    v: &Vector3<f64>,
    b: &[[f64; 2]; 4],
    eps_rel: f64,
    lambda_rel: f64,
) -> (Vector4<f64>, u32) {
    let clamp = |x: &Vector4<f64>| Vector4::from_fn(|i, _| x[i].max(b[i][0]).min(b[i][1]));
    // Every joint inside its interval (the usual case): one branch-free test.
    if (0..4).fold(true, |ok, i| ok & (u[i] >= b[i][0]) & (u[i] <= b[i][1])) {
        return (*u, 0);
    }
    let mut out = *u;
    let mut fixed = [false; 4];
    let mut c = Vector4::zeros();
    let mut n_fixed = 0u32;
    for _ in 0..4 {
        // The free joint furthest outside its interval.
        let mut worst = None;
        let mut worst_d = 0.0;
        for i in 0..4 {
            if fixed[i] {
                continue;
            }
            let d = (out[i] - b[i][1]).max(b[i][0] - out[i]);
            if d > 0.0 {
                let d = d / (1.0 + out[i].abs());
                if d > worst_d {
                    worst_d = d;
                    worst = Some(i);
                }
            }
        }
        let Some(i) = worst else {
            return (out, n_fixed);
        };
        fixed[i] = true;
        n_fixed += 1;
        c[i] = out[i].max(b[i][0]).min(b[i][1]);
        let mut jf = *j_v;
        for (k, _) in fixed.iter().enumerate().filter(|(_, f)| **f) {
            jf.set_column(k, &Vector3::zeros());
        }
        if n_fixed == 4 {
            return (c, n_fixed);
        }
        match scaled_damped_pinv(&jf, a_v, eps_rel, lambda_rel) {
            Some((pinv, _, _)) => {
                let r = v - j_v * c;
                let mut w = pinv * r;
                for (k, _) in fixed.iter().enumerate().filter(|(_, f)| **f) {
                    w[k] = c[k];
                }
                if !w.iter().all(|x| x.is_finite()) {
                    return (clamp(u), n_fixed);
                }
                out = w;
            }
            None => return (clamp(u), n_fixed),
        }
    }
    (clamp(&out), n_fixed)
}

/// R12 (theory.md § Robust, "R12 initial scale"): the least-squares factor `c` with
/// `M_k ≈ c P_k` between the measured feature displacements `M_k = p(t_k) − p(t_0)` and those
/// predicted by the current estimate, `P_k = Σ Ĵ_v Δθ`, over the frames of the first window:
/// `c = Σ M_kᵀP_k / Σ |P_k|²`. `None` when the predicted motion is below `min_rms` (too little
/// excitation for the noise) or `c ≤ 0`.
pub fn scale_from_motion(sum_mp: f64, sum_pp: f64, count: u32, min_rms: f64) -> Option<f64> {
    if count == 0 || !(sum_pp.is_finite() && sum_mp.is_finite()) {
        return None;
    }
    if sum_pp.is_nan() || sum_pp <= 0.0 || (sum_pp / count as f64).sqrt() < min_rms {
        return None;
    }
    let c = sum_mp / sum_pp;
    (c > 0.0).then_some(c)
}

/// R1 (theory.md § Robust, "R1 area weight"): the weight `w_a = 1/(4 a_ref)` of the area error in
/// `V = ½(|e_xy|² + |e_o|² + w_a e_a²) + …`; the adaptation laws of Table 1 keep their form with
/// `e_a` replaced by `w_a e_a`, and every term of `V` is then in px² (`w_a e_a² ≈ e_{√a}²`).
pub fn area_weight(a_ref: f64) -> f64 {
    if a_ref.is_finite() && a_ref > 0.0 {
        0.25 / a_ref
    } else {
        1.0
    }
}

/// R2 (theory.md § Robust, "R2 relative gains"): `Γ⊥ = γ⊥ |â⊥(0)|²/a_ref`,
/// `Γ_z = γ_z |â_z(0)|²/a_ref`. With R1, an image scaling by `s` (focal length, camera distance:
/// `p − o_c → s(p − o_c)`, `a_v → s² a_v`, `a⊥ → a⊥`, `a_z → a_z/s`) maps the relative rates
/// `â̇⊥/|â⊥|`, `â̇_z/|â_z|` to themselves.
pub fn relative_adaptation_gains(
    gamma_perp_rel: f64,
    gamma_z_rel: f64,
    a_perp0: &Vector6<f64>,
    a_z0: &Vector3<f64>,
    a_ref: f64,
) -> (f64, f64) {
    (
        gamma_perp_rel * a_perp0.norm_squared() / a_ref,
        gamma_z_rel * a_z0.norm_squared() / a_ref,
    )
}

/// R3 (theory.md § Robust, "R3 scaled pseudo-inverse"): with `D = diag(1, 1, 1/(2√a_v))` (the
/// area row in px of `√a_v`), the damped right inverse of `J_s = D Ĵ_v`,
/// `J_sᵀ(J_s J_sᵀ + λ²I)⁻¹`, `λ² = (λ_rel σ_max)²(1 − (σ_min/(ε_rel σ_max))²)` below the relative
/// threshold and 0 above. Undamped, `J_s^† D = Ĵ_v^†` (row scaling does not change the right
/// inverse of a full-rank matrix). Returns `(J_s^† D, J_s^† J_s, λ²)`, or `None` when the
/// Jacobian is not finite or zero.
///
/// The eigenvalues are computed only when needed: when `J_s J_sᵀ − ε_rel² tr(J_s J_sᵀ) I` is
/// certainly positive definite ([`min_eigenvalue_at_least`]), `σ_min ≥ ε_rel σ_max` and λ² = 0
/// without them (`tr(J_s J_sᵀ) = ‖J_s‖_F² ≥ σ_max²`). A floor of `10⁻¹² tr(J_s J_sᵀ)` on the
/// diagonal keeps the inverse defined at an exact singularity.
pub fn scaled_damped_pinv(
    j_v: &Matrix3x4<f64>,
    a_v: f64,
    eps_rel: f64,
    lambda_rel: f64,
) -> Option<(Matrix4x3<f64>, Matrix4<f64>, f64)> {
    scaled_damped_pinv_with(j_v, a_v, eps_rel, lambda_rel, true)
}

/// [`scaled_damped_pinv`] with the eigenvalues of `J_s J_sᵀ` by [`symmetric_eigenvalues_3x3`]
/// (`allow_jacobi`) or by nalgebra's iteration (the tests compare both).
fn scaled_damped_pinv_with(
    j_v: &Matrix3x4<f64>,
    a_v: f64,
    eps_rel: f64,
    lambda_rel: f64,
    allow_jacobi: bool,
) -> Option<(Matrix4x3<f64>, Matrix4<f64>, f64)> {
    // A non-finite Jacobian entry makes a diagonal entry of `J_s J_sᵀ` non-finite (squares
    // summed): the test of `jjt` below refuses it, without a pass over `j_v` of its own.
    if !(a_v.is_finite() && a_v > 0.0) {
        return None;
    }
    let d = Vector3::new(1.0, 1.0, 0.5 / a_v.sqrt());
    let mut js = *j_v;
    for c in 0..4 {
        js[(2, c)] *= d[2];
    }
    let jjt: Matrix3<f64> = js * js.transpose();
    if !all_finite(jjt.as_slice()) {
        return None;
    }
    // tr(J_s J_sᵀ) = ‖J_s‖_F² bounds σ_max² from above (σ_max² ≤ tr ≤ 3 σ_max²), without the
    // square root of ‖J_s J_sᵀ‖_F (on the step's critical path).
    let tr = jjt.trace();
    if tr <= 0.0 {
        return None;
    }
    let certified = min_eigenvalue_at_least(&jjt, (eps_rel * eps_rel + 32.0 * f64::EPSILON) * tr);
    let lambda2 = if allow_jacobi && certified {
        // σ_min² ≥ ε_rel² tr ≥ ε_rel² σ_max²: not damped, no eigenvalues needed.
        0.0
    } else {
        let eig = if allow_jacobi {
            symmetric_eigenvalues_3x3(&jjt)
        } else {
            let e = jjt.symmetric_eigenvalues();
            [e[0], e[1], e[2]]
        };
        if !eig.iter().all(|v| v.is_finite()) {
            return None;
        }
        let smax2 = eig[0].max(eig[1]).max(eig[2]);
        if smax2 <= 0.0 {
            return None;
        }
        let smin2 = eig[0].min(eig[1]).min(eig[2]).max(0.0);
        let ratio = (smin2 / smax2).sqrt();
        if ratio >= eps_rel {
            0.0
        } else {
            lambda_rel * lambda_rel * smax2 * (1.0 - (ratio / eps_rel).powi(2))
        }
    };
    // The floor is relative to tr(J_s J_sᵀ) (within 3 of σ_max²).
    let reg = jjt + Matrix3::identity() * (lambda2 + 1e-12 * tr);
    let inv = symmetric_inverse_3x3(&reg)?;
    let pinv_s = js.transpose() * inv;
    let proj = pinv_s * js;
    let mut out = pinv_s;
    for r in 0..4 {
        out[(r, 2)] *= d[2];
    }
    if !all_finite_in([out.as_slice(), proj.as_slice()]) {
        return None;
    }
    Some((out, proj, lambda2))
}

/// The inverse of a symmetric 3×3 matrix by its cofactors (six, the matrix's upper triangle
/// read), with one division (`1/det`, then products) where the general inverse divides all nine
/// entries: the same inverse to rounding (≤ 2 ulp per entry more; test
/// `symmetric_inverse_is_the_inverse`), exactly symmetric. `None` for a zero determinant.
fn symmetric_inverse_3x3(a: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a00, a01, a02) = (a[(0, 0)], a[(0, 1)], a[(0, 2)]);
    let (a11, a12, a22) = (a[(1, 1)], a[(1, 2)], a[(2, 2)]);
    let c00 = a11 * a22 - a12 * a12;
    let c01 = a02 * a12 - a01 * a22;
    let c02 = a01 * a12 - a02 * a11;
    let det = a00 * c00 + a01 * c01 + a02 * c02;
    if det == 0.0 {
        return None;
    }
    let d = 1.0 / det;
    let c11 = a00 * a22 - a02 * a02;
    let c12 = a01 * a02 - a00 * a12;
    let c22 = a00 * a11 - a01 * a01;
    let (i01, i02, i12) = (c01 * d, c02 * d, c12 * d);
    Some(Matrix3::new(
        c00 * d,
        i01,
        i02,
        i01,
        c11 * d,
        i12,
        i02,
        i12,
        c22 * d,
    ))
}

/// Whether `a − cI` (`a` symmetric 3×3) has positive LDLᵀ pivots, i.e. is positive definite:
/// the smallest eigenvalue of `a` exceeds `c`. The pivots carry rounding of a few `ε‖a‖`, so a
/// caller that needs a certain bound adds that margin to `c` ([`scaled_damped_pinv`] adds
/// `32ε‖a‖_F`). One division (the first pivot's reciprocal), no square root, no eigenvalues.
fn min_eigenvalue_at_least(a: &Matrix3<f64>, c: f64) -> bool {
    // `x > 0.0` is false for NaN too: a non-finite pivot is never certified.
    let d0 = a[(0, 0)] - c;
    let (a10, a20) = (a[(1, 0)], a[(2, 0)]);
    let r0 = 1.0 / d0;
    let (l10, l20) = (a10 * r0, a20 * r0);
    let d1 = a[(1, 1)] - c - l10 * a10;
    let a21 = a[(2, 1)] - l20 * a10;
    // The last pivot `d2 = e2 − a21²/d1` is positive, for `d1 > 0`, exactly when
    // `d1 e2 > a21²`: no second division on the step's critical path.
    let e2 = a[(2, 2)] - c - l20 * a20;
    d0 > 0.0 && d1 > 0.0 && d1 * e2 > a21 * a21
}

/// The eigenvalues (unordered) of a symmetric 3×3 matrix by cyclic Jacobi rotations
/// (Rutishauser's formulation: `t = sgn θ/(|θ| + √(θ² + 1))`, `θ = (a_qq − a_pp)/(2a_pq)`), the
/// diagonal and the three off-diagonal entries only (no eigenvectors). Converges quadratically;
/// an off-diagonal entry below `ε/4 √|a_pp a_qq|` is treated as zero, and at most
/// [`JACOBI_SWEEPS`] sweeps run (a fixed bound: no allocation, no panic). The eigenvalues agree
/// with nalgebra's symmetric QR iteration to rounding: within `16 ε λ_max`, measured `9 ε λ_max`
/// at worst over 4,000 ill-scaled and near-singular cases (test
/// `jacobi_eigenvalues_equal_the_iteration`; the rejected closed-form solver was `72 ε λ_max` off). Non-finite input gives non-finite output.
fn symmetric_eigenvalues_3x3(a: &Matrix3<f64>) -> [f64; 3] {
    let mut d = [a[(0, 0)], a[(1, 1)], a[(2, 2)]];
    // Off-diagonal entries (0,1), (0,2), (1,2).
    let mut o = [a[(0, 1)], a[(0, 2)], a[(1, 2)]];
    // Plane (p, q), its entry in `o`, and the entries (r,p), (r,q) of the third index r.
    const PLANES: [(usize, usize, usize, usize, usize); 3] =
        [(0, 1, 0, 1, 2), (0, 2, 1, 0, 2), (1, 2, 2, 0, 1)];
    for _ in 0..JACOBI_SWEEPS {
        let mut rotated = false;
        for &(p, q, k, rp, rq) in &PLANES {
            let apq = o[k];
            if apq.abs() <= 0.25 * f64::EPSILON * (d[p] * d[q]).abs().sqrt() {
                o[k] = 0.0;
                continue;
            }
            rotated = true;
            let theta = (d[q] - d[p]) / (2.0 * apq);
            let t = if theta.abs() > 1e150 {
                0.5 / theta
            } else {
                theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
            };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            d[p] -= t * apq;
            d[q] += t * apq;
            o[k] = 0.0;
            let (arp, arq) = (o[rp], o[rq]);
            o[rp] = c * arp - s * arq;
            o[rq] = s * arp + c * arq;
        }
        if !rotated {
            break;
        }
    }
    d
}

/// The sweep bound of [`symmetric_eigenvalues_3x3`] (it converges in 3–5).
const JACOBI_SWEEPS: usize = 8;

/// R4 (theory.md § Robust, "R4 projection"): the closed convex set
/// `C = {x ∈ ℝ²: x·n ≥ r_lo, |x| ≤ r_hi}` (`|n| = 1`, `0 < r_lo < r_hi`): a disk cut by a
/// half-plane that keeps `x` away from 0 and its direction within `acos(r_lo/r_hi)` of `n`.
/// Returns the Euclidean projection of `x` onto `C` (the feasible point nearest to `x` among `x`,
/// its projections onto the line and the circle and their two intersections — the projection of a
/// point onto a convex set lies on one face or at a vertex).
pub fn project_pair(x: &Vector2<f64>, n: &Vector2<f64>, r_lo: f64, r_hi: f64) -> Vector2<f64> {
    let feasible =
        |p: &Vector2<f64>| p.dot(n) >= r_lo - 1e-12 * r_hi && p.norm() <= r_hi * (1.0 + 1e-12);
    if feasible(x) {
        return *x;
    }
    let mut best = n * (0.5 * (r_lo + r_hi));
    let mut best_d = f64::INFINITY;
    let mut consider = |p: Vector2<f64>| {
        if p.iter().all(|v| v.is_finite()) && feasible(&p) {
            let d = (p - x).norm_squared();
            if d < best_d {
                best_d = d;
                best = p;
            }
        }
    };
    // Onto the line x·n = r_lo.
    consider(x + n * (r_lo - x.dot(n)));
    // Onto the circle |x| = r_hi.
    let nx = x.norm();
    if nx > 0.0 {
        consider(x * (r_hi / nx));
    }
    // The two vertices.
    let t = Vector2::new(-n.y, n.x);
    let h = (r_hi * r_hi - r_lo * r_lo).max(0.0).sqrt();
    consider(n * r_lo + t * h);
    consider(n * r_lo - t * h);
    best
}

/// R4: the parameter set of `â⊥` and `â_z` derived from the parameterisation (§1.3–1.4):
/// `a⊥ = βfα [l cφ; l sφ]` pairs `(a⊥_i, a⊥_{i+3}) = βfα l_i (cφ, sφ)` — a positive magnitude
/// `βfα l_i` (focal length, depth constant and links positive) and one camera angle `φ` — each
/// pair in the [`project_pair`] set around the initial estimate's direction with magnitudes in
/// `[|pair(0)|/ρ, ρ|pair(0)|]`; `a_z = β l` in the box `[a_z(0)/ρ, ρ a_z(0)]` (positive).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSet {
    pub dir: [Vector2<f64>; 3],
    pub r_lo: [f64; 3],
    pub r_hi: [f64; 3],
    pub z_lo: Vector3<f64>,
    pub z_hi: Vector3<f64>,
}

impl ParamSet {
    /// The set around the initial estimates with ratio `rho > 1`.
    pub fn around(a_perp0: &Vector6<f64>, a_z0: &Vector3<f64>, rho: f64) -> ParamSet {
        let mut dir = [Vector2::new(1.0, 0.0); 3];
        let mut r_lo = [0.0; 3];
        let mut r_hi = [f64::INFINITY; 3];
        for i in 0..3 {
            let p = Vector2::new(a_perp0[i], a_perp0[i + 3]);
            let m = p.norm();
            if m > 0.0 && m.is_finite() {
                dir[i] = p / m;
                r_lo[i] = m / rho;
                r_hi[i] = m * rho;
            }
        }
        let (mut z_lo, mut z_hi) = (Vector3::zeros(), Vector3::zeros());
        for i in 0..3 {
            let (a, b) = (a_z0[i] / rho, a_z0[i] * rho);
            z_lo[i] = a.min(b);
            z_hi[i] = a.max(b);
        }
        ParamSet {
            dir,
            r_lo,
            r_hi,
            z_lo,
            z_hi,
        }
    }

    /// Whether `(a⊥, a_z)` is in the set.
    pub fn contains(&self, a_perp: &Vector6<f64>, a_z: &Vector3<f64>) -> bool {
        let (p, z) = self.project(a_perp, a_z);
        (p - a_perp).norm() <= 1e-12 * (1.0 + a_perp.norm()) && (z - a_z).norm() == 0.0
    }

    /// The Euclidean projection of `(a⊥, a_z)` onto the set (block by block: the set is a
    /// product of convex sets).
    pub fn project(
        &self,
        a_perp: &Vector6<f64>,
        a_z: &Vector3<f64>,
    ) -> (Vector6<f64>, Vector3<f64>) {
        let mut p = *a_perp;
        for i in 0..3 {
            if self.r_hi[i].is_finite() {
                let q = project_pair(
                    &Vector2::new(a_perp[i], a_perp[i + 3]),
                    &self.dir[i],
                    self.r_lo[i],
                    self.r_hi[i],
                );
                p[i] = q.x;
                p[i + 3] = q.y;
            }
        }
        let mut z = *a_z;
        for i in 0..3 {
            if self.z_hi[i] > self.z_lo[i] {
                z[i] = a_z[i].clamp(self.z_lo[i], self.z_hi[i]);
            }
        }
        (p, z)
    }
}

/// R5 (theory.md § Robust, "R5 dead zone"): the adaptation is frozen while
/// `|(e_xy, e_o, √w_a e_a)| ≤ d₀` (the error part of `V` is at most `½d₀²`).
pub fn in_dead_zone(e_xy: &Vector2<f64>, e_o: &Vector2<f64>, e_a: f64, w_a: f64, d0: f64) -> bool {
    (e_xy.norm_squared() + e_o.norm_squared() + w_a * e_a * e_a).sqrt() <= d0
}

/// R6 (theory.md § Robust, "R6 σ-modification"): the leakage `−σ(â − â(0))` added to an
/// adaptation rate.
pub fn sigma_modification<const N: usize>(
    sigma: f64,
    a: &nalgebra::SVector<f64, N>,
    a0: &nalgebra::SVector<f64, N>,
) -> nalgebra::SVector<f64, N> {
    (a - a0) * (-sigma)
}

/// R7 (theory.md § Robust, "R7 innovation gate"): whether a detection `p_meas` (latency-
/// compensated) is consistent with the observer: `|p_meas,xy − p̂_xy| ≤ max(g_min, g_rel √a)`
/// and `|a_meas/a − 1| ≤ g_area` (`a` the last accepted area). A jump of hundreds of px fails;
/// a genuine offset from the trajectory does not enter the innovation at all.
pub fn innovation_gate(
    p_meas: &Vector3<f64>,
    p_hat_xy: &Vector2<f64>,
    a_last: f64,
    gate_rel: f64,
    gate_min_px: f64,
    gate_area_rel: f64,
) -> bool {
    let nu = Vector2::new(p_meas[0] - p_hat_xy[0], p_meas[1] - p_hat_xy[1]).norm();
    let thr = gate_min_px.max(gate_rel * a_last.max(0.0).sqrt());
    let area_ok = a_last > 0.0 && (p_meas[2] / a_last - 1.0).abs() <= gate_area_rel;
    nu <= thr && area_ok
}

/// R13 (theory.md § Robust, "R13 integral action"): the centroid part of the commanded feature
/// velocity gains an integral of its error, `v_xy = ṗ_vd,xy − K_xy e_xy − K_i z`, `ż = e_xy`,
/// with `K_i,j = r·K_xy,j²/4` (r = 1: critically damped error dynamics `ë + K ė + K_i e = 0`)
/// and each `|K_i,j z_j|` clamped at `limit` (anti-windup). Integrates `z` by `e·dt` and returns
/// the term `K_i z` to subtract.
pub fn centroid_integral(
    z: &mut Vector2<f64>,
    e_xy: &Vector2<f64>,
    dt: f64,
    k_xy: &Vector2<f64>,
    ratio: f64,
    limit: f64,
) -> Vector2<f64> {
    if ratio.is_nan() || ratio <= 0.0 {
        return Vector2::zeros();
    }
    let mut out = Vector2::zeros();
    for j in 0..2 {
        let ki = ratio * k_xy[j] * k_xy[j] / 4.0;
        if ki.is_nan() || ki <= 0.0 {
            continue;
        }
        let zmax = limit / ki;
        z[j] = (z[j] + e_xy[j] * dt).clamp(-zmax, zmax);
        out[j] = ki * z[j];
    }
    out
}

/// R8 (theory.md § Robust, "R8 reference transition"): the tracked reference
/// `p_vd'(t) = p_vd(t) + δ h(τ)`, `ṗ_vd' = ṗ_vd + δ h'(τ)/T`, with `δ = p_v(t₀) − p_vd(t₀)` the
/// offset at (re)acquisition, `τ = (t − t₀)/T ∈ [0, 1]` and the quintic (minimum-jerk)
/// `h = 1 − τ³(10 − 15τ + 6τ²)`, `h' = −30τ²(1 − τ)²`: it starts at the measured features,
/// its rate starts and ends at the trajectory's (`h'(0) = h'(1) = 0`, `h''` too), its extra
/// rate peaks at `15|δ|/(8T)` and it is on the trajectory exactly from `t₀ + T` on — the
/// exponential `δe^{−(t−t₀)/T}` it replaces needed `T ln(|δ|/ε)` to come within ε (3.3 s for the
/// 26 px a 3-s occlusion leaves, with T = 1 s). The duration comes from
/// [`transition_duration`]. `T ≤ 0` (or NaN): no transition.
pub fn blended_reference(
    r: &FeatureReference,
    delta: &Vector3<f64>,
    elapsed: f64,
    t_blend: f64,
) -> FeatureReference {
    if t_blend.is_nan() || t_blend <= 0.0 {
        return *r;
    }
    // From t₀ + T on, x = 1: h = 0 and h' = 0 exactly (the trajectory itself).
    let x = (elapsed.max(0.0) / t_blend).min(1.0);
    let y = 1.0 - x;
    let h = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
    let dh = -30.0 * x * x * y * y;
    FeatureReference {
        p_vd: r.p_vd + delta * h,
        dp_vd: r.dp_vd + delta * (dh / t_blend),
    }
}

/// R8 (theory.md § Robust, "R8 reference transition"), its duration at (re)acquisition:
/// `T = max(T_min, 15|δ_xy|/(8 v̄ √a), 15|δ_a|/(16 v̄ a))`, which keeps the extra rate
/// `15|δ|/(8T)` of [`blended_reference`] within `v̄` marker sides per second on the centroid
/// (a side is `√a` px) and on the side length (`|ȧ| = 2√a ṡ`). A long occlusion on a fast
/// trajectory leaves a large `δ`: the transition then lasts longer instead of asking for a
/// rate the velocity bounds R11/R14 would clip (the arm left behind its reference, the
/// integral R13 winding up). `v̄ = 0`, no area or a non-finite offset: `T_min` (the bounds are
/// then infinite or NaN, and a non-finite `T` falls back to `T_min`).
pub fn transition_duration(delta: &Vector3<f64>, area: f64, t_min: f64, speed: f64) -> f64 {
    let v_xy = speed * area.sqrt();
    let v_a = 2.0 * speed * area;
    let d_xy = Vector2::new(delta[0], delta[1]).norm();
    let t = t_min
        .max(1.875 * d_xy / v_xy)
        .max(1.875 * delta[2].abs() / v_a);
    if t.is_finite() {
        t
    } else {
        t_min
    }
}

/// R9 (theory.md § Robust, "R9 latency"): the features now from the measurement captured when the
/// joints were at `θ_c`: `p_v ≈ p_v(t_c) + Ĵ_v (θ − θ_c)` (first order, with the current
/// estimate); the area is kept positive.
pub fn predict_features(
    p_meas: &Vector3<f64>,
    j_v: &Matrix3x4<f64>,
    dtheta: &Vector4<f64>,
) -> Vector3<f64> {
    predicted_features(p_meas, &(j_v * dtheta))
}

/// [`predict_features`] with the first-order change `dp = Ĵ_v(θ − θ_c)` given (e.g. by
/// [`crate::leite::feature_jacobian_mul`], without forming `Ĵ_v`).
pub fn predicted_features(p_meas: &Vector3<f64>, dp: &Vector3<f64>) -> Vector3<f64> {
    let p = p_meas + dp;
    if p.iter().all(|v| v.is_finite()) && p[2] > 0.25 * p_meas[2] {
        p
    } else {
        *p_meas
    }
}

/// R10 (theory.md § Robust, "R10 joint limits"): `q̇₀ = −k_l ∇H`,
/// `H = Σ ½ pen_i²/m` with `pen_i` the depth of `θ_i` inside the margin `m` of its limits; the
/// command adds `(I − Ĵ_v^†Ĵ_v) q̇₀` (null space of the image task). Limits `lo < +∞`, `hi > −∞`
/// and a finite margin, as [`super::LeiteGains::validate`] requires.
pub fn joint_limit_velocity(
    theta: &Vector4<f64>,
    limits: &[[f64; 2]; 4],
    margin: f64,
    gain: f64,
) -> Vector4<f64> {
    let mut v = Vector4::zeros();
    if margin.is_nan() || margin <= 0.0 {
        return v;
    }
    for i in 0..4 {
        let [lo, hi] = limits[i];
        // An infinite limit never tests true (`θ < −∞ + m`, `θ > +∞ − m`): no finiteness test.
        if theta[i] < lo + margin {
            v[i] = gain * (lo + margin - theta[i]) / margin;
        } else if theta[i] > hi - margin {
            v[i] = -gain * (theta[i] - (hi - margin)) / margin;
        }
    }
    v
}

/// R10: how deep the deepest joint is inside its limit margin, in `[0, 1]` (0 outside every
/// margin, 1 at a limit): the weight `(1 − act)²` of the pitch task. Limits `lo < +∞`,
/// `hi > −∞`, as [`super::LeiteGains::validate`] requires; 0 for a margin not in `(0, +∞)`.
pub fn limit_activation(theta: &Vector4<f64>, limits: &[[f64; 2]; 4], margin: f64) -> f64 {
    if !(margin > 0.0 && margin < f64::INFINITY) {
        return 0.0;
    }
    // The deepest penetration first, divided once: division by `margin > 0` is monotonic and
    // correctly rounded, so max(x_i / m) = max(x_i) / m exactly. An infinite limit gives −∞
    // (no finiteness test); a NaN penetration is skipped, as `f64::max` skips it.
    let mut x = f64::NEG_INFINITY;
    for i in 0..4 {
        let [lo, hi] = limits[i];
        let below = lo + margin - theta[i];
        let above = theta[i] - (hi - margin);
        if below > x {
            x = below;
        }
        if above > x {
            x = above;
        }
    }
    (x / margin).clamp(0.0, 1.0)
}

/// History of the joint angles for [`predict_features`] (fixed size, allocation-free).
pub const THETA_HISTORY: usize = 256;

/// The state of the robust modifications.
#[derive(Debug, Clone)]
pub struct RobustState {
    pub events: Events,
    pub a_ref: f64,
    pub w_a: f64,
    pub gamma_perp: f64,
    pub gamma_z: f64,
    pub a_perp0: Vector6<f64>,
    pub a_z0: Vector3<f64>,
    pub set: ParamSet,
    pub delta: Vector3<f64>,
    /// R8: the start and the duration of the transition.
    pub t_blend0: f64,
    pub t_blend: f64,
    pub theta_c: Vector4<f64>,
    pub gate_closed_since: Option<f64>,
    /// Frames the innovation gate let through (the safety layer counts `frames_accepted`).
    pub gated_in: u64,
    pub was_ok: bool,
    pub need_reacquire: bool,
    /// Initial scale identification (R12): start time, start features, integrated prediction,
    /// sums `ΣMᵀP`, `Σ|P|²` for the centroid and the area, frame count; `done` once applied.
    pub id_t0: f64,
    pub id_p0: Vector3<f64>,
    pub id_pred: Vector3<f64>,
    pub id_theta: Vector4<f64>,
    pub id_sums: [f64; 6],
    pub id_count: u32,
    pub id_started: bool,
    pub id_done: bool,
    /// R13: the integral of the centroid error.
    pub z_xy: Vector2<f64>,
    /// R14: the per-joint command bounds ([`velocity_bounds`] of the gains).
    pub velocity_bounds: Vector4<f64>,
    /// R17: the projective camera estimate and its filter.
    pub proj: ProjParams,
    pub pfilt: PositionFilter,
    hist_t: [f64; THETA_HISTORY],
    hist_q: [Vector4<f64>; THETA_HISTORY],
    hist_head: usize,
    hist_len: usize,
}

impl RobustState {
    /// The state at the start, for the robust gains `rg` (R14's bounds computed once).
    pub fn new(
        a_perp0: &Vector6<f64>,
        a_z0: &Vector3<f64>,
        rg: &RobustGains,
        axis: crate::camera::OpticalAxis,
    ) -> Self {
        let rho = rg.param_ratio;
        RobustState {
            velocity_bounds: velocity_bounds(rg.u_max, rg.velocity_ratio, &rg.joint_velocity),
            events: Events::default(),
            a_ref: 0.0,
            w_a: 1.0,
            gamma_perp: 0.0,
            gamma_z: 0.0,
            a_perp0: *a_perp0,
            a_z0: *a_z0,
            set: ParamSet::around(a_perp0, a_z0, rho),
            delta: Vector3::zeros(),
            t_blend0: 0.0,
            t_blend: 0.0,
            theta_c: Vector4::zeros(),
            gate_closed_since: None,
            gated_in: 0,
            was_ok: false,
            need_reacquire: true,
            z_xy: Vector2::zeros(),
            proj: embed_leite(a_perp0, a_z0, axis),
            pfilt: PositionFilter::default(),
            id_t0: 0.0,
            id_p0: Vector3::zeros(),
            id_pred: Vector3::zeros(),
            id_theta: Vector4::zeros(),
            id_sums: [0.0; 6],
            id_count: 0,
            id_started: false,
            id_done: false,
            hist_t: [f64::NEG_INFINITY; THETA_HISTORY],
            hist_q: [Vector4::zeros(); THETA_HISTORY],
            hist_head: 0,
            hist_len: 0,
        }
    }

    fn push(&mut self, t: f64, theta: &Vector4<f64>) {
        self.hist_head = (self.hist_head + 1) % THETA_HISTORY;
        self.hist_t[self.hist_head] = t;
        self.hist_q[self.hist_head] = *theta;
        self.hist_len = (self.hist_len + 1).min(THETA_HISTORY);
    }

    /// The joint angles at the latest recorded time not after `tc` (the oldest if none).
    fn theta_at(&self, tc: f64, fallback: &Vector4<f64>) -> Vector4<f64> {
        let mut out = *fallback;
        for k in 0..self.hist_len {
            let i = (self.hist_head + THETA_HISTORY - k) % THETA_HISTORY;
            out = self.hist_q[i];
            if self.hist_t[i] <= tc {
                break;
            }
        }
        out
    }
}

impl<R: SlotineLiRegressor<4>> LeiteController<R> {
    /// The robust step (see the module doc). Never fails: every non-finite intermediate falls
    /// back to holding the arm (`u = 0`, adaptation frozen).
    pub(super) fn step_robust(
        &mut self,
        t: f64,
        dt: f64,
        theta: &Vector4<f64>,
        dtheta: &Vector4<f64>,
        sample: Option<(f64, Vector3<f64>)>,
        reference: &FeatureReference,
    ) -> Vector4<f64> {
        let g = &self.gains;
        let rg = &g.robust;
        let st = &mut self.state;
        let rs = &mut self.robust;
        let table1 = rg.camera_model == CameraModel::Table1;
        rs.push(t, theta);
        let trig = Trig::new(theta);

        // --- The new detection: validity, gate, acceptance.
        if let Some((ts, p_meas)) = sample {
            let valid = ts.is_finite() && p_meas.iter().all(|v| v.is_finite()) && p_meas[2] > 0.0;
            if !valid {
                rs.events.frames_invalid += 1;
            } else {
                let theta_c = rs.theta_at(ts, theta);
                let vision_ok_now = st.initialized && t - st.sample_time <= g.sample_timeout;
                let mut accept = true;
                if st.initialized && vision_ok_now && !rs.need_reacquire {
                    let p_pred = if rg.latency_comp {
                        let (jp, jz) = camera_jacobians(rg, rs, st, &trig, self.axis);
                        let dth = theta - theta_c;
                        let dp = feature_jacobian_mul(&jp, &jz, &p_meas, &self.o_c, &dth);
                        predicted_features(&p_meas, &dp)
                    } else {
                        p_meas
                    };
                    accept = innovation_gate(
                        &p_pred,
                        &st.p_hat_xy,
                        st.p_v[2],
                        rg.gate_rel,
                        rg.gate_min_px,
                        rg.gate_area_rel,
                    );
                    if !accept {
                        rs.events.frames_outlier += 1;
                        let since = *rs.gate_closed_since.get_or_insert(t);
                        if t - since > rg.gate_reset_s {
                            // The target really moved (or the observer is lost): re-acquire.
                            accept = true;
                            rs.need_reacquire = true;
                        }
                    }
                }
                if accept {
                    rs.gate_closed_since = None;
                    rs.gated_in += 1;
                    st.p_v = p_meas;
                    st.sample_time = ts;
                    rs.theta_c = theta_c;
                    if table1 && rg.scale_id_s > 0.0 && !rs.id_done && st.initialized {
                        if !rs.id_started {
                            rs.id_started = true;
                            rs.id_t0 = ts;
                            rs.id_p0 = p_meas;
                            rs.id_pred = Vector3::zeros();
                            rs.id_theta = theta_c;
                        } else {
                            let jp = j_perp_trig(&trig, &st.a_perp, self.axis);
                            let jz = j_z_trig(&trig, &st.a_z, self.axis);
                            let jv = feature_jacobian(&jp, &jz, &p_meas, &self.o_c);
                            rs.id_pred += jv * (theta_c - rs.id_theta);
                            rs.id_theta = theta_c;
                            let m = p_meas - rs.id_p0;
                            let pr = rs.id_pred;
                            rs.id_sums[0] += m[0] * pr[0] + m[1] * pr[1];
                            rs.id_sums[1] += pr[0] * pr[0] + pr[1] * pr[1];
                            rs.id_sums[2] += m[2] * pr[2];
                            rs.id_sums[3] += pr[2] * pr[2];
                            rs.id_sums[4] += m[0] * m[0] + m[1] * m[1];
                            rs.id_sums[5] += m[2] * m[2];
                            rs.id_count += 1;
                        }
                    }
                    if !st.initialized {
                        st.initialized = true;
                        rs.a_ref = p_meas[2];
                        rs.w_a = area_weight(rs.a_ref);
                        (rs.gamma_perp, rs.gamma_z) = relative_adaptation_gains(
                            rg.gamma_perp_rel,
                            rg.gamma_z_rel,
                            &rs.a_perp0,
                            &rs.a_z0,
                            rs.a_ref,
                        );
                        rs.need_reacquire = true;
                    }
                    // R17: the position fit at the capture-time joint angles.
                    if !table1 {
                        if let Some(y) = measured_outputs(&p_meas, &self.o_c) {
                            let phi = regressor_phi(&Trig::new(&theta_c));
                            if rs.pfilt.update(&mut rs.proj, &phi, &y, ts, &rg.filter) {
                                (st.a_perp, st.a_z) = leite_part(&rs.proj, self.axis);
                            }
                        }
                    }
                }
            }
        }

        if rs.id_started && !rs.id_done && t - rs.id_t0 > rg.scale_id_s {
            // Noise floor of the fit: 2 px of measured centroid motion, 2 px of √a on the area.
            // Without enough motion the window extends, up to 4 windows.
            let n = rs.id_count.max(1) as f64;
            let sa = 4.0 * rs.a_ref.max(1.0).sqrt();
            let moved_xy = (rs.id_sums[4] / n).sqrt() >= 2.0;
            let moved_a = (rs.id_sums[5] / n).sqrt() >= sa;
            let expired = t - rs.id_t0 > 4.0 * rg.scale_id_s;
            if (moved_xy && moved_a) || expired {
                rs.id_done = true;
                let lim = rg.param_ratio;
                if moved_a {
                    if let Some(c) =
                        scale_from_motion(rs.id_sums[2], rs.id_sums[3], rs.id_count, 0.0)
                    {
                        st.a_z *= c.clamp(1.0 / lim, lim);
                    }
                }
                if moved_xy {
                    if let Some(c) =
                        scale_from_motion(rs.id_sums[0], rs.id_sums[1], rs.id_count, 0.0)
                    {
                        st.a_perp *= c.clamp(1.0 / lim, lim);
                    }
                }
                let (pp, pz) = rs.set.project(&st.a_perp, &st.a_z);
                st.a_perp = pp;
                st.a_z = pz;
            }
        }
        st.vision_ok = st.initialized && t - st.sample_time <= g.sample_timeout;
        if st.vision_ok && !rs.was_ok && st.sample_time > f64::NEG_INFINITY && rs.gated_in > 1 {
            rs.need_reacquire = true;
        }
        if !st.vision_ok && rs.was_ok {
            rs.events.vision_lost += 1;
        }
        rs.was_ok = st.vision_ok;

        let prev_u = st.u;
        let mut d_p_hat = Vector2::zeros();
        let mut d_a_perp = Vector6::zeros();
        let mut d_a_z = Vector3::zeros();
        let mut adapt = false;
        let mut hold = !st.vision_ok;
        if st.vision_ok {
            let (jp, jz) = camera_jacobians(rg, rs, st, &trig, self.axis);
            // R9: the features now.
            let p_v = if rg.latency_comp {
                let dth = theta - rs.theta_c;
                let dp = feature_jacobian_mul(&jp, &jz, &st.p_v, &self.o_c, &dth);
                predicted_features(&st.p_v, &dp)
            } else {
                st.p_v
            };
            if rs.need_reacquire {
                // R8: start the transition from what is seen now; the observer restarts there.
                st.p_hat_xy = Vector2::new(p_v[0], p_v[1]);
                rs.delta = p_v - reference.p_vd;
                rs.t_blend =
                    transition_duration(&rs.delta, p_v[2], rg.ref_blend_s, rg.ref_blend_speed);
                rs.t_blend0 = t;
                rs.need_reacquire = false;
            }
            let r = blended_reference(reference, &rs.delta, t - rs.t_blend0, rs.t_blend);
            let p_v_hat = Vector3::new(st.p_hat_xy[0], st.p_hat_xy[1], p_v[2]);
            let jv = feature_jacobian(&jp, &jz, &p_v_hat, &self.o_c);
            match scaled_damped_pinv(&jv, p_v[2], rg.pinv_eps_rel, rg.pinv_lambda_rel) {
                Some((pinv, proj, l2)) => {
                    if l2 > 0.0 {
                        rs.events.regularised_steps += 1;
                    }
                    st.lambda2 = l2;
                    let e = p_v_hat - r.p_vd;
                    let zi = centroid_integral(
                        &mut rs.z_xy,
                        &Vector2::new(e[0], e[1]),
                        dt,
                        &Vector2::new(g.k_xy[0], g.k_xy[1]),
                        rg.integral_ratio,
                        rg.integral_limit,
                    );
                    let v = r.dp_vd
                        - Vector3::new(
                            g.k_xy[0] * e[0] + zi[0],
                            g.k_xy[1] * e[1] + zi[1],
                            g.k_a * e[2],
                        );
                    let mut u = pinv * v;
                    let act = limit_activation(theta, &rg.joint_limits, rg.limit_margin);
                    if let Some((k, phi_d)) = g.pitch_task {
                        // The pitch task yields to the joint-limit task near a limit.
                        let w = (1.0 - act).powi(2);
                        u += pitch_task(theta, &proj, &u, k * w, phi_d) * w;
                    }
                    let ql = joint_limit_velocity(
                        theta,
                        &rg.joint_limits,
                        rg.limit_margin,
                        rg.limit_gain,
                    );
                    // Inside every margin (the usual case) q̇₀ = 0 and so is its projection.
                    if ql != Vector4::zeros() {
                        u += (Matrix4::identity() - proj) * ql;
                    }
                    // R15: keep off the position limits, re-solving the task on the free joints.
                    if rg.damper_gain > 0.0 {
                        let db = damper_bounds(
                            theta,
                            &rg.joint_limits,
                            rg.damper_gain,
                            rg.damper_margin,
                        );
                        u = saturate_in_task(
                            &u,
                            &jv,
                            p_v[2],
                            &v,
                            &db,
                            rg.pinv_eps_rel,
                            rg.pinv_lambda_rel,
                        )
                        .0;
                    }
                    // R11 + R14: the direction-preserving velocity bound, per joint.
                    let u = limit_command_per_joint(&u, &rs.velocity_bounds);
                    (st.e_xy, st.e_o, st.e_a) = output_errors(&p_v, &st.p_hat_xy, &r.p_vd);
                    let jpu = jp * u;
                    let jzu = (jz * u)[0];
                    d_p_hat = super::observer_rate(
                        &jpu, jzu, &p_v, &self.o_c, &st.e_xy, &st.e_o, &g.k_o, &g.k_xy,
                    );
                    // R17: the camera is fitted at the frames (above), not by Table 1's laws.
                    adapt = !table1
                        || !in_dead_zone(&st.e_xy, &st.e_o, st.e_a, rs.w_a, rg.dead_zone_px);
                    if adapt && table1 {
                        let ybp = y_bar_perp_from(&y_perp_trig(&trig, &u, self.axis), &p_v);
                        let ybz = y_bar_z_from(&y_z_trig(&trig, &u, self.axis), &p_v, &self.o_c);
                        (d_a_perp, d_a_z) = super::adaptation_rates(
                            &ybp,
                            &ybz,
                            &st.e_xy,
                            &st.e_o,
                            rs.w_a * st.e_a,
                            &Vector6::repeat(rs.gamma_perp),
                            &Vector3::repeat(rs.gamma_z),
                        );
                    }
                    if table1 && rg.sigma_mod > 0.0 {
                        d_a_perp += sigma_modification(rg.sigma_mod, &st.a_perp, &rs.a_perp0);
                        d_a_z += sigma_modification(rg.sigma_mod, &st.a_z, &rs.a_z0);
                    }
                    (d_a_perp, d_a_z) = link_subspace_rates(&d_a_perp, &d_a_z, &rg.link_shape);
                    if all_finite(u.as_slice()) {
                        st.u = u;
                    } else {
                        hold = true;
                    }
                }
                None => hold = true,
            }
        }
        if hold {
            st.u = Vector4::zeros();
            d_p_hat = Vector2::zeros();
            d_a_perp = Vector6::zeros();
            d_a_z = Vector3::zeros();
            adapt = false;
            rs.events.hold_steps += 1;
        }
        if !adapt {
            rs.events.adaptation_frozen_steps += 1;
        }

        let (dq_r, ddq_r) = ReferenceFilter {
            tau: g.ref_filter_tau,
        }
        .references(&st.u, &st.dq_r, &prev_u, dt);
        // The joint angles' sin/cos from §1.1's abbreviations: the torque law computes none.
        let known = trig.joint_sin_cos().map(Some);
        let mut tau = match torque_law_with_sin_cos(
            &mut self.regressor,
            &known,
            theta,
            dtheta,
            &dq_r,
            &ddq_r,
            &st.a_d,
            &g.k_d,
            &mut self.grad,
        ) {
            Ok(t) if all_finite(t.as_slice()) => t,
            _ => {
                // Non-finite torque: damping only, no dynamics adaptation this period.
                rs.events.hold_steps += 1;
                self.grad.iter_mut().for_each(|x| *x = 0.0);
                -g.k_d.component_mul(dtheta)
            }
        };
        st.saturated = saturate(&mut tau, &g.tau_limit);
        st.sigma = dtheta - dq_r;
        st.ddq_r = ddq_r;
        st.tau = tau;

        // Explicit Euler, then projection (R4); non-finite updates are discarded.
        let ph = st.p_hat_xy + d_p_hat * dt;
        if all_finite(ph.as_slice()) {
            st.p_hat_xy = ph;
        }
        let ap = st.a_perp + d_a_perp * dt;
        let az = st.a_z + d_a_z * dt;
        if table1 && all_finite(ap.as_slice()) && all_finite(az.as_slice()) {
            let (pp, pz) = rs.set.project(&ap, &az);
            if pp != ap || pz != az {
                rs.events.projection_steps += 1;
            }
            st.a_perp = pp;
            st.a_z = pz;
        }
        if !hold && st.vision_ok {
            // `â_d − dt Γ_d Y_dᵀσ` into the spare buffer, taken only when every entry is finite
            // (a non-finite gradient, or one that overflows `â_d`, leaves `â_d` as it was).
            let next = &mut self.a_d_next;
            if super::dynamics_adaptation_step(next, &st.a_d, &self.grad, &g.gamma_d, dt) {
                std::mem::swap(&mut st.a_d, next);
            }
        }
        let dq_r_next = if g.ref_filter_tau > 0.0 {
            dq_r + ddq_r * dt
        } else {
            st.u
        };
        if all_finite(dq_r_next.as_slice()) {
            st.dq_r = dq_r_next;
        } else {
            st.dq_r = Vector4::zeros();
        }
        tau
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::leite::{y_bar_perp_from, y_bar_z_from};
    use nalgebra::{Matrix2x6, Matrix3x6, RowVector3};

    /// A small deterministic generator (xorshift) for the randomised identities (also used by
    /// the tests of `super::projective`).
    pub(in crate::control::leite) struct Lcg(pub(in crate::control::leite) u64);
    impl Lcg {
        pub(in crate::control::leite) fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        pub(in crate::control::leite) fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    /// R3's certificate: `min_eigenvalue_at_least(a, c)` with the margin `32ε‖a‖_F` is never
    /// true when nalgebra's smallest eigenvalue is below `c`, and is true whenever that
    /// eigenvalue exceeds `c` by more than `10⁻¹⁰‖a‖_F` (so the fast path is taken when it can
    /// be). Random Gram matrices, ill scaled over 6 decades, near rank 2 and rank 2, and `c`
    /// drawn around the true smallest eigenvalue.
    #[test]
    fn eigenvalue_certificate_is_sound_and_tight() {
        let mut rng = Lcg(0x9e37_79b9_7f4a_7c15);
        let (mut certified, mut refused) = (0, 0);
        for trial in 0..20_000 {
            let mut j = Matrix3x4::from_fn(|_, _| rng.range(-1.0, 1.0));
            if trial % 3 == 1 {
                for r in 0..3 {
                    let sr = 10f64.powf(rng.range(-3.0, 3.0));
                    for c in 0..4 {
                        j[(r, c)] *= sr;
                    }
                }
            }
            if trial % 5 == 2 {
                let eps = 10f64.powf(rng.range(-9.0, -1.0));
                let r = j.row(0) * 2.0 + j.row(2) * eps;
                j.set_row(1, &r);
            }
            let a: Matrix3<f64> = j * j.transpose();
            let fro = a.norm();
            let e = a.symmetric_eigenvalues();
            let lmin = e[0].min(e[1]).min(e[2]);
            // c around the smallest eigenvalue, relative to the scale.
            let c = (lmin + fro * rng.range(-1e-3, 1e-3)).max(0.0);
            let margin = 32.0 * f64::EPSILON * fro;
            let ok = min_eigenvalue_at_least(&a, c + margin);
            if ok {
                certified += 1;
                assert!(
                    lmin >= c,
                    "certified {lmin:e} >= {c:e} wrongly (trial {trial})"
                );
            } else {
                refused += 1;
                assert!(
                    lmin <= c + margin + 1e-10 * fro,
                    "refused {lmin:e} >= {c:e} + margin (trial {trial})"
                );
            }
        }
        assert!(
            certified > 5000 && refused > 5000,
            "{certified} / {refused}"
        );
        // Non-finite or zero input is never certified.
        assert!(!min_eigenvalue_at_least(
            &Matrix3::from_element(f64::NAN),
            0.0
        ));
        assert!(!min_eigenvalue_at_least(&Matrix3::zeros(), 0.0));
    }

    /// R3's Jacobi eigenvalues against nalgebra's iteration on the same `J_s J_sᵀ`: eigenvalues
    /// within `16 ε λ_max`, `λ²` within `1e-14 σ_max²` and the inverse and projector within
    /// `1e-11` relative (well scaled, rows and columns ill scaled over 6 decades, near rank 2 into
    /// the damping band, two equal largest singular values, exact rank 2).
    #[test]
    fn jacobi_eigenvalues_equal_the_iteration() {
        let mut rng = Lcg(0x2545_f491_4f6c_dd1d);
        let (mut worst_l, mut worst_l2, mut worst, mut damped) = (0.0f64, 0.0f64, 0.0f64, 0);
        for trial in 0..4000 {
            let mut j = Matrix3x4::from_fn(|_, _| rng.range(-1.0, 1.0));
            match trial % 6 {
                1 => {
                    for r in 0..3 {
                        let sr = 10f64.powf(rng.range(-3.0, 3.0));
                        for c in 0..4 {
                            j[(r, c)] *= sr * 10f64.powf(rng.range(-1.0, 1.0));
                        }
                    }
                }
                2 => {
                    // Third row nearly a combination of the first two (into the band or near it).
                    let t = 10f64.powf(rng.range(-8.0, 0.0));
                    for c in 0..4 {
                        j[(2, c)] = 0.3 * j[(0, c)] - 0.8 * j[(1, c)] + t * j[(2, c)];
                    }
                }
                3 => {
                    // Two orthonormal rows of equal norm: two equal largest singular values.
                    let a = Vector4::new(1.0, 2.0, -0.5, 0.3).normalize();
                    let mut b = Vector4::new(-0.2, 0.4, 1.0, 0.7);
                    b -= a * a.dot(&b);
                    let b = b.normalize();
                    let sc = rng.range(0.1, 10.0);
                    for c in 0..4 {
                        j[(0, c)] = sc * a[c];
                        j[(1, c)] = sc * b[c];
                        j[(2, c)] *= rng.range(0.01, 1.0);
                    }
                }
                4 => {
                    // Exact rank 2 (up to the rounding of J_s J_sᵀ).
                    for c in 0..4 {
                        j[(2, c)] = 2.0 * j[(0, c)] - 0.5 * j[(1, c)];
                    }
                }
                _ => {}
            }
            // The area row of Ĵ_v scales with √a_v (R3's D makes it comparable to the others).
            let a_v = 10f64.powf(rng.range(1.0, 5.0));
            let area_scale = 2.0 * a_v.sqrt() * rng.range(0.2, 5.0);
            for c in 0..4 {
                j[(2, c)] *= area_scale;
            }
            let mut js = j;
            for c in 0..4 {
                js[(2, c)] *= 0.5 / a_v.sqrt();
            }
            let jjt = js * js.transpose();
            let mut lj = symmetric_eigenvalues_3x3(&jjt);
            let e = jjt.symmetric_eigenvalues();
            let mut li = [e[0], e[1], e[2]];
            lj.sort_by(f64::total_cmp);
            li.sort_by(f64::total_cmp);
            for (a, b) in lj.iter().zip(&li) {
                worst_l = worst_l.max((a - b).abs() / (li[2] * f64::EPSILON));
            }
            let (eps, lam) = (0.05, 0.1);
            let jac = scaled_damped_pinv_with(&j, a_v, eps, lam, true).unwrap();
            let it = scaled_damped_pinv_with(&j, a_v, eps, lam, false).unwrap();
            damped += usize::from(it.2 > 0.0);
            worst_l2 = worst_l2.max((jac.2 - it.2).abs() / li[2]);
            let e0 = (jac.0 - it.0).abs().max() / it.0.abs().max();
            let e1 = (jac.1 - it.1).abs().max() / it.1.abs().max();
            worst = worst.max(e0).max(e1);
        }
        println!("eigenvalues {worst_l} eps*lmax, lambda2 {worst_l2:e}, outputs {worst:e}, damped {damped}");
        assert!(
            worst_l <= 16.0,
            "eigenvalues differ by {worst_l} eps*lambda_max"
        );
        assert!(worst_l2 <= 1e-14, "lambda2 relative {worst_l2:e}");
        assert!(worst <= 1e-11, "inverse/projector relative {worst:e}");
        assert!(damped > 1000, "damped {damped}");
    }

    fn random_set(rng: &mut Lcg) -> (ParamSet, Vector6<f64>, Vector3<f64>) {
        let phi = rng.range(-3.0, 3.0);
        let k = rng.range(0.5, 10.0);
        let l = Vector3::new(0.42, 0.31, 0.36);
        let ap0 = Vector6::new(
            k * l[0] * phi.cos(),
            k * l[1] * phi.cos(),
            k * l[2] * phi.cos(),
            k * l[0] * phi.sin(),
            k * l[1] * phi.sin(),
            k * l[2] * phi.sin(),
        );
        let az0 = l * rng.range(1e-3, 1e-1);
        (ParamSet::around(&ap0, &az0, rng.range(1.5, 20.0)), ap0, az0)
    }

    /// R4, the property the Lyapunov argument uses: for every `θ ∈ C` and every update `z`,
    /// `(Proj(z) − θ)ᵀ(Proj(z) − z) ≤ 0`, hence `|Proj(z) − θ| ≤ |z − θ|` (V never grows by
    /// projecting); and `Proj(z) ∈ C`, the nearest point of `C` to `z`.
    #[test]
    fn projection_property_on_random_points() {
        let mut rng = Lcg(0x9e3779b97f4a7c15);
        for _ in 0..2000 {
            let (set, ap0, az0) = random_set(&mut rng);
            let scale = ap0.norm() * 30.0;
            let zscale = az0.norm() * 30.0;
            let zp = Vector6::from_fn(|_, _| rng.range(-scale, scale));
            let zz = Vector3::from_fn(|_, _| rng.range(-zscale, zscale));
            let (pp, pz) = set.project(&zp, &zz);
            assert!(set.contains(&pp, &pz), "projection not in the set");
            // A random member of the set: a random point projected.
            let (tp, tz) = set.project(
                &Vector6::from_fn(|_, _| rng.range(-scale, scale)),
                &Vector3::from_fn(|_, _| rng.range(-zscale, zscale)),
            );
            let lhs = (pp - tp).dot(&(pp - zp)) + (pz - tz).dot(&(pz - zz));
            let tol = 1e-9 * (scale * scale + zscale * zscale);
            assert!(lhs <= tol, "(P − θ)ᵀ(P − z) = {lhs}");
            assert!(
                (pp - tp).norm_squared() + (pz - tz).norm_squared()
                    <= (zp - tp).norm_squared() + (zz - tz).norm_squared() + tol
            );
            // Nearest point: no sampled member of the pair set is closer.
            let x = Vector2::new(zp[0], zp[3]);
            let p = Vector2::new(pp[0], pp[3]);
            for _ in 0..50 {
                let c = set
                    .project(&Vector6::from_fn(|_, _| rng.range(-scale, scale)), &az0)
                    .0;
                let q = Vector2::new(c[0], c[3]);
                assert!((p - x).norm() <= (q - x).norm() + 1e-9 * scale);
            }
        }
    }

    /// R1: with `e_a` weighted by `w_a` in `V` and in the adaptation laws, every parameter cross
    /// term of `V̇` cancels, for any weight (the identity behind `V̇ = −e_xyᵀK_xy e_xy − e_oᵀK_o e_o
    /// − w_a k_a e_a²`).
    #[test]
    fn weighted_area_error_keeps_the_exact_cancellation() {
        let mut rng = Lcg(12345);
        for _ in 0..500 {
            let yp = Matrix2x6::from_fn(|_, _| rng.range(-5.0, 5.0));
            let yz = RowVector3::from_fn(|_, _| rng.range(-5.0, 5.0));
            let p_v = Vector3::new(
                rng.range(0.0, 640.0),
                rng.range(0.0, 480.0),
                rng.range(100.0, 5000.0),
            );
            let o_c = Vector2::new(320.0, 240.0);
            let ybp: Matrix3x6<f64> = y_bar_perp_from(&yp, &p_v);
            let ybz = y_bar_z_from(&yz, &p_v, &o_c);
            let dap = Vector6::from_fn(|_, _| rng.range(-1.0, 1.0));
            let daz = Vector3::from_fn(|_, _| rng.range(-1e-2, 1e-2));
            let e_xy = Vector2::new(rng.range(-50.0, 50.0), rng.range(-50.0, 50.0));
            let e_o = Vector2::new(rng.range(-5.0, 5.0), rng.range(-5.0, 5.0));
            let e_a = rng.range(-500.0, 500.0);
            let w = area_weight(p_v[2]);
            let (gp, gz) = (rng.range(0.01, 1.0), rng.range(1e-8, 1e-4));
            let (rp, rz) = super::super::adaptation_rates(
                &ybp,
                &ybz,
                &e_xy,
                &e_o,
                w * e_a,
                &Vector6::repeat(gp),
                &Vector3::repeat(gz),
            );
            let m = ybp * dap - ybz * daz;
            let m_xy = Vector2::new(m[0], m[1]);
            let v_dot = -e_xy.dot(&m_xy)
                + e_o.dot(&m_xy)
                + w * e_a * (ybz * daz)[2]
                + dap.dot(&rp) / gp
                + daz.dot(&rz) / gz;
            let size = e_xy.norm() * m_xy.norm() + w * e_a.abs() * (ybz * daz)[2].abs() + 1.0;
            assert!(v_dot.abs() < 1e-9 * size, "cross terms {v_dot}");
        }
    }

    /// R2 + R3: under an image scaling by `s` (focal length or camera distance) the relative
    /// adaptation rates and the command `u` are unchanged, and so is the relative damping.
    #[test]
    fn relative_gains_are_invariant_under_image_scaling() {
        let mut rng = Lcg(777);
        let o_c = Vector2::new(320.0, 240.0);
        for _ in 0..200 {
            let th = Vector4::from_fn(|_, _| rng.range(-2.0, 2.0));
            let trig = Trig::new(&th);
            let u = Vector4::from_fn(|_, _| rng.range(-0.5, 0.5));
            let axis = crate::camera::OpticalAxis::MinusZ;
            let l = Vector3::new(0.42, 0.31, 0.36);
            let phi = rng.range(-3.0, 3.0);
            let ap = crate::leite::a_perp(&l, 0.02, 500.0, phi).unwrap();
            let az = crate::leite::a_z(&l, 0.02).unwrap();
            let p = Vector3::new(
                rng.range(-100.0, 100.0),
                rng.range(-100.0, 100.0),
                rng.range(200.0, 3000.0),
            );
            let e_xy = Vector2::new(rng.range(-20.0, 20.0), rng.range(-20.0, 20.0));
            let e_o = Vector2::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
            let e_a = rng.range(-200.0, 200.0);
            let s = rng.range(0.5, 2.0);
            let rates = |k: f64| {
                let az_k = az / k;
                let p_k = Vector3::new(o_c[0] + k * p[0], o_c[1] + k * p[1], k * k * p[2]);
                let a_ref = k * k * p[2];
                let (gp, gz) = relative_adaptation_gains(2.0, 20.0, &ap, &az_k, a_ref);
                let ybp = y_bar_perp_from(&y_perp_trig(&trig, &u, axis), &p_k);
                let ybz = y_bar_z_from(&y_z_trig(&trig, &u, axis), &p_k, &o_c);
                let (rp, rz) = super::super::adaptation_rates(
                    &ybp,
                    &ybz,
                    &(e_xy * k),
                    &(e_o * k),
                    area_weight(a_ref) * e_a * k * k,
                    &Vector6::repeat(gp),
                    &Vector3::repeat(gz),
                );
                let jv = feature_jacobian(
                    &j_perp_trig(&trig, &ap, axis),
                    &j_z_trig(&trig, &az_k, axis),
                    &p_k,
                    &o_c,
                );
                let (pinv, _, l2) = scaled_damped_pinv(&jv, p_k[2], 0.05, 0.05).unwrap();
                let v = Vector3::new(k * e_xy[0], k * e_xy[1], k * k * e_a);
                let smax2 = {
                    let mut js = jv;
                    for c in 0..4 {
                        js[(2, c)] *= 0.5 / p_k[2].sqrt();
                    }
                    (js * js.transpose()).symmetric_eigenvalues().max()
                };
                (rp, rz * k, pinv * v, l2 / smax2)
            };
            let (rp1, rz1, u1, l1) = rates(1.0);
            let (rps, rzs, us, ls) = rates(s);
            assert!((rp1 - rps).norm() <= 1e-9 * (1.0 + rp1.norm()), "â⊥ rate");
            assert!(
                (rz1 - rzs).norm() <= 1e-9 * (1.0 + rz1.norm()),
                "â_z relative rate"
            );
            assert!((u1 - us).norm() <= 1e-8 * (1.0 + u1.norm()), "u");
            assert!((l1 - ls).abs() <= 1e-9, "relative damping");
        }
    }

    /// R3: away from singularity the scaled inverse is the Moore–Penrose inverse of Ĵ_v; at an
    /// exact singularity it stays finite and bounded.
    #[test]
    fn scaled_pinv_is_exact_when_well_conditioned_and_bounded_at_a_singularity() {
        let j = Matrix3x4::new(
            100.0, 20.0, -30.0, 10.0, 0.0, 150.0, 40.0, -20.0, 3e3, 1e3, 2e4, 5e3,
        );
        let (p, proj, l2) = scaled_damped_pinv(&j, 900.0, 0.05, 0.05).unwrap();
        assert_eq!(l2, 0.0);
        assert!((j * p - Matrix3::identity()).abs().max() < 1e-9);
        assert!((proj * proj - proj).abs().max() < 1e-9);
        let mut s = j;
        let r = s.row(0) * 2.0;
        s.set_row(1, &r);
        let (p, _, l2) = scaled_damped_pinv(&s, 900.0, 0.05, 0.05).unwrap();
        assert!(l2 > 0.0 && p.iter().all(|v| v.is_finite()));
        assert!(scaled_damped_pinv(&Matrix3x4::zeros(), 900.0, 0.05, 0.05).is_none());
        assert!(
            scaled_damped_pinv(&Matrix3x4::from_element(f64::NAN), 900.0, 0.05, 0.05).is_none()
        );
        // One non-finite entry anywhere (refused through J_s J_sᵀ's diagonal), and a
        // non-finite or non-positive area.
        for r in 0..3 {
            for c in 0..4 {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut b = j;
                    b[(r, c)] = bad;
                    assert!(
                        scaled_damped_pinv(&b, 900.0, 0.05, 0.05).is_none(),
                        "({r}, {c})"
                    );
                }
            }
        }
        for a in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(scaled_damped_pinv(&j, a, 0.05, 0.05).is_none(), "a_v {a}");
        }
    }

    /// R3's damping and floor by value, on `J_s J_sᵀ = diag(σ1², σ2², σ3²)` (`a_v = 1/4`, so
    /// `D = I`): `λ² = (λ_rel σ1)²(1 − (σ3/(ε_rel σ1))²)` below the threshold, 0 above it; with
    /// `λ_rel = 0` and σ3² far below the floor, `Ĵ_v J^†`'s third diagonal entry is
    /// `σ3²/(σ3² + 10⁻¹²‖J_sJ_sᵀ‖_F)`.
    #[test]
    fn scaled_pinv_damping_and_floor_by_value() {
        let j = |s1: f64, s2: f64, s3: f64| {
            Matrix3x4::new(s1, 0.0, 0.0, 0.0, 0.0, s2, 0.0, 0.0, 0.0, 0.0, s3, 0.0)
        };
        let (eps, lam) = (0.05, 0.1);
        for (s1, s2, s3) in [
            (10.0, 7.0, 0.2),
            (10.0, 10.0, 0.45),
            (3.0, 1.0, 0.01),
            (5.0, 4.0, 0.3),
        ] {
            let (_, _, l2) = scaled_damped_pinv(&j(s1, s2, s3), 0.25, eps, lam).unwrap();
            let ratio: f64 = s3 / s1;
            let want = if ratio >= eps {
                0.0
            } else {
                lam * lam * s1 * s1 * (1.0 - (ratio / eps).powi(2))
            };
            assert!(
                (l2 - want).abs() <= 1e-12 * want.max(1e-300),
                "{l2} vs {want}"
            );
        }
        let (s1, s2, s3) = (10.0f64, 5.0f64, 1e-7f64);
        let tr = s1 * s1 + s2 * s2 + s3 * s3;
        let jm = j(s1, s2, s3);
        let (p, _, l2) = scaled_damped_pinv(&jm, 0.25, eps, 0.0).unwrap();
        assert_eq!(l2, 0.0);
        let e = (jm * p)[(2, 2)];
        let want = s3 * s3 / (s3 * s3 + 1e-12 * tr);
        assert!((e - want).abs() <= 1e-6 * want, "{e} vs {want}");
    }

    /// R7: a +300 px detection fails the gate; a detection consistent with the observer passes,
    /// however far the trajectory is (the gate never sees the reference).
    /// The cofactor inverse of R3's regularised Gram matrix is nalgebra's inverse to rounding
    /// (relative to the inverse's norm times its condition number), symmetric, with a residual
    /// `A A⁻¹ − I` within 4× nalgebra's (near rank 2 too); `None` for a singular matrix.
    #[test]
    fn symmetric_inverse_is_the_inverse() {
        let mut rng = Lcg(0x1_0e75);
        for k in 0..20_000 {
            let j = Matrix3x4::from_fn(|_, _| rng.range(-1.0, 1.0));
            let scale = 10f64.powf(rng.range(-6.0, 6.0));
            let mut a = j * j.transpose() * scale;
            if k % 3 == 0 {
                // Near rank 2, as at a singularity, with R3's floor.
                let v = j.row(0).into_owned();
                let mut j2 = j;
                j2.set_row(2, &(v * 2.0));
                a = j2 * j2.transpose() * scale;
                a += Matrix3::identity() * (1e-12 * a.norm());
            }
            let want = a.try_inverse().unwrap();
            let got = symmetric_inverse_3x3(&a).unwrap();
            let cond = a.norm() * want.norm();
            let err = (got - want).norm() / want.norm();
            assert!(
                err <= 8.0 * f64::EPSILON * cond,
                "case {k}: {err:e}, cond {cond:e}"
            );
            assert_eq!(got, got.transpose());
            let id = (a * got - Matrix3::identity()).norm();
            let id_want = (a * want - Matrix3::identity()).norm();
            assert!(
                id <= 4.0 * id_want + 8.0 * f64::EPSILON * cond,
                "case {k}: |A A⁻¹ − I| = {id:e} (nalgebra's {id_want:e})"
            );
        }
        assert!(symmetric_inverse_3x3(&Matrix3::zeros()).is_none());
        let rank2 = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 3.0, 6.0, 9.0);
        assert!(symmetric_inverse_3x3(&rank2).is_none());
    }

    #[test]
    fn innovation_gate_rejects_300_px_but_not_a_consistent_detection() {
        let p_hat = Vector2::new(300.0, 200.0);
        let a = 900.0;
        let seen = Vector3::new(302.0, 199.0, 905.0);
        assert!(innovation_gate(&seen, &p_hat, a, 1.0, 15.0, 0.5));
        assert!(!innovation_gate(
            &(seen + Vector3::new(300.0, 0.0, 0.0)),
            &p_hat,
            a,
            1.0,
            15.0,
            0.5
        ));
        assert!(!innovation_gate(
            &Vector3::new(302.0, 199.0, 3000.0),
            &p_hat,
            a,
            1.0,
            15.0,
            0.5
        ));
    }

    /// R8: the transition starts at the measured features with the trajectory's rate, follows
    /// the quintic (hand values at τ = ½: `h = ½`, `h' = −15/8`), is on the trajectory exactly
    /// from `t₀ + T` on, and its rate is the derivative of its position.
    #[test]
    fn blended_reference_starts_at_the_measurement_and_ends_on_the_trajectory() {
        let r = FeatureReference {
            p_vd: Vector3::new(100.0, 50.0, 900.0),
            dp_vd: Vector3::new(1.0, 2.0, 3.0),
        };
        let delta = Vector3::new(30.0, -10.0, 50.0);
        let t = 1.5;
        let b0 = blended_reference(&r, &delta, 0.0, t);
        assert!((b0.p_vd - (r.p_vd + delta)).norm() < 1e-12);
        assert!((b0.dp_vd - r.dp_vd).norm() < 1e-12);
        let h = blended_reference(&r, &delta, 0.75, t);
        let p = r.p_vd + delta * 0.5;
        let v = r.dp_vd + delta * (-15.0 / 8.0 / t);
        assert!((h.p_vd - p).norm() < 1e-12, "{} vs {}", h.p_vd, p);
        assert!((h.dp_vd - v).norm() < 1e-12, "{} vs {}", h.dp_vd, v);
        for e in [t, t + 1e-9, 20.0] {
            assert_eq!(blended_reference(&r, &delta, e, t), r);
        }
        // Before t₀ (not called so, but defined): the start.
        assert_eq!(blended_reference(&r, &delta, -0.5, t), b0);
        let just = blended_reference(&r, &delta, t - 1e-6, t);
        assert!((just.p_vd - r.p_vd).norm() < 1e-9 && (just.dp_vd - r.dp_vd).norm() < 1e-6);
        // The rate is the time derivative of the position (central differences).
        for k in 1..30 {
            let e = t * k as f64 / 30.0;
            let d = 1e-6;
            let fd = (blended_reference(&r, &delta, e + d, t).p_vd
                - blended_reference(&r, &delta, e - d, t).p_vd)
                / (2.0 * d);
            // (r itself does not move: its rate r.dp_vd is added on top.)
            let an = blended_reference(&r, &delta, e, t).dp_vd - r.dp_vd;
            assert!((fd - an).norm() < 1e-5, "at {e}: {fd} vs {an}");
        }
        // No transition: the trajectory itself.
        for tb in [0.0, -1.0, f64::NAN] {
            assert_eq!(blended_reference(&r, &delta, 0.0, tb), r);
        }
    }

    /// R8: the duration keeps the quintic's peak extra rate `15|δ|/(8T)` within `v̄` marker
    /// sides per second (hand values: a = 1600 px², a 40 px side; v̄ = 2: 80 px/s on the
    /// centroid, 6400 px²/s on the area).
    #[test]
    fn transition_duration_bounds_the_rate_by_the_offset() {
        let a = 1600.0;
        // |δ_xy| = 50 px: 15·50/(8·80) = 1.17 s.
        let small = Vector3::new(30.0, 40.0, 100.0);
        assert_eq!(transition_duration(&small, a, 1.5, 2.0), 1.5);
        assert!((transition_duration(&small, a, 1.0, 2.0) - 1.171875).abs() < 1e-12);
        // 200 px: T = 15·200/(8·80) = 4.6875 s.
        let big = Vector3::new(120.0, 160.0, 0.0);
        let t = transition_duration(&big, a, 1.0, 2.0);
        assert!((t - 4.6875).abs() < 1e-12, "{t}");
        // The planned transition's peak extra rate is v̄ √a = 80 px/s (at τ = ½).
        let rf = FeatureReference {
            p_vd: Vector3::zeros(),
            dp_vd: Vector3::zeros(),
        };
        let peak = (0..=1000)
            .map(|k| {
                let b = blended_reference(&rf, &big, t * k as f64 / 1e3, t);
                Vector2::new(b.dp_vd[0], b.dp_vd[1]).norm()
            })
            .fold(0.0, f64::max);
        assert!((peak - 80.0).abs() < 1e-9, "{peak}");
        // The area: 16000 px² at 6400 px²/s: T = 15·16000/(8·6400) = 4.6875 s.
        let area = Vector3::new(0.0, 0.0, 16000.0);
        let t = transition_duration(&area, a, 1.0, 2.0);
        assert!((t - 4.6875).abs() < 1e-12, "{t}");
        // v̄ = 0, no area, a non-finite offset: the shortest duration (also with no offset).
        assert_eq!(transition_duration(&big, a, 1.0, 0.0), 1.0);
        assert_eq!(transition_duration(&Vector3::zeros(), a, 1.0, 0.0), 1.0);
        assert_eq!(transition_duration(&big, 0.0, 1.0, 2.0), 1.0);
        assert_eq!(transition_duration(&big, a, 1.0, f64::INFINITY), 1.0);
        let nan = Vector3::new(f64::NAN, 0.0, f64::INFINITY);
        assert_eq!(transition_duration(&nan, a, 1.0, 2.0), 1.0);
    }

    /// R10: inside the margin the joint-limit velocity points away from the limit; outside it
    /// is zero.
    /// R12's `c = Σ MᵀP / Σ|P|²` by hand, and each refusal: no frame, a non-finite sum, too
    /// little predicted motion (rms `√(Σ|P|²/count)` below `min_rms`), `c ≤ 0`.
    #[test]
    fn scale_from_motion_is_the_least_squares_factor_or_none() {
        // 4 frames, Σ|P|² = 3 (rms √0.75 ≈ 0.866), Σ MᵀP = 6: c = 2
        assert_eq!(scale_from_motion(6.0, 3.0, 4, 0.5), Some(2.0));
        assert_eq!(scale_from_motion(-1.5, 3.0, 4, 0.0), None);
        assert_eq!(scale_from_motion(0.0, 3.0, 4, 0.0), None);
        assert_eq!(scale_from_motion(6.0, 3.0, 4, 0.9), None);
        assert_eq!(scale_from_motion(6.0, 0.0, 4, 0.0), None);
        // no frame: None even with finite, positive sums
        assert_eq!(scale_from_motion(6.0, 3.0, 0, 0.0), None);
        // a non-finite sum with frames: None (not c = ∞ or NaN)
        assert_eq!(scale_from_motion(f64::INFINITY, 3.0, 4, 0.0), None);
        assert_eq!(scale_from_motion(6.0, f64::INFINITY, 4, 0.0), None);
        assert_eq!(scale_from_motion(f64::NAN, 3.0, 4, 0.0), None);
    }

    /// R10's activation equals the maximum of the per-limit relative penetrations
    /// `(lo + d − θ)/d`, `(θ − hi + d)/d` clamped to [0, 1], bit for bit (random angles, limits
    /// with some infinite, margins from 1e-3 to 1 rad), and is 0 for a margin that is not
    /// positive and finite.
    #[test]
    fn limit_activation_is_the_deepest_relative_penetration() {
        let mut rng = Lcg(0x11a);
        for k in 0..20_000 {
            let theta = Vector4::from_fn(|_, _| rng.range(-3.5, 3.5));
            let mut limits = [[0.0; 2]; 4];
            for (i, l) in limits.iter_mut().enumerate() {
                let lo = rng.range(-3.0, -0.5);
                let hi = rng.range(0.5, 3.0);
                *l = match (k + i) % 4 {
                    0 => [f64::NEG_INFINITY, hi],
                    1 => [lo, f64::INFINITY],
                    2 => [f64::NEG_INFINITY, f64::INFINITY],
                    _ => [lo, hi],
                };
            }
            let margin = 10f64.powf(rng.range(-3.0, 0.0));
            let mut want: f64 = 0.0;
            for i in 0..4 {
                let [lo, hi] = limits[i];
                if lo.is_finite() {
                    want = want.max((lo + margin - theta[i]) / margin);
                }
                if hi.is_finite() {
                    want = want.max((theta[i] - (hi - margin)) / margin);
                }
            }
            let want = want.clamp(0.0, 1.0);
            assert_eq!(limit_activation(&theta, &limits, margin), want, "case {k}");
        }
        let (th, lim) = (Vector4::repeat(2.9), [[-3.0, 3.0]; 4]);
        assert!(limit_activation(&th, &lim, 0.5) > 0.0);
        for m in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            assert_eq!(limit_activation(&th, &lim, m), 0.0);
        }
    }

    /// R10's and R15's per-joint terms without a finiteness test of the limits equal the
    /// definitions that skip an infinite limit, bit for bit, on random angles, finite and
    /// infinite limits (the domain `LeiteGains::validate` admits) and margins.
    #[test]
    fn limit_terms_equal_the_definitions_that_skip_infinite_limits() {
        let mut rng = Lcg(0x005e_ed11);
        for k in 0..20_000 {
            let theta = Vector4::from_fn(|_, _| rng.range(-3.5, 3.5));
            let mut limits = [[0.0; 2]; 4];
            for (i, l) in limits.iter_mut().enumerate() {
                let lo = rng.range(-3.0, 0.2);
                let hi = lo + rng.range(0.0, 4.0);
                *l = match (k + i) % 4 {
                    0 => [f64::NEG_INFINITY, hi],
                    1 => [lo, f64::INFINITY],
                    2 => [f64::NEG_INFINITY, f64::INFINITY],
                    _ => [lo, hi],
                };
            }
            let margin = 10f64.powf(rng.range(-3.0, 0.0));
            let gain = rng.range(0.1, 5.0);
            let mut jlv = Vector4::zeros();
            let mut db = [[f64::NEG_INFINITY, f64::INFINITY]; 4];
            for i in 0..4 {
                let [lo, hi] = limits[i];
                if lo.is_finite() && theta[i] < lo + margin {
                    jlv[i] = gain * (lo + margin - theta[i]) / margin;
                } else if hi.is_finite() && theta[i] > hi - margin {
                    jlv[i] = -gain * (theta[i] - (hi - margin)) / margin;
                }
                if hi.is_finite() {
                    db[i][1] = gain * (hi - margin - theta[i]);
                }
                if lo.is_finite() {
                    db[i][0] = -gain * (theta[i] - lo - margin);
                }
                if db[i][0] > db[i][1] {
                    let mid = gain * (0.5 * (lo + hi) - theta[i]);
                    db[i] = [mid, mid];
                }
            }
            let got = joint_limit_velocity(&theta, &limits, margin, gain);
            assert!(
                (0..4).all(|i| got[i].to_bits() == jlv[i].to_bits()),
                "case {k}"
            );
            let got = damper_bounds(&theta, &limits, gain, margin);
            for i in 0..4 {
                for e in 0..2 {
                    assert_eq!(got[i][e].to_bits(), db[i][e].to_bits(), "case {k} {i} {e}");
                }
            }
        }
    }

    #[test]
    fn joint_limit_velocity_pushes_away_from_limits() {
        let lim = [[-2.0, 2.0]; 4];
        let v = joint_limit_velocity(&Vector4::new(0.0, 1.9, -1.9, 1.0), &lim, 0.35, 2.0);
        assert_eq!(v[0], 0.0);
        assert!(v[1] < 0.0 && v[2] > 0.0 && v[3] == 0.0);
        // Exactly on the lower margin's edge of a range narrower than two margins: the lower
        // term is zero there, so the upper one pushes (−k (θ − (hi − m))/m = −0.5 k).
        let v = joint_limit_velocity(
            &Vector4::new(0.2, 0.0, 0.0, 0.0),
            &[[0.0, 0.3]; 4],
            0.2,
            2.0,
        );
        assert!((v[0] + 1.0).abs() < 1e-12, "{}", v[0]);
    }

    /// R14: `b_i = min(u_max, r q̇_max,i)`; the per-joint bound keeps the direction of `u`, puts
    /// every `|u_i| ≤ b_i` with equality on the binding joint, and leaves a small `u` alone.
    #[test]
    fn per_joint_velocity_bound_keeps_the_direction() {
        let vlim = [1.3963, 1.3963, f64::INFINITY, 1.2218];
        let b = velocity_bounds(1.0, 0.4, &vlim);
        assert!((b - Vector4::new(0.4 * 1.3963, 0.4 * 1.3963, 1.0, 0.4 * 1.2218)).norm() < 1e-15);
        assert_eq!(
            velocity_bounds(0.0, 0.0, &vlim),
            Vector4::repeat(f64::INFINITY)
        );
        assert_eq!(velocity_bounds(0.7, 0.0, &vlim), Vector4::repeat(0.7));
        let u = Vector4::new(0.2, -0.9, 0.5, 0.8);
        let l = limit_command_per_joint(&u, &b);
        // Binding: joint 4 (0.8/0.4887 = 1.64) over joint 2 (0.9/0.5585 = 1.61).
        let k = 0.4 * 1.2218 / 0.8;
        assert!((l - u * k).norm() < 1e-12, "{l:?}");
        assert!((0..4).all(|i| l[i].abs() <= b[i] + 1e-12));
        assert!((l[3].abs() - b[3]).abs() < 1e-12);
        let small = Vector4::new(0.1, -0.1, 0.2, 0.05);
        assert_eq!(limit_command_per_joint(&small, &b), small);
        // u_max alone is R11: the largest |u_i| brought to u_max, the direction kept.
        let r11 = limit_command(&u, 0.5);
        assert!((r11 - u * (0.5 / u.amax())).norm() < 1e-15, "{r11:?}");
        assert!((r11.amax() - 0.5).abs() < 1e-15);
        assert_eq!(limit_command(&small, 0.5), small);
        assert_eq!(limit_command(&u, 0.0), u);
    }

    /// R15: the damper interval is `[−k(θ − lo − d_s), k(hi − d_s − θ)]`, turns to push back
    /// past `hi − d_s`, is unbounded without a limit or with `k = 0`, and never empty.
    #[test]
    fn damper_bounds_are_the_velocity_damper() {
        let lim = [
            [-2.0, 2.0],
            [f64::NEG_INFINITY, f64::INFINITY],
            [-2.0, 2.0],
            [0.0, 0.01],
        ];
        let th = Vector4::new(1.5, 0.0, 2.1, 0.005);
        let b = damper_bounds(&th, &lim, 2.0, 0.02);
        assert!((b[0][1] - 2.0 * (2.0 - 0.02 - 1.5)).abs() < 1e-12);
        assert!((b[0][0] + 2.0 * (1.5 + 2.0 - 0.02)).abs() < 1e-12);
        assert_eq!(b[1], [f64::NEG_INFINITY, f64::INFINITY]);
        assert!(
            b[2][1] < 0.0 && b[2][0] <= b[2][1],
            "past the limit: push back"
        );
        assert!(b[3][0] <= b[3][1]);
        assert!((b[3][0] - 2.0 * (0.005 - 0.005)).abs() < 1e-12);
        let off = damper_bounds(&th, &lim, 0.0, 0.02);
        assert!(off.iter().all(|x| *x == [f64::NEG_INFINITY, f64::INFINITY]));
    }

    /// R15, the identity the Lyapunov argument uses: for random well-conditioned Ĵ_v and task
    /// velocities `v`, a `u` that meets the task but leaves a joint's interval is replaced by one
    /// inside every interval that still meets the task exactly (`Ĵ_v u = v`), with the fixed
    /// joint at its bound; a `u` inside the intervals is returned unchanged.
    #[test]
    fn saturation_in_task_keeps_the_task_and_the_bounds() {
        let mut rng = Lcg(4242);
        let mut tested = 0;
        for _ in 0..2000 {
            let a_v = rng.range(400.0, 4000.0);
            // The area row in px² (R3 scales it by 1/(2√a_v)).
            let ra = 2.0 * a_v.sqrt();
            let j =
                Matrix3x4::from_fn(|r, _| rng.range(-200.0, 200.0) * if r == 2 { ra } else { 1.0 });
            let v = Vector3::new(
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0) * ra,
            );
            let Some((pinv, _, l2)) = scaled_damped_pinv(&j, a_v, 0.05, 0.05) else {
                continue;
            };
            if l2 > 0.0 {
                continue;
            }
            let u = pinv * v;
            let i = (rng.next() * 4.0) as usize % 4;
            // Joint i may move at most half as fast as the task asks, towards its limit.
            let mut b = [[f64::NEG_INFINITY, f64::INFINITY]; 4];
            if u[i] > 0.0 {
                b[i][1] = 0.5 * u[i];
            } else {
                b[i][0] = 0.5 * u[i];
            }
            // The reduced Jacobian must be well conditioned for an exact re-solve.
            let mut jf = j;
            jf.set_column(i, &Vector3::zeros());
            match scaled_damped_pinv(&jf, a_v, 0.05, 0.05) {
                Some((_, _, 0.0)) => {}
                _ => continue,
            }
            let (w, n) = saturate_in_task(&u, &j, a_v, &v, &b, 0.05, 0.05);
            assert_eq!(n, 1);
            assert!((w[i] - 0.5 * u[i]).abs() < 1e-12);
            assert!((0..4).all(|k| w[k] >= b[k][0] - 1e-9 && w[k] <= b[k][1] + 1e-9));
            assert!((j * w - v).norm() <= 1e-8 * (1.0 + v.norm()), "task lost");
            let (same, n0) = saturate_in_task(&u, &j, a_v, &v, &[[-1e9, 1e9]; 4], 0.05, 0.05);
            assert_eq!((same, n0), (u, 0));
            // On the bounds exactly: inside, returned as is.
            let tight = [0, 1, 2, 3].map(|k| [u[k], u[k]]);
            assert_eq!(
                saturate_in_task(&u, &j, a_v, &v, &tight, 0.05, 0.05),
                (u, 0)
            );
            // Every joint outside (all above, or all below, their intervals): each is brought
            // inside.
            for side in [1.0, -1.0] {
                let b = [0, 1, 2, 3].map(|k| {
                    let m = u[k] - side * (0.1 + u[k].abs());
                    if side > 0.0 {
                        [m - 1.0, m]
                    } else {
                        [m, m + 1.0]
                    }
                });
                let (w, n) = saturate_in_task(&u, &j, a_v, &v, &b, 0.05, 0.05);
                assert!(n >= 1, "side {side}: nothing fixed");
                assert!(
                    (0..4).all(|k| w[k] >= b[k][0] - 1e-9 && w[k] <= b[k][1] + 1e-9),
                    "side {side}: {w:?} outside {b:?}"
                );
            }
            tested += 1;
        }
        assert!(tested > 500, "only {tested} cases");
    }

    /// R9: the prediction is the measurement plus the first-order change (`Ĵ_v δθ`, or `dp`
    /// given), and falls back to the measurement when the predicted area is below a quarter of
    /// the measured one or anything is not finite.
    #[test]
    fn predicted_features_are_the_first_order_prediction_or_the_measurement() {
        let mut rng = Lcg(5);
        for _ in 0..500 {
            let p = Vector3::new(
                rng.range(0.0, 640.0),
                rng.range(0.0, 480.0),
                rng.range(1e2, 1e4),
            );
            let j = Matrix3x4::from_fn(|r, _| {
                rng.range(-300.0, 300.0) * if r == 2 { 10.0 } else { 1.0 }
            });
            let dth = Vector4::from_fn(|_, _| rng.range(-0.01, 0.01));
            let dp = j * dth;
            let got = predict_features(&p, &j, &dth);
            assert_eq!(got, predicted_features(&p, &dp));
            if p[2] + dp[2] > 0.25 * p[2] {
                assert_eq!(got, p + dp);
            } else {
                assert_eq!(got, p);
            }
        }
        let p = Vector3::new(100.0, 200.0, 400.0);
        assert_eq!(
            predicted_features(&p, &Vector3::new(1.0, -2.0, 50.0)),
            Vector3::new(101.0, 198.0, 450.0)
        );
        assert_eq!(predicted_features(&p, &Vector3::new(1.0, -2.0, -300.0)), p);
        assert_eq!(
            predicted_features(&p, &Vector3::new(1.0, -2.0, -299.0)),
            Vector3::new(101.0, 198.0, 101.0)
        );
        assert_eq!(predicted_features(&p, &Vector3::new(f64::NAN, 0.0, 0.0)), p);
        assert_eq!(
            predicted_features(&p, &Vector3::new(0.0, f64::INFINITY, 0.0)),
            p
        );
    }

    /// R16: the projected rates lie in the span of the links, the projection is idempotent, and
    /// the part it removes is orthogonal to every parameter error in the span (the identity by
    /// which the cross terms of `V̇` still cancel); zero links leave the rates alone.
    #[test]
    fn link_subspace_rates_keep_the_cancellation() {
        let mut rng = Lcg(99);
        for _ in 0..500 {
            let l = [
                rng.range(0.1, 1.0),
                rng.range(0.1, 1.0),
                rng.range(0.1, 1.0),
            ];
            let lv = Vector3::from(l);
            let dp = Vector6::from_fn(|_, _| rng.range(-5.0, 5.0));
            let dz = Vector3::from_fn(|_, _| rng.range(-1.0, 1.0));
            let (pp, pz) = link_subspace_rates(&dp, &dz, &l);
            let x = Vector3::new(pp[0], pp[1], pp[2]);
            let y = Vector3::new(pp[3], pp[4], pp[5]);
            for w in [x, y, pz] {
                assert!(
                    w.cross(&lv).norm() <= 1e-12 * (1.0 + w.norm()),
                    "not along l"
                );
            }
            let (qq, qz) = link_subspace_rates(&pp, &pz, &l);
            assert!((qq - pp).norm() < 1e-12 && (qz - pz).norm() < 1e-12);
            // A parameter error in the span: [c1 l; c2 l], c3 l.
            let (c1, c2, c3) = (
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            );
            let da = Vector6::new(
                c1 * l[0],
                c1 * l[1],
                c1 * l[2],
                c2 * l[0],
                c2 * l[1],
                c2 * l[2],
            );
            let cross = da.dot(&(dp - pp)) + (lv * c3).dot(&(dz - pz));
            assert!(cross.abs() < 1e-12 * (1.0 + dp.norm() + dz.norm()) * 10.0);
        }
        let dp = Vector6::from_fn(|i, _| i as f64);
        let dz = Vector3::new(1.0, -2.0, 3.0);
        assert_eq!(link_subspace_rates(&dp, &dz, &[0.0; 3]), (dp, dz));
    }

    /// R13: `K_i z` with `K_i,j = r K_xy,j²/4`, `z += e dt`, each `|K_i,j z_j|` clamped at the
    /// limit; off (zero, z untouched) for r = 0.
    #[test]
    fn centroid_integral_is_the_clamped_scaled_integral() {
        let k = Vector2::new(12.0, 8.0);
        let e = Vector2::new(2.0, -1.0);
        let mut z = Vector2::zeros();
        assert_eq!(
            centroid_integral(&mut z, &e, 0.01, &k, 0.0, 20.0),
            Vector2::zeros()
        );
        assert_eq!(z, Vector2::zeros());
        let out = centroid_integral(&mut z, &e, 0.01, &k, 1.0, 20.0);
        assert!(
            (out - Vector2::new(36.0 * 0.02, 16.0 * -0.01)).norm() < 1e-12,
            "{out:?}"
        );
        let out = centroid_integral(&mut z, &e, 0.01, &k, 1.0, 20.0);
        assert!((out - Vector2::new(36.0 * 0.04, 16.0 * -0.02)).norm() < 1e-12);
        let ki = Vector2::new(0.5 * 36.0, 0.5 * 16.0);
        let mut z2 = Vector2::zeros();
        centroid_integral(&mut z2, &e, 0.01, &k, 0.5, 20.0);
        assert!((z2 - e * 0.01).norm() < 1e-15);
        for _ in 0..100_000 {
            centroid_integral(&mut z2, &e, 0.01, &k, 0.5, 20.0);
        }
        let out = centroid_integral(&mut z2, &e, 0.01, &k, 0.5, 20.0);
        assert!((out - Vector2::new(20.0, -20.0)).norm() < 1e-9, "{out:?}");
        assert!((z2[0] * ki[0] - 20.0).abs() < 1e-9);
    }
}

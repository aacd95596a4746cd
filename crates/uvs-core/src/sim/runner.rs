//! Batch closed loops on the Rust plant: build plant, camera and controller from a
//! [`Scenario`], run at the control rate, log, and summarise.

use super::camera::{quad_area, quad_centroid, CameraSim, PinholeCamera, Rng};
use super::plant::Plant;
use super::scenario::{ControllerConfig, Scenario, TrajectoryConfig};
use super::trajectory::{Circle, Translation};
use crate::camera::OpticalAxis;
use crate::control::ibvs::IbvsController;
use crate::control::leite::{kinematic_lyapunov, FeatureReference, LeiteController, LeiteGains};
use crate::control::wang_liu::WangLiuController;
use crate::control::{ModelRegressor, PointServo};
use crate::dynamics::Model;
use crate::error::{Result, UvsError};
use crate::gen3::Links;
use crate::leite::{a_perp, a_z, planar_lengths};
use crate::wang_liu::{
    m_from_theta, potential::singularity_measure, regressor_w, theta_from_m, AdaptiveLaw,
    AlphaBetaConfig, Dims, ImageVelocityEstimator, JointVector, PinvConfig, PotentialParams, Theta,
    WangLiu, WangLiuGains, WangLiuModel, K_MAX, N_THETA,
};
use nalgebra::{Matrix3, Matrix3x4, Rotation3, SVector, Vector2, Vector3, Vector4, Vector6};
use std::time::Instant;

/// Active and locked joints of the reduced Gen3 (both papers' 4-DoF arm).
pub const ACTIVE_JOINTS: [&str; 4] = ["joint_1", "joint_2", "joint_4", "joint_6"];
/// URDF values of the locked joints for the seed's (θ3, θ5, θ7) = (0, 0, 0).
pub const LOCKED_JOINTS: [(&str, f64); 3] = [("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)];
/// `q = SEED_SIGN ∘ θ` between the seed's convention and the URDF's (q4 = −θ4, q6 = −θ6).
pub const SEED_SIGN: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// One logged signal: `rows × width` values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: &'static str,
    pub width: usize,
    pub data: Vec<f64>,
}

/// Summary of a run (the `--metrics` JSON).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    /// RMS image-position error (px) over the last 20 % of the run (true projections).
    pub rms_px_last: f64,
    pub max_px_last: f64,
    /// Leite only: largest relative area error over the last 20 %.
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

/// The logs and the summary.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub channels: Vec<Channel>,
    pub metrics: Metrics,
}

impl RunOutput {
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }
}

/// The controller a [`ScenarioController`] runs, with the truth it is compared against:
/// Leite's `(a⊥, a_z)`, Wang–Liu's `θ` (scaled to the fixed `m34`) and dynamic parameters `φ`.
pub enum Controller {
    Leite(
        Box<LeiteController<ModelRegressor<4>>>,
        Vector6<f64>,
        Vector3<f64>,
    ),
    WangLiu(Box<WangLiuController>, Theta, Vec<f64>),
    Ibvs(Box<IbvsController>),
}
use Controller as Ctl;

fn sign() -> Vector4<f64> {
    Vector4::from(SEED_SIGN)
}

fn builtin_model(urdf: &str, s: &Scenario) -> Result<Model> {
    Model::from_urdf_str(
        urdf,
        "base_link",
        &s.robot.target_link,
        Some(&ACTIVE_JOINTS),
        &LOCKED_JOINTS,
    )
}

/// Inertial parameters with each body's 10 scaled by `1 + e·s_b`, `s_b = ±1` drawn from `rng`:
/// every body ≥ |e| off and still physically consistent.
fn perturbed_dynamics(p: &[f64], e: f64, rng: &mut Rng) -> Vec<f64> {
    let mut out = p.to_vec();
    for body in out.chunks_mut(10) {
        let f = if rng.uniform() < 0.5 {
            1.0 + e
        } else {
            1.0 - e
        };
        body.iter_mut().for_each(|v| *v *= f.max(0.05));
    }
    out
}

/// The camera's rotation about the base z-axis as seen by the Leite parameterisation:
/// `x_c = (cφ, sφ, 0)`.
fn axis_angle(cam: &PinholeCamera) -> f64 {
    cam.r_cw[(0, 1)].atan2(cam.r_cw[(0, 0)])
}

fn marker_points_local(s: &Scenario, k: usize) -> Vec<[f64; 3]> {
    let h = 0.5 * s.robot.marker_side;
    let z = s.robot.marker_z;
    if k == 1 {
        vec![[0.0, 0.0, z]]
    } else {
        vec![[-h, h, z], [h, h, z], [h, -h, z], [-h, -h, z]]
    }
}

/// A camera estimate: intrinsics scaled by `1 + e`, rotated by `rot_deg` about a fixed oblique
/// axis and shifted by `e` times 10 cm along it.
fn perturbed_camera(cam: &PinholeCamera, e: f64, rot_deg: f64) -> Matrix3x4<f64> {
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

/// Desired features of the scenario's trajectory.
#[derive(Debug, Clone, Copy)]
enum Desired {
    Translation(Translation),
    Circle(Circle),
}

/// Which controller a [`ScenarioController`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Leite,
    WangLiu,
    Ibvs,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Leite => "leite",
            Kind::WangLiu => "wang-liu",
            Kind::Ibvs => "ibvs",
        }
    }
}

/// One scenario's controller and desired trajectory behind a single `step`: joint state in URDF
/// coordinates of the four active joints, the newest camera frame as four marker corners
/// (top-left, top-right, bottom-right, bottom-left), torques out. The Rust plant and the PyBullet
/// lab both drive this object, so both run exactly the same control code.
pub struct ScenarioController {
    ctl: Ctl,
    kind: Kind,
    k: usize,
    desired: Desired,
    offsets: [Vector2<f64>; 4],
    yd: [Vector2<f64>; K_MAX],
    ydd: [Vector2<f64>; K_MAX],
    pts: [Vector2<f64>; K_MAX],
    p_vd: Vector3<f64>,
    dp_vd: Vector3<f64>,
    tau: Vector4<f64>,
    q: Vector4<f64>,
    camera: PinholeCamera,
}

impl ScenarioController {
    /// Builds the controller the scenario names, with its initial estimates drawn from the
    /// scenario's truth (camera table, URDF) and relative errors, seeded by `scenario.seed`.
    pub fn new(s: &Scenario, urdf: &str) -> Result<Self> {
        s.validate()?;
        let mut rng = Rng::new(s.seed);
        let model = builtin_model(urdf, s)?;
        let c = &s.camera;
        let cam =
            PinholeCamera::look_at(c.position, c.look_at, c.up, c.fov_deg, c.width, c.height)?;
        let tau_limit = Vector4::from_column_slice(&s.robot.tau_limit);
        let phi_true = model.parameters().to_vec();
        let phi0 = match &s.estimates.dynamics {
            Some(p) => p.clone(),
            None => perturbed_dynamics(&phi_true, s.estimates.dynamics_error, &mut rng),
        };
        let e = s.estimates.camera_error;
        // The marker at the initial pose, for Γ scaling and trajectory defaults.
        let q0 = Vector4::from(s.robot.initial_theta).component_mul(&sign());
        let mut kin = Plant::new(
            model.clone(),
            &s.robot.target_link,
            s.robot.marker_side,
            s.robot.marker_z,
            0.0,
            0.0,
            q0.as_slice(),
        )?;
        let corners0 = kin.marker_corners()?;
        let px0 = corners0.map(|p| {
            cam.project(&p)
                .unwrap_or_else(|| Vector2::new(cam.cx, cam.cy))
        });
        let centre0 = quad_centroid(&px0).unwrap_or(Vector2::new(cam.cx, cam.cy));
        let area0 = quad_area(&px0);
        let offsets = px0.map(|p| p - centre0);

        let (ctl, kind, k) = match &s.controller {
            ControllerConfig::Leite(g) => {
                let axis = if g.optical_axis == "-z" {
                    OpticalAxis::MinusZ
                } else {
                    OpticalAxis::PlusZ
                };
                let l = planar_lengths(&Links::SEED);
                let beta = 1.0 / (cam.fy * s.robot.marker_side);
                let phi = axis_angle(&cam);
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
                let gains = LeiteGains {
                    k_xy: Vector2::repeat(g.k_xy),
                    k_a: g.k_a,
                    k_o: Vector2::repeat(g.k_o),
                    gamma_perp: Vector6::repeat(g.gamma_perp),
                    gamma_z: Vector3::repeat(g.gamma_z),
                    gamma_d: vec![g.gamma_d; phi0.len()],
                    k_d: Vector4::from(g.k_d),
                    ref_filter_tau: g.ref_filter_tau,
                    pinv_eps: g.pinv_eps,
                    pinv_lambda_max: g.pinv_lambda_max,
                    pitch_task: (g.pitch_gain > 0.0).then_some((g.pitch_gain, g.pitch_d)),
                    tau_limit,
                    sample_timeout: g.sample_timeout,
                };
                let reg = ModelRegressor::new(model.clone(), SVector::from(SEED_SIGN))?;
                let o_c = Vector2::new(cam.cx, cam.cy);
                (
                    Ctl::Leite(
                        Box::new(LeiteController::new(
                            gains, axis, o_c, reg, ap0, az0, &phi0,
                        )?),
                        ap_true,
                        az_true,
                    ),
                    Kind::Leite,
                    1,
                )
            }
            ControllerConfig::WangLiu(g) => {
                let k = g.points;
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
                    None => perturbed_camera(&cam, e, s.estimates.camera_rotation_deg),
                };
                let m34 = m0[(2, 3)];
                let theta0 = theta_from_m(&m0);
                let theta_true = theta_from_m(&(m_true * (m34 / m_true[(2, 3)])));
                let pts_local = marker_points_local(s, k);
                // Γ scaled per parameter by the projection-error regressor at the start (eq. 31).
                let pose = kin.target_pose()?;
                let mut scale = Theta::zeros();
                for p in &pts_local {
                    let x = pose.apply_point(&Vector3::from(*p));
                    let y = cam
                        .project(&x)
                        .unwrap_or_else(|| Vector2::new(cam.cx, cam.cy));
                    let w = regressor_w(&x, &y);
                    for j in 0..N_THETA {
                        scale[j] += w[(0, j)].powi(2) + w[(1, j)].powi(2);
                    }
                }
                let law = if g.law == "printed" {
                    AdaptiveLaw::Printed
                } else {
                    AdaptiveLaw::Implementable
                };
                let mut k1 = JointVector::zeros();
                k1.as_mut_slice()[..4].copy_from_slice(&g.k1);
                let wl_model = WangLiuModel {
                    dims: Dims::new(k, 4)?,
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
                    potential: PotentialParams::relative_to(singularity_measure(&theta0))?,
                    pinv: PinvConfig::default(),
                    qddot_r_tau: g.qddot_r_tau,
                    law,
                };
                let wl = WangLiu::new(wl_model, theta0)?;
                let vel = ImageVelocityEstimator::new(
                    AlphaBetaConfig::fading_memory(
                        g.velocity_xi,
                        g.sample_timeout,
                        g.sample_timeout,
                    ),
                    k,
                )?;
                let ctl = WangLiuController::new(
                    wl,
                    model.clone(),
                    &s.robot.target_link,
                    &pts_local,
                    &phi0,
                    g.k4,
                    tau_limit,
                    g.sample_timeout,
                    vel,
                )?;
                (
                    Ctl::WangLiu(Box::new(ctl), theta_true, phi_true.clone()),
                    Kind::WangLiu,
                    k,
                )
            }
            ControllerConfig::Ibvs(g) => {
                let fe = 1.0 + s.estimates.focal_error;
                let mut cal = cam;
                cal.fx *= fe;
                cal.fy *= fe;
                let pts_local = marker_points_local(s, g.points);
                let ctl = IbvsController::new(
                    cal.projection_matrix(),
                    model.clone(),
                    &s.robot.target_link,
                    &pts_local,
                    g.lambda,
                    Vector4::from(g.k_v),
                    g.ref_filter_tau,
                    g.damping,
                    tau_limit,
                    g.sample_timeout,
                )?;
                (Ctl::Ibvs(Box::new(ctl)), Kind::Ibvs, g.points)
            }
        };
        let desired = match &s.trajectory {
            TrajectoryConfig::Translation {
                center_px,
                amplitude_px,
                area_px2,
                area_ratio,
                period_s,
            } => Desired::Translation(Translation {
                center: center_px.map(Vector2::from).unwrap_or(centre0),
                amplitude: Vector2::from(*amplitude_px),
                area: area_px2.unwrap_or(area0),
                area_ratio: *area_ratio,
                period_s: *period_s,
            }),
            TrajectoryConfig::Circle {
                center_px,
                radius_px,
                omega,
            } => Desired::Circle(Circle {
                center: Vector2::from(*center_px),
                radius: *radius_px,
                omega: *omega,
            }),
        };
        if kind == Kind::Leite && matches!(desired, Desired::Circle(_)) {
            return Err(UvsError::Model(
                "scenario: the leite controller needs a translation trajectory (centroid and area)"
                    .into(),
            ));
        }
        Ok(ScenarioController {
            ctl,
            kind,
            k,
            desired,
            offsets,
            yd: [Vector2::zeros(); K_MAX],
            ydd: [Vector2::zeros(); K_MAX],
            pts: [Vector2::zeros(); K_MAX],
            p_vd: Vector3::zeros(),
            dp_vd: Vector3::zeros(),
            tau: Vector4::zeros(),
            q: q0,
            camera: cam,
        })
    }

    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Number of image points the controller uses (1 for Leite's centroid + area).
    pub fn points(&self) -> usize {
        self.k
    }

    /// The controller itself (e.g. to step it directly in tests and benchmarks).
    pub fn into_controller(self) -> Controller {
        self.ctl
    }

    /// The scenario's camera model (the truth of the Rust plant).
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Sets the desired features at time `t` (Leite: `p_vd`, `ṗ_vd`; others: `y_id`, `ẏ_id`).
    fn update_desired(&mut self, t: f64) {
        let (c, v) = match self.desired {
            Desired::Translation(tr) => {
                let (p, dp) = tr.at(t);
                self.p_vd = p;
                self.dp_vd = dp;
                (Vector2::new(p.x, p.y), Vector2::new(dp.x, dp.y))
            }
            Desired::Circle(ci) => ci.at(t),
        };
        for i in 0..self.k {
            self.yd[i] = if self.k == 1 { c } else { c + self.offsets[i] };
            self.ydd[i] = v;
        }
    }

    /// One control period at time `t`: `q`, `dq` of the active joints (URDF convention),
    /// `frame` the newest camera frame if one arrived — its capture time and the marker's four
    /// corners — or `None`. Returns the saturated torques (URDF convention).
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &Vector4<f64>,
        dq: &Vector4<f64>,
        frame: Option<(f64, &[Vector2<f64>; 4])>,
    ) -> Result<Vector4<f64>> {
        self.update_desired(t);
        self.q = *q;
        let k = self.k;
        let tau = match &mut self.ctl {
            Ctl::Leite(c, _, _) => {
                let sample = match frame {
                    Some((ts, corners)) => {
                        let centre = quad_centroid(corners).ok_or(UvsError::Domain {
                            arg: "frame",
                            reason: "degenerate marker corners",
                        })?;
                        Some((ts, Vector3::new(centre.x, centre.y, quad_area(corners))))
                    }
                    None => None,
                };
                let r = FeatureReference {
                    p_vd: self.p_vd,
                    dp_vd: self.dp_vd,
                };
                c.step(
                    t,
                    dt,
                    &q.component_mul(&sign()),
                    &dq.component_mul(&sign()),
                    sample,
                    &r,
                )?
                .component_mul(&sign())
            }
            Ctl::WangLiu(c, _, _) => point_step(
                c.as_mut(),
                t,
                dt,
                q,
                dq,
                frame,
                k,
                &mut self.pts,
                &self.yd,
                &self.ydd,
            )?,
            Ctl::Ibvs(c) => point_step(
                c.as_mut(),
                t,
                dt,
                q,
                dq,
                frame,
                k,
                &mut self.pts,
                &self.yd,
                &self.ydd,
            )?,
        };
        self.tau = tau;
        Ok(tau)
    }

    /// Desired features after the last step: Leite `[p_xd, p_yd, a_vd]` (3), others the `k`
    /// desired points (2k). Writes into `out` and returns the count.
    pub fn desired(&self, out: &mut [f64]) -> usize {
        match self.kind {
            Kind::Leite => {
                let n = out.len().min(3);
                out[..n].copy_from_slice(&self.p_vd.as_slice()[..n]);
                n
            }
            _ => {
                let mut n = 0;
                for p in &self.yd[..self.k] {
                    for v in p.iter() {
                        if let Some(o) = out.get_mut(n) {
                            *o = *v;
                            n += 1;
                        }
                    }
                }
                n
            }
        }
    }

    /// The camera estimates: Leite `[â⊥ (6), â_z (3)]`, Wang–Liu `θ̂` (11), IBVS none.
    pub fn estimates(&self, out: &mut [f64]) -> usize {
        let src: &[f64] = match &self.ctl {
            Ctl::Leite(c, _, _) => {
                let st = c.state();
                for (o, v) in out.iter_mut().zip(st.a_perp.iter().chain(st.a_z.iter())) {
                    *o = *v;
                }
                return out.len().min(9);
            }
            Ctl::WangLiu(c, _, _) => c.kinematic().theta_hat().as_slice(),
            Ctl::Ibvs(_) => &[],
        };
        let n = out.len().min(src.len());
        out[..n].copy_from_slice(&src[..n]);
        n
    }

    /// Distance of the camera estimate from the truth: Leite `|â⊥ − a⊥|/|a⊥|`, Wang–Liu
    /// `‖M̂/‖M̂‖ − M/‖M‖‖` (eq. 48: M up to scale), IBVS 0.
    pub fn estimate_error(&self) -> f64 {
        match &self.ctl {
            Ctl::Leite(c, ap, _) => (c.state().a_perp - ap).norm() / ap.norm(),
            Ctl::WangLiu(c, th_true, _) => {
                let m34 = c.kinematic().model().m34;
                let mt = m_from_theta(th_true, m34);
                let me = m_from_theta(c.kinematic().theta_hat(), m34);
                (me / me.norm() - mt / mt.norm()).norm()
            }
            Ctl::Ibvs(_) => 0.0,
        }
    }

    /// Leite: the kinematic Lyapunov function (module doc of `control::leite`) at the nominal
    /// truth; Wang–Liu: eq. (38) at the last step's `q` with the scenario's truth (camera and
    /// URDF parameters; NaN if it cannot be evaluated); IBVS 0.
    pub fn lyapunov(&mut self) -> f64 {
        let q = self.q;
        match &mut self.ctl {
            Ctl::Leite(c, ap, az) => kinematic_lyapunov(c.state(), c.gains(), ap, az),
            Ctl::WangLiu(c, th, phi) => c.lyapunov(&q, th, phi).unwrap_or(f64::NAN),
            Ctl::Ibvs(_) => 0.0,
        }
    }

    /// Whether the controller had a recent enough camera frame at the last step.
    pub fn vision_ok(&self) -> bool {
        match &self.ctl {
            Ctl::Leite(c, _, _) => c.state().vision_ok,
            Ctl::WangLiu(c, _, _) => c.status().vision_ok,
            Ctl::Ibvs(c) => c.vision_ok(),
        }
    }

    /// Leite only: observer error `e_o` and the estimate `p̂_xy`.
    pub fn observer(&self) -> Option<(Vector2<f64>, Vector2<f64>)> {
        match &self.ctl {
            Ctl::Leite(c, _, _) => Some((c.state().e_o, c.state().p_hat_xy)),
            _ => None,
        }
    }

    /// The last torques.
    pub fn tau(&self) -> &Vector4<f64> {
        &self.tau
    }

    /// Number of camera estimates [`ScenarioController::estimates`] writes.
    pub fn n_estimates(&self) -> usize {
        match self.kind {
            Kind::Leite => 9,
            Kind::WangLiu => N_THETA,
            Kind::Ibvs => 0,
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn point_step(
    c: &mut dyn PointServo,
    t: f64,
    dt: f64,
    q: &Vector4<f64>,
    dq: &Vector4<f64>,
    frame: Option<(f64, &[Vector2<f64>; 4])>,
    k: usize,
    pts: &mut [Vector2<f64>; K_MAX],
    yd: &[Vector2<f64>; K_MAX],
    ydd: &[Vector2<f64>; K_MAX],
) -> Result<Vector4<f64>> {
    let sample = fill_points(k, frame, pts)?;
    c.step_points(
        t,
        dt,
        q,
        dq,
        sample.map(|ts| (ts, &pts[..k])),
        &yd[..k],
        &ydd[..k],
    )
}

fn fill_points(
    k: usize,
    frame: Option<(f64, &[Vector2<f64>; 4])>,
    pts: &mut [Vector2<f64>; K_MAX],
) -> Result<Option<f64>> {
    match frame {
        None => Ok(None),
        Some((ts, corners)) => {
            if k == 1 {
                pts[0] = quad_centroid(corners).ok_or(UvsError::Domain {
                    arg: "frame",
                    reason: "degenerate marker corners",
                })?;
            } else {
                pts[..4].copy_from_slice(corners);
            }
            Ok(Some(ts))
        }
    }
}

/// Runs `scenario` on the Rust plant built from `urdf` (the text of the variant's URDF) for
/// `duration` seconds (default: the scenario's). Allocates the logs up front; the loop itself
/// calls only allocation-free code.
pub fn run(scenario: &Scenario, urdf: &str, duration: Option<f64>) -> Result<RunOutput> {
    run_logged(scenario, urdf, duration, true)
}

/// As [`run`], metrics only: no log is allocated or recorded (the sweeps' fast path).
pub fn run_metrics(scenario: &Scenario, urdf: &str, duration: Option<f64>) -> Result<Metrics> {
    run_logged(scenario, urdf, duration, false).map(|o| o.metrics)
}

fn run_logged(
    scenario: &Scenario,
    urdf: &str,
    duration: Option<f64>,
    log: bool,
) -> Result<RunOutput> {
    let s = scenario;
    let mut ctl = ScenarioController::new(s, urdf)?;
    let duration = duration.unwrap_or(s.duration_s);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(UvsError::Domain {
            arg: "duration",
            reason: "must be positive",
        });
    }
    let dt = s.dt;
    let steps = (duration / dt).round() as usize;
    let model = builtin_model(urdf, s)?;
    let q0 = Vector4::from(s.robot.initial_theta).component_mul(&sign());
    let mut plant = Plant::new(
        model,
        &s.robot.target_link,
        s.robot.marker_side,
        s.robot.marker_z,
        s.robot.damping,
        s.robot.payload_kg,
        q0.as_slice(),
    )?;
    let c = &s.camera;
    let mut camsim = CameraSim::new(
        *ctl.camera(),
        c.rate_hz,
        c.latency_s,
        c.noise_px,
        s.seed ^ 0xC0FFEE,
    )?;
    let tau_limit = Vector4::from_column_slice(&s.robot.tau_limit);
    let k = ctl.points();
    let feat_w = if ctl.kind() == Kind::Leite { 3 } else { 2 * k };
    let est_w = ctl.n_estimates();

    let n_log = if log { steps / s.log_every + 1 } else { 0 };
    let mk = |name: &'static str, width: usize| Channel {
        name,
        width,
        data: Vec::with_capacity(n_log * width),
    };
    let mut ch = [
        mk("t", 1),
        mk("q", 4),
        mk("dq", 4),
        mk("tau", 4),
        mk("features", feat_w),
        mk("desired", feat_w),
        mk("error_px", 1),
        mk("area_error", 1),
        mk("estimates", est_w),
        mk("estimate_error", 1),
        mk("lyapunov", 1),
        mk("vision_ok", 1),
        mk("corners", 8),
        mk("observer_error", 2),
    ];
    let mut m = Metrics {
        torque_within_limits: true,
        ..Metrics::default()
    };
    let mut sq_sum = 0.0;
    let mut n_last = 0usize;
    let last_from = (steps as f64 * 0.8) as usize;
    let mut buf = [0.0; 2 * K_MAX + N_THETA];
    let wall = Instant::now();
    for step in 0..steps {
        let t = step as f64 * dt;
        let corners = plant.marker_corners()?;
        if camsim.due(t) {
            camsim.capture(t, &corners);
            m.frames += 1;
        }
        let frame = camsim.deliver(t);
        if frame.is_some_and(|f| !f.visible) {
            m.frames_not_visible += 1;
        }
        let frame = frame.filter(|f| f.visible);
        let q = Vector4::from_column_slice(plant.q());
        let dq = Vector4::from_column_slice(plant.dq());
        let tau = ctl.step(
            t,
            dt,
            &q,
            &dq,
            frame.as_ref().map(|f| (f.t_capture, &f.corners)),
        )?;
        // True (noise-free, current) image of the marker for the metrics.
        let px = corners.map(|c| camsim.camera.project(&c).unwrap_or_else(Vector2::zeros));
        let centre = quad_centroid(&px).unwrap_or_else(Vector2::zeros);
        let area = quad_area(&px);
        let nd = ctl.desired(&mut buf);
        let (err, area_err) = match ctl.kind() {
            Kind::Leite => (
                (centre - Vector2::new(buf[0], buf[1])).norm(),
                (area - buf[2]).abs() / buf[2],
            ),
            _ if k == 1 => ((centre - Vector2::new(buf[0], buf[1])).norm(), 0.0),
            _ => (
                (0..4)
                    .map(|i| (px[i] - Vector2::new(buf[2 * i], buf[2 * i + 1])).norm_squared())
                    .sum::<f64>()
                    .sqrt()
                    / 2.0,
                0.0,
            ),
        };
        m.max_abs_torque = m.max_abs_torque.max(tau.abs().max());
        if tau
            .iter()
            .zip(tau_limit.iter())
            .any(|(t, l)| t.abs() > l * (1.0 + 1e-12))
        {
            m.torque_within_limits = false;
        }
        if tau
            .iter()
            .zip(tau_limit.iter())
            .any(|(t, l)| t.abs() >= l * (1.0 - 1e-12))
        {
            m.saturated_steps += 1;
        }
        if step >= last_from {
            sq_sum += err * err;
            n_last += 1;
            m.max_px_last = m.max_px_last.max(err);
            m.area_err_rel_last = m.area_err_rel_last.max(area_err);
        }
        if log && step % s.log_every == 0 {
            ch[0].data.push(t);
            ch[1].data.extend_from_slice(q.as_slice());
            ch[2].data.extend_from_slice(dq.as_slice());
            ch[3].data.extend_from_slice(tau.as_slice());
            if ctl.kind() == Kind::Leite {
                ch[4].data.extend_from_slice(&[centre.x, centre.y, area]);
            } else if k == 1 {
                ch[4].data.extend_from_slice(centre.as_slice());
            } else {
                px.iter()
                    .for_each(|p| ch[4].data.extend_from_slice(p.as_slice()));
            }
            ch[5].data.extend_from_slice(&buf[..nd]);
            ch[6].data.push(err);
            ch[7].data.push(area_err);
            let ne = ctl.estimates(&mut buf);
            ch[8].data.extend_from_slice(&buf[..ne]);
            ch[9].data.push(ctl.estimate_error());
            ch[10].data.push(ctl.lyapunov());
            ch[11].data.push(f64::from(u8::from(ctl.vision_ok())));
            px.iter()
                .for_each(|p| ch[12].data.extend_from_slice(p.as_slice()));
            let eo = ctl
                .observer()
                .map(|(e, _)| e)
                .unwrap_or_else(Vector2::zeros);
            ch[13].data.extend_from_slice(eo.as_slice());
        }
        plant.step(tau.as_slice(), dt)?;
    }
    m.wall_s = wall.elapsed().as_secs_f64();
    m.steps = steps;
    m.rms_px_last = if n_last > 0 {
        (sq_sum / n_last as f64).sqrt()
    } else {
        0.0
    };
    m.realtime_factor = if m.wall_s > 0.0 {
        duration / m.wall_s
    } else {
        f64::INFINITY
    };
    Ok(RunOutput {
        channels: ch.into_iter().collect(),
        metrics: m,
    })
}

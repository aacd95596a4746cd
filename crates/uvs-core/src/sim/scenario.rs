//! Scenario files: one TOML document describes a whole experiment (robot, camera, controller
//! and its gains, initial estimates, desired trajectory, seed). The same schema drives the Rust
//! plant (`uvs run --plant rust`) and the PyBullet lab.

use crate::control::registry::Registry;
use crate::error::{Result, UvsError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

fn default_dt() -> f64 {
    1e-3
}
fn default_log_every() -> usize {
    10
}
fn default_marker_side() -> f64 {
    0.10
}
fn default_marker_z() -> f64 {
    0.001
}

/// A complete experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seed of every random draw (initial-estimate signs, pixel noise).
    pub seed: u64,
    /// Default run length (s).
    pub duration_s: f64,
    /// Control and physics period (s).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Log one sample every this many steps.
    #[serde(default = "default_log_every")]
    pub log_every: usize,
    pub robot: RobotConfig,
    pub camera: CameraConfig,
    /// `[controller]`: `kind` names the law (see [`crate::control::registry`]); the other keys
    /// are the law's own, checked by its entry.
    pub controller: toml::Table,
    pub estimates: EstimatesConfig,
    pub trajectory: TrajectoryConfig,
    /// `[success]`: when a run counts as a success (default: [`SuccessConfig::default`]).
    #[serde(default)]
    pub success: SuccessConfig,
    /// `[[faults]]`: faults injected into the run (see [`crate::sim::faults`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::sim::faults::FaultConfig>,
    /// `[safety]`: the law-independent safety layer (frame gate, joint-sample gate,
    /// joint-limit shield); on by default.
    #[serde(default)]
    pub safety: crate::control::safety::SafetyConfig,
}

fn default_rms_px_max() -> f64 {
    1.0
}
fn default_joint_rms_max() -> f64 {
    0.01
}
fn default_true() -> bool {
    true
}

/// `[success]`: the criterion of a successful run, the same on both plants
/// ([`crate::sim::metrics::evaluate_success`]): the run finished (no abort), the tracking error
/// of the last 20 % is below its bound — the RMS image error below `rms_px_max` for a law that
/// tracks image features, the RMS joint error below `joint_rms_max` for a joint-space law
/// (`controller.kind = "joint-tracking"`) — and (when required) every torque and every joint
/// stayed within its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessConfig {
    /// Largest RMS image error over the last 20 % of the run (px, exclusive).
    #[serde(default = "default_rms_px_max")]
    pub rms_px_max: f64,
    /// Largest RMS joint-tracking error `‖q_d − q‖` over the last 20 % of the run (rad,
    /// exclusive), for joint-space laws.
    #[serde(default = "default_joint_rms_max")]
    pub joint_rms_max: f64,
    #[serde(default = "default_true")]
    pub require_torques_within_limits: bool,
    /// Joint positions within the URDF limits and speeds within the URDF velocity limits.
    #[serde(default = "default_true")]
    pub require_joints_within_limits: bool,
}

impl Default for SuccessConfig {
    fn default() -> Self {
        SuccessConfig {
            rms_px_max: default_rms_px_max(),
            joint_rms_max: default_joint_rms_max(),
            require_torques_within_limits: true,
            require_joints_within_limits: true,
        }
    }
}

/// `[robot]`: the arm, the joints that move, where it starts and where the marker sits.
///
/// Canonical keys (what [`Scenario::normalize`] leaves): `urdf` (a built-in name such as
/// `"gen3"`, `"gen3-seed"`, or a path, resolved by the caller to the URDF text), `base_link`,
/// `tip_link` (the link that carries the marker), `active_joints`, `locked` (every other movable
/// joint, with its value), `initial_q` (URDF convention, one per active joint), the marker pose
/// on the tip link (`marker_side`, `marker_offset`, `marker_rpy`) and an optional `tau_limit`
/// override of the URDF efforts. The keys of earlier versions keep their meaning and are folded
/// into these: `variant` (`"kinova"` → `urdf = "gen3"`, `"seed"` → `"gen3-seed"`),
/// `initial_theta` (the Leite–Lizarralde angles of the reduced Gen3, mapped by
/// [`crate::gen3::seed_to_urdf`]), `target_link` (= `tip_link`) and `marker_z`
/// (= `marker_offset[2]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub urdf: Option<String>,
    /// The chain's first link (default: the URDF's root link).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_link: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_link: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_joints: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub locked: Option<BTreeMap<String, f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_q: Option<Vec<f64>>,
    /// Extra point mass at the tip link's origin (kg), unknown to the controllers.
    #[serde(default)]
    pub payload_kg: f64,
    /// Viscous joint damping of the plant (N·m·s/rad).
    #[serde(default)]
    pub damping: f64,
    /// Torque saturation of the active joints (N·m); default: the URDF efforts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau_limit: Option<Vec<f64>>,
    /// Side of the marker's square (m).
    #[serde(default = "default_marker_side")]
    pub marker_side: f64,
    /// Marker centre in the tip link's frame (m); default `[0, 0, 0.001]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_offset: Option<[f64; 3]>,
    /// Marker orientation on the tip link (roll, pitch, yaw as in URDF origins, rad); the marker
    /// lies in the rotated frame's xy-plane, its normal along the rotated z.
    #[serde(default)]
    pub marker_rpy: [f64; 3],
    /// Earlier key: `"kinova"` or `"seed"` (folded into `urdf`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// Earlier key: `[θ1, θ2, θ4, θ6]` of the reduced Gen3 (folded into `initial_q`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_theta: Option<[f64; 4]>,
    /// Earlier key (folded into `tip_link`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_link: Option<String>,
    /// Earlier key (folded into `marker_offset`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_z: Option<f64>,
}

impl RobotConfig {
    /// The tip link (after [`Scenario::normalize`]).
    pub fn tip(&self) -> &str {
        self.tip_link.as_deref().unwrap_or("target_link")
    }
    /// The URDF name or path (after [`Scenario::normalize`]).
    pub fn urdf_name(&self) -> &str {
        self.urdf.as_deref().unwrap_or("gen3")
    }
    /// The active joints (empty before [`Scenario::normalize`] when not given).
    pub fn active(&self) -> Vec<&str> {
        self.active_joints
            .as_ref()
            .map(|v| v.iter().map(String::as_str).collect())
            .unwrap_or_default()
    }
    /// The locked joints and their values.
    pub fn locked_pairs(&self) -> Vec<(&str, f64)> {
        self.locked
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.as_str(), *v)).collect())
            .unwrap_or_default()
    }
    /// The marker's four corners in the tip link's frame (top-left, top-right, bottom-right,
    /// bottom-left as seen looking at the marker's face), and its centre.
    pub fn marker_corners_local(&self) -> ([[f64; 3]; 4], [f64; 3]) {
        let h = 0.5 * self.marker_side;
        let o = self.marker_offset.unwrap_or([0.0, 0.0, default_marker_z()]);
        let [r, p, y] = self.marker_rpy;
        let rot = nalgebra::Rotation3::from_euler_angles(r, p, y);
        let c = |x: f64, yv: f64| {
            let v = rot * nalgebra::Vector3::new(x, yv, 0.0);
            [v.x + o[0], v.y + o[1], v.z + o[2]]
        };
        ([c(-h, h), c(h, h), c(h, -h), c(-h, -h)], o)
    }
}

/// Whether a `urdf` value names one of the shipped Gen3 URDFs.
pub fn is_gen3(urdf: &str) -> bool {
    matches!(urdf, "gen3" | "gen3-seed")
}

/// `[camera]`: a fixed pinhole camera. Intrinsics: `fx`, `fy`, `cx`, `cy` (px) when given, else
/// square pixels from the vertical `fov_deg` with the principal point at the image centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub position: [f64; 3],
    pub look_at: [f64; 3],
    pub up: [f64; 3],
    #[serde(default = "default_fov")]
    pub fov_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fx: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fy: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    pub width: u32,
    pub height: u32,
    pub rate_hz: f64,
    #[serde(default)]
    pub latency_s: f64,
    #[serde(default)]
    pub noise_px: f64,
    /// Probability that an exposed frame is lost (0 ≤ r < 1), drawn per frame from the camera's
    /// own random stream.
    #[serde(default)]
    pub drop_rate: f64,
}

fn default_fov() -> f64 {
    50.0
}

/// `[estimates]`: how wrong the controller's initial knowledge is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatesConfig {
    /// Relative error of every camera-related initial estimate (lengths, focal length, depth
    /// constant, intrinsics), e.g. 0.3 for 30 %.
    pub camera_error: f64,
    /// Error of the camera's rotation estimate (deg).
    pub camera_rotation_deg: f64,
    /// Relative error of every body's inertial parameters.
    pub dynamics_error: f64,
    /// IBVS only: relative error of the focal length of the "calibrated" camera.
    #[serde(default)]
    pub focal_error: f64,
    /// Explicit initial estimates override the relative errors.
    #[serde(default)]
    pub a_perp: Option<[f64; 6]>,
    #[serde(default)]
    pub a_z: Option<[f64; 3]>,
    #[serde(default)]
    pub theta: Option<Vec<f64>>,
    #[serde(default)]
    pub dynamics: Option<Vec<f64>>,
}

/// `[trajectory]`, selected by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectoryConfig {
    /// Leite–Lizarralde: centroid in x and y, area (depth). `center_px` and `area_px2` default
    /// to the first measured features.
    Translation {
        #[serde(default)]
        center_px: Option<[f64; 2]>,
        amplitude_px: [f64; 2],
        #[serde(default)]
        area_px2: Option<f64>,
        area_ratio: f64,
        period_s: f64,
    },
    /// Wang & Liu §IV: `(r sin ωt + c_x, −r cos ωt + c_y)`; with 4 points each corner keeps
    /// its first measured offset from the centre.
    Circle {
        center_px: [f64; 2],
        radius_px: f64,
        omega: f64,
    },
    /// A joint-space exciting trajectory for identification before servoing
    /// (docs/identification.md): a finite Fourier series per joint starting at rest at
    /// `robot.initial_q`, designed at construction for the condition number of the stacked base
    /// regressor within the joint, velocity, acceleration and torque bounds
    /// ([`crate::identify::design_excitation`]). Tracked by a joint-space law
    /// (`controller.kind = "joint-tracking"`).
    Excitation(ExcitationConfig),
}

fn default_excitation_period() -> f64 {
    10.0
}
fn default_harmonics() -> usize {
    5
}
fn default_one() -> f64 {
    1.0
}
fn default_excitation_margin() -> f64 {
    0.2
}
fn default_half() -> f64 {
    0.5
}
fn default_acceleration_max() -> f64 {
    3.0
}
fn default_torque_fraction() -> f64 {
    0.8
}
fn default_iterations() -> usize {
    300
}
fn default_samples() -> usize {
    100
}
fn default_friction() -> String {
    "viscous".into()
}

/// `[trajectory] kind = "excitation"`: the design of the exciting trajectory.
///
/// Joint j moves within `[q0_j − f (q0_j − lo_j), q0_j + f (hi_j − q0_j)]`, `lo_j`, `hi_j` the
/// URDF limits moved in by `margin_rad` (a continuous joint: `q0_j ± π`) and `f` the
/// `amplitude_fraction`; its speed within `velocity_fraction` of the URDF velocity limit, its
/// acceleration within `acceleration_max`, and the nominal model's torque within
/// `torque_fraction` of the torque limits (a penalty of the design).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationConfig {
    /// Period of the series `T = 2π/ω_f` (s); the run may last several periods.
    #[serde(default = "default_excitation_period")]
    pub period_s: f64,
    /// Harmonics per joint (`ω_f, 2ω_f, …, L ω_f`).
    #[serde(default = "default_harmonics")]
    pub harmonics: usize,
    /// Fraction (0, 1] of the room between `initial_q` and each joint's limits (minus the
    /// margin) the trajectory may use.
    #[serde(default = "default_one")]
    pub amplitude_fraction: f64,
    /// Distance kept from the URDF position limits (rad).
    #[serde(default = "default_excitation_margin")]
    pub margin_rad: f64,
    /// Fraction (0, 1] of the URDF velocity limits.
    #[serde(default = "default_half")]
    pub velocity_fraction: f64,
    /// Acceleration bound (rad/s²).
    #[serde(default = "default_acceleration_max")]
    pub acceleration_max: f64,
    /// Fraction (0, 1] of the torque limits the nominal torque may reach.
    #[serde(default = "default_torque_fraction")]
    pub torque_fraction: f64,
    /// Evaluations of the optimiser: the first 10 are random starts, the rest a (1+1)
    /// evolution strategy from the best (10 or fewer: random starts only).
    #[serde(default = "default_iterations")]
    pub iterations: usize,
    /// Samples per period at which the condition number is evaluated.
    #[serde(default = "default_samples")]
    pub samples: usize,
    /// Seed of the design (default: the scenario's `seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Friction model of the regressor the design conditions: `"none"`, `"viscous"` or
    /// `"viscous+coulomb"` (use the one you will identify with).
    #[serde(default = "default_friction")]
    pub friction: String,
}

impl ExcitationConfig {
    /// Checks the ranges (of a parsed section).
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(UvsError::Model(format!("scenario: trajectory.{what}")));
        let frac = |v: f64| v.is_finite() && v > 0.0 && v <= 1.0;
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return bad("period_s must be positive");
        }
        if !(1..=20).contains(&self.harmonics) {
            return bad("harmonics must be in 1..=20");
        }
        if !frac(self.amplitude_fraction) {
            return bad("amplitude_fraction must be in (0, 1]");
        }
        if !(self.margin_rad.is_finite() && self.margin_rad >= 0.0) {
            return bad("margin_rad must be non-negative");
        }
        if !frac(self.velocity_fraction) {
            return bad("velocity_fraction must be in (0, 1]");
        }
        if !(self.acceleration_max.is_finite() && self.acceleration_max > 0.0) {
            return bad("acceleration_max must be positive (rad/s²)");
        }
        if !frac(self.torque_fraction) {
            return bad("torque_fraction must be in (0, 1]");
        }
        if !(1..=100_000).contains(&self.iterations) {
            return bad("iterations must be in 1..=100000");
        }
        if !(10..=10_000).contains(&self.samples) {
            return bad("samples must be in 10..=10000");
        }
        self.friction_model()?;
        Ok(())
    }

    /// The friction model named by `friction`.
    pub fn friction_model(&self) -> Result<crate::identify::Friction> {
        use crate::identify::Friction;
        match self.friction.as_str() {
            "none" => Ok(Friction::None),
            "viscous" => Ok(Friction::Viscous),
            "viscous+coulomb" => Ok(Friction::ViscousCoulomb),
            _ => Err(UvsError::Model(
                "scenario: trajectory.friction must be \"none\", \"viscous\" or \"viscous+coulomb\""
                    .into(),
            )),
        }
    }
}

impl Scenario {
    /// Parses a TOML document, folds the earlier keys into the canonical ones and validates it
    /// against the built-in laws.
    pub fn from_toml(text: &str) -> Result<Scenario> {
        let s: Scenario =
            toml::from_str(text).map_err(|e| UvsError::Model(format!("scenario: {e}")))?;
        s.normalized(&Registry::builtin())
    }

    /// [`Scenario::from_toml`] against the laws of `registry` (e.g. the built-ins plus one's own).
    pub fn from_toml_with(text: &str, registry: &Registry) -> Result<Scenario> {
        let s: Scenario =
            toml::from_str(text).map_err(|e| UvsError::Model(format!("scenario: {e}")))?;
        s.normalized(registry)
    }

    /// Parses a JSON document (the form the Python layer sends), normalised and validated.
    pub fn from_json(text: &str) -> Result<Scenario> {
        let s: Scenario =
            serde_json::from_str(text).map_err(|e| UvsError::Model(format!("scenario: {e}")))?;
        s.normalized(&Registry::builtin())
    }

    /// The scenario as TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| UvsError::Model(format!("scenario: {e}")))
    }

    /// The scenario as JSON.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| UvsError::Model(format!("scenario: {e}")))
    }

    /// The law named by `controller.kind`.
    pub fn controller_kind(&self) -> &str {
        self.controller
            .get("kind")
            .and_then(|v| v.as_str())
            .unwrap_or("")
    }

    /// The canonical form: earlier `[robot]` keys folded into the current ones (see
    /// [`RobotConfig`]), the reduced Gen3's joints filled in for the shipped Gen3 URDFs, the
    /// `[controller]` section normalised by its law; then [`Scenario::validate_with`].
    pub fn normalized(mut self, registry: &Registry) -> Result<Scenario> {
        let bad = |what: String| Err(UvsError::Model(format!("scenario: {what}")));
        let r = &mut self.robot;
        if let Some(v) = r.variant.take() {
            let name = match v.as_str() {
                "kinova" => "gen3",
                "seed" => "gen3-seed",
                _ => {
                    return bad(format!(
                        "robot.variant must be \"kinova\" or \"seed\", got {v:?}"
                    ))
                }
            };
            if r.urdf.as_deref().is_some_and(|u| u != name) {
                return bad("robot.variant and robot.urdf disagree".into());
            }
            r.urdf = Some(name.into());
        }
        let urdf = r.urdf.get_or_insert_with(|| "gen3".into()).clone();
        if let Some(t) = r.target_link.take() {
            if r.tip_link.as_deref().is_some_and(|l| l != t) {
                return bad("robot.target_link and robot.tip_link disagree".into());
            }
            r.tip_link = Some(t);
        }
        if let Some(z) = r.marker_z.take() {
            if r.marker_offset.is_some() {
                return bad("give robot.marker_offset or robot.marker_z, not both".into());
            }
            r.marker_offset = Some([0.0, 0.0, z]);
        }
        r.marker_offset
            .get_or_insert([0.0, 0.0, default_marker_z()]);
        if is_gen3(&urdf) {
            r.tip_link.get_or_insert_with(|| "target_link".into());
            if r.active_joints.is_none() {
                r.active_joints = Some(REDUCED_GEN3_ACTIVE.iter().map(|s| s.to_string()).collect());
                if r.locked.is_none() {
                    r.locked = Some(
                        REDUCED_GEN3_LOCKED
                            .iter()
                            .map(|(k, v)| (k.to_string(), *v))
                            .collect(),
                    );
                }
            }
        } else if r.tip_link.is_none() {
            return bad("robot.tip_link: required for a URDF other than the shipped Gen3".into());
        }
        r.locked.get_or_insert_with(BTreeMap::new);
        if let Some(th) = r.initial_theta.take() {
            if r.initial_q.is_some() {
                return bad("give robot.initial_q or robot.initial_theta, not both".into());
            }
            let reduced = r
                .active_joints
                .as_ref()
                .is_some_and(|a| a.iter().map(String::as_str).eq(REDUCED_GEN3_ACTIVE));
            if !(is_gen3(&urdf) && reduced) {
                return bad(
                    "robot.initial_theta (the seed's angles) applies only to the reduced Gen3; \
                     use robot.initial_q"
                        .into(),
                );
            }
            r.initial_q = Some(crate::gen3::seed_to_urdf(&th).to_vec());
        }
        if r.initial_q.is_none() {
            return bad("robot.initial_q: required (one angle per active joint)".into());
        }
        let kind = self.controller_kind().to_string();
        if kind.is_empty() {
            return bad(format!(
                "controller.kind: required; one of {}",
                registry.kinds().join(", ")
            ));
        }
        self.controller = (registry.get(&kind)?.normalize)(&self.controller)?;
        self.validate()?;
        Ok(self)
    }

    /// Checks ranges that the types cannot express (of a normalised scenario).
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(UvsError::Model(format!("scenario: {what}")));
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return bad("duration_s must be positive");
        }
        if !(self.dt.is_finite() && (DT_MIN..=DT_MAX).contains(&self.dt)) {
            return bad("dt must be in [0.0001, 0.05] s");
        }
        if self.log_every == 0 {
            return bad("log_every must be at least 1");
        }
        self.safety.validate()?;
        let r = &self.robot;
        let n = r.active_joints.as_ref().map_or(0, Vec::len);
        if n == 0 || n > crate::wang_liu::N_MAX {
            return bad("robot.active_joints must name 1 to 7 joints");
        }
        match &r.initial_q {
            Some(q) if q.len() == n && q.iter().all(|v| v.is_finite()) => {}
            _ => return bad("robot.initial_q must hold one finite angle per active joint"),
        }
        if let Some(t) = &r.tau_limit {
            if t.len() != n || t.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
                return bad("robot.tau_limit must hold one positive torque per active joint");
            }
        }
        if r.locked_pairs().iter().any(|(_, v)| !v.is_finite()) {
            return bad("robot.locked values must be finite");
        }
        if !(r.marker_side.is_finite() && r.marker_side > 0.0) {
            return bad("robot.marker_side must be positive");
        }
        let finite3 = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        if !(r.marker_offset.as_ref().is_none_or(finite3) && finite3(&r.marker_rpy)) {
            return bad("robot.marker_offset and robot.marker_rpy must be finite");
        }
        if !(r.payload_kg.is_finite()
            && r.payload_kg >= 0.0
            && r.damping.is_finite()
            && r.damping >= 0.0)
        {
            return bad("robot.payload_kg and robot.damping must be non-negative");
        }
        let c = &self.camera;
        if !(c.rate_hz > 0.0
            && c.latency_s >= 0.0
            && c.noise_px >= 0.0
            && c.fov_deg > 0.0
            && c.fov_deg < 179.0)
        {
            return bad(
                "camera: rate_hz and fov_deg must be positive, latency_s and noise_px non-negative",
            );
        }
        for (name, v) in [("fx", c.fx), ("fy", c.fy)] {
            if v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                return bad(&format!("camera.{name} must be positive (px)"));
            }
        }
        for (name, v) in [("cx", c.cx), ("cy", c.cy)] {
            if v.is_some_and(|v| !v.is_finite()) {
                return bad(&format!("camera.{name} must be finite (px)"));
            }
        }
        if c.fx.is_some() != c.fy.is_some() {
            return bad("camera: give both fx and fy (or neither)");
        }
        if !(c.drop_rate.is_finite() && (0.0..1.0).contains(&c.drop_rate)) {
            return bad("camera.drop_rate must be in [0, 1)");
        }
        let sc = &self.success;
        if !(sc.rms_px_max.is_finite() && sc.rms_px_max > 0.0) {
            return bad("success.rms_px_max must be positive (px)");
        }
        if !(sc.joint_rms_max.is_finite() && sc.joint_rms_max > 0.0) {
            return bad("success.joint_rms_max must be positive (rad)");
        }
        if let TrajectoryConfig::Excitation(x) = &self.trajectory {
            x.validate()?;
        }
        crate::sim::faults::validate(&self.faults, None)?;
        let e = &self.estimates;
        if !(e.camera_error.is_finite()
            && e.camera_error > -1.0
            && e.dynamics_error > -1.0
            && e.focal_error > -1.0)
        {
            return bad("estimates: relative errors must be greater than -1");
        }
        Ok(())
    }
}

/// Smallest and largest control period (s).
pub const DT_MIN: f64 = 1e-4;
pub const DT_MAX: f64 = 0.05;

/// The reduced Gen3 of both papers: the active joints and the locked ones (URDF names and
/// values for the seed's θ3 = θ5 = θ7 = 0).
pub const REDUCED_GEN3_ACTIVE: [&str; 4] = ["joint_1", "joint_2", "joint_4", "joint_6"];
pub const REDUCED_GEN3_LOCKED: [(&str, f64); 3] =
    [("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)];

//! Closed loops on the Rust plant: build the arm, the camera and the scenario's law (through the
//! [`Registry`]), run at the control rate, log, and summarise with [`MetricsAccumulator`] (the
//! same accumulator the PyBullet lab uses).

use super::camera::{quad_area, quad_centroid, CameraSim, PinholeCamera, Rng};
use super::faults::{FaultConfig, FaultInjector};
use super::metrics::{Metrics, MetricsAccumulator};
use super::plant::Plant;
use super::scenario::{Scenario, TrajectoryConfig};
use super::trajectory::{Circle, Translation};
use crate::control::registry::{BuildContext, Registry};
use crate::control::safety::{
    FrameGate, FrameVerdict, JointLimitShield, JointSampleGate, SafetyConfig,
};
use crate::control::servo::{Desired, Events, Features, Frame, Servo, Telemetry, Trajectory};
use crate::dynamics::Model;
use crate::error::{Result, UvsError};
use crate::wang_liu::N_MAX;
use nalgebra::Vector2;
use std::time::Instant;

/// One logged signal: `rows × width` values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: &'static str,
    pub width: usize,
    pub data: Vec<f64>,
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

/// Inertial parameters with each body's 10 scaled by `1 + e·s_b`, `s_b = ±1` drawn from `rng`:
/// every body ≥ |e| off and still physically consistent.
pub fn perturbed_dynamics(p: &[f64], e: f64, rng: &mut Rng) -> Vec<f64> {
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

/// The arm of a scenario: the chain `base_link → tip_link` of `urdf` (the URDF text) with the
/// scenario's active and locked joints and the true inertial parameters.
pub fn scenario_model(s: &Scenario, urdf: &str) -> Result<Model> {
    let r = &s.robot;
    let active = r.active();
    let base = match &r.base_link {
        Some(b) => b.clone(),
        None => Model::urdf_root_link(urdf)?,
    };
    Model::from_urdf_str(
        urdf,
        &base,
        r.tip(),
        (!active.is_empty()).then_some(&active[..]),
        &r.locked_pairs(),
    )
}

/// The torque limits of a scenario: `robot.tau_limit`, else the URDF efforts.
pub fn scenario_tau_limit(s: &Scenario, model: &Model) -> Result<Vec<f64>> {
    let lim: Vec<f64> = match &s.robot.tau_limit {
        Some(t) => t.clone(),
        None => model.joint_limits().iter().map(|l| l.effort).collect(),
    };
    if lim.len() != model.dof() || lim.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(UvsError::Model(
            "scenario: robot.tau_limit: one positive limit per active joint is needed (the URDF \
             gives no usable effort)"
                .into(),
        ));
    }
    Ok(lim)
}

/// One scenario's law behind a single `step`: joint state of the active joints (URDF
/// convention), the newest camera frame as four marker corners (top-left, top-right,
/// bottom-right, bottom-left), torques out. The Rust plant and the PyBullet lab both drive this
/// object, so both run exactly the same control code.
pub struct ScenarioController {
    servo: Box<dyn Servo>,
    model: Model,
    camera: PinholeCamera,
    q0: Vec<f64>,
    marker: [[f64; 3]; 4],
    tau_limit: Vec<f64>,
    tau: [f64; N_MAX],
    n: usize,
    /// Law-independent events (frame timing, joint samples, joint-limit shield).
    events: Events,
    safety: SafetyConfig,
    frame_gate: FrameGate,
    joint_gate: JointSampleGate,
    shield: JointLimitShield,
    /// The scenario's `[[faults]]` (checked against the arm's joints at construction).
    faults: Vec<FaultConfig>,
    /// The designed joint-space trajectory (`[trajectory] kind = "excitation"`).
    joint_trajectory: Option<crate::identify::FourierTrajectory>,
}

impl ScenarioController {
    /// Builds the law the scenario names (built-in registry), with its initial estimates drawn
    /// from the scenario's truth (camera, URDF) and relative errors, seeded by `scenario.seed`.
    /// `urdf` is the text of the scenario's URDF.
    pub fn new(s: &Scenario, urdf: &str) -> Result<Self> {
        Self::with_registry(s, urdf, &Registry::builtin())
    }

    /// [`ScenarioController::new`] with the laws of `registry`.
    pub fn with_registry(s: &Scenario, urdf: &str, registry: &Registry) -> Result<Self> {
        s.validate()?;
        let entry = registry.get(s.controller_kind())?;
        let mut rng = Rng::new(s.seed);
        let model = scenario_model(s, urdf)?;
        let cam = PinholeCamera::from_config(&s.camera)?;
        let tau_limit = scenario_tau_limit(s, &model)?;
        let phi_true = model.parameters().to_vec();
        let phi0 = match &s.estimates.dynamics {
            Some(p) => {
                if p.len() != phi_true.len() {
                    return Err(UvsError::Model(format!(
                        "scenario: estimates.dynamics holds {} values, the arm has {} parameters",
                        p.len(),
                        phi_true.len()
                    )));
                }
                p.clone()
            }
            None => perturbed_dynamics(&phi_true, s.estimates.dynamics_error, &mut rng),
        };
        let q0 = s
            .robot
            .initial_q
            .clone()
            .ok_or_else(|| UvsError::Model("scenario: robot.initial_q is required".into()))?;
        let (marker, centre) = s.robot.marker_corners_local();
        let mut kin = Plant::new(model.clone(), s.robot.tip(), &marker, 0.0, 0.0, &q0)?;
        let corners0 = kin.marker_corners()?;
        let px0 = corners0.map(|p| {
            cam.project(&p)
                .unwrap_or_else(|| Vector2::new(cam.cx, cam.cy))
        });
        let centre0 = quad_centroid(&px0).unwrap_or(Vector2::new(cam.cx, cam.cy));
        let area0 = quad_area(&px0);
        // A joint-space trajectory is designed here, once, on the arm's nominal (URDF) model.
        let joint_trajectory = match &s.trajectory {
            TrajectoryConfig::Excitation(x) => Some(
                crate::identify::design_from_config(&model, &q0, &tau_limit, x, s.seed)?.trajectory,
            ),
            _ => None,
        };
        let trajectory = match &s.trajectory {
            TrajectoryConfig::Translation {
                center_px,
                amplitude_px,
                area_px2,
                area_ratio,
                period_s,
            } => Trajectory::Translation(Translation {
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
            } => Trajectory::Circle(Circle {
                center: Vector2::from(*center_px),
                radius: *radius_px,
                omega: *omega,
            }),
            // joint space: the image is not tracked; the desired image holds the first one
            TrajectoryConfig::Excitation(_) => Trajectory::Translation(Translation {
                center: centre0,
                amplitude: Vector2::zeros(),
                area: area0,
                area_ratio: 0.0,
                period_s: 1.0,
            }),
        };
        let desired = Desired {
            trajectory,
            offsets: px0.map(|p| p - centre0),
        };
        let ctx = BuildContext {
            scenario: s,
            model: &model,
            camera: &cam,
            q0: &q0,
            marker_corners: marker,
            marker_centre: centre,
            image0: px0,
            desired,
            phi0: &phi0,
            tau_limit: &tau_limit,
            joint_trajectory: joint_trajectory.as_ref(),
        };
        let servo = (entry.build)(&ctx, &s.controller)?;
        if joint_trajectory.is_some() && !servo.features().is_joint_space() {
            return Err(UvsError::Model(format!(
                "scenario: trajectory.kind = \"excitation\" is a joint-space trajectory; the {} \
                 law tracks image features (use a joint-space law: controller.kind = \
                 \"joint-tracking\")",
                servo.kind()
            )));
        }
        if joint_trajectory.is_none() && servo.features().is_joint_space() {
            return Err(UvsError::Model(format!(
                "scenario: the {} law tracks a joint-space trajectory; give [trajectory] kind = \
                 \"excitation\"",
                servo.kind()
            )));
        }
        if servo.dof() != model.dof() {
            return Err(UvsError::Model(format!(
                "scenario: the {} law drives {} joints, the arm has {}",
                servo.kind(),
                servo.dof(),
                model.dof()
            )));
        }
        let n = model.dof();
        FaultInjector::new(&s.faults, model.joint_names())?;
        let limits = model.joint_limits().to_vec();
        Ok(ScenarioController {
            joint_trajectory,
            faults: s.faults.clone(),
            safety: s.safety.clone(),
            frame_gate: FrameGate::new(),
            joint_gate: JointSampleGate::new(&limits),
            shield: JointLimitShield::new(&limits, &tau_limit, &s.safety),
            servo,
            model,
            camera: cam,
            q0,
            marker,
            tau_limit,
            tau: [0.0; N_MAX],
            n,
            events: Events::default(),
        })
    }

    /// A fresh injector of the scenario's `[[faults]]` (one per run).
    pub fn fault_injector(&self) -> Result<FaultInjector> {
        FaultInjector::new(&self.faults, self.model.joint_names())
    }

    /// A metrics accumulator for a run of `steps` periods of this controller: its features,
    /// torque and joint limits, joint names and the scenario's `[success]` criterion.
    pub fn metrics_accumulator(
        &self,
        steps: usize,
        success: &super::scenario::SuccessConfig,
    ) -> Result<MetricsAccumulator> {
        MetricsAccumulator::new(self.features(), steps, &self.tau_limit)?.with_joints(
            self.model.joint_names(),
            self.model.joint_limits(),
            success,
        )
    }

    /// The joint-space trajectory designed for `[trajectory] kind = "excitation"` (`None` for an
    /// image-space trajectory).
    pub fn joint_trajectory(&self) -> Option<&crate::identify::FourierTrajectory> {
        self.joint_trajectory.as_ref()
    }

    /// The law's registry name.
    pub fn kind(&self) -> &'static str {
        self.servo.kind()
    }
    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.n
    }
    /// What the law tracks.
    pub fn features(&self) -> Features {
        self.servo.features()
    }
    /// Number of image points the law uses (1 for Leite's centroid + area).
    pub fn points(&self) -> usize {
        self.servo.features().points()
    }
    /// The scenario's camera model (the truth of the Rust plant).
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }
    /// The arm (active joints, true parameters).
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The initial joint angles (URDF convention).
    pub fn q0(&self) -> &[f64] {
        &self.q0
    }
    /// The marker's corners in the tip link's frame.
    pub fn marker_corners(&self) -> &[[f64; 3]; 4] {
        &self.marker
    }
    /// The torque limits of the active joints.
    pub fn tau_limit(&self) -> &[f64] {
        &self.tau_limit
    }
    /// The law itself.
    pub fn servo_mut(&mut self) -> &mut dyn Servo {
        self.servo.as_mut()
    }
    /// The law, by value (tests and benchmarks step it directly).
    pub fn into_servo(self) -> Box<dyn Servo> {
        self.servo
    }

    /// One control period at time `t`: `q`, `dq` of the active joints (URDF convention),
    /// `frame` the newest camera frame if one arrived — its capture time and the marker's four
    /// corners — or `None`. Returns the saturated torques (URDF convention).
    ///
    /// The step runs inside the safety layer ([`crate::control::safety`], switched by the
    /// scenario's `[safety]`): stale, future-stamped and non-finite frames are withheld from the
    /// law, physically impossible joint samples are replaced by their prediction, and the
    /// joint-limit shield acts on the law's torques near the limits. Errors only for invalid
    /// calls (wrong lengths, non-finite joint state or time).
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        frame: Option<(f64, &[Vector2<f64>; 4])>,
    ) -> Result<&[f64]> {
        let n = self.n;
        crate::error::check_len("q", n, q.len())?;
        crate::error::check_len("dq", n, dq.len())?;
        crate::error::check_finite("q", q)?;
        crate::error::check_finite("dq", dq)?;
        let frame = match frame {
            Some((tc, corners)) if self.safety.frame_gate => {
                match self.frame_gate.admit(t, tc, corners, &mut self.events) {
                    FrameVerdict::Accepted => Some(Frame {
                        t_capture: tc,
                        corners,
                    }),
                    _ => None,
                }
            }
            Some((tc, corners)) => {
                self.events.frames_accepted += 1;
                Some(Frame {
                    t_capture: tc,
                    corners,
                })
            }
            None => None,
        };
        let mut qf = [0.0; N_MAX];
        let mut dqf = [0.0; N_MAX];
        if self.safety.joint_gate {
            self.joint_gate
                .filter(dt, q, dq, &mut qf[..n], &mut dqf[..n], &mut self.events);
        } else {
            qf[..n].copy_from_slice(q);
            dqf[..n].copy_from_slice(dq);
        }
        self.servo
            .step(t, dt, &qf[..n], &dqf[..n], frame, &mut self.tau[..n])?;
        if self.safety.joint_limit_shield
            && self.shield.apply(&qf[..n], &dqf[..n], &mut self.tau[..n])
        {
            self.events.joint_limit_steps += 1;
        }
        Ok(&self.tau[..n])
    }

    /// The law's telemetry after the last step, refreshed (Lyapunov value, estimates).
    pub fn telemetry(&mut self) -> &Telemetry {
        self.servo.telemetry()
    }

    /// The telemetry as the last step left it (desired features; other fields as of the last
    /// refresh), without evaluating anything.
    pub fn last_telemetry(&self) -> &Telemetry {
        self.servo.last_telemetry()
    }

    /// Everything handled without stopping so far: the law's own events plus the wrapper's
    /// (frame timing, joint samples, joint-limit shield).
    pub fn events(&self) -> Events {
        self.events.merge(&self.servo.last_telemetry().events)
    }

    /// The last torques.
    pub fn tau(&self) -> &[f64] {
        &self.tau[..self.n]
    }

    /// The law's current estimate of the dynamic parameters (10 per body, the URDF model's
    /// order and joint convention), empty if it adapts none ([`Servo::dynamics_estimate`]).
    /// For comparisons with offline identification.
    pub fn dynamics_estimate(&self) -> &[f64] {
        self.servo.dynamics_estimate()
    }

    /// Names of the camera estimates of the telemetry.
    pub fn estimate_names(&self) -> &'static [&'static str] {
        self.servo.estimate_names()
    }
}

/// Largest number of control steps a run may have (a 10-hour run at 1 kHz, one hour at 10 kHz).
/// The logs grow with the run (one row every `log_every` periods), so this bounds their memory
/// too; the Python front end (`uvs.scenarios.MAX_STEPS`) is stricter.
pub const MAX_STEPS: usize = 36_000_000;

/// Runs `scenario` on the Rust plant built from `urdf` (the text of its URDF) for `duration`
/// seconds (default: the scenario's), with the built-in laws.
pub fn run(scenario: &Scenario, urdf: &str, duration: Option<f64>) -> Result<RunOutput> {
    run_with(scenario, urdf, duration, &Registry::builtin(), true)
}

/// [`run`] with the laws of `registry`; `log = false` keeps the metrics only (batch sweeps).
/// One [`Runner`] advanced to the end in a single call.
///
/// Errors before the run (an invalid scenario or duration, a law that cannot be built) are
/// returned as `Err`. An error *during* the run (the law gives up, the plant's state becomes
/// non-finite) ends the loop: the output then holds the logs up to that period and the metrics
/// of the periods run, with `aborted_at_s`, `error` and `success = false`.
pub fn run_with(
    scenario: &Scenario,
    urdf: &str,
    duration: Option<f64>,
    registry: &Registry,
    log: bool,
) -> Result<RunOutput> {
    let mut r = Runner::with_registry(scenario, urdf, duration, registry, log)?;
    r.advance(usize::MAX);
    Ok(r.finish())
}

/// Names of the logged channels, in the order of [`RunOutput::channels`].
pub const CHANNELS: [&str; 14] = [
    "t",
    "q",
    "dq",
    "tau",
    "features",
    "desired",
    "error_px",
    "area_error",
    "estimates",
    "estimate_error",
    "lyapunov",
    "vision_ok",
    "corners",
    "observer_error",
];

/// One closed loop on the Rust plant, advanced a chunk of periods at a time: a caller can stop
/// between chunks (the Python binding checks for Ctrl-C there) and still [`Runner::finish`]
/// with the logs and metrics of what was simulated. Chunking does not change the results: any
/// sequence of [`Runner::advance`] calls gives, bit for bit, the logs and metrics of one call.
///
/// The logs grow with the run: each `advance` reserves the rows it will log (one every
/// `log_every` periods) before its loop starts, so memory is proportional to what was
/// simulated and the periods themselves allocate nothing. A metrics-only runner (`log =
/// false`) allocates no logs at all.
pub struct Runner {
    ctl: ScenarioController,
    plant: Plant,
    camsim: CameraSim,
    faults: FaultInjector,
    acc: MetricsAccumulator,
    channels: [Channel; 14],
    features: Features,
    n: usize,
    dt: f64,
    duration: f64,
    log_every: usize,
    log: bool,
    steps: usize,
    step: usize,
    last_from: usize,
    stopped: bool,
    started: Option<Instant>,
}

impl Runner {
    /// A run of `scenario` with the built-in laws and logs (see [`run`]).
    pub fn new(scenario: &Scenario, urdf: &str, duration: Option<f64>) -> Result<Self> {
        Self::with_registry(scenario, urdf, duration, &Registry::builtin(), true)
    }

    /// A run of `scenario` for `duration` s (default: the scenario's) with the laws of
    /// `registry`; `log = false` keeps the metrics only. Errors as [`run_with`]'s before the run.
    pub fn with_registry(
        scenario: &Scenario,
        urdf: &str,
        duration: Option<f64>,
        registry: &Registry,
        log: bool,
    ) -> Result<Self> {
        let s = scenario;
        let duration = duration.unwrap_or(s.duration_s);
        if !(duration.is_finite() && duration > 0.0) {
            return Err(UvsError::Domain {
                arg: "duration",
                reason: "must be positive",
            });
        }
        let dt = s.dt;
        let steps_f = (duration / dt).round();
        if steps_f < 1.0 {
            return Err(UvsError::Domain {
                arg: "duration",
                reason: "shorter than one control period",
            });
        }
        if steps_f > MAX_STEPS as f64 {
            return Err(UvsError::Domain {
                arg: "duration",
                reason: "more than 36,000,000 control periods",
            });
        }
        let steps = steps_f as usize;
        let ctl = ScenarioController::with_registry(s, urdf, registry)?;
        let n = ctl.dof();
        let plant = Plant::new(
            ctl.model().clone(),
            s.robot.tip(),
            ctl.marker_corners(),
            s.robot.damping,
            s.robot.payload_kg,
            ctl.q0(),
        )?;
        let c = &s.camera;
        let camsim = CameraSim::new(*ctl.camera(), c.rate_hz, c.latency_s, c.noise_px, s.seed)?
            .with_drop_rate(c.drop_rate)?;
        let faults = ctl.fault_injector()?;
        let features = ctl.features();
        let feat_w = features.width();
        let est_w = ctl.estimate_names().len();
        let acc = ctl.metrics_accumulator(steps, &s.success)?;
        let last_from = acc.last_from();
        let widths = [1, n, n, n, feat_w, feat_w, 1, 1, est_w, 1, 1, 1, 8, 2];
        let channels = std::array::from_fn(|i| Channel {
            name: CHANNELS[i],
            width: widths[i],
            data: Vec::new(),
        });
        Ok(Runner {
            ctl,
            plant,
            camsim,
            faults,
            acc,
            channels,
            features,
            n,
            dt,
            duration,
            log_every: s.log_every,
            log,
            steps,
            step: 0,
            last_from,
            stopped: false,
            started: None,
        })
    }

    /// Control periods of the whole run.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Control periods run so far.
    pub fn steps_done(&self) -> usize {
        self.step
    }

    /// Simulated time so far (s).
    pub fn t(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// Whether the run is over: every period run, or stopped by an error or [`Runner::stop`].
    pub fn is_done(&self) -> bool {
        self.stopped || self.step >= self.steps
    }

    /// Runs up to `max_steps` more periods (fewer at the end of the run, or when an error stops
    /// it). Returns whether the run is over.
    pub fn advance(&mut self, max_steps: usize) -> bool {
        if self.is_done() {
            return true;
        }
        self.started.get_or_insert_with(Instant::now);
        let end = self.steps.min(self.step.saturating_add(max_steps));
        if self.log {
            // rows logged in [step, end): the multiples of log_every
            let k = self.log_every;
            let rows = end.div_ceil(k) - self.step.div_ceil(k);
            for c in &mut self.channels {
                c.data.reserve(rows * c.width);
            }
        }
        while self.step < end {
            let step = self.step;
            let t = step as f64 * self.dt;
            if let Err(err) = self.period(step, t) {
                self.acc.abort(step, t, &err.to_string());
                self.stopped = true;
                break;
            }
            self.step += 1;
        }
        self.is_done()
    }

    /// Ends the run before its end (e.g. on Ctrl-C): the metrics then cover the periods run,
    /// with `aborted_at_s` the simulated time reached, `error = reason` and `success = false`.
    /// Does nothing once the run is over.
    pub fn stop(&mut self, reason: &str) {
        if !self.is_done() {
            self.acc.abort(self.step, self.t(), reason);
            self.stopped = true;
        }
    }

    /// The logs of the periods run so far, taken out of the runner (the next rows start empty):
    /// a caller may stream them chunk by chunk.
    pub fn take_logs(&mut self) -> Vec<Channel> {
        self.channels
            .iter_mut()
            .map(|c| Channel {
                name: c.name,
                width: c.width,
                data: std::mem::take(&mut c.data),
            })
            .collect()
    }

    /// The logs (those not yet taken) and the metrics of what was simulated. A run stopped
    /// early (an error, [`Runner::stop`]) is not a success; one never advanced has run no
    /// period.
    pub fn finish(mut self) -> RunOutput {
        if !self.is_done() {
            self.stop("stopped before the end of the run");
        }
        let wall = self.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        self.acc.set_events(self.ctl.events());
        let simulated = if self.stopped {
            self.t()
        } else {
            self.duration
        };
        let metrics = self.acc.finish(wall, simulated);
        RunOutput {
            channels: self.channels.into_iter().collect(),
            metrics,
        }
    }

    /// One control period (allocation-free; the log rows were reserved by `advance`).
    #[inline]
    fn period(&mut self, step: usize, t: f64) -> Result<()> {
        let Runner {
            ctl,
            plant,
            camsim,
            faults,
            acc,
            channels: ch,
            features,
            n,
            dt,
            log_every,
            log,
            last_from,
            ..
        } = self;
        let (n, dt, features) = (*n, *dt, *features);
        let logging = *log && step % *log_every == 0;
        // The marker's pose is needed for a camera frame, the logs and the tracking metrics (the
        // last 20 %); the other periods only count torques (a metrics-only sweep skips the FK).
        let need_image = camsim.due(t) || logging || step >= *last_from;
        let corners = if need_image {
            plant.marker_corners()?
        } else {
            [nalgebra::Vector3::zeros(); 4]
        };
        if camsim.due(t) {
            if camsim.capture(t, &corners, faults.hidden(t)) {
                acc.frame_dropped();
            }
            acc.frame_captured();
        }
        let frame = camsim.deliver(t);
        if frame.is_some_and(|f| !f.visible) {
            acc.frame_not_visible();
        }
        // the faults act between the camera and the controller, and on the joint sample
        let frame = faults.frame(
            t,
            frame
                .filter(|f| f.visible)
                .map(|f| (f.t_capture, f.corners)),
        );
        let mut q = [0.0; N_MAX];
        let mut dq = [0.0; N_MAX];
        q[..n].copy_from_slice(plant.q());
        dq[..n].copy_from_slice(plant.dq());
        acc.record_joints(&q[..n], &dq[..n]);
        let (mut qm, mut dqm) = (q, dq);
        faults.joints(t, &mut qm[..n], &mut dqm[..n]);
        let mut tau = [0.0; N_MAX];
        tau[..n].copy_from_slice(ctl.step(
            t,
            dt,
            &qm[..n],
            &dqm[..n],
            frame.as_ref().map(|(tc, c)| (*tc, c)),
        )?);
        if !need_image {
            acc.record_torques(&tau[..n]);
            return plant.step(&tau[..n], dt);
        }
        // True (noise-free, current) image of the marker for the metrics.
        let px = corners.map(|c| camsim.camera.project(&c).unwrap_or_else(Vector2::zeros));
        let (err, area_err) = acc.record(step, &px, ctl.last_telemetry().desired(), &tau[..n]);
        if logging {
            let tel = ctl.telemetry();
            ch[0].data.push(t);
            ch[1].data.extend_from_slice(&q[..n]);
            ch[2].data.extend_from_slice(&dq[..n]);
            ch[3].data.extend_from_slice(&tau[..n]);
            MetricsAccumulator::features_of(features, &px, &q[..n], &mut ch[4].data);
            ch[5].data.extend_from_slice(tel.desired());
            ch[6].data.push(err);
            ch[7].data.push(area_err);
            ch[8].data.extend_from_slice(tel.estimates());
            ch[9].data.push(tel.estimate_error);
            ch[10].data.push(tel.lyapunov);
            ch[11].data.push(f64::from(u8::from(tel.vision_ok)));
            px.iter()
                .for_each(|p| ch[12].data.extend_from_slice(p.as_slice()));
            ch[13].data.extend_from_slice(&tel.observer_error);
        }
        plant.step(&tau[..n], dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");
    const SCENARIOS: [&str; 3] = [
        include_str!("../../../../python/uvs/scenarios/leite-translation.toml"),
        include_str!("../../../../python/uvs/scenarios/wang-liu-circle.toml"),
        include_str!("../../../../python/uvs/scenarios/ibvs-baseline.toml"),
    ];

    fn scenario(i: usize) -> Scenario {
        let mut s = Scenario::from_toml(SCENARIOS[i]).unwrap();
        s.camera.noise_px = 0.5;
        s.log_every = 7; // rows that straddle the chunk boundaries
        s
    }

    /// The metrics without the wall-clock fields, printed exactly (`{:?}` of an `f64` round-trips
    /// its bits).
    fn exact(m: &Metrics) -> String {
        let mut m = m.clone();
        m.wall_s = 0.0;
        m.realtime_factor = 0.0;
        format!("{m:?}")
    }

    fn bits(chs: &[Channel]) -> Vec<(&'static str, usize, Vec<u64>)> {
        chs.iter()
            .map(|c| {
                (
                    c.name,
                    c.width,
                    c.data.iter().map(|v| v.to_bits()).collect(),
                )
            })
            .collect()
    }

    /// Runs in chunks of `chunk` periods, taking the logs out after every chunk (as a streaming
    /// caller would) and concatenating them.
    fn chunked(s: &Scenario, d: f64, chunk: usize, log: bool) -> RunOutput {
        let mut r = Runner::with_registry(s, URDF, Some(d), &Registry::builtin(), log).unwrap();
        let mut logs: Vec<Channel> = Vec::new();
        let append = |part: Vec<Channel>, logs: &mut Vec<Channel>| {
            if logs.is_empty() {
                *logs = part;
            } else {
                for (a, b) in logs.iter_mut().zip(part) {
                    a.data.extend_from_slice(&b.data);
                }
            }
        };
        while !r.advance(chunk) {
            append(r.take_logs(), &mut logs);
        }
        let mut out = r.finish();
        append(std::mem::take(&mut out.channels), &mut logs);
        out.channels = logs;
        out
    }

    #[test]
    fn chunked_runs_give_the_logs_and_metrics_of_one_run_bit_for_bit() {
        for i in 0..SCENARIOS.len() {
            let s = scenario(i);
            let whole = run(&s, URDF, Some(0.4)).unwrap();
            assert_eq!(whole.metrics.steps, 400);
            assert!(whole.metrics.aborted_at_s.is_none());
            assert_eq!(
                whole.channel("t").unwrap().data.len(),
                400_usize.div_ceil(7)
            );
            for chunk in [1, 7, 64, 333, 400, 10_000] {
                let c = chunked(&s, 0.4, chunk, true);
                assert_eq!(
                    bits(&c.channels),
                    bits(&whole.channels),
                    "{i} chunk {chunk}"
                );
                assert_eq!(
                    exact(&c.metrics),
                    exact(&whole.metrics),
                    "{i} chunk {chunk}"
                );
            }
            // metrics only: the same metrics, and no logs at all
            let m = chunked(&s, 0.4, 33, false);
            assert!(m.channels.iter().all(|c| c.data.capacity() == 0));
            assert_eq!(exact(&m.metrics), exact(&whole.metrics), "{i} metrics only");
        }
    }

    #[test]
    fn a_stopped_run_has_the_metrics_and_logs_of_what_was_simulated() {
        let s = scenario(1);
        let whole = run(&s, URDF, Some(0.5)).unwrap();
        let mut r = Runner::new(&s, URDF, Some(0.5)).unwrap();
        assert!(!r.advance(150));
        assert!(!r.advance(50));
        assert_eq!((r.steps_done(), r.steps()), (200, 500));
        r.stop("interrupted (Ctrl-C)");
        assert!(r.is_done() && r.advance(10), "a stopped run stays stopped");
        let part = r.finish();
        let m = &part.metrics;
        assert_eq!(m.steps, 200);
        assert_eq!(m.aborted_at_s, Some(0.2));
        assert!(!m.success);
        assert_eq!(
            m.failure_reason,
            "aborted at t = 0.200 s: interrupted (Ctrl-C)"
        );
        // stopped before the last 20 %: no tracking error; the torques of the periods run
        assert!(m.rms_px_last.is_nan());
        assert!(m.max_abs_torque > 0.0 && m.max_abs_torque <= whole.metrics.max_abs_torque);
        assert!(m.frames > 0 && m.frames < whole.metrics.frames);
        // the logs are the first rows of the whole run's, bit for bit
        for (p, w) in part.channels.iter().zip(&whole.channels) {
            let rows = 200_usize.div_ceil(7);
            assert_eq!(p.data.len(), rows * p.width, "{}", p.name);
            let prefix: Vec<u64> = w.data[..p.data.len()].iter().map(|v| v.to_bits()).collect();
            let got: Vec<u64> = p.data.iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, prefix, "{}", p.name);
        }
        // stopping a finished run changes nothing
        let mut r = Runner::new(&s, URDF, Some(0.5)).unwrap();
        assert!(r.advance(usize::MAX));
        r.stop("too late");
        assert_eq!(exact(&r.finish().metrics), exact(&whole.metrics));
    }

    #[test]
    fn absurd_durations_are_refused_before_anything_is_built() {
        let s = scenario(0);
        for d in [1e12, 1e300, f64::INFINITY, -1.0, 1e-9] {
            assert!(
                matches!(
                    Runner::new(&s, URDF, Some(d)),
                    Err(UvsError::Domain {
                        arg: "duration",
                        ..
                    })
                ),
                "{d}"
            );
        }
    }
}

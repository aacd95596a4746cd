//! Shared by `tests/controllers_alloc.rs` and `benches/controllers.rs`: the built-in scenarios'
//! laws on the 4-DoF reduced Gen3, built the way `uvs_core::sim::runner::run` builds them
//! (through the registry: same scenario files, URDF, estimates and gains), and a recorder that
//! runs the closed loop (plant + camera + law) and keeps every law input, so a fresh law can
//! replay the exact same steps.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector4};
use uvs_core::control::servo::{Frame, Servo};
use uvs_core::dynamics::Model;
use uvs_core::sim::camera::{CameraSim, PinholeCamera};
use uvs_core::sim::plant::Plant;
use uvs_core::sim::runner::{scenario_model, ScenarioController};
use uvs_core::sim::scenario::Scenario;

pub const GEN3_URDF: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");
pub const LEITE_TOML: &str =
    include_str!("../../../../python/uvs/scenarios/leite-translation.toml");
pub const WANG_LIU_TOML: &str =
    include_str!("../../../../python/uvs/scenarios/wang-liu-circle.toml");
pub const IBVS_TOML: &str = include_str!("../../../../python/uvs/scenarios/ibvs-baseline.toml");

/// The controller kinds measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Leite,
    WangLiu1,
    WangLiu4,
    Ibvs,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Leite, Kind::WangLiu1, Kind::WangLiu4, Kind::Ibvs];

    pub fn label(self) -> &'static str {
        match self {
            Kind::Leite => "leite",
            Kind::WangLiu1 => "wang_liu_k1",
            Kind::WangLiu4 => "wang_liu_k4",
            Kind::Ibvs => "ibvs",
        }
    }

    /// The built-in scenario of this kind (Wang–Liu k = 4: the circle scenario with the four
    /// marker corners as feature points).
    pub fn scenario(self) -> Scenario {
        let text = match self {
            Kind::Leite => LEITE_TOML,
            Kind::WangLiu1 | Kind::WangLiu4 => WANG_LIU_TOML,
            Kind::Ibvs => IBVS_TOML,
        };
        let mut s = Scenario::from_toml(text).expect("built-in scenario parses");
        if self == Kind::WangLiu4 {
            s.controller
                .insert("points".into(), toml::Value::Integer(4));
        }
        s
    }
}

/// A law, as the runner holds it.
pub type Ctl = Box<dyn Servo>;

/// A delivered camera frame: capture time and the marker's four corners.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    pub corners: [Vector2<f64>; 4],
}

/// One recorded law input: what the runner passes to `step` at one control period.
#[derive(Debug, Clone, Copy)]
pub struct Input {
    pub t: f64,
    /// URDF joint angles and rates of the active joints.
    pub q: Vector4<f64>,
    pub dq: Vector4<f64>,
    /// A new camera frame, if one was delivered.
    pub sample: Option<Sample>,
    /// Torque the law returned in the recorded run (URDF convention).
    pub tau: Vector4<f64>,
}

/// Everything needed to rebuild a fresh law and plant cheaply (no URDF parsing).
pub struct Setup {
    pub kind: Kind,
    pub scenario: Scenario,
    pub model: Model,
    pub cam: PinholeCamera,
    pub k: usize,
}

impl Setup {
    pub fn new(kind: Kind) -> Setup {
        let mut scenario = kind.scenario();
        // The harness steps the bare law; the joint-limit shield of the safety layer (tested in
        // `control::safety`) would change the torques near the limits.
        scenario.safety.joint_limit_shield = false;
        let model = scenario_model(&scenario, GEN3_URDF).expect("gen3 urdf");
        let cam = PinholeCamera::from_config(&scenario.camera).expect("camera");
        let k = ScenarioController::new(&scenario, GEN3_URDF)
            .expect("scenario controller")
            .points();
        Setup {
            kind,
            scenario,
            model,
            cam,
            k,
        }
    }

    pub fn plant(&self) -> Plant {
        let s = &self.scenario;
        let (marker, _) = s.robot.marker_corners_local();
        Plant::new(
            self.model.clone(),
            s.robot.tip(),
            &marker,
            s.robot.damping,
            s.robot.payload_kg,
            s.robot.initial_q.as_deref().expect("initial_q"),
        )
        .expect("plant")
    }

    pub fn camera_sim(&self) -> CameraSim {
        let c = &self.scenario.camera;
        CameraSim::new(
            self.cam,
            c.rate_hz,
            c.latency_s,
            c.noise_px,
            self.scenario.seed,
        )
        .expect("camera sim")
    }

    /// A fresh law, built by `ScenarioController::new` exactly as `runner::run` builds it
    /// (construction may allocate).
    pub fn controller(&self) -> Ctl {
        ScenarioController::new(&self.scenario, GEN3_URDF)
            .expect("scenario controller")
            .into_servo()
    }

    /// Runs the closed loop for `steps` periods and records every law input. With
    /// `blind_after = Some(t)`, no frame is delivered from `t` on (the target-lost path).
    /// With `every_step`, the camera delivers a fresh frame at every period (no latency).
    pub fn record(&self, steps: usize, blind_after: Option<f64>, every_step: bool) -> Vec<Input> {
        let s = &self.scenario;
        let dt = s.dt;
        let mut plant = self.plant();
        let mut camsim = self.camera_sim();
        if every_step {
            camsim = CameraSim::new(self.cam, 1.0 / dt, 0.0, s.camera.noise_px, s.seed)
                .expect("camera sim");
        }
        let mut ctl = self.controller();
        let mut out = Vec::with_capacity(steps);
        for step in 0..steps {
            let t = step as f64 * dt;
            let corners = plant.marker_corners().expect("corners");
            if camsim.due(t) {
                camsim.capture(t, &corners, false);
            }
            let frame = camsim
                .deliver(t)
                .filter(|f| f.visible && blind_after.is_none_or(|tb| t < tb));
            let mut input = Input {
                t,
                q: Vector4::from_column_slice(plant.q()),
                dq: Vector4::from_column_slice(plant.dq()),
                sample: frame.map(|f| Sample {
                    t: f.t_capture,
                    corners: f.corners,
                }),
                tau: Vector4::zeros(),
            };
            let tau = step_ctl(&mut ctl, &input, dt).expect("closed-loop step");
            input.tau = tau;
            out.push(input);
            plant.step(tau.as_slice(), dt).expect("plant step");
        }
        out
    }
}

/// One law step on a recorded input, exactly as the runner calls it. Returns the torque.
pub fn step_ctl(ctl: &mut Ctl, inp: &Input, dt: f64) -> uvs_core::Result<Vector4<f64>> {
    let mut tau = Vector4::zeros();
    let frame = inp.sample.as_ref().map(|s| Frame {
        t_capture: s.t,
        corners: &s.corners,
    });
    ctl.step(
        inp.t,
        dt,
        inp.q.as_slice(),
        inp.dq.as_slice(),
        frame,
        tau.as_mut_slice(),
    )?;
    Ok(tau)
}

/// Whether the law's last step had a fresh camera sample.
pub fn vision_ok(ctl: &mut Ctl) -> bool {
    ctl.telemetry().vision_ok
}

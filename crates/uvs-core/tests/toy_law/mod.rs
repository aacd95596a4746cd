//! A toy law written by the recipe of `docs/architecture.md` ("Adding a control law"), in its own
//! folder, registered with one line (`Registry::builtin().with(toy_law::LAW)`): `joint-hold`, a
//! PD law on the initial configuration with the nominal model's gravity,
//! `τ = g(q) − K_p (q − q₀) − K_d q̇`. It uses no vision; its telemetry reports the joint error.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use uvs_core::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use uvs_core::control::servo::{check_joint_args, Features, Frame, Servo, Telemetry};
use uvs_core::dynamics::{self, Data, Model};
use uvs_core::error::{Result, UvsError};
use uvs_core::wang_liu::N_MAX;

/// The registry entry: the one line a program adds.
pub const LAW: LawEntry = LawEntry {
    kind: "joint-hold",
    summary: "toy: PD on the initial joint configuration with gravity compensation",
    normalize,
    build,
};

/// `[controller]` of `kind = "joint-hold"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointHoldConfig {
    pub kp: f64,
    pub kd: f64,
}

fn validate(c: &JointHoldConfig) -> Result<()> {
    if !(c.kp.is_finite() && c.kp > 0.0 && c.kd.is_finite() && c.kd > 0.0) {
        return Err(UvsError::Model(
            "scenario: controller.kp and controller.kd must be positive".into(),
        ));
    }
    Ok(())
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<JointHoldConfig>("joint-hold", t, validate)
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let g: JointHoldConfig = parse_config(table)?;
    let n = ctx.model.dof();
    let mut q0 = [0.0; N_MAX];
    q0[..n].copy_from_slice(ctx.q0);
    let mut lim = [0.0; N_MAX];
    lim[..n].copy_from_slice(ctx.tau_limit);
    let model = ctx.model.clone().with_parameters(ctx.phi0)?;
    let data = Data::new(&model);
    Ok(Box::new(JointHold {
        cfg: g,
        data,
        model,
        q0,
        lim,
        n,
        tel: Telemetry::default(),
    }))
}

/// The toy law.
pub struct JointHold {
    cfg: JointHoldConfig,
    model: Model,
    data: Data,
    q0: [f64; N_MAX],
    lim: [f64; N_MAX],
    n: usize,
    tel: Telemetry,
}

impl Servo for JointHold {
    fn kind(&self) -> &'static str {
        "joint-hold"
    }
    fn dof(&self) -> usize {
        self.n
    }
    fn features(&self) -> Features {
        Features::Points(1)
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
        check_joint_args(self.n, t, dt, q, dq, tau)?;
        dynamics::gravity(&self.model, &mut self.data, q, tau)?;
        let mut err = 0.0;
        for j in 0..self.n {
            let e = q[j] - self.q0[j];
            err += e * e;
            tau[j] -= self.cfg.kp * e + self.cfg.kd * dq[j];
            tau[j] = tau[j].clamp(-self.lim[j], self.lim[j]);
        }
        if let Some(f) = frame {
            // the metrics compare the image with the desired features: report the centroid
            let c = f.corners.iter().fold(Vector2::zeros(), |a, p| a + p) / 4.0;
            self.tel.set_desired(&[c.x, c.y]);
        }
        self.tel.lyapunov = 0.5 * err;
        self.tel.vision_ok = true;
        Ok(())
    }
    fn telemetry(&mut self) -> &Telemetry {
        &self.tel
    }
    fn last_telemetry(&self) -> &Telemetry {
        &self.tel
    }
}

//! A test law, `recorder`: the toy PD hold of `toy_law` that also records what the runner hands
//! it (step time, frame stamp and corners, joint sample) in a thread-local log, and fails on
//! demand (`fail_at_s`) — to check fault injection and aborted runs through the real runner.

use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use uvs_core::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use uvs_core::control::servo::{check_joint_args, Features, Frame, Servo, Telemetry};
use uvs_core::dynamics::{self, Data, Model};
use uvs_core::error::{Result, UvsError};
use uvs_core::wang_liu::N_MAX;

pub const LAW: LawEntry = LawEntry {
    kind: "recorder",
    summary: "test: PD hold that records its inputs",
    normalize,
    build,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderConfig {
    pub kp: f64,
    pub kd: f64,
    #[serde(default)]
    pub fail_at_s: Option<f64>,
}

/// One control step as the law saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Seen {
    pub t: f64,
    pub frame: Option<(f64, [[f64; 2]; 4])>,
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
}

thread_local! {
    pub static LOG: RefCell<Vec<Seen>> = const { RefCell::new(Vec::new()) };
}

/// Takes the log of the runs made on this thread so far.
pub fn take() -> Vec<Seen> {
    LOG.with(|l| std::mem::take(&mut *l.borrow_mut()))
}

fn validate(_c: &RecorderConfig) -> Result<()> {
    Ok(())
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<RecorderConfig>("recorder", t, validate)
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let cfg: RecorderConfig = parse_config(table)?;
    let n = ctx.model.dof();
    let mut q0 = [0.0; N_MAX];
    q0[..n].copy_from_slice(ctx.q0);
    Ok(Box::new(Recorder {
        cfg,
        model: ctx.model.clone(),
        data: Data::new(ctx.model),
        q0,
        n,
        tel: Telemetry::default(),
    }))
}

pub struct Recorder {
    cfg: RecorderConfig,
    model: Model,
    data: Data,
    q0: [f64; N_MAX],
    n: usize,
    tel: Telemetry,
}

impl Servo for Recorder {
    fn kind(&self) -> &'static str {
        "recorder"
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
        if self.cfg.fail_at_s.is_some_and(|f| t >= f) {
            return Err(UvsError::Model("recorder: told to fail".into()));
        }
        LOG.with(|l| {
            l.borrow_mut().push(Seen {
                t,
                frame: frame.map(|f| (f.t_capture, f.corners.map(|c| [c.x, c.y]))),
                q: q.to_vec(),
                dq: dq.to_vec(),
            })
        });
        dynamics::gravity(&self.model, &mut self.data, q, tau)?;
        for j in 0..self.n {
            tau[j] -= self.cfg.kp * (q[j] - self.q0[j]) + self.cfg.kd * dq[j];
        }
        if let Some(f) = frame {
            let c = f
                .corners
                .iter()
                .fold(nalgebra::Vector2::zeros(), |a, p| a + p)
                / 4.0;
            self.tel.set_desired(&[c.x, c.y]);
        }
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

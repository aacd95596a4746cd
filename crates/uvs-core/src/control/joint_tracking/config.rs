//! The joint-tracking law behind the [`Servo`] interface: its `[controller]` section, builder
//! (the nominal model is the arm with the scenario's initial dynamics estimate, the trajectory
//! the scenario's joint-space one) and registry entry. Any arm of 1–7 active joints.

use super::JointTrackingController;
use crate::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use crate::control::servo::{check_joint_args, Features, Frame, Servo, Telemetry};
use crate::control::wang_liu::config::joint_gains;
use crate::error::{Result, UvsError};
use serde::{Deserialize, Serialize};

/// The registry entry.
pub const LAW: LawEntry = LawEntry {
    kind: "joint-tracking",
    summary: "computed-torque tracking of a joint-space trajectory (excitation for identification; no vision)",
    normalize,
    build,
};

fn default_kp() -> Vec<f64> {
    vec![100.0]
}
fn default_kd() -> Vec<f64> {
    vec![20.0]
}

/// `[controller]` of `kind = "joint-tracking"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTrackingConfig {
    /// Position gains `K_p` (1/s²): one per active joint, or one for all.
    #[serde(default = "default_kp")]
    pub kp: Vec<f64>,
    /// Velocity gains `K_d` (1/s): one per active joint, or one for all.
    #[serde(default = "default_kd")]
    pub kd: Vec<f64>,
}

fn validate(c: &JointTrackingConfig) -> Result<()> {
    for (name, v) in [("kp", &c.kp), ("kd", &c.kd)] {
        if v.is_empty() || v.len() > crate::wang_liu::N_MAX {
            return Err(UvsError::Model(format!(
                "scenario: controller.{name} must hold one gain per active joint (or one for all)"
            )));
        }
        if v.iter().any(|g| !(g.is_finite() && *g > 0.0)) {
            return Err(UvsError::Model(format!(
                "scenario: controller.{name}: gains must be positive"
            )));
        }
    }
    Ok(())
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<JointTrackingConfig>("joint-tracking", t, validate)
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let g: JointTrackingConfig = parse_config(table)?;
    validate(&g)?;
    let traj = ctx.joint_trajectory.ok_or_else(|| {
        UvsError::Model(
            "scenario: the joint-tracking controller tracks a joint-space trajectory; give \
             [trajectory] kind = \"excitation\""
                .into(),
        )
    })?;
    let n = ctx.model.dof();
    let kp = joint_gains("kp", &g.kp, n)?;
    let kd = joint_gains("kd", &g.kd, n)?;
    let nominal = ctx.model.clone().with_parameters(ctx.phi0)?;
    let ctl = JointTrackingController::new(
        nominal,
        traj.clone(),
        &kp.as_slice()[..n],
        &kd.as_slice()[..n],
        ctx.tau_limit,
    )?;
    let mut tel = Telemetry {
        vision_ok: true,
        ..Telemetry::default()
    };
    tel.set_desired(ctl.desired().0);
    Ok(Box::new(JointTrackingServo { ctl, tel }))
}

/// [`JointTrackingController`] behind [`Servo`]. Its features are the joint positions: the
/// telemetry's desired features are `q_d(t)` (rad); it takes no camera frame (`vision_ok` is
/// always true: nothing it needs is missing).
pub struct JointTrackingServo {
    ctl: JointTrackingController,
    tel: Telemetry,
}

impl JointTrackingServo {
    /// The controller itself.
    pub fn controller(&self) -> &JointTrackingController {
        &self.ctl
    }
}

impl Servo for JointTrackingServo {
    fn kind(&self) -> &'static str {
        "joint-tracking"
    }
    fn dof(&self) -> usize {
        self.ctl.dof()
    }
    fn features(&self) -> Features {
        Features::Joints(self.ctl.dof())
    }

    fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        _frame: Option<Frame<'_>>,
        tau: &mut [f64],
    ) -> Result<()> {
        check_joint_args(self.ctl.dof(), t, dt, q, dq, tau)?;
        self.ctl.step(t, q, dq, tau)?;
        self.tel.set_desired(self.ctl.desired().0);
        self.tel.saturated = self.ctl.saturated();
        Ok(())
    }

    fn last_telemetry(&self) -> &Telemetry {
        &self.tel
    }

    fn telemetry(&mut self) -> &Telemetry {
        &self.tel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(key: &str, v: toml::Value) -> Result<toml::Table> {
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String("joint-tracking".into()));
        t.insert(key.into(), v);
        normalize(&t)
    }

    /// One rejection per rule of `validate` (for both gain lists), and the accepted values.
    #[test]
    fn validate_rejects_each_rule() {
        use toml::Value::{Array, Float};
        for key in ["kp", "kd"] {
            assert!(with(key, Array(vec![Float(1.0); 7])).is_ok());
            assert!(with(key, Array(vec![Float(1e-9)])).is_ok());
            for bad in [
                vec![],
                vec![Float(1.0); 8],
                vec![Float(1.0), Float(0.0)],
                vec![Float(-1.0)],
                vec![Float(f64::NAN)],
                vec![Float(f64::INFINITY)],
            ] {
                let v = Array(bad);
                assert!(
                    matches!(with(key, v.clone()), Err(UvsError::Model(_))),
                    "{key} = {v} accepted"
                );
            }
        }
    }
}

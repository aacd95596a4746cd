//! The calibrated IBVS baseline behind the [`Servo`] interface: its `[controller]` section,
//! builder (the "calibrated" camera is the true one with `estimates.focal_error`) and registry
//! entry. Any arm of 1–7 active joints; a redundant arm (`n > 2k`) gets the joint-centring
//! null-space task.

use super::IbvsController;
use crate::control::registry::{normalize_as, parse_config, BuildContext, LawEntry};
use crate::control::servo::{check_joint_args, Features, Frame, PointReference, Servo, Telemetry};
use crate::control::wang_liu::config::{feature_points, joint_gains, perturbed_camera};
use crate::control::NullSpaceTask;
use crate::error::{Result, UvsError};
use serde::{Deserialize, Serialize};

/// The registry entry.
pub const LAW: LawEntry = LawEntry {
    kind: "ibvs",
    summary:
        "calibrated IBVS + computed torque (the baseline; estimates.focal_error mis-calibrates)",
    normalize,
    build,
};

fn default_timeout() -> f64 {
    0.1
}
fn default_null_gain() -> f64 {
    0.5
}

/// `[controller]` of `kind = "ibvs"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IbvsConfig {
    pub points: usize,
    pub lambda: f64,
    /// Velocity-loop gains: one per active joint (or one for all).
    pub k_v: Vec<f64>,
    pub ref_filter_tau: f64,
    pub damping: f64,
    #[serde(default = "default_timeout")]
    pub sample_timeout: f64,
    /// Gain of the joint-centring null-space task (redundant arms only; 0 disables it).
    #[serde(default = "default_null_gain")]
    pub null_space_gain: f64,
    /// The camera the baseline inverts: `"calibrated"` (the true camera with
    /// `estimates.focal_error`, the default) or `"initial-estimate"` (the same wrong camera the
    /// adaptive laws start from: `estimates.camera_error` and `camera_rotation_deg` applied by
    /// [`crate::control::wang_liu::config::perturbed_camera`]) — the baseline a sweep reports
    /// beside the adaptive laws given the same wrong parameters.
    #[serde(default = "default_camera_estimate")]
    pub camera_estimate: String,
}

fn default_camera_estimate() -> String {
    "calibrated".into()
}

fn validate(c: &IbvsConfig) -> Result<()> {
    if !matches!(c.points, 1 | 4) {
        return Err(UvsError::Model(
            "scenario: controller.points must be 1 or 4".into(),
        ));
    }
    if !matches!(
        c.camera_estimate.as_str(),
        "calibrated" | "initial-estimate"
    ) {
        return Err(UvsError::Model(
            "scenario: controller.camera_estimate must be \"calibrated\" or \"initial-estimate\""
                .into(),
        ));
    }
    if c.k_v.is_empty() || c.k_v.len() > crate::wang_liu::N_MAX {
        return Err(UvsError::Model(
            "scenario: controller.k_v must hold one gain per active joint (or one for all)".into(),
        ));
    }
    Ok(())
}

fn normalize(t: &toml::Table) -> Result<toml::Table> {
    normalize_as::<IbvsConfig>("ibvs", t, validate)
}

fn build(ctx: &BuildContext<'_>, table: &toml::Table) -> Result<Box<dyn Servo>> {
    let g: IbvsConfig = parse_config(table)?;
    validate(&g)?;
    let n = ctx.model.dof();
    let est = &ctx.scenario.estimates;
    let m_cal = if g.camera_estimate == "initial-estimate" {
        perturbed_camera(ctx.camera, est.camera_error, est.camera_rotation_deg)
    } else {
        let fe = 1.0 + est.focal_error;
        let mut cal = *ctx.camera;
        cal.fx *= fe;
        cal.fy *= fe;
        cal.projection_matrix()
    };
    let pts_local = feature_points(ctx, g.points);
    let k_v = joint_gains("k_v", &g.k_v, n)?;
    let null_space = (n > 2 * g.points && g.null_space_gain > 0.0)
        .then(|| NullSpaceTask::from_limits(g.null_space_gain, ctx.model.joint_limits()))
        .transpose()?;
    let ctl = IbvsController::new(
        m_cal,
        ctx.model.clone(),
        ctx.model.tip_link(),
        &pts_local,
        g.lambda,
        &k_v.as_slice()[..n],
        g.ref_filter_tau,
        g.damping,
        ctx.tau_limit,
        g.sample_timeout,
        null_space,
    )?;
    Ok(Box::new(IbvsServo {
        ctl,
        refs: PointReference::new(ctx.desired, g.points),
        n,
        tel: Telemetry::default(),
    }))
}

/// [`IbvsController`] behind [`Servo`].
pub struct IbvsServo {
    ctl: IbvsController,
    refs: PointReference,
    n: usize,
    tel: Telemetry,
}

impl IbvsServo {
    /// The controller itself.
    pub fn controller(&self) -> &IbvsController {
        &self.ctl
    }
}

impl Servo for IbvsServo {
    fn kind(&self) -> &'static str {
        "ibvs"
    }
    fn dof(&self) -> usize {
        self.n
    }
    fn features(&self) -> Features {
        Features::Points(self.refs.k)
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
        self.refs.report(&mut self.tel);
        Ok(())
    }

    fn last_telemetry(&self) -> &Telemetry {
        &self.tel
    }

    fn telemetry(&mut self) -> &Telemetry {
        self.tel.vision_ok = self.ctl.vision_ok();
        self.tel.saturated = self.ctl.saturated();
        &self.tel
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(key: &str, v: toml::Value) -> Result<toml::Table> {
        let mut t: toml::Table = toml::from_str(
            "kind = \"ibvs\"\npoints = 1\nlambda = 2.0\nk_v = [20.0]\nref_filter_tau = 0.01\n\
             damping = 1e-3\n",
        )
        .unwrap();
        t.insert(key.into(), v);
        normalize(&t)
    }

    /// One rejection per rule of `validate`, and the accepted values.
    #[test]
    fn validate_rejects_each_rule() {
        use toml::Value::{Array, Float, Integer, String as S};
        for (k, v) in [
            ("points", Integer(4)),
            ("camera_estimate", S("initial-estimate".into())),
            ("k_v", Array(vec![Float(1.0); 7])),
        ] {
            assert!(with(k, v.clone()).is_ok(), "{k} = {v} refused");
        }
        for (k, v) in [
            ("points", Integer(3)),
            ("camera_estimate", S("true".into())),
            ("k_v", Array(vec![])),
            ("k_v", Array(vec![Float(1.0); 8])),
        ] {
            assert!(
                matches!(with(k, v.clone()), Err(UvsError::Model(_))),
                "{k} = {v} accepted"
            );
        }
    }
}

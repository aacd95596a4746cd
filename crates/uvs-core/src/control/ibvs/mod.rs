//! The classic calibrated baseline: joint-space image-based visual servoing with a *calibrated*
//! (possibly deliberately mis-calibrated) camera, in cascade with computed torque on the nominal
//! dynamics — what users compare the adaptive laws against.
//!
//! With the calibrated projection `M̂ = K̂[R̂|t̂]`, each feature point's image Jacobian is
//! `J_img,i = (1/ẑ_i)(P̂ − y_i m̂3ᵀ) J_i` (eq. (4) of Wang & Liu with known `M`), and
//! `q̇_r = J_img⁺ (ẏ_d − λ (y − y_d))` (damped Moore–Penrose, both `2k > n` and `2k ≤ n`);
//! `q̈_r` is the derivative of a first-order filter on `q̇_r`, and
//! `τ = M(q)(q̈_r − K_v s) + C(q, q̇) q̇ + g(q)` with `s = q̇ − q̇_r` and the nominal parameters.

pub mod config;

use super::{saturate_slice, LinkPoints, NullSpaceTask};
use crate::dynamics::{self, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::wang_liu::{
    null_space_projection, Dims, ImageVector, JointVector, Pinv, PinvConfig, PointJacobian,
    QMatrix, K_MAX,
};
use nalgebra::{Matrix3x4, Vector2, Vector3};

/// IBVS + computed-torque controller on an arm of 1 to 7 active joints.
pub struct IbvsController {
    m: Matrix3x4<f64>,
    lambda: f64,
    k_v: JointVector,
    filter_tau: f64,
    tau_limit: JointVector,
    null_space: Option<NullSpaceTask>,
    timeout: f64,
    pinv_cfg: PinvConfig,
    points: LinkPoints,
    dims: Dims,
    params: Vec<f64>,
    pinv: Pinv,
    y: [Vector2<f64>; K_MAX],
    sample_time: f64,
    dq_r: JointVector,
    vision_ok: bool,
    saturated: bool,
}

impl IbvsController {
    /// `m`: the calibrated projection matrix; `model`: the arm with its *nominal* parameters;
    /// `k_v`, `tau_limit`: one entry per active joint; `null_space`: the optional secondary task
    /// of a redundant arm.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        m: Matrix3x4<f64>,
        model: Model,
        link: &str,
        points: &[[f64; 3]],
        lambda: f64,
        k_v: &[f64],
        filter_tau: f64,
        damping_band: f64,
        tau_limit: &[f64],
        timeout: f64,
        null_space: Option<NullSpaceTask>,
    ) -> Result<Self> {
        check_finite("m", m.as_slice())?;
        let n = model.dof();
        let dims = Dims::new(points.len(), n)?;
        check_len("k_v", n, k_v.len())?;
        check_len("tau_limit", n, tau_limit.len())?;
        if let Some(ns) = &null_space {
            ns.check(n)?;
        }
        if tau_limit.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(UvsError::Domain {
                arg: "tau_limit",
                reason: "torque limits must be positive",
            });
        }
        if !(lambda > 0.0 && filter_tau >= 0.0 && timeout > 0.0 && k_v.iter().all(|k| *k > 0.0)) {
            return Err(UvsError::Domain {
                arg: "gains",
                reason: "lambda, k_v and the timeout must be positive",
            });
        }
        let params = model.parameters().to_vec();
        let points = LinkPoints::new(model, link, points)?;
        let pinv_cfg = PinvConfig {
            damping_band,
            ..PinvConfig::default()
        };
        pinv_cfg.validate()?;
        let mut kv = JointVector::zeros();
        kv.as_mut_slice()[..n].copy_from_slice(k_v);
        let mut lim = JointVector::zeros();
        lim.as_mut_slice()[..n].copy_from_slice(tau_limit);
        Ok(IbvsController {
            m,
            lambda,
            k_v: kv,
            filter_tau,
            tau_limit: lim,
            null_space,
            timeout,
            pinv_cfg,
            points,
            dims,
            params,
            pinv: Pinv::new(),
            y: [Vector2::zeros(); K_MAX],
            sample_time: f64::NEG_INFINITY,
            dq_r: JointVector::zeros(),
            vision_ok: false,
            saturated: false,
        })
    }

    /// Whether the last step had a fresh enough camera sample.
    pub fn vision_ok(&self) -> bool {
        self.vision_ok
    }

    /// Whether the last step clamped a torque.
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    /// The filtered joint-velocity reference (first n entries).
    pub fn dq_r(&self) -> &[f64] {
        &self.dq_r.as_slice()[..self.dims.n()]
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.dims.n()
    }

    /// One control period; see [`crate::control::wang_liu::WangLiuController::step`].
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        sample: Option<(f64, &[Vector2<f64>])>,
        y_d: &[Vector2<f64>],
        yd_dot: &[Vector2<f64>],
    ) -> Result<JointVector> {
        let n = self.dims.n();
        check_finite("t", &[t, dt])?;
        check_len("q", n, q.len())?;
        check_len("dq", n, dq.len())?;
        check_finite("q", q)?;
        check_finite("dq", dq)?;
        let k = self.dims.k();
        check_len("y_d", k, y_d.len())?;
        check_len("yd_dot", k, yd_dot.len())?;
        if let Some((ts, pts)) = sample {
            check_len("sample", k, pts.len())?;
            for p in pts {
                check_finite("sample", p.as_slice())?;
            }
            self.y[..k].copy_from_slice(pts);
            self.sample_time = ts;
        }
        self.vision_ok = t - self.sample_time <= self.timeout;
        let mut u = JointVector::zeros();
        if self.vision_ok {
            let mut x = [Vector3::zeros(); K_MAX];
            let mut jacs = [PointJacobian::zeros(); K_MAX];
            self.points.evaluate(q, &mut x[..k], &mut jacs[..k])?;
            let mut qm = QMatrix::zeros();
            let mut b = ImageVector::zeros();
            for i in 0..k {
                let xh = x[i].push(1.0);
                let z = self.m.row(2).dot(&xh.transpose());
                if z.is_nan() || z <= 0.0 {
                    return Err(UvsError::Domain {
                        arg: "q",
                        reason: "feature point behind the calibrated camera",
                    });
                }
                let yi = self.y[i];
                for r in 0..2 {
                    // Row r of (1/z)(P − y m3ᵀ) J_i (eq. (4) of Wang & Liu with M known).
                    let a = (self.m.row(r) - self.m.row(2) * yi[r])
                        .fixed_columns::<3>(0)
                        .into_owned();
                    let row = a * jacs[i] / z;
                    for c in 0..n {
                        qm[(2 * i + r, c)] = row[c];
                    }
                    b[2 * i + r] = yd_dot[i][r] - self.lambda * (yi[r] - y_d[i][r]);
                }
            }
            self.pinv.factor(&qm, self.dims, &self.pinv_cfg)?;
            u = self.pinv.solve(&qm, &b);
            if let Some(ns) = &self.null_space {
                let mut z = JointVector::zeros();
                ns.velocity(q, &mut z.as_mut_slice()[..n]);
                u += null_space_projection(&self.pinv, &qm, self.dims, &z);
            }
        }
        let ddq_r = if self.filter_tau > 0.0 {
            (u - self.dq_r) / self.filter_tau
        } else {
            (u - self.dq_r) / dt
        };
        let dq_r = if self.filter_tau > 0.0 { self.dq_r } else { u };
        let mut dqv = JointVector::zeros();
        dqv.as_mut_slice()[..n].copy_from_slice(dq);
        let s = dqv - dq_r;
        let acc = ddq_r - self.k_v.component_mul(&s);
        let mut tau = JointVector::zeros();
        // Computed torque M(q)(q̈_r − K_v s) + C(q, q̇) q̇ + g(q): the Slotine–Li torque with q̇_r = q̇.
        let (kin, data) = self.points.model_and_data();
        dynamics::slotine_li(
            kin,
            data,
            q,
            dq,
            dq,
            &acc.as_slice()[..n],
            Some(&self.params),
            &mut tau.as_mut_slice()[..n],
        )?;
        if tau.iter().any(|v| !v.is_finite()) {
            return Err(UvsError::Singular {
                what: "IBVS torque is not finite",
            });
        }
        self.saturated = saturate_slice(
            &mut tau.as_mut_slice()[..n],
            &self.tau_limit.as_slice()[..n],
        );
        self.dq_r = if self.filter_tau > 0.0 {
            dq_r + ddq_r * dt
        } else {
            u
        };
        Ok(tau)
    }
}

//! Stacking the base regressor over a logged trajectory and the weighted least-squares estimate
//! of the base parameters, with standard errors, condition number, an optional ridge toward the
//! nominal parameters, held-out prediction error and a physical-consistency check.

use faer::linalg::solvers::SolveLstsq;
use faer::Mat;

use super::base::{base_parameters, identification_regressor, BaseParameters, Friction};
use super::consistency::feasible_standard;
use super::filter::{butterworth2, filtfilt_columns, second_difference};
use crate::dynamics::{Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};

/// A logged joint-space trajectory: `rows` samples of time, positions, velocities and applied
/// joint torques (row-major `rows × dof`), uniformly sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLog {
    pub dof: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub tau: Vec<f64>,
}

impl JointLog {
    /// Number of samples.
    pub fn rows(&self) -> usize {
        self.t.len()
    }

    /// Checks shapes, finiteness and a uniform, increasing time base; returns the period.
    pub fn validate(&self) -> Result<f64> {
        let n = self.dof;
        let rows = self.t.len();
        if n == 0 {
            return Err(UvsError::Domain {
                arg: "log",
                reason: "zero joints",
            });
        }
        check_len("q", rows * n, self.q.len())?;
        check_len("dq", rows * n, self.dq.len())?;
        check_len("tau", rows * n, self.tau.len())?;
        for (name, v) in [
            ("t", &self.t),
            ("q", &self.q),
            ("dq", &self.dq),
            ("tau", &self.tau),
        ] {
            check_finite(name, v)?;
        }
        if rows < 3 {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "at least three samples are needed",
            });
        }
        let h = (self.t[rows - 1] - self.t[0]) / (rows - 1) as f64;
        if h.is_nan() || h <= 0.0 {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "time must increase",
            });
        }
        if self
            .t
            .windows(2)
            .any(|w| ((w[1] - w[0]) - h).abs() > 1e-6 * h.max(1e-9) + 1e-12)
        {
            return Err(UvsError::Domain {
                arg: "t",
                reason: "the samples must be uniformly spaced (resample the log first)",
            });
        }
        Ok(h)
    }
}

/// How the rows of the stacked system are weighted.
#[derive(Debug, Clone, PartialEq)]
pub enum Weighting {
    /// Ordinary least squares.
    Uniform,
    /// Two-step weighted least squares (Gautier & Khalil): ordinary least squares first, then
    /// joint j's rows weighted by `1/σ̂_j` with `σ̂_j` the RMS of its residuals.
    PerJoint,
    /// Given per-joint torque noise standard deviations (N·m).
    Sigma(Vec<f64>),
}

/// Options of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    pub friction: Friction,
    /// Cut-off (Hz) of the zero-phase Butterworth filter applied to q, q̇ and τ before the
    /// acceleration is taken; `None`: no filtering (exact for noise-free logs of the Rust plant).
    pub cutoff_hz: Option<f64>,
    /// Use every `stride`-th sample (decimation after filtering).
    pub stride: usize,
    /// Fraction of the samples, at the end of the log, held out for validation (0 ≤ h < 1).
    pub holdout: f64,
    pub weighting: Weighting,
    /// Ridge weight λ ≥ 0 toward the nominal base parameters, relative to each column's weight
    /// in the data (see [`ridge_rows`]); 0: plain (weighted) least squares.
    pub ridge: f64,
    /// Random states used to find the base parameters ([`base_parameters`]).
    pub base_samples: usize,
    pub seed: u64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            friction: Friction::Viscous,
            cutoff_hz: None,
            stride: 1,
            holdout: 0.0,
            weighting: Weighting::PerJoint,
            ridge: 0.0,
            base_samples: 400,
            seed: 1,
        }
    }
}

/// The estimate and its diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    pub base: BaseParameters,
    /// Estimated base parameters β̂ (length r).
    pub beta: Vec<f64>,
    /// Their standard errors `sqrt(diag Σ_β)`.
    pub std_err: Vec<f64>,
    /// Covariance Σ_β (r × r, row-major).
    pub covariance: Vec<f64>,
    /// Base parameters of the nominal model (`β = K [π_nom; 0]`).
    pub beta_nominal: Vec<f64>,
    /// Condition number of the stacked base regressor (training rows, unweighted).
    pub cond: f64,
    /// Condition number after scaling every column to unit norm.
    pub cond_scaled: f64,
    /// Per-joint torque residual RMS on the training rows (N·m).
    pub sigma: Vec<f64>,
    /// Samples used for estimation and held out.
    pub n_train: usize,
    pub n_holdout: usize,
    /// Per-joint relative RMS torque prediction error `rms(τ̂ − τ)/rms(τ)`, training and
    /// held-out samples (empty without held-out samples); `*_total` over all joints:
    /// `‖τ̂ − τ‖/‖τ‖`.
    pub train_error: Vec<f64>,
    pub train_error_total: f64,
    pub holdout_error: Vec<f64>,
    pub holdout_error_total: f64,
    /// Standard parameters reproducing β̂: from the ones closest to the nominal
    /// ([`nearest_standard`]), moved toward physical consistency by alternating projections
    /// ([`feasible_standard`]); 10 per body then friction.
    pub standard: Vec<f64>,
    /// Whether each body of [`Identification::standard`] is physically consistent (a real mass
    /// distribution). A `true` proves β̂ physically feasible; a `false` is inconclusive.
    pub physically_consistent: Vec<bool>,
}

/// The base regressor and torques stacked over a range of samples: rows `n·s + j` for sample s,
/// joint j.
pub struct Stacked {
    pub phi: Mat<f64>,
    pub tau: Vec<f64>,
    pub dof: usize,
}

/// Samples (indices into the log) usable after filtering and differentiation, and the
/// (possibly filtered) signals with the acceleration estimate.
struct Prepared {
    q: Vec<f64>,
    dq: Vec<f64>,
    tau: Vec<f64>,
    /// Accelerations of samples 1 … rows − 2 (row k − 1 for sample k).
    ddq: Vec<f64>,
    samples: Vec<usize>,
}

fn prepare(log: &JointLog, cutoff_hz: Option<f64>, stride: usize) -> Result<Prepared> {
    let h = log.validate()?;
    if stride == 0 {
        return Err(UvsError::Domain {
            arg: "stride",
            reason: "must be at least 1",
        });
    }
    let n = log.dof;
    let rows = log.rows();
    let (q, dq, tau, edge) = match cutoff_hz {
        None => (log.q.clone(), log.dq.clone(), log.tau.clone(), 0),
        Some(fc) => {
            let fs = 1.0 / h;
            let c = butterworth2(fc, fs)?;
            let pad = ((3.0 * fs / fc).ceil() as usize).min(rows - 1);
            let edge = ((fs / fc).ceil() as usize).min(rows / 4);
            (
                filtfilt_columns(&c, &log.q, n, pad),
                filtfilt_columns(&c, &log.dq, n, pad),
                filtfilt_columns(&c, &log.tau, n, pad),
                edge,
            )
        }
    };
    let ddq = second_difference(&q, n, h);
    let first = 1 + edge;
    let last = rows - 2 - edge.min(rows - 3);
    let samples: Vec<usize> = (first..=last.max(first)).step_by(stride).collect();
    if samples.is_empty() || first > last {
        return Err(UvsError::Domain {
            arg: "log",
            reason: "too short for the filter and the acceleration estimate",
        });
    }
    Ok(Prepared {
        q,
        dq,
        tau,
        ddq,
        samples,
    })
}

/// Stacks `[Y_b(q_s, q̇_s, q̇_s, q̈_s)]` and `[τ_s]` over the samples `s` (see [`Stacked`]).
fn stack(
    model: &Model,
    base: &BaseParameters,
    prep: &Prepared,
    samples: &[usize],
) -> Result<Stacked> {
    let n = model.dof();
    let p = base.n_standard;
    let r = base.rank();
    let mut data = Data::new(model);
    let mut y_buf = vec![0.0; n * 10 * n];
    let mut row = vec![0.0; n * p];
    let mut rb = vec![0.0; n * r];
    let mut phi = Mat::<f64>::zeros(samples.len() * n, r);
    let mut tau = Vec::with_capacity(samples.len() * n);
    for (s, &k) in samples.iter().enumerate() {
        let sl = k * n..(k + 1) * n;
        let ddq = &prep.ddq[(k - 1) * n..k * n];
        identification_regressor(
            model,
            &mut data,
            base.friction,
            &prep.q[sl.clone()],
            &prep.dq[sl.clone()],
            ddq,
            &mut y_buf,
            &mut row,
        )?;
        base.select_columns(&row, &mut rb)?;
        for i in 0..n {
            for c in 0..r {
                phi[(s * n + i, c)] = rb[i * r + c];
            }
        }
        tau.extend_from_slice(&prep.tau[sl]);
    }
    Ok(Stacked { phi, tau, dof: n })
}

/// Stacks the base regressor of `base` over a log (filtered and differentiated as `opts` says,
/// every sample used, no hold-out): for prediction and for excitation design.
pub fn stack_log(
    model: &Model,
    base: &BaseParameters,
    log: &JointLog,
    cutoff_hz: Option<f64>,
    stride: usize,
) -> Result<Stacked> {
    check_len("log.dof", model.dof(), log.dof)?;
    let prep = prepare(log, cutoff_hz, stride)?;
    let s = prep.samples.clone();
    stack(model, base, &prep, &s)
}

/// Predicted torques `Y_b β` of a stacked system.
pub fn predict(st: &Stacked, beta: &[f64]) -> Result<Vec<f64>> {
    check_len("beta", st.phi.ncols(), beta.len())?;
    Ok((0..st.phi.nrows())
        .map(|i| (0..beta.len()).map(|c| st.phi[(i, c)] * beta[c]).sum())
        .collect())
}

/// Per-joint relative RMS error `rms_j(τ̂ − τ)/rms_j(τ)` and the total `‖τ̂ − τ‖/‖τ‖`.
pub fn relative_errors(pred: &[f64], tau: &[f64], n: usize) -> (Vec<f64>, f64) {
    let mut num = vec![0.0; n];
    let mut den = vec![0.0; n];
    for (i, (p, t)) in pred.iter().zip(tau).enumerate() {
        num[i % n] += (p - t) * (p - t);
        den[i % n] += t * t;
    }
    let total = (num.iter().sum::<f64>() / den.iter().sum::<f64>().max(f64::MIN_POSITIVE)).sqrt();
    let per = num
        .iter()
        .zip(&den)
        .map(|(a, b)| (a / b.max(f64::MIN_POSITIVE)).sqrt())
        .collect();
    (per, total)
}

/// Solves the upper-triangular `R x = b` in place (r × r, faer matrix).
fn back_substitute(r: &Mat<f64>, b: &mut [f64]) -> Result<()> {
    let n = b.len();
    for i in (0..n).rev() {
        let mut s = b[i];
        for j in i + 1..n {
            s -= r[(i, j)] * b[j];
        }
        let d = r[(i, i)];
        if d == 0.0 || !d.is_finite() {
            return Err(UvsError::Singular {
                what: "stacked base regressor is rank deficient (the trajectory does not excite every base parameter)",
            });
        }
        b[i] = s / d;
    }
    Ok(())
}

/// `R⁻¹` of an upper-triangular r × r factor (column by column, [`back_substitute`]).
fn triangular_inverse(r: &Mat<f64>) -> Result<Mat<f64>> {
    let n = r.ncols();
    let mut inv = Mat::<f64>::zeros(n, n);
    let mut e = vec![0.0; n];
    for c in 0..n {
        e.iter_mut().for_each(|v| *v = 0.0);
        e[c] = 1.0;
        back_substitute(r, &mut e)?;
        for i in 0..n {
            inv[(i, c)] = e[i];
        }
    }
    Ok(inv)
}

/// The condition number `σ_max/σ_min` of a matrix from its R factor (same singular values).
fn condition_number(r: &Mat<f64>) -> Result<f64> {
    let s = r.singular_values().map_err(|_| UvsError::Singular {
        what: "SVD of the stacked regressor did not converge",
    })?;
    let (mx, mn) = (
        s.first().copied().unwrap_or(0.0),
        s.last().copied().unwrap_or(0.0),
    );
    Ok(if mn > 0.0 { mx / mn } else { f64::INFINITY })
}

/// Least squares `min ‖A x − b‖` by Householder QR (faer); returns x and the r × r factor R.
fn qr_solve(a: &Mat<f64>, b: &[f64]) -> Result<(Vec<f64>, Mat<f64>)> {
    let (m, r) = (a.nrows(), a.ncols());
    if m < r {
        return Err(UvsError::Domain {
            arg: "log",
            reason: "fewer torque samples than base parameters",
        });
    }
    let qr = a.qr();
    let rhs = Mat::<f64>::from_fn(m, 1, |i, _| b[i]);
    let x = qr.solve_lstsq(&rhs);
    let rr = Mat::<f64>::from_fn(r, r, |i, j| if j >= i { qr.R()[(i, j)] } else { 0.0 });
    let x: Vec<f64> = (0..r).map(|i| x[(i, 0)]).collect();
    check_finite("beta", &x).map_err(|_| UvsError::Singular {
        what: "stacked base regressor is rank deficient (the trajectory does not excite every base parameter)",
    })?;
    if (0..r).any(|i| rr[(i, i)].abs() <= 1e-14 * rr[(0, 0)].abs()) {
        return Err(UvsError::Singular {
            what: "stacked base regressor is rank deficient (the trajectory does not excite every base parameter)",
        });
    }
    Ok((x, rr))
}

/// The ridge rows appended to the weighted system for `min ‖W^{1/2}(Φ_b β − τ)‖² +
/// λ Σ_i s_i² (β_i − β_nom,i)²` with `s_i = ‖W^{1/2} Φ_b e_i‖` (so λ is relative to each
/// column's weight in the data and dimensionless): rows `√λ s_i e_iᵀ`, right-hand side
/// `√λ s_i β_nom,i`.
pub fn ridge_rows(a: &Mat<f64>, lambda: f64, beta_nom: &[f64]) -> (Mat<f64>, Vec<f64>) {
    let r = a.ncols();
    let mut rows = Mat::<f64>::zeros(r, r);
    let mut rhs = vec![0.0; r];
    for i in 0..r {
        let s = a.col(i).norm_l2();
        rows[(i, i)] = lambda.sqrt() * s;
        rhs[i] = lambda.sqrt() * s * beta_nom[i];
    }
    (rows, rhs)
}

/// The standard parameters closest (Euclidean) to the nominal `π_nom` that reproduce the base
/// parameters β: `π = π_nom + Kᵀ (K Kᵀ)⁻¹ (β − K π_nom)`, the minimum-norm correction within
/// the parameters the data determine (everything in the null space of K stays nominal).
pub fn nearest_standard(base: &BaseParameters, beta: &[f64], pi_nom: &[f64]) -> Result<Vec<f64>> {
    let p = base.n_standard;
    let r = base.rank();
    check_len("beta", r, beta.len())?;
    let k = base.projection_matrix();
    let bn = base.project(pi_nom)?;
    let mut kk = Mat::<f64>::zeros(r, r);
    for i in 0..r {
        for j in 0..r {
            kk[(i, j)] = (0..p).map(|c| k[i * p + c] * k[j * p + c]).sum();
        }
    }
    let d: Vec<f64> = beta.iter().zip(&bn).map(|(a, b)| a - b).collect();
    let (y, _) = qr_solve(&kk, &d)?;
    Ok((0..p)
        .map(|c| pi_nom[c] + (0..r).map(|i| k[i * p + c] * y[i]).sum::<f64>())
        .collect())
}

/// Batch identification of the base parameters of `model` from `log` (module documentation of
/// [`crate::identify`]): structural base parameters ([`base_parameters`]), acceleration by the
/// zero-phase second difference, stacked base regressor, (two-step weighted) least squares by QR
/// with the covariance `Σ_β = s² (AᵀA)⁻¹`, `s² = ‖A β̂ − b‖²/(m − r)` on the weighted system
/// `A = W^{1/2} Φ_b`, `b = W^{1/2} τ` (with a ridge: the sandwich
/// `s² (AᵀA + Λ)⁻¹ AᵀA (AᵀA + Λ)⁻¹`). `model`'s own parameters are the nominal ones (for the
/// ridge, the reported `beta_nominal` and [`nearest_standard`]); nominal friction is zero.
pub fn identify(model: &Model, log: &JointLog, opts: &IdentifyOptions) -> Result<Identification> {
    let base = base_parameters(model, opts.friction, opts.base_samples, opts.seed)?;
    identify_with_base(model, &base, log, opts)
}

/// [`identify`] with precomputed base parameters (e.g. shared by many logs).
pub fn identify_with_base(
    model: &Model,
    base: &BaseParameters,
    log: &JointLog,
    opts: &IdentifyOptions,
) -> Result<Identification> {
    let n = model.dof();
    check_len("log.dof", n, log.dof)?;
    if base.dof != n || base.friction != opts.friction {
        return Err(UvsError::Domain {
            arg: "base",
            reason: "base parameters of another model or friction model",
        });
    }
    if !(opts.holdout.is_finite() && (0.0..1.0).contains(&opts.holdout)) {
        return Err(UvsError::Domain {
            arg: "holdout",
            reason: "must be in [0, 1)",
        });
    }
    if !(opts.ridge.is_finite() && opts.ridge >= 0.0) {
        return Err(UvsError::Domain {
            arg: "ridge",
            reason: "must be finite and non-negative",
        });
    }
    let r = base.rank();
    let prep = prepare(log, opts.cutoff_hz, opts.stride)?;
    let n_all = prep.samples.len();
    let n_train = ((1.0 - opts.holdout) * n_all as f64).round() as usize;
    let n_train = n_train.clamp(1, n_all);
    let train = stack(model, base, &prep, &prep.samples[..n_train])?;
    let m = train.phi.nrows();

    let mut pi_nom = model.parameters().to_vec();
    pi_nom.resize(base.n_standard, 0.0);
    let beta_nominal = base.project(&pi_nom)?;

    // Ordinary least squares; its R gives the condition numbers.
    let (beta_ols, r_ols) = qr_solve(&train.phi, &train.tau)?;
    let cond = condition_number(&r_ols)?;
    let norms: Vec<f64> = (0..r).map(|c| train.phi.col(c).norm_l2()).collect();
    let r_scaled =
        Mat::<f64>::from_fn(r, r, |i, j| r_ols[(i, j)] / norms[j].max(f64::MIN_POSITIVE));
    let cond_scaled = condition_number(&r_scaled)?;

    // Per-joint residual RMS of the OLS fit.
    let pred = predict(&train, &beta_ols)?;
    let n_s = n_train as f64;
    let dof_corr = (m as f64 / (m as f64 - r as f64).max(1.0)).sqrt();
    let mut sigma = vec![0.0; n];
    for (i, (p, t)) in pred.iter().zip(&train.tau).enumerate() {
        sigma[i % n] += (p - t) * (p - t);
    }
    sigma
        .iter_mut()
        .for_each(|s| *s = (*s / n_s).sqrt() * dof_corr);

    let w: Vec<f64> = match &opts.weighting {
        Weighting::Uniform => vec![1.0; n],
        Weighting::PerJoint => {
            let rms_tau: Vec<f64> = (0..n)
                .map(|j| {
                    (train
                        .tau
                        .iter()
                        .skip(j)
                        .step_by(n)
                        .map(|v| v * v)
                        .sum::<f64>()
                        / n_s)
                        .sqrt()
                })
                .collect();
            sigma
                .iter()
                .zip(&rms_tau)
                .map(|(s, t)| 1.0 / s.max(1e-12 * t.max(1.0)))
                .collect()
        }
        Weighting::Sigma(sg) => {
            check_len("sigma", n, sg.len())?;
            if sg.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(UvsError::Domain {
                    arg: "sigma",
                    reason: "noise standard deviations must be positive",
                });
            }
            sg.iter().map(|s| 1.0 / s).collect()
        }
    };
    let a = Mat::<f64>::from_fn(m, r, |i, c| train.phi[(i, c)] * w[i % n]);
    let b: Vec<f64> = train
        .tau
        .iter()
        .enumerate()
        .map(|(i, t)| t * w[i % n])
        .collect();

    let (beta, covariance) = if opts.ridge > 0.0 {
        let (rows, rhs) = ridge_rows(&a, opts.ridge, &beta_nominal);
        let mut aug = Mat::<f64>::zeros(m + r, r);
        for i in 0..m {
            for c in 0..r {
                aug[(i, c)] = a[(i, c)];
            }
        }
        for i in 0..r {
            aug[(m + i, i)] = rows[(i, i)];
        }
        let mut baug = b.clone();
        baug.extend_from_slice(&rhs);
        let (beta, ra) = qr_solve(&aug, &baug)?;
        let s2 = residual_variance(&a, &b, &beta, m, r);
        let rinv = triangular_inverse(&ra)?;
        let minv = &rinv * rinv.transpose();
        let ata = a.transpose() * &a;
        let cov = &minv * &ata * &minv;
        (beta, scale_cov(&cov, s2))
    } else {
        let (beta, rw) = qr_solve(&a, &b)?;
        let s2 = residual_variance(&a, &b, &beta, m, r);
        let rinv = triangular_inverse(&rw)?;
        let cov = &rinv * rinv.transpose();
        (beta, scale_cov(&cov, s2))
    };
    let std_err = (0..r)
        .map(|i| covariance[i * r + i].max(0.0).sqrt())
        .collect();

    let pred = predict(&train, &beta)?;
    let (train_error, train_error_total) = relative_errors(&pred, &train.tau, n);
    let (holdout_error, holdout_error_total) = if n_train < n_all {
        let test = stack(model, base, &prep, &prep.samples[n_train..])?;
        let pt = predict(&test, &beta)?;
        relative_errors(&pt, &test.tau, n)
    } else {
        (Vec::new(), f64::NAN)
    };
    let nearest = nearest_standard(base, &beta, &pi_nom)?;
    let feas = feasible_standard(base, &beta, &pi_nom, &nearest, 300)?;
    let standard = feas.standard;
    let physically_consistent = feas.consistent;
    Ok(Identification {
        base: base.clone(),
        beta,
        std_err,
        covariance,
        beta_nominal,
        cond,
        cond_scaled,
        sigma,
        n_train,
        n_holdout: n_all - n_train,
        train_error,
        train_error_total,
        holdout_error,
        holdout_error_total,
        standard,
        physically_consistent,
    })
}

/// `s² = ‖A x − b‖² / (m − r)`, the residual variance of the weighted system.
fn residual_variance(a: &Mat<f64>, b: &[f64], x: &[f64], m: usize, r: usize) -> f64 {
    let rss: f64 = (0..m)
        .map(|i| {
            let p: f64 = (0..r).map(|c| a[(i, c)] * x[c]).sum();
            (p - b[i]) * (p - b[i])
        })
        .sum();
    rss / (m as f64 - r as f64).max(1.0)
}

fn scale_cov(cov: &Mat<f64>, s2: f64) -> Vec<f64> {
    let r = cov.nrows();
    let mut out = vec![0.0; r * r];
    for i in 0..r {
        for j in 0..r {
            out[i * r + j] = cov[(i, j)] * s2;
        }
    }
    out
}

/// Torques predicted by standard parameters `pi` (10 per body then friction, length
/// `base.n_standard`; e.g. an adaptive controller's φ̂ with zero friction) on the held-out part
/// of `log` as [`identify`] splits it with the same options (the whole log when
/// `opts.holdout == 0`): `(predicted, measured, per-joint relative error, total)`, see
/// [`relative_errors`]. `Y π = Y_b K π`, so this is also the prediction of the base
/// parameters `K π`.
#[allow(clippy::type_complexity)]
pub fn predict_standard(
    model: &Model,
    base: &BaseParameters,
    log: &JointLog,
    opts: &IdentifyOptions,
    pi: &[f64],
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>, f64)> {
    check_len("log.dof", model.dof(), log.dof)?;
    if !(opts.holdout.is_finite() && (0.0..1.0).contains(&opts.holdout)) {
        return Err(UvsError::Domain {
            arg: "holdout",
            reason: "must be in [0, 1)",
        });
    }
    let beta = base.project(pi)?;
    let prep = prepare(log, opts.cutoff_hz, opts.stride)?;
    let n_all = prep.samples.len();
    let n_train = (((1.0 - opts.holdout) * n_all as f64).round() as usize).clamp(1, n_all);
    let from = if n_train < n_all { n_train } else { 0 };
    let st = stack(model, base, &prep, &prep.samples[from..])?;
    let pred = predict(&st, &beta)?;
    let (per, total) = relative_errors(&pred, &st.tau, model.dof());
    Ok((pred, st.tau, per, total))
}

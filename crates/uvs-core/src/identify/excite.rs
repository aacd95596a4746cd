//! Exciting trajectories for identification: finite Fourier series within the joint limits,
//! optimised for the condition number of the stacked base regressor (Swevers, Ganseman, Tükel,
//! De Schutter & Van Brussel 1997), and their execution on the Rust plant.

use faer::Mat;

use super::base::{identification_regressor, BaseParameters, Friction};
use super::lstsq::JointLog;
use crate::dynamics::{self, Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::sim::camera::Rng;
use crate::sim::plant::Plant;

/// A finite Fourier series per joint, period `T = 2π/ω_f`, `L` harmonics:
/// `q_j(t) = q_0,j + Σ_l [a_jl/(ω_f l) sin(ω_f l t) − b_jl/(ω_f l) (cos(ω_f l t) − 1)]`,
/// so `q(0) = q_0`; [`FourierTrajectory::new`] enforces `q̇(0) = Σ_l a_jl = 0` and
/// `q̈(0) = ω_f Σ_l l b_jl = 0`, so the trajectory starts at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierTrajectory {
    pub period_s: f64,
    pub harmonics: usize,
    pub q0: Vec<f64>,
    /// `a_jl` and `b_jl`, row-major `dof × harmonics` (rad/s).
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

impl FourierTrajectory {
    /// Validates and projects the coefficients onto the start-at-rest constraints
    /// ([`rest_at_start`]).
    pub fn new(
        period_s: f64,
        harmonics: usize,
        q0: &[f64],
        a: &[f64],
        b: &[f64],
    ) -> Result<FourierTrajectory> {
        let n = q0.len();
        if !(period_s.is_finite() && period_s > 0.0) || harmonics == 0 || n == 0 {
            return Err(UvsError::Domain {
                arg: "trajectory",
                reason: "period must be positive, with at least one harmonic and one joint",
            });
        }
        check_len("a", n * harmonics, a.len())?;
        check_len("b", n * harmonics, b.len())?;
        check_finite("q0", q0)?;
        check_finite("a", a)?;
        check_finite("b", b)?;
        let mut t = FourierTrajectory {
            period_s,
            harmonics,
            q0: q0.to_vec(),
            a: a.to_vec(),
            b: b.to_vec(),
        };
        rest_at_start(&mut t.a, &mut t.b, harmonics);
        Ok(t)
    }

    pub fn dof(&self) -> usize {
        self.q0.len()
    }

    /// `ω_f = 2π/T`.
    pub fn omega(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.period_s
    }

    /// Position, velocity and acceleration at `t` (the series of the type documentation and its
    /// derivatives `q̇_j = Σ a_jl cos(ω_f l t) + b_jl sin(ω_f l t)`,
    /// `q̈_j = Σ ω_f l (−a_jl sin(ω_f l t) + b_jl cos(ω_f l t))`).
    pub fn eval(&self, t: f64, q: &mut [f64], dq: &mut [f64], ddq: &mut [f64]) {
        let w = self.omega();
        let l_max = self.harmonics;
        for j in 0..self.dof() {
            let (mut p, mut v, mut acc) = (self.q0[j], 0.0, 0.0);
            for l in 0..l_max {
                let wl = w * (l + 1) as f64;
                let (s, c) = (wl * t).sin_cos();
                let (a, b) = (self.a[j * l_max + l], self.b[j * l_max + l]);
                p += a / wl * s - b / wl * (c - 1.0);
                v += a * c + b * s;
                acc += wl * (-a * s + b * c);
            }
            if let Some(x) = q.get_mut(j) {
                *x = p;
            }
            if let Some(x) = dq.get_mut(j) {
                *x = v;
            }
            if let Some(x) = ddq.get_mut(j) {
                *x = acc;
            }
        }
    }

    /// Scales joint j's oscillation (`a_j`, `b_j`) by `s_j`.
    fn scale_joint(&mut self, j: usize, s: f64) {
        let l = self.harmonics;
        self.a[j * l..(j + 1) * l].iter_mut().for_each(|v| *v *= s);
        self.b[j * l..(j + 1) * l].iter_mut().for_each(|v| *v *= s);
    }
}

/// Projects the coefficients of every joint onto `Σ_l a_jl = 0` (zero start velocity) and
/// `Σ_l l b_jl = 0` (zero start acceleration), the closest such coefficients in the Euclidean
/// sense: `a_j ← a_j − mean(a_j)`, `b_j ← b_j − l (Σ_l l b_jl)/(Σ_l l²)`.
pub fn rest_at_start(a: &mut [f64], b: &mut [f64], harmonics: usize) {
    let l = harmonics;
    let sum_l2: f64 = (1..=l).map(|k| (k * k) as f64).sum();
    for (aj, bj) in a.chunks_mut(l).zip(b.chunks_mut(l)) {
        let mean = aj.iter().sum::<f64>() / l as f64;
        aj.iter_mut().for_each(|v| *v -= mean);
        let lb: f64 = bj.iter().enumerate().map(|(k, v)| (k + 1) as f64 * v).sum();
        bj.iter_mut()
            .enumerate()
            .for_each(|(k, v)| *v -= (k + 1) as f64 * lb / sum_l2);
    }
}

/// Bounds an exciting trajectory must respect, per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationBounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    /// Torque limits the nominal model's torque along the trajectory must stay within.
    pub torque: Vec<f64>,
}

impl ExcitationBounds {
    /// From the model's URDF limits: positions within `[lower + margin, upper − margin]` (a
    /// continuous joint: `q0 ± π`), `velocity_fraction` of the velocity limits, the given
    /// acceleration bound, `torque_fraction` of the effort limits.
    pub fn from_model(
        model: &Model,
        q0: &[f64],
        margin: f64,
        velocity_fraction: f64,
        acceleration: f64,
        torque_fraction: f64,
    ) -> Result<ExcitationBounds> {
        let n = model.dof();
        check_len("q0", n, q0.len())?;
        check_finite(
            "bounds",
            &[margin, velocity_fraction, acceleration, torque_fraction],
        )?;
        let mut out = ExcitationBounds {
            lower: Vec::with_capacity(n),
            upper: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            acceleration: vec![acceleration; n],
            torque: Vec::with_capacity(n),
        };
        for (j, lim) in model.joint_limits().iter().enumerate() {
            let (lo, hi) = if lim.lower.is_finite() && lim.upper.is_finite() {
                (lim.lower + margin, lim.upper - margin)
            } else {
                (q0[j] - std::f64::consts::PI, q0[j] + std::f64::consts::PI)
            };
            if !(lo < q0[j] && q0[j] < hi) {
                return Err(UvsError::Domain {
                    arg: "q0",
                    reason:
                        "the start pose must lie strictly inside the joint limits (with the margin)",
                });
            }
            out.lower.push(lo);
            out.upper.push(hi);
            let v = if lim.velocity.is_finite() && lim.velocity > 0.0 {
                lim.velocity
            } else {
                2.0
            };
            out.velocity.push(velocity_fraction * v);
            let e = if lim.effort.is_finite() && lim.effort > 0.0 {
                lim.effort
            } else {
                f64::INFINITY
            };
            out.torque.push(torque_fraction * e);
        }
        Ok(out)
    }
}

/// Uniform sample times of one period.
fn sample_times(period: f64, samples: usize) -> impl Iterator<Item = f64> {
    (0..samples).map(move |k| period * k as f64 / samples as f64)
}

/// Scales each joint's oscillation down (never up) until the sampled position, velocity and
/// acceleration stay within `bounds`: `s_j = min(1, min_t bound/|deviation|)` — the deviation
/// from `q0`, the velocity and the acceleration are all linear in `(a_j, b_j)`.
pub fn fit_to_bounds(traj: &mut FourierTrajectory, bounds: &ExcitationBounds, samples: usize) {
    // At least 40 samples per period of the highest harmonic, so the bounds hold between them.
    let samples = samples.max(40 * traj.harmonics);
    let n = traj.dof();
    let mut s = vec![1.0f64; n];
    let (mut q, mut dq, mut ddq) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for t in sample_times(traj.period_s, samples) {
        traj.eval(t, &mut q, &mut dq, &mut ddq);
        for j in 0..n {
            let dev = q[j] - traj.q0[j];
            if dev > 0.0 {
                s[j] = s[j].min((bounds.upper[j] - traj.q0[j]) / dev);
            } else if dev < 0.0 {
                s[j] = s[j].min((bounds.lower[j] - traj.q0[j]) / dev);
            }
            if dq[j].abs() > 0.0 {
                s[j] = s[j].min(bounds.velocity[j] / dq[j].abs());
            }
            if ddq[j].abs() > 0.0 {
                s[j] = s[j].min(bounds.acceleration[j] / ddq[j].abs());
            }
        }
    }
    for (j, sj) in s.iter().enumerate() {
        traj.scale_joint(j, sj.max(0.0));
    }
}

/// The condition number of the base regressor stacked at `samples` uniform times of one period
/// of `traj` (analytic q, q̇, q̈), and the largest ratio `max_t |τ_nom,j(t)| / τ_limit,j` of the
/// nominal model's torque to the bound.
pub fn excitation_condition(
    model: &Model,
    base: &BaseParameters,
    traj: &FourierTrajectory,
    samples: usize,
    torque_limit: &[f64],
) -> Result<(f64, f64)> {
    let n = model.dof();
    check_len("trajectory.dof", n, traj.dof())?;
    let p = base.n_standard;
    let r = base.rank();
    let mut data = Data::new(model);
    let mut y_buf = vec![0.0; n * 10 * n];
    let mut row = vec![0.0; n * p];
    let mut rb = vec![0.0; n * r];
    let mut phi = Mat::<f64>::zeros(samples * n, r);
    let (mut q, mut dq, mut ddq, mut tau) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut torque_ratio = 0.0f64;
    for (s, t) in sample_times(traj.period_s, samples).enumerate() {
        traj.eval(t, &mut q, &mut dq, &mut ddq);
        identification_regressor(
            model,
            &mut data,
            base.friction,
            &q,
            &dq,
            &ddq,
            &mut y_buf,
            &mut row,
        )?;
        base.select_columns(&row, &mut rb)?;
        for i in 0..n {
            for c in 0..r {
                phi[(s * n + i, c)] = rb[i * r + c];
            }
        }
        dynamics::rnea(model, &mut data, &q, &dq, &ddq, &mut tau)?;
        for j in 0..n {
            torque_ratio = torque_ratio.max(tau[j].abs() / torque_limit[j]);
        }
    }
    if phi.nrows() < r {
        return Err(UvsError::Domain {
            arg: "samples",
            reason: "too few samples per period for the number of base parameters",
        });
    }
    let sv = phi.singular_values().map_err(|_| UvsError::Singular {
        what: "SVD of the excitation regressor did not converge",
    })?;
    let (mx, mn) = (sv[0], sv[sv.len() - 1]);
    Ok((if mn > 0.0 { mx / mn } else { f64::INFINITY }, torque_ratio))
}

/// Options of [`design_excitation`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationOptions {
    pub period_s: f64,
    pub harmonics: usize,
    /// Samples per period at which the condition number is evaluated.
    pub samples: usize,
    /// Evaluations of the optimiser.
    pub iterations: usize,
    pub seed: u64,
    pub friction: Friction,
}

impl Default for ExcitationOptions {
    fn default() -> Self {
        ExcitationOptions {
            period_s: 10.0,
            harmonics: 5,
            samples: 100,
            iterations: 300,
            seed: 7,
            friction: Friction::Viscous,
        }
    }
}

/// The designed trajectory and its figures of merit.
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    pub trajectory: FourierTrajectory,
    /// Condition number of the base regressor over one period (see [`excitation_condition`]).
    pub cond: f64,
    /// Largest nominal torque over its bound (≤ 1 when feasible).
    pub torque_ratio: f64,
    /// Condition number of the best random start, before optimisation.
    pub cond_initial: f64,
}

/// The design objective: `ln cond + 10 · max(0, torque_ratio − 1)`.
fn objective(cond: f64, torque_ratio: f64) -> f64 {
    cond.ln() + 10.0 * (torque_ratio - 1.0).max(0.0)
}

/// Designs an exciting trajectory starting at rest at `q0`: Fourier coefficients (
/// [`FourierTrajectory`]) projected onto the start-at-rest constraints and scaled into `bounds`
/// ([`fit_to_bounds`]), minimising the condition number of the stacked base regressor
/// ([`objective`]) by a (1+1) evolution strategy with the 1/5-success step rule (Rechenberg),
/// from the best of 10 random starts. Deterministic for a given seed.
pub fn design_excitation(
    model: &Model,
    base: &BaseParameters,
    q0: &[f64],
    bounds: &ExcitationBounds,
    opts: &ExcitationOptions,
) -> Result<Excitation> {
    let n = model.dof();
    check_len("q0", n, q0.len())?;
    if opts.samples * n < base.rank() || opts.iterations == 0 {
        return Err(UvsError::Domain {
            arg: "options",
            reason: "too few samples per period or no iterations",
        });
    }
    let l = opts.harmonics;
    let dim = 2 * n * l;
    let mut rng = Rng::new(opts.seed);
    let build = |x: &[f64]| -> Result<FourierTrajectory> {
        let mut t = FourierTrajectory::new(opts.period_s, l, q0, &x[..n * l], &x[n * l..])?;
        fit_to_bounds(&mut t, bounds, opts.samples);
        Ok(t)
    };
    let eval = |x: &[f64]| -> Result<(f64, FourierTrajectory, f64, f64)> {
        let t = build(x)?;
        let (c, tr) = excitation_condition(model, base, &t, opts.samples, &bounds.torque)?;
        Ok((objective(c, tr), t, c, tr))
    };
    let vmax = bounds
        .velocity
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        .max(1e-3);
    let mut best_x = vec![0.0; dim];
    let mut best = (f64::INFINITY, None, f64::INFINITY, 0.0);
    let starts = 10.min(opts.iterations);
    for _ in 0..starts {
        let x: Vec<f64> = (0..dim).map(|_| vmax * rng.normal()).collect();
        let (f, t, c, tr) = eval(&x)?;
        if f < best.0 {
            best = (f, Some(t), c, tr);
            best_x = x;
        }
    }
    let cond_initial = best.2;
    let mut step = 0.3 * vmax;
    for _ in starts..opts.iterations {
        let x: Vec<f64> = best_x.iter().map(|v| v + step * rng.normal()).collect();
        let (f, t, c, tr) = eval(&x)?;
        if f < best.0 {
            best = (f, Some(t), c, tr);
            best_x = x;
            step *= 1.5;
        } else {
            step *= 1.5f64.powf(-0.25);
        }
    }
    let (_, traj, cond, torque_ratio) = best;
    let trajectory = traj.ok_or(UvsError::Domain {
        arg: "options",
        reason: "no candidate trajectory was evaluated",
    })?;
    Ok(Excitation {
        trajectory,
        cond,
        torque_ratio,
        cond_initial,
    })
}

/// Gains of the computed-torque tracking used to execute an exciting trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingGains {
    pub kp: f64,
    pub kd: f64,
}

impl Default for TrackingGains {
    fn default() -> Self {
        TrackingGains {
            kp: 100.0,
            kd: 20.0,
        }
    }
}

/// The computed-torque law `τ = M̂(q)(q̈_d + K_d(q̇_d − q̇) + K_p(q_d − q)) + Ĉ(q, q̇)q̇ + ĝ(q)`,
/// one RNEA pass of the nominal model `nominal` (Spong & Vidyasagar), into `tau`.
#[allow(clippy::too_many_arguments)]
pub fn computed_torque(
    nominal: &Model,
    data: &mut Data,
    gains: TrackingGains,
    q: &[f64],
    dq: &[f64],
    q_d: &[f64],
    dq_d: &[f64],
    ddq_d: &[f64],
    v_buf: &mut [f64],
    tau: &mut [f64],
) -> Result<()> {
    for j in 0..q.len() {
        v_buf[j] = ddq_d[j] + gains.kd * (dq_d[j] - dq[j]) + gains.kp * (q_d[j] - q[j]);
    }
    dynamics::rnea(nominal, data, q, dq, v_buf, tau)
}

/// Executes `traj` on the Rust plant (true model `plant_model`, viscous damping `damping`)
/// for `duration` s at period `dt`, under computed-torque tracking with the `nominal` model,
/// torques clamped to the URDF effort limits. Logs `t, q, q̇, τ` (the torque commanded at the
/// logged state) at every period: the input of [`super::identify`].
pub fn run_on_plant(
    plant_model: &Model,
    nominal: &Model,
    traj: &FourierTrajectory,
    duration: f64,
    dt: f64,
    damping: f64,
    gains: TrackingGains,
) -> Result<JointLog> {
    let n = plant_model.dof();
    check_len("nominal.dof", n, nominal.dof())?;
    check_len("trajectory.dof", n, traj.dof())?;
    if !(duration.is_finite() && dt.is_finite() && duration > 0.0 && dt > 0.0 && dt < duration) {
        return Err(UvsError::Domain {
            arg: "duration",
            reason: "duration and dt must be positive with dt < duration",
        });
    }
    // The plant carries a (here unused) 5 cm marker at its tip link.
    let marker = [
        [-0.025, 0.025, 0.0],
        [0.025, 0.025, 0.0],
        [0.025, -0.025, 0.0],
        [-0.025, -0.025, 0.0],
    ];
    let mut plant = Plant::new(
        plant_model.clone(),
        plant_model.tip_link(),
        &marker,
        damping,
        0.0,
        &traj.q0,
    )?;
    let mut data = Data::new(nominal);
    let steps = (duration / dt).round() as usize + 1;
    let limits: Vec<f64> = plant_model
        .joint_limits()
        .iter()
        .map(|l| {
            if l.effort.is_finite() && l.effort > 0.0 {
                l.effort
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let mut log = JointLog {
        dof: n,
        t: Vec::with_capacity(steps),
        q: Vec::with_capacity(steps * n),
        dq: Vec::with_capacity(steps * n),
        tau: Vec::with_capacity(steps * n),
    };
    let (mut qd, mut dqd, mut ddqd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut v, mut tau) = (vec![0.0; n], vec![0.0; n]);
    for k in 0..steps {
        let t = k as f64 * dt;
        traj.eval(t, &mut qd, &mut dqd, &mut ddqd);
        computed_torque(
            nominal,
            &mut data,
            gains,
            plant.q(),
            plant.dq(),
            &qd,
            &dqd,
            &ddqd,
            &mut v,
            &mut tau,
        )?;
        for (t, l) in tau.iter_mut().zip(&limits) {
            *t = t.clamp(-l, *l);
        }
        log.t.push(t);
        log.q.extend_from_slice(plant.q());
        log.dq.extend_from_slice(plant.dq());
        log.tau.extend_from_slice(&tau);
        plant.step(&tau, dt)?;
    }
    Ok(log)
}

/// Adds Gaussian measurement noise to the logged torques: joint j gets standard deviation
/// `relative · rms_j(τ)`. Returns the standard deviations used.
pub fn add_torque_noise(log: &mut JointLog, relative: f64, seed: u64) -> Result<Vec<f64>> {
    let n = log.dof;
    log.validate()?;
    if !(relative.is_finite() && relative >= 0.0) {
        return Err(UvsError::Domain {
            arg: "relative",
            reason: "must be finite and non-negative",
        });
    }
    let rows = log.rows() as f64;
    let sd: Vec<f64> = (0..n)
        .map(|j| {
            relative
                * (log
                    .tau
                    .iter()
                    .skip(j)
                    .step_by(n)
                    .map(|v| v * v)
                    .sum::<f64>()
                    / rows)
                    .sqrt()
        })
        .collect();
    let mut rng = Rng::new(seed);
    for (i, t) in log.tau.iter_mut().enumerate() {
        *t += sd[i % n] * rng.normal();
    }
    Ok(sd)
}

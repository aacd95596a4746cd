//! The identification model `τ = Y(q, q̇, q̇, q̈) π + F(q̇) f` and its base parameters.
//!
//! The "standard" parameter vector of identification stacks the 10 inertial parameters of every
//! moving body (the order of [`crate::dynamics::inertial`]) and then, per the chosen [`Friction`],
//! one viscous coefficient `f_v,j` (torque `f_v,j q̇_j`) and one Coulomb coefficient `f_c,j`
//! (torque `f_c,j sign(q̇_j)`) per joint.
//!
//! Not every standard parameter shows in the torques: body 0 turns about one fixed axis, so only
//! its inertia about that axis matters; parameters of consecutive bodies enter only in
//! combinations. The *base parameters* are a minimal set of such combinations,
//! `β = π_I + B π_D` ([`BaseParameters`]), found numerically (Gautier 1990) by QR with column
//! pivoting of the regressor stacked at random states, `W P = Q [R₁₁ R₁₂; 0 0]`: the first r
//! pivoted columns `I` are independent, the others `D` are combinations of them,
//! `W_D = W_I R₁₁⁻¹ R₁₂`, hence `W π = W_I (π_I + R₁₁⁻¹ R₁₂ π_D)` and `B = R₁₁⁻¹ R₁₂`.

use faer::Mat;

use crate::dynamics::{self, Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::sim::camera::Rng;

/// Friction terms appended to the rigid-body regressor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Friction {
    /// Rigid-body parameters only.
    None,
    /// Plus one viscous coefficient per joint (`τ_f = f_v q̇`).
    Viscous,
    /// Plus viscous and Coulomb (`τ_f = f_v q̇ + f_c sign(q̇)`) coefficients per joint.
    ViscousCoulomb,
}

impl Friction {
    /// Number of friction parameters for `n` joints.
    pub fn count(self, n: usize) -> usize {
        match self {
            Friction::None => 0,
            Friction::Viscous => n,
            Friction::ViscousCoulomb => 2 * n,
        }
    }

    /// Parses `"none"`, `"viscous"` or `"viscous+coulomb"`.
    pub fn parse(s: &str) -> Result<Friction> {
        match s {
            "none" => Ok(Friction::None),
            "viscous" => Ok(Friction::Viscous),
            "viscous+coulomb" | "coulomb" => Ok(Friction::ViscousCoulomb),
            _ => Err(UvsError::Domain {
                arg: "friction",
                reason: "expected \"none\", \"viscous\" or \"viscous+coulomb\"",
            }),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Friction::None => "none",
            Friction::Viscous => "viscous",
            Friction::ViscousCoulomb => "viscous+coulomb",
        }
    }
}

/// Names of the 10 inertial parameters of one body, in the order of [`crate::dynamics::inertial`].
pub const INERTIAL_NAMES: [&str; 10] = [
    "m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz",
];

/// Names of the standard parameters: `"<name>_<body>"` and `"fv_<joint>"`, `"fc_<joint>"`.
pub fn standard_names(n: usize, friction: Friction) -> Vec<String> {
    let mut out = Vec::with_capacity(10 * n + friction.count(n));
    for b in 0..n {
        for p in INERTIAL_NAMES {
            out.push(format!("{p}_{b}"));
        }
    }
    if friction != Friction::None {
        out.extend((0..n).map(|j| format!("fv_{j}")));
    }
    if friction == Friction::ViscousCoulomb {
        out.extend((0..n).map(|j| format!("fc_{j}")));
    }
    out
}

/// The identification regressor at one sample: `[Y(q, q̇, q̇, q̈) | diag(q̇) | diag(sign q̇)]`
/// (n rows × (10n + friction) columns, row-major into `out`), so that
/// `out · [π; f] = M(q) q̈ + C(q, q̇) q̇ + g(q) + f_v∘q̇ + f_c∘sign(q̇)` (the Slotine–Li regressor
/// of [`dynamics::regressor`] with `q̇_r = q̇`, `q̈_r = q̈`).
#[allow(clippy::too_many_arguments)]
pub fn identification_regressor(
    model: &Model,
    data: &mut Data,
    friction: Friction,
    q: &[f64],
    dq: &[f64],
    ddq: &[f64],
    y_buf: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let n = model.dof();
    let p_in = 10 * n;
    let p = p_in + friction.count(n);
    check_len("out", n * p, out.len())?;
    dynamics::regressor(model, data, q, dq, dq, ddq, y_buf)?;
    out.fill(0.0);
    for i in 0..n {
        out[i * p..i * p + p_in].copy_from_slice(&y_buf[i * p_in..(i + 1) * p_in]);
        if friction != Friction::None {
            out[i * p + p_in + i] = dq[i];
        }
        if friction == Friction::ViscousCoulomb {
            out[i * p + p_in + n + i] = if dq[i] > 0.0 {
                1.0
            } else if dq[i] < 0.0 {
                -1.0
            } else {
                0.0
            };
        }
    }
    Ok(())
}

/// The base parameters `β = π_I + B π_D` of a model (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameters {
    /// Degrees of freedom of the model.
    pub dof: usize,
    pub friction: Friction,
    /// Number of standard parameters p (10 per body plus friction).
    pub n_standard: usize,
    /// The standard parameter each base parameter starts from (`I`, increasing).
    pub independent: Vec<usize>,
    /// The standard parameters that only appear through the others (`D`, increasing).
    pub dependent: Vec<usize>,
    /// `B`, r × |D| row-major: `β_i = π_{I_i} + Σ_k B_ik π_{D_k}`.
    pub combination: Vec<f64>,
}

impl BaseParameters {
    /// Number of base parameters r.
    pub fn rank(&self) -> usize {
        self.independent.len()
    }

    /// Base parameters `β = π_I + B π_D` of a standard parameter vector (length
    /// [`BaseParameters::n_standard`]).
    pub fn project(&self, pi: &[f64]) -> Result<Vec<f64>> {
        check_len("params", self.n_standard, pi.len())?;
        check_finite("params", pi)?;
        let nd = self.dependent.len();
        Ok(self
            .independent
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                pi[c]
                    + self
                        .dependent
                        .iter()
                        .enumerate()
                        .map(|(k, &d)| self.combination[i * nd + k] * pi[d])
                        .sum::<f64>()
            })
            .collect())
    }

    /// The r × p matrix `K` with `β = K π` (row-major).
    pub fn projection_matrix(&self) -> Vec<f64> {
        let p = self.n_standard;
        let nd = self.dependent.len();
        let mut k = vec![0.0; self.rank() * p];
        for (i, &c) in self.independent.iter().enumerate() {
            k[i * p + c] = 1.0;
            for (kk, &d) in self.dependent.iter().enumerate() {
                k[i * p + d] = self.combination[i * nd + kk];
            }
        }
        k
    }

    /// Human-readable names: the leading standard parameter and its combination, e.g.
    /// `"Izz_0 + 0.0144*m_1 + ..."` (coefficients below 1e-10 omitted).
    pub fn names(&self) -> Vec<String> {
        let std = standard_names(self.dof, self.friction);
        let nd = self.dependent.len();
        self.independent
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let mut s = std[c].clone();
                for (k, &d) in self.dependent.iter().enumerate() {
                    let b = self.combination[i * nd + k];
                    if b.abs() > 1e-10 {
                        let sign = if b < 0.0 { '-' } else { '+' };
                        s.push_str(&format!(" {sign} {:.6}*{}", b.abs(), std[d]));
                    }
                }
                s
            })
            .collect()
    }

    /// Copies the columns `I` of identification-regressor rows (`rows × p`, row-major) into
    /// `out` (`rows × r`): the base regressor `Y_b` with `Y_b β = Y π`.
    pub fn select_columns(&self, rows: &[f64], out: &mut [f64]) -> Result<()> {
        let p = self.n_standard;
        let r = self.rank();
        let m = rows.len().checked_div(p).unwrap_or(0);
        check_len("rows", m * p, rows.len())?;
        check_len("out", m * r, out.len())?;
        for i in 0..m {
            for (k, &c) in self.independent.iter().enumerate() {
                out[i * r + k] = rows[i * p + c];
            }
        }
        Ok(())
    }
}

/// Relative tolerance on the diagonal of R below which a pivoted column is taken as a
/// combination of the previous ones.
pub const RANK_TOL: f64 = 1e-9;

/// The base parameters of `model` (with `friction`) by QR with column pivoting of the
/// identification regressor stacked at `samples` random states (uniform joint angles in
/// `[−π, π]`, velocities and accelerations in `[−2, 2]`), see the module documentation. The
/// result depends on the structure of the chain only, not on any trajectory.
pub fn base_parameters(
    model: &Model,
    friction: Friction,
    samples: usize,
    seed: u64,
) -> Result<BaseParameters> {
    let n = model.dof();
    let p = 10 * n + friction.count(n);
    if samples * n < p {
        return Err(UvsError::Domain {
            arg: "samples",
            reason: "too few random samples to reveal the rank of the regressor",
        });
    }
    let mut data = Data::new(model);
    let mut rng = Rng::new(seed);
    let mut y_buf = vec![0.0; n * 10 * n];
    let mut row = vec![0.0; n * p];
    let mut w = Mat::<f64>::zeros(samples * n, p);
    let (mut q, mut dq, mut ddq) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for s in 0..samples {
        for j in 0..n {
            q[j] = std::f64::consts::PI * (2.0 * rng.uniform() - 1.0);
            dq[j] = 2.0 * (2.0 * rng.uniform() - 1.0);
            ddq[j] = 2.0 * (2.0 * rng.uniform() - 1.0);
        }
        identification_regressor(
            model, &mut data, friction, &q, &dq, &ddq, &mut y_buf, &mut row,
        )?;
        for i in 0..n {
            for c in 0..p {
                w[(s * n + i, c)] = row[i * p + c];
            }
        }
    }
    let qr = w.col_piv_qr();
    let r_mat = qr.R();
    let perm = qr.P();
    let fwd = perm.arrays().0;
    let r00 = r_mat[(0, 0)].abs();
    if !(r00.is_finite() && r00 > 0.0) {
        return Err(UvsError::Singular {
            what: "identification regressor is zero",
        });
    }
    let mut rank = 0;
    while rank < p.min(samples * n) && r_mat[(rank, rank)].abs() > RANK_TOL * r00 {
        rank += 1;
    }
    // B = R11⁻¹ R12 by back substitution (R11 upper triangular, rank × rank).
    let nd = p - rank;
    let mut b = vec![0.0; rank * nd];
    for k in 0..nd {
        for i in (0..rank).rev() {
            let mut s = r_mat[(i, rank + k)];
            for j in i + 1..rank {
                s -= r_mat[(i, j)] * b[j * nd + k];
            }
            b[i * nd + k] = s / r_mat[(i, i)];
        }
    }
    // Sort I and D by standard index (β's order and B's rows and columns follow).
    let ind: Vec<usize> = fwd[..rank].to_vec();
    let dep: Vec<usize> = fwd[rank..].to_vec();
    let mut order_i: Vec<usize> = (0..rank).collect();
    order_i.sort_by_key(|&i| ind[i]);
    let mut order_d: Vec<usize> = (0..nd).collect();
    order_d.sort_by_key(|&k| dep[k]);
    let mut comb = vec![0.0; rank * nd];
    for (ii, &i) in order_i.iter().enumerate() {
        for (kk, &k) in order_d.iter().enumerate() {
            let v = b[i * nd + k];
            // Exact structural combinations come out within rounding of simple numbers.
            comb[ii * nd + kk] = if v.abs() < 1e-12 { 0.0 } else { v };
        }
    }
    Ok(BaseParameters {
        dof: n,
        friction,
        n_standard: p,
        independent: order_i.iter().map(|&i| ind[i]).collect(),
        dependent: order_d.iter().map(|&k| dep[k]).collect(),
        combination: comb,
    })
}

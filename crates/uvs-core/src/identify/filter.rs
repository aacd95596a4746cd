//! Zero-phase low-pass filtering and the acceleration estimate of identification.
//!
//! The joint accelerations of a logged trajectory are not measured: they are the symmetric
//! second difference of the (optionally low-pass filtered) positions,
//! [`second_difference`]. A symmetric stencil has zero phase, and on the Rust plant's
//! semi-implicit Euler integrator (`q̇_{k+1} = q̇_k + h q̈_k`, `q_{k+1} = q_k + h q̇_{k+1}`) it is
//! exact: `(q_{k+1} − 2q_k + q_{k−1})/h² = (q̇_{k+1} − q̇_k)/h = q̈_k`. For measured data the
//! positions, velocities and torques are all passed through the same zero-phase filter
//! ([`filtfilt`], a second-order Butterworth run forward then backward), so that the regressor
//! and the torques see the same (flat, zero-phase) pass band.

use crate::error::{Result, UvsError};

/// Coefficients `(b0, b1, b2, a1, a2)` of the second-order Butterworth low-pass with cut-off
/// `fc` at sampling rate `fs`, by the bilinear transform with pre-warping:
/// `K = tan(π fc / fs)`, `b0 = K²/(1 + √2 K + K²)`, `b1 = 2 b0`, `b2 = b0`,
/// `a1 = 2(K² − 1)/(1 + √2 K + K²)`, `a2 = (1 − √2 K + K²)/(1 + √2 K + K²)`.
pub fn butterworth2(fc: f64, fs: f64) -> Result<[f64; 5]> {
    if !(fc.is_finite() && fs.is_finite() && fc > 0.0 && fs > 0.0 && fc < 0.5 * fs) {
        return Err(UvsError::Domain {
            arg: "cutoff_hz",
            reason: "the cut-off must be positive and below the Nyquist frequency",
        });
    }
    let k = (std::f64::consts::PI * fc / fs).tan();
    let s2 = std::f64::consts::SQRT_2;
    let norm = 1.0 / (1.0 + s2 * k + k * k);
    let b0 = k * k * norm;
    Ok([
        b0,
        2.0 * b0,
        b0,
        2.0 * (k * k - 1.0) * norm,
        (1.0 - s2 * k + k * k) * norm,
    ])
}

/// One causal pass of the biquad `y_k = b0 x_k + b1 x_{k−1} + b2 x_{k−2} − a1 y_{k−1} − a2 y_{k−2}`
/// (transposed direct form II), started in the steady state of a constant input `x_0` (unit DC
/// gain: `z2 = (b2 − a2) x_0`, `z1 = (b1 − a1) x_0 + z2`).
fn biquad_pass(c: &[f64; 5], x: &mut [f64]) {
    let [b0, b1, b2, a1, a2] = *c;
    let Some(&x0) = x.first() else { return };
    let mut z2 = (b2 - a2) * x0;
    let mut z1 = (b1 - a1) * x0 + z2;
    for v in x.iter_mut() {
        let xi = *v;
        let y = b0 * xi + z1;
        z1 = b1 * xi - a1 * y + z2;
        z2 = b2 * xi - a2 * y;
        *v = y;
    }
}

/// Zero-phase filtering of one signal: odd extension by `pad` samples at both ends
/// (`x_{−k} = 2x_0 − x_k`), the biquad forward, then backward, then the padding removed — the
/// magnitude response is `|H(e^{jω})|²` and the phase is zero.
pub fn filtfilt(c: &[f64; 5], x: &[f64], pad: usize) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let pad = pad.min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    for k in (1..=pad).rev() {
        ext.push(2.0 * x[0] - x[k]);
    }
    ext.extend_from_slice(x);
    for k in 1..=pad {
        ext.push(2.0 * x[n - 1] - x[n - 1 - k]);
    }
    biquad_pass(c, &mut ext);
    ext.reverse();
    biquad_pass(c, &mut ext);
    ext.reverse();
    ext[pad..pad + n].to_vec()
}

/// Filters every column of a row-major `rows × width` array with [`filtfilt`].
pub fn filtfilt_columns(c: &[f64; 5], data: &[f64], width: usize, pad: usize) -> Vec<f64> {
    let rows = data.len().checked_div(width).unwrap_or(0);
    let mut out = vec![0.0; rows * width];
    let mut col = vec![0.0; rows];
    for j in 0..width {
        for (i, v) in col.iter_mut().enumerate() {
            *v = data[i * width + j];
        }
        let f = filtfilt(c, &col, pad);
        for (i, v) in f.iter().enumerate() {
            out[i * width + j] = *v;
        }
    }
    out
}

/// The symmetric second difference `q̈_k = (q_{k+1} − 2 q_k + q_{k−1}) / h²` of a row-major
/// `rows × width` array sampled every `h` seconds, for `k = 1 … rows − 2` (row k − 1 of the
/// result). Exact for the semi-implicit Euler integrator of [`crate::sim::plant::Plant`].
pub fn second_difference(q: &[f64], width: usize, h: f64) -> Vec<f64> {
    let rows = q.len().checked_div(width).unwrap_or(0);
    if rows < 3 {
        return Vec::new();
    }
    let inv = 1.0 / (h * h);
    let mut out = Vec::with_capacity((rows - 2) * width);
    for k in 1..rows - 1 {
        for j in 0..width {
            out.push(
                (q[(k + 1) * width + j] - 2.0 * q[k * width + j] + q[(k - 1) * width + j]) * inv,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_has_unit_dc_gain_and_half_power_at_cutoff() {
        let c = butterworth2(10.0, 1000.0).unwrap();
        let dc = (c[0] + c[1] + c[2]) / (1.0 + c[3] + c[4]);
        assert!((dc - 1.0).abs() < 1e-12);
        // |H(e^{jw})|² at the cut-off is 1/2.
        let w = 2.0 * std::f64::consts::PI * 10.0 / 1000.0;
        let z = |k: f64| (-(k * w)).cos();
        let zs = |k: f64| (-(k * w)).sin();
        let num = (
            c[0] + c[1] * z(1.0) + c[2] * z(2.0),
            c[1] * zs(1.0) + c[2] * zs(2.0),
        );
        let den = (
            1.0 + c[3] * z(1.0) + c[4] * z(2.0),
            c[3] * zs(1.0) + c[4] * zs(2.0),
        );
        let g2 = (num.0 * num.0 + num.1 * num.1) / (den.0 * den.0 + den.1 * den.1);
        assert!((g2 - 0.5).abs() < 1e-9, "{g2}");
        assert!(butterworth2(600.0, 1000.0).is_err());
        assert!(butterworth2(-1.0, 1000.0).is_err());
    }

    #[test]
    fn filtfilt_has_zero_phase_and_keeps_the_pass_band() {
        // A 1 Hz sine through a 20 Hz zero-phase filter: unchanged (no lag) to ~1e-4.
        let h = 1e-3;
        let x: Vec<f64> = (0..4000)
            .map(|k| (2.0 * std::f64::consts::PI * k as f64 * h).sin())
            .collect();
        let c = butterworth2(20.0, 1000.0).unwrap();
        let y = filtfilt(&c, &x, 300);
        let err = x[500..3500]
            .iter()
            .zip(&y[500..3500])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-4, "{err}");
        // A 200 Hz component is removed.
        let z: Vec<f64> = (0..4000)
            .map(|k| (2.0 * std::f64::consts::PI * 200.0 * k as f64 * h).sin())
            .collect();
        let yz = filtfilt(&c, &z, 300);
        assert!(yz[500..3500].iter().all(|v| v.abs() < 0.02));
    }

    #[test]
    fn second_difference_of_a_parabola_is_exact() {
        let h = 0.01;
        let q: Vec<f64> = (0..10)
            .flat_map(|k| {
                let t = k as f64 * h;
                [3.0 * t * t + t, -t * t]
            })
            .collect();
        let a = second_difference(&q, 2, h);
        assert_eq!(a.len(), 16);
        for r in a.chunks(2) {
            assert!((r[0] - 6.0).abs() < 1e-9 && (r[1] + 2.0).abs() < 1e-9);
        }
    }
}

//! Desired image trajectories of the built-in scenarios: each returns position and velocity
//! analytically at any time.

use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

/// Leite–Lizarralde translational tracking: the centroid moves in x and y and the area (depth)
/// oscillates: `p_x = c_x + A_x sin ωt`, `p_y = c_y + A_y (1 − cos ωt)`,
/// `a_v = a_0 (1 + ρ sin(ωt/2))` with `ω = 2π/T`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Translation {
    pub center: Vector2<f64>,
    pub amplitude: Vector2<f64>,
    pub area: f64,
    pub area_ratio: f64,
    pub period_s: f64,
}

impl Translation {
    /// `(p_vd, ṗ_vd)` at time `t`.
    ///
    /// One `sin_cos`, of the half angle: `sin ωt = 2 sin(ωt/2) cos(ωt/2)` and
    /// `1 − cos ωt = 2 sin²(ωt/2)` (no cancellation where `cos ωt ≈ 1`).
    pub fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let w = 2.0 * PI / self.period_s;
        let (s2, c2) = crate::sincos::sin_cos(0.5 * w * t);
        let s = 2.0 * s2 * c2;
        let one_minus_c = 2.0 * s2 * s2;
        let c = 1.0 - one_minus_c;
        let p = Vector3::new(
            self.center.x + self.amplitude.x * s,
            self.center.y + self.amplitude.y * one_minus_c,
            self.area * (1.0 + self.area_ratio * s2),
        );
        let dp = Vector3::new(
            self.amplitude.x * w * c,
            self.amplitude.y * w * s,
            self.area * self.area_ratio * 0.5 * w * c2,
        );
        (p, dp)
    }
}

/// Wang & Liu §IV: `y_d(t) = (r sin ωt + c_x, −r cos ωt + c_y)` (the paper: r = 60 px,
/// ω = 0.2 rad/s, c = (265, 190) px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vector2<f64>,
    pub radius: f64,
    pub omega: f64,
}

impl Circle {
    /// `(y_d, ẏ_d)` at time `t`.
    pub fn at(&self, t: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (s, c) = crate::sincos::sin_cos(self.omega * t);
        (
            Vector2::new(
                self.radius * s + self.center.x,
                -self.radius * c + self.center.y,
            ),
            Vector2::new(self.radius * self.omega * c, self.radius * self.omega * s),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocities_are_the_derivatives_of_the_positions() {
        let tr = Translation {
            center: Vector2::new(300.0, 200.0),
            amplitude: Vector2::new(40.0, 30.0),
            area: 2500.0,
            area_ratio: 0.2,
            period_s: 12.0,
        };
        let ci = Circle {
            center: Vector2::new(265.0, 190.0),
            radius: 60.0,
            omega: 0.2,
        };
        let h = 1e-5;
        for t in [0.0, 1.3, 7.7, 20.0] {
            let fd = (tr.at(t + h).0 - tr.at(t - h).0) / (2.0 * h);
            assert!((fd - tr.at(t).1).norm() < 1e-6);
            let fd = (ci.at(t + h).0 - ci.at(t - h).0) / (2.0 * h);
            assert!((fd - ci.at(t).1).norm() < 1e-6);
        }
        // The half-angle forms equal the doc's `c + A sin ωt`, `c + A(1 − cos ωt)`,
        // `A ω cos ωt` to rounding, over many periods.
        let w = 2.0 * PI / tr.period_s;
        for k in 0..2000 {
            let t = 0.0137 * k as f64;
            let (p, dp) = tr.at(t);
            let (s, c) = (w * t).sin_cos();
            let want_p = [300.0 + 40.0 * s, 200.0 + 30.0 * (1.0 - c)];
            let want_dp = [40.0 * w * c, 30.0 * w * s];
            for i in 0..2 {
                assert!((p[i] - want_p[i]).abs() < 1e-12 * 300.0, "t {t}: p[{i}]");
                assert!((dp[i] - want_dp[i]).abs() < 1e-13 * 40.0, "t {t}: dp[{i}]");
            }
        }
        // The paper's circle starts at (265, 130).
        assert!((ci.at(0.0).0 - Vector2::new(265.0, 130.0)).norm() < 1e-12);
    }
}

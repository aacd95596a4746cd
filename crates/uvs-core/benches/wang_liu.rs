//! Criterion benchmark of one full Wang & Liu kinematic step (eqs. (5)–(34): Q̂, damped
//! pseudo-inverse, q̇_r, q̈_r, s_q, potential, image torque, adaptive rate and θ̂ update) plus
//! the image-velocity estimate, for n = 4 joints and k = 1 and k = 4 points.
//! Run with `cargo bench -p uvs-core --bench wang_liu`.
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix3x4, Vector2, Vector3};
use std::hint::black_box;
use uvs_core::wang_liu::*;

type Setup = (
    WangLiu,
    Vec<Vector3<f64>>,
    Vec<PointJacobian>,
    Vec<Vector2<f64>>,
);

fn setup(k: usize, n: usize) -> Setup {
    let m = Matrix3x4::new(
        1806.0, 282.0, 0.0, 1000.0, 0.0, 249.0, -1812.0, 1300.0, 0.0, 1.0, 0.0, 0.8,
    );
    let th = theta_from_m(&normalize_m(&m, 1.0).unwrap());
    let x: Vec<_> = (0..k)
        .map(|i| {
            Vector3::new(
                0.05 * i as f64,
                0.5 + 0.03 * i as f64,
                0.5 - 0.02 * i as f64,
            )
        })
        .collect();
    let jac: Vec<_> = (0..k)
        .map(|i| {
            PointJacobian::from_fn(|r, c| {
                if c < n {
                    (((r + 1) * (c + 2) * (i + 3)) as f64 * 0.731).sin()
                } else {
                    0.0
                }
            })
        })
        .collect();
    let y: Vec<_> = x.iter().map(|xi| project(&th, 1.0, xi).unwrap()).collect();
    let theta0 = th * 1.1;
    let model = WangLiuModel {
        dims: Dims::new(k, n).unwrap(),
        m34: 1.0,
        gains: WangLiuGains {
            lambda: 2.0,
            k1: JointVector::repeat(10.0),
            k2: 1e-3,
            k3: 1e-3,
            gamma: Theta::repeat(1e3),
            b1: Vector2::new(1e-4, 1e-4),
            b2: Theta::repeat(1e-6),
        },
        potential: PotentialParams::relative_to(potential::singularity_measure(&theta0), 0.5)
            .unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.005,
        law: AdaptiveLaw::Implementable,
    };
    (WangLiu::new(model, theta0).unwrap(), x, jac, y)
}

fn bench_step(c: &mut Criterion) {
    for &k in &[1usize, 4] {
        let n = 4;
        let (mut ctl, x, jac, y) = setup(k, n);
        let mut est = ImageVelocityEstimator::new(AlphaBetaConfig::default(), k).unwrap();
        for s in 0..4 {
            est.update(s as f64 * 0.008, &y).unwrap();
        }
        let qdot = vec![0.1; n];
        let y_d: Vec<_> = y.iter().map(|v| v + Vector2::new(5.0, -3.0)).collect();
        let yd_dot = vec![Vector2::new(1.0, -1.0); k];
        let mut ye = vec![Vector2::zeros(); k];
        let mut ve = vec![Vector2::zeros(); k];
        let fphi = vec![0.2; n];
        let mut tau = vec![0.0; n];
        let theta0 = *ctl.theta_hat();
        c.bench_function(&format!("wang_liu_step_k{k}_n{n}"), |b| {
            b.iter(|| {
                est.estimate(0.03, &mut ye, &mut ve).unwrap();
                let inp = StepInput {
                    x: &x,
                    jacobians: &jac,
                    y: &ye,
                    y_dot: &ve,
                    qdot: &qdot,
                    y_d: &y_d,
                    yd_dot: &yd_dot,
                    qdot_null: None,
                };
                ctl.step(black_box(&inp), 1e-3).unwrap();
                ctl.torque(&fphi, &mut tau).unwrap();
                ctl.set_theta_hat(theta0).unwrap();
                black_box(tau[0])
            })
        });
    }
}

criterion_group!(wang_liu, bench_step);
criterion_main!(wang_liu);

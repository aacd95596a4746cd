//! Proves that the Wang & Liu hot path allocates nothing after construction: a counting global
//! allocator wraps the system allocator and every kernel / controller step is run many times
//! between two readings of the counter.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Vector2, Vector3};
use uvs_core::wang_liu::*;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}

/// A camera looking along +y at points around (0, 0.5, 0.5), m34 = 1.
fn theta_true() -> Theta {
    let m = nalgebra::Matrix3x4::new(
        1806.0,
        282.0,
        0.0,
        1806.0 * 0.05 + 282.0 * 0.8,
        0.0,
        249.0,
        -1812.0,
        1812.0 * 0.6 + 249.0 * 0.8,
        0.0,
        1.0,
        0.0,
        0.8,
    );
    theta_from_m(&normalize_m(&m, 1.0).unwrap())
}

fn scene(k: usize, n: usize, t: f64) -> (Vec<Vector3<f64>>, Vec<PointJacobian>, Vec<Vector2<f64>>) {
    let th = theta_true();
    let x: Vec<_> = (0..k)
        .map(|i| {
            Vector3::new(
                0.05 * i as f64 + 0.01 * t.sin(),
                0.5 + 0.03 * i as f64,
                0.5 - 0.02 * i as f64,
            )
        })
        .collect();
    let jac: Vec<_> = (0..k)
        .map(|i| {
            PointJacobian::from_fn(|r, c| {
                if c < n {
                    (((r + 1) * (c + 2) * (i + 3)) as f64 * 0.731 + 0.1 * t).sin()
                } else {
                    0.0
                }
            })
        })
        .collect();
    let y: Vec<_> = x.iter().map(|xi| project(&th, 1.0, xi).unwrap()).collect();
    (x, jac, y)
}

#[test]
fn controller_step_and_kernels_allocate_nothing() {
    // The counter does count (so the zero below means something).
    let b = allocations();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > b);
    drop(probe);
    for &(k, n) in &[(1usize, 4usize), (4, 4), (8, 7), (2, 7), (3, 1)] {
        let dims = Dims::new(k, n).unwrap();
        let th = theta_true();
        let theta0 = th * 1.1;
        let model = WangLiuModel {
            dims,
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
            potential: PotentialParams::relative_to(
                10.0 * potential::singularity_measure(&theta0),
                0.5,
            )
            .unwrap(),
            pinv: PinvConfig::default(),
            qddot_r_tau: 0.005,
            law: AdaptiveLaw::Implementable,
        };
        let mut ctl = WangLiu::new(model, theta0).unwrap();
        // The robust law (projection, dead zone, velocity-prediction term) and the gated trackers.
        let mut ctl_r = WangLiu::new(
            WangLiuModel {
                law: AdaptiveLaw::Robust,
                pinv: PinvConfig {
                    singular_tol: 0.0,
                    ..PinvConfig::default()
                },
                ..model
            },
            theta0,
        )
        .unwrap();
        ctl_r
            .set_robust(RobustParams {
                b3: 1e-4,
                ..RobustParams::default()
            })
            .unwrap();
        let gate = InnovationGate {
            px: 15.0,
            sigmas: 6.0,
            max_rejects: 12,
        };
        let mut est_g = ImageVelocityEstimator::new(AlphaBetaConfig::default(), k).unwrap();
        let mut est = ImageVelocityEstimator::new(AlphaBetaConfig::default(), k).unwrap();
        // Precompute inputs for many periods (allocation allowed here).
        let frames: Vec<_> = (0..50).map(|s| scene(k, n, s as f64 * 0.01)).collect();
        let qdot: Vec<f64> = (0..n).map(|j| 0.1 * j as f64).collect();
        let y_d: Vec<_> = (0..k)
            .map(|i| Vector2::new(300.0 + i as f64, 200.0))
            .collect();
        let yd_dot = vec![Vector2::new(1.0, -1.0); k];
        let mut y_est = vec![Vector2::zeros(); k];
        let mut v_est = vec![Vector2::zeros(); k];
        let mut tau = vec![0.0; n];
        let fphi = vec![0.5; n];
        let mut phi_rate = vec![0.0; 6];
        let f = vec![0.1; n * 6];
        let k4 = vec![2.0; 6];
        let pp = model.potential;
        let mut q = QMatrix::zeros();
        let mut pinv = Pinv::new();
        let mut g = StackedRegressor::zeros();

        let before = allocations();
        let mut checksum = 0.0;
        for (s, (x, jac, y)) in frames.iter().enumerate() {
            let t = s as f64 * 0.01;
            est.update(t, y).unwrap();
            est.estimate(t + 0.004, &mut y_est, &mut v_est).unwrap();
            let inp = StepInput {
                x,
                jacobians: jac,
                y: &y_est,
                y_dot: &v_est,
                qdot: &qdot,
                y_d: &y_d,
                yd_dot: &yd_dot,
                qdot_null: None,
            };
            ctl.step(&inp, 1e-3).unwrap();
            est_g.update_gated(t, y, &gate).unwrap();
            ctl_r.set_noise_level(est_g.noise_level());
            ctl_r.set_adaptation_velocity(&v_est);
            ctl_r.step(&inp, 1e-3).unwrap();
            checksum += ctl_r.theta_hat()[0] + ctl_r.image_torque()[0];
            ctl.torque(&fphi, &mut tau).unwrap();
            dynamics_parameter_rate(&f, n, ctl.s_q(), &k4, &mut phi_rate).unwrap();
            // the individual kernels
            combined_matrix_q(&th, 1.0, y, jac, dims, &mut q).unwrap();
            pinv.factor(&q, dims, &PinvConfig::default()).unwrap();
            let qp = pinv.matrix(&q);
            let pi = pinv.projector(&q);
            let mut qd = JointVector::zeros();
            qd.as_mut_slice()[..n].copy_from_slice(&qdot);
            stacked_bracket_regressor(x, jac, y, &v_est, &qd, dims, &mut g).unwrap();
            let yreg = regressor_y(&g, &pi, 1e-3, dims);
            let l = regressor_l(&q, 1e-3, x, &v_est, dims).unwrap();
            let w = regressor_w(&x[0], &y[0]);
            let e = projection_error(&theta0, 1.0, &x[0], &y[0]);
            let gu = potential::potential_gradient(&pp, &theta0);
            let v = lyapunov_v(&[], &[], &(theta0 - th), &model.gains.gamma, &[], &[]).unwrap();
            // error paths allocate nothing either
            let bad = StepInput {
                qdot: &qdot[..n - 1],
                ..inp
            };
            assert!(ctl.step(&bad, 1e-3).is_err());
            checksum += tau[0]
                + phi_rate[0]
                + qp[(0, 0)]
                + yreg[(0, 0)]
                + l[(0, 8)]
                + w[(0, 0)]
                + e[0]
                + gu[0]
                + v;
        }
        let after = allocations();
        assert!(checksum.is_finite());
        assert_eq!(
            after - before,
            0,
            "k={k} n={n}: {} allocations in 50 periods",
            after - before
        );
    }
}

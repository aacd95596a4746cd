//! Criterion benchmarks of the rigid-body dynamics on the Gen3 URDF, 7-DoF and the 4-DoF reduced
//! arm (joints 3, 5, 7 locked). Run with `cargo bench -p uvs-core --bench dynamics`.
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use uvs_core::dynamics::{
    coriolis_matrix, forward_dynamics, gravity, mass_matrix, regressor, regressor_transpose_mul,
    rnea, slotine_li, Data, Model, SlotineLiKernel,
};

const GEN3: &str = include_str!("../../../python/uvs/robots/data/gen3.urdf");

fn bench_model(c: &mut Criterion, label: &str, model: &Model) {
    let n = model.dof();
    let mut data = Data::new(model);
    let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.2 * i as f64).collect();
    let dq: Vec<f64> = (0..n).map(|i| -0.5 + 0.15 * i as f64).collect();
    let dq_r: Vec<f64> = (0..n).map(|i| 0.2 - 0.1 * i as f64).collect();
    let ddq_r: Vec<f64> = (0..n).map(|i| 0.7 - 0.2 * i as f64).collect();
    let params = model.parameters().to_vec();
    let (mut tau, mut m, mut y, mut yt) = (
        vec![0.0; n],
        vec![0.0; n * n],
        vec![0.0; n * 10 * n],
        vec![0.0; 10 * n],
    );

    c.bench_function(&format!("{label}/rnea"), |b| {
        b.iter(|| rnea(model, &mut data, black_box(&q), &dq, &ddq_r, &mut tau))
    });
    c.bench_function(&format!("{label}/mass_matrix"), |b| {
        b.iter(|| mass_matrix(model, &mut data, black_box(&q), &mut m))
    });
    c.bench_function(&format!("{label}/coriolis_matrix"), |b| {
        b.iter(|| coriolis_matrix(model, &mut data, black_box(&q), &dq, &mut m))
    });
    c.bench_function(&format!("{label}/gravity"), |b| {
        b.iter(|| gravity(model, &mut data, black_box(&q), &mut tau))
    });
    c.bench_function(&format!("{label}/regressor"), |b| {
        b.iter(|| regressor(model, &mut data, black_box(&q), &dq, &dq_r, &ddq_r, &mut y))
    });
    c.bench_function(&format!("{label}/regressor_transpose_mul"), |b| {
        b.iter(|| {
            regressor_transpose_mul(
                model,
                &mut data,
                black_box(&q),
                &dq,
                &dq_r,
                &ddq_r,
                &dq,
                &mut yt,
            )
        })
    });
    c.bench_function(&format!("{label}/slotine_li"), |b| {
        b.iter(|| {
            slotine_li(
                model,
                &mut data,
                black_box(&q),
                &dq,
                &dq_r,
                &ddq_r,
                Some(&params),
                &mut tau,
            )
        })
    });
    c.bench_function(&format!("{label}/forward_dynamics"), |b| {
        b.iter(|| forward_dynamics(model, &mut data, black_box(&q), &dq, &ddq_r, &mut tau))
    });
}

fn benches(c: &mut Criterion) {
    let full =
        Model::from_urdf_str(GEN3, "base_link", "target_link", None, &[]).expect("gen3 urdf");
    let reduced = Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_1", "joint_2", "joint_4", "joint_6"]),
        &[("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)],
    )
    .expect("gen3 reduced");
    bench_model(c, "gen3_7dof", &full);
    bench_model(c, "gen3_4dof", &reduced);
    bench_kernel::<4>(c, "gen3_4dof", &reduced);
    bench_kernel::<7>(c, "gen3_7dof", &full);
}

/// The fixed-size Slotine–Li kernel (τ = Yπ and Yᵀσ in one call, σ = q̇ − q̇_r as the laws
/// form it), as the Leite and the point-feature laws call it each period.
fn bench_kernel<const N: usize>(c: &mut Criterion, label: &str, model: &Model) {
    let kernel = SlotineLiKernel::<N>::new(model, &[1.0; N]).expect("kernel");
    let q: [f64; N] = std::array::from_fn(|i| 0.3 + 0.2 * i as f64);
    let dq: [f64; N] = std::array::from_fn(|i| -0.5 + 0.15 * i as f64);
    let dq_r: [f64; N] = std::array::from_fn(|i| 0.2 - 0.1 * i as f64);
    let ddq_r: [f64; N] = std::array::from_fn(|i| 0.7 - 0.2 * i as f64);
    let sigma: [f64; N] = std::array::from_fn(|i| dq[i] - dq_r[i]);
    let params = model.parameters().to_vec();
    let (mut tau, mut grad) = ([0.0; N], vec![0.0; 10 * N]);
    c.bench_function(&format!("{label}/slotine_li_kernel"), |b| {
        b.iter(|| {
            kernel
                .torque_and_gradient(
                    black_box(&q),
                    &dq,
                    &dq_r,
                    &ddq_r,
                    &params,
                    &sigma,
                    &mut tau,
                    &mut grad,
                )
                .expect("kernel")
        })
    });
}

criterion_group! {
    name = dynamics;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = benches
}
criterion_main!(dynamics);

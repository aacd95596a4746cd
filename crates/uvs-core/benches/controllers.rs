//! Criterion benchmarks of one control period of every controller on the 4-DoF reduced Gen3
//! (URDF dynamics), and of the Rust plant's step. Run with
//! `cargo bench -p uvs-core --bench controllers`.
//!
//! Each controller replays a recorded closed loop of its built-in scenario (the exact inputs the
//! runner gives it: joint state, delivered camera frames, desired features), so the time is that
//! of real steps, not of one repeated input. Three input streams per controller:
//! * `camera_rate` — the scenario's camera (60 or 120 fps, 10 ms latency): most periods bring no
//!   new frame;
//! * `sample_every_step` — a fresh frame at every period (the worst case of the vision path);
//! * `target_lost` — the target seen for 0.2 s, then never again (the blind path after 0.1 s).
//!
//! `scenario_controller/*` times `ScenarioController::step` (what the Python binding calls:
//! desired trajectory + frame conversion + controller); `plant/step` the forward-dynamics step;
//! `breakdown/*` two pieces of the Wang–Liu k = 4 step.
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector3, Vector4};
use std::hint::black_box;
use std::time::{Duration, Instant};
use uvs_core::control::{ModelRegressor, SlotineLiRegressor};
use uvs_core::dynamics::{link_pose, point_jacobian, Data};
use uvs_core::sim::runner::ScenarioController;

#[path = "../tests/support/gen3_loop.rs"]
mod support;
use support::{step_ctl, Input, Kind, Setup};

const RECORD: usize = 2000;

/// Times `iters` steps of `step`, cycling through `rec` and rebuilding the stepped object
/// (untimed) with `fresh` whenever the recording wraps; step 0 is the untimed warm-up.
fn replay<T>(
    iters: u64,
    rec: &[Input],
    mut fresh: impl FnMut() -> T,
    mut step: impl FnMut(&mut T, &Input),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut done = 0u64;
    let mut obj = fresh();
    step(&mut obj, &rec[0]);
    let mut i = 1usize;
    while done < iters {
        let n = ((iters - done) as usize).min(rec.len() - i);
        let start = Instant::now();
        for inp in &rec[i..i + n] {
            step(&mut obj, black_box(inp));
        }
        total += start.elapsed();
        done += n as u64;
        i += n;
        if i == rec.len() {
            obj = fresh();
            step(&mut obj, &rec[0]);
            i = 1;
        }
    }
    total
}

fn controllers(c: &mut Criterion) {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        let dt = setup.scenario.dt;
        let streams = [
            ("camera_rate", setup.record(RECORD, None, false)),
            ("sample_every_step", setup.record(RECORD, None, true)),
            ("target_lost", setup.record(RECORD, Some(0.2), false)),
        ];
        for (label, rec) in &streams {
            c.bench_function(&format!("{}/{label}", kind.label()), |b| {
                b.iter_custom(|iters| {
                    replay(
                        iters,
                        rec,
                        || setup.controller(),
                        |ctl, inp| {
                            let tau = step_ctl(ctl, inp, dt).expect("replayed step");
                            black_box(tau);
                        },
                    )
                })
            });
        }
        let rec = &streams[0].1;
        c.bench_function(
            &format!("scenario_controller/{}/camera_rate", kind.label()),
            |b| {
                b.iter_custom(|iters| {
                    replay(
                        iters,
                        rec,
                        || {
                            ScenarioController::new(&setup.scenario, support::GEN3_URDF)
                                .expect("scenario controller")
                        },
                        |sc, inp| {
                            let f = inp.sample.map(|s| (s.t, s.corners));
                            let tau = sc
                                .step(
                                    inp.t,
                                    dt,
                                    inp.q.as_slice(),
                                    inp.dq.as_slice(),
                                    f.as_ref().map(|(t, c)| (*t, c)),
                                )
                                .expect("replayed step");
                            black_box(tau.len());
                        },
                    )
                })
            },
        );
    }
}

fn plant(c: &mut Criterion) {
    let setup = Setup::new(Kind::Leite);
    let rec = setup.record(RECORD, None, false);
    let dt = setup.scenario.dt;
    c.bench_function("plant/step", |b| {
        b.iter_custom(|iters| {
            replay(
                iters,
                &rec,
                || setup.plant(),
                |p, inp| {
                    p.step(black_box(inp.tau.as_slice()), dt)
                        .expect("plant step");
                },
            )
        })
    });
    // What the runner computes for the camera every period.
    c.bench_function("plant/marker_corners", |b| {
        let mut p = setup.plant();
        b.iter(|| black_box(p.marker_corners().expect("corners")))
    });
}

/// Pieces of the Wang–Liu k = 4 step on its recorded states: the forward kinematics and point
/// Jacobians of the four feature points (one `link_pose` + four `point_jacobian`, each of which
/// recomputes the kinematics), and the regressor products `F φ̂`, `Fᵀ s_q`.
fn breakdown(c: &mut Criterion) {
    let setup = Setup::new(Kind::WangLiu4);
    let rec = setup.record(RECORD, None, false);
    let model = &setup.model;
    let link = model.link_index("target_link").expect("link");
    let mut data = Data::new(model);
    let (pts, _) = setup.scenario.robot.marker_corners_local();
    let mut jac = [0.0; 12];
    let mut i = 0usize;
    c.bench_function("breakdown/link_pose_and_4_point_jacobians", |b| {
        b.iter(|| {
            i = (i + 1) % rec.len();
            let q = black_box(rec[i].q);
            let pose = link_pose(model, &mut data, q.as_slice(), link).expect("pose");
            for p in &pts {
                black_box(pose.apply_point(&Vector3::from(*p)));
                point_jacobian(model, &mut data, q.as_slice(), link, p, &mut jac).expect("jac");
                black_box(&jac);
            }
        })
    });
    let mut reg = ModelRegressor::new(model.clone(), Vector4::repeat(1.0)).expect("regressor");
    let params = model.parameters().to_vec();
    let mut grad = vec![0.0; params.len()];
    let mut tau = Vector4::zeros();
    c.bench_function("breakdown/slotine_li_and_regressor_transpose_mul", |b| {
        b.iter(|| {
            i = (i + 1) % rec.len();
            let inp = black_box(&rec[i]);
            let r = inp.dq * 0.5;
            reg.torque_and_gradient(
                &inp.q, &inp.dq, &r, &inp.dq, &params, &inp.dq, &mut tau, &mut grad,
            )
            .expect("regressor");
            black_box(&tau);
        })
    });
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500))
}

criterion_group! {
    name = benches;
    config = config();
    targets = controllers, plant, breakdown
}
criterion_main!(benches);

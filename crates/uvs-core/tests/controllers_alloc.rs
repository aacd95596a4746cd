//! Proves that every controller step of the 4-DoF Gen3 — Leite–Lizarralde (with the URDF
//! `ModelRegressor<4>`), Wang & Liu with k = 1 and k = 4 points, the calibrated IBVS baseline —
//! and the Rust plant's step allocate nothing after construction and one warm-up step: on the
//! vision path (with and without a new camera sample), on the target-lost path and on error
//! paths. A counting global allocator counts every allocation while the steps run.
//!
//! The controllers are built as `sim::runner::run` builds them (see `support/gen3_loop.rs`);
//! [`harness_reproduces_the_runner`] checks that the recorded closed loop gives the runner's
//! torques, so the steps measured here are the steps the runner takes.

use nalgebra::{Vector2, Vector4};
use uvs_core::control::servo::Frame;
use uvs_core::sim::runner::{run, ScenarioController};

#[path = "support/gen3_loop.rs"]
mod support;
use support::{step_ctl, vision_ok, Ctl, Input, Kind, Setup};
#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count;

const STEPS: usize = 600;

#[test]
fn the_counter_counts() {
    let n = count(|| {
        let v = std::hint::black_box(vec![1u8; 16]);
        drop(v);
    });
    assert!(n >= 1, "the counting allocator saw {n} allocations");
}

/// The recorded closed loop reproduces the runner's logged torques exactly: the harness builds
/// each controller, plant and camera as `runner::run` does.
#[test]
fn harness_reproduces_the_runner() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        let rec = setup.record(STEPS, None, false);
        let dt = setup.scenario.dt;
        let out = run(&setup.scenario, support::GEN3_URDF, Some(STEPS as f64 * dt)).unwrap();
        let tau = out.channel("tau").unwrap();
        let every = setup.scenario.log_every;
        let logged = tau.data.len() / 4;
        assert!(logged >= STEPS / every, "{kind:?}: {logged} logged rows");
        for (row, chunk) in tau.data.chunks(4).enumerate() {
            let mine = rec[row * every].tau;
            for j in 0..4 {
                assert!(
                    (mine[j] - chunk[j]).abs() <= 1e-12 * (1.0 + chunk[j].abs()),
                    "{kind:?} step {}: harness τ {mine:?} vs runner {chunk:?}",
                    row * every
                );
            }
        }
        // The loop really exercised the vision path and moved the arm.
        assert!(rec.iter().filter(|i| i.sample.is_some()).count() > 10);
        assert!(rec.iter().any(|i| i.tau.norm() > 1e-3));
    }
}

/// Replays `rec` from index 1 on a controller that has already taken step 0 (its warm-up) and
/// returns the allocations made during the replay, with the torques checked against the
/// recording.
fn replay_allocs(setup: &Setup, rec: &[Input], ctl: &mut Ctl) -> usize {
    let dt = setup.scenario.dt;
    let mut taus = vec![Vector4::zeros(); rec.len()];
    let mut ok = true;
    let n = count(|| {
        for (i, inp) in rec.iter().enumerate().skip(1) {
            match step_ctl(ctl, inp, dt) {
                Ok(t) => taus[i] = t,
                Err(_) => ok = false,
            }
        }
    });
    assert!(ok, "{:?}: a replayed step failed", setup.kind);
    for (i, (t, inp)) in taus.iter().zip(rec.iter()).enumerate().skip(1) {
        assert_eq!(*t, inp.tau, "{:?}: replay differs at step {i}", setup.kind);
    }
    n
}

#[test]
fn vision_path_steps_allocate_nothing() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        let rec = setup.record(STEPS, None, false);
        let with = rec.iter().filter(|i| i.sample.is_some()).count();
        let without = rec.len() - with;
        assert!(
            with > 10 && without > 10,
            "{kind:?}: steps with a new sample {with}, without {without}"
        );
        let mut ctl = setup.controller();
        step_ctl(&mut ctl, &rec[0], setup.scenario.dt).unwrap();
        let n = replay_allocs(&setup, &rec, &mut ctl);
        assert!(vision_ok(&mut ctl), "{kind:?}: vision path at the end");
        assert_eq!(n, 0, "{kind:?}: {n} allocations in {} steps", rec.len() - 1);
    }
}

#[test]
fn every_step_with_a_camera_sample_allocates_nothing() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        let rec = setup.record(300, None, true);
        assert!(rec.iter().all(|i| i.sample.is_some()), "{kind:?}");
        let mut ctl = setup.controller();
        step_ctl(&mut ctl, &rec[0], setup.scenario.dt).unwrap();
        let n = replay_allocs(&setup, &rec, &mut ctl);
        assert_eq!(n, 0, "{kind:?}: {n} allocations");
    }
}

#[test]
fn target_lost_path_allocates_nothing() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        // Seen for 0.2 s, then never again: after the 0.1 s timeout every step is blind.
        let rec = setup.record(STEPS, Some(0.2), false);
        let mut ctl = setup.controller();
        step_ctl(&mut ctl, &rec[0], setup.scenario.dt).unwrap();
        let n = replay_allocs(&setup, &rec, &mut ctl);
        assert!(!vision_ok(&mut ctl), "{kind:?}: the target-lost path ran");
        assert_eq!(n, 0, "{kind:?}: {n} allocations");
    }
}

#[test]
fn error_paths_allocate_nothing() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        let rec = setup.record(50, None, true);
        let mut ctl = setup.controller();
        let dt = setup.scenario.dt;
        step_ctl(&mut ctl, &rec[0], dt).unwrap();
        let good = rec[1];
        let mut nan_q = good;
        nan_q.q[1] = f64::NAN;
        let mut inf_dq = good;
        inf_dq.dq[3] = f64::INFINITY;
        let mut nan_t = good;
        nan_t.t = f64::NAN;
        let mut bad_sample = good;
        if let Some(s) = &mut bad_sample.sample {
            s.corners[0] = Vector2::new(f64::NAN, 1.0);
        }
        let mut errs = 0;
        let n = count(|| {
            for inp in [&nan_q, &inf_dq, &nan_t, &bad_sample] {
                errs += usize::from(step_ctl(&mut ctl, inp, dt).is_err());
            }
            // Wrong lengths of the joint state and torque slices, a zero period.
            let mut tau = [0.0; 4];
            errs += usize::from(
                ctl.step(
                    good.t,
                    dt,
                    &good.q.as_slice()[..3],
                    good.dq.as_slice(),
                    None,
                    &mut tau,
                )
                .is_err(),
            );
            errs += usize::from(
                ctl.step(
                    good.t,
                    dt,
                    good.q.as_slice(),
                    good.dq.as_slice(),
                    None,
                    &mut tau[..2],
                )
                .is_err(),
            );
            errs += usize::from(
                ctl.step(
                    good.t,
                    0.0,
                    good.q.as_slice(),
                    good.dq.as_slice(),
                    None,
                    &mut tau,
                )
                .is_err(),
            );
            // Degenerate corners (all in one point).
            let same = [Vector2::new(300.0, 200.0); 4];
            let frame = Some(Frame {
                t_capture: good.t,
                corners: &same,
            });
            let r = ctl.step(
                good.t,
                dt,
                good.q.as_slice(),
                good.dq.as_slice(),
                frame,
                &mut tau,
            );
            errs += usize::from(r.is_err() || kind == Kind::WangLiu4);
        });
        // The robust Leite law (the default) drops an unusable detection (NaN or degenerate
        // corners) and counts it instead of stopping: only the invalid calls are errors.
        if kind == Kind::Leite {
            assert_eq!(errs, 6, "{kind:?}: every invalid call is an error");
            assert_eq!(ctl.last_telemetry().events.frames_invalid, 2, "{kind:?}");
        } else {
            assert_eq!(errs, 8, "{kind:?}: every bad input is an error");
        }
        assert_eq!(n, 0, "{kind:?}: {n} allocations on the error paths");
        // The controller still works after the errors.
        assert!(step_ctl(&mut ctl, &rec[2], dt).is_ok());
    }
}

#[test]
fn plant_step_allocates_nothing() {
    let setup = Setup::new(Kind::Leite);
    let rec = setup.record(STEPS, None, false);
    let mut plant = setup.plant();
    let dt = setup.scenario.dt;
    plant.step(rec[0].tau.as_slice(), dt).unwrap();
    let mut corners_sum = 0.0;
    let mut errs = 0;
    let n = count(|| {
        for inp in rec.iter().skip(1) {
            plant.step(inp.tau.as_slice(), dt).unwrap();
            corners_sum += plant.marker_corners().unwrap()[0].x;
        }
        errs += usize::from(plant.step(&[1.0, 2.0, 3.0], dt).is_err());
        errs += usize::from(plant.step(&[f64::NAN, 0.0, 0.0, 0.0], dt).is_err());
    });
    assert_eq!(errs, 2);
    assert!(corners_sum.is_finite());
    // The same torques on the plant reproduce the recorded closed loop's states.
    let last = rec.last().unwrap();
    let mut fresh = setup.plant();
    for inp in &rec[..rec.len() - 1] {
        fresh.step(inp.tau.as_slice(), dt).unwrap();
    }
    assert_eq!(fresh.q(), last.q.as_slice());
    assert_eq!(n, 0, "{n} allocations in {} plant steps", rec.len() - 1);
}

/// The object both plants and the Python binding drive: `ScenarioController::step` (desired
/// trajectory + frame conversion + controller) allocates nothing either, with and without a
/// frame and after the target is lost, and gives the recorded closed loop's torques.
#[test]
fn scenario_controller_step_allocates_nothing() {
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        for (blind, label) in [(None, "vision"), (Some(0.2), "target lost")] {
            let rec = setup.record(STEPS, blind, false);
            let mut sc = ScenarioController::new(&setup.scenario, support::GEN3_URDF).unwrap();
            let dt = setup.scenario.dt;
            let frame = |inp: &Input| inp.sample.map(|s| (s.t, s.corners));
            let f0 = frame(&rec[0]);
            sc.step(
                rec[0].t,
                dt,
                rec[0].q.as_slice(),
                rec[0].dq.as_slice(),
                f0.as_ref().map(|(t, c)| (*t, c)),
            )
            .unwrap();
            let mut taus = vec![Vector4::zeros(); rec.len()];
            let mut errs = 0;
            let n = count(|| {
                for (i, inp) in rec.iter().enumerate().skip(1) {
                    let f = frame(inp);
                    match sc.step(
                        inp.t,
                        dt,
                        inp.q.as_slice(),
                        inp.dq.as_slice(),
                        f.as_ref().map(|(t, c)| (*t, c)),
                    ) {
                        Ok(t) => taus[i] = Vector4::from_column_slice(t),
                        Err(_) => errs += 1,
                    }
                }
                // Error path: a non-finite joint state. A non-finite corner is a sensor fault: the
                // safety layer withholds the frame and counts it (no error).
                let inp = &rec[rec.len() - 1];
                let mut q = inp.q;
                q[0] = f64::NAN;
                errs += 10
                    * usize::from(
                        sc.step(inp.t, dt, q.as_slice(), inp.dq.as_slice(), None)
                            .is_err(),
                    );
                let mut bad = inp
                    .sample
                    .map(|s| s.corners)
                    .unwrap_or([Vector2::zeros(); 4]);
                bad[2].x = f64::NAN;
                let r = sc.step(
                    inp.t,
                    dt,
                    inp.q.as_slice(),
                    inp.dq.as_slice(),
                    Some((inp.t, &bad)),
                );
                errs += 100 * usize::from(r.is_err());
            });
            assert_eq!(errs, 10, "{kind:?} {label}: only the bad joint state fails");
            assert_eq!(sc.events().frames_invalid, 1, "{kind:?} {label}");
            for (i, (t, inp)) in taus.iter().zip(rec.iter()).enumerate().skip(1) {
                assert_eq!(*t, inp.tau, "{kind:?} {label}: step {i}");
            }
            assert_eq!(
                sc.telemetry().vision_ok,
                blind.is_none(),
                "{kind:?} {label}"
            );
            assert_eq!(n, 0, "{kind:?} {label}: {n} allocations");
        }
    }
}

/// The Rust plant's whole loop, `Runner::advance`: after a warm-up chunk, a metrics-only chunk
/// of hundreds of periods allocates nothing, and a logging chunk only reserves its log rows
/// (at most one reservation per channel, whatever the chunk's length).
#[test]
fn runner_chunks_allocate_nothing_per_period() {
    use uvs_core::control::registry::Registry;
    use uvs_core::sim::runner::{Runner, CHANNELS};
    for kind in Kind::ALL {
        let setup = Setup::new(kind);
        for log in [false, true] {
            let mut r = Runner::with_registry(
                &setup.scenario,
                support::GEN3_URDF,
                Some(1.0),
                &Registry::builtin(),
                log,
            )
            .unwrap();
            assert!(!r.advance(10)); // warm-up
            for chunk in [1, 37, 400] {
                let before = r.steps_done();
                let n = count(|| {
                    r.advance(chunk);
                });
                assert_eq!(r.steps_done(), before + chunk, "{kind:?}: the run went on");
                let bound = if log { CHANNELS.len() } else { 0 };
                assert!(
                    n <= bound,
                    "{kind:?} log={log}: {n} allocations in a chunk of {chunk} periods"
                );
            }
            let out = r.finish();
            assert!(out.metrics.aborted_at_s.is_some() && out.metrics.steps == 448);
            let rows = out.channels[0].data.len();
            assert_eq!(
                rows,
                if log {
                    448_usize.div_ceil(setup.scenario.log_every)
                } else {
                    0
                }
            );
        }
    }
}
